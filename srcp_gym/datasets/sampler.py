"""Episode-aware index sampling: which dataset steps make up a training batch.

Steps of all episodes are concatenated (reset step included), so episode ``e`` owns the step
rows ``starts[e] .. starts[e] + lengths[e]`` and has ``lengths[e]`` transitions. A sampled
transition is identified by its observation row ``c``: ``(obs = c, action = c + 1,
next_obs = c + 1)``. Frame stacks of ``k`` frames end at a row and are clamped at the episode
start (the first frame repeats), as the environments do at reset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class BatchIndex:
    """Row indices of one batch (all shape ``(B,)``, int64)."""

    obs: np.ndarray  # observation row c
    start: np.ndarray  # first row of c's episode
    future: np.ndarray  # c + Geometric(1 - gamma), clipped to the episode's last row
    goal: np.ndarray  # the future row, or a random dataset row with probability p_randomgoal
    goal_start: np.ndarray  # first row of the goal's episode
    random_goal: np.ndarray  # bool, which goals are random rows


class EpisodeIndex:
    """Where each episode's rows and transitions are, with vectorised look-ups."""

    def __init__(self, lengths):
        lengths = np.asarray(lengths, dtype=np.int64).reshape(-1)
        if len(lengths) == 0:
            raise ValueError("A dataset needs at least one episode.")
        if np.any(lengths < 1):
            raise ValueError("Every episode needs at least one transition.")
        self.lengths = lengths
        self.steps = lengths + 1
        self.starts = np.concatenate([[0], np.cumsum(self.steps)[:-1]])
        self.transition_starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        self.n_episodes = len(lengths)
        self.n_transitions = int(lengths.sum())
        self.n_steps = int(self.steps.sum())

    def episode_of_step(self, rows: np.ndarray) -> np.ndarray:
        return np.searchsorted(self.starts, rows, side="right") - 1

    def transition_rows(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Observation row and episode start of transitions ``t`` (0 .. n_transitions - 1)."""
        t = np.asarray(t, dtype=np.int64)
        e = np.searchsorted(self.transition_starts, t, side="right") - 1
        return self.starts[e] + (t - self.transition_starts[e]), self.starts[e]

    def all_transition_rows(self) -> np.ndarray:
        """Observation row of every transition, in order (n_transitions,)."""
        return self.transition_rows(np.arange(self.n_transitions))[0]

    @staticmethod
    def stack(rows: np.ndarray, starts: np.ndarray, k: int) -> np.ndarray:
        """(B, k) rows of the k-frame stack ending at ``rows``, clamped at ``starts``."""
        offsets = np.arange(1 - k, 1, dtype=np.int64)
        return np.maximum(rows[:, None] + offsets, starts[:, None])

    def sample(self, batch_size: int, rng: np.random.Generator, p_randomgoal: float = 0.375,
               future_discount: float = 0.99) -> BatchIndex:
        """Uniform transitions with geometric future rows and HILP-style goals.

        The same number of random draws is made whatever the probabilities, in a fixed order,
        so a seeded Generator gives the same batch.
        """
        if int(batch_size) != batch_size or batch_size < 1:
            raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}.")
        if not 0.0 <= p_randomgoal <= 1.0:
            raise ValueError(f"p_randomgoal must be in [0, 1], got {p_randomgoal}.")
        if not 0.0 <= future_discount < 1.0:
            raise ValueError(f"future_discount must be in [0, 1), got {future_discount}.")
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator (np.random.default_rng(seed)).")
        b = int(batch_size)
        t = rng.integers(self.n_transitions, size=b)
        offset = rng.geometric(1.0 - future_discount, size=b)
        coin = rng.random(b)
        random_row = rng.integers(self.n_steps, size=b)
        e = np.searchsorted(self.transition_starts, t, side="right") - 1
        start = self.starts[e]
        obs = start + (t - self.transition_starts[e])
        last = start + self.lengths[e]
        future = np.minimum(obs + offset, last)
        random_goal = coin < p_randomgoal
        goal = np.where(random_goal, random_row, future)
        goal_start = np.where(random_goal, self.starts[self.episode_of_step(random_row)], start)
        return BatchIndex(obs, start, future, goal, goal_start, random_goal)
