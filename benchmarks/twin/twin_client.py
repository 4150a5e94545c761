"""Our side of the persistent authors' worker (``authors_worker.py --serve``).

:class:`AuthorsAgent` starts the authors' python on a private unix socket and keeps their
agent alive across updates: ``init`` builds it (their weights come back, to load into ours),
``update`` runs their ``agent.update`` on one of our batches, ``save`` / ``load`` checkpoint
it, ``act`` and ``infer`` are their own policy and skill inference.
"""

from __future__ import annotations

import os
import secrets
import subprocess
import tempfile
import time
from multiprocessing.connection import Listener
from typing import Any

import numpy as np
from equivalence import ACTION_DIM, WORKER, authors_env

#: The γ their replay buffer multiplies into each transition's discount (sf.py's 0.98).
SF_DISCOUNT = 0.98


def authors_batch(batch: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """One of our sampler's batches as their ``EpisodeBatch`` fields (as equivalence.py
    feeds them): our ``goal`` (future or random with p 0.375) is their ``future_obs``,
    which is what their HILP φ and FB read as the goal; ``discount`` is γ·discount, (B, 1)."""
    return {"obs": batch["obs"], "next_obs": batch["next_obs"], "future_obs": batch["goal"],
            "action": np.asarray(batch["action"], np.float32),
            "discount": (SF_DISCOUNT * np.asarray(batch["discount"], np.float32))[:, None]}


def lockstep_update(theirs: AuthorsAgent, model: Any, batch: dict[str, np.ndarray],
                    step: int) -> tuple[dict[str, float], dict[str, float], float, float]:
    """One update of both sides on ``batch``: theirs is sent first and runs in its process
    while ours runs here. Returns (our logs, their metrics, our seconds, both's seconds)."""
    t = time.perf_counter()
    theirs.send(cmd="update", batch=authors_batch(batch), step=step)
    logs = model.train_step(model._batch_to_tensors(batch))
    t_ours = time.perf_counter() - t
    metrics = theirs.receive()["metrics"]
    return logs, metrics, t_ours, time.perf_counter() - t


class AuthorsAgent:
    """A live authors' agent in its own venv; every call is one message and its reply."""

    def __init__(self, threads: int = 1) -> None:
        _, python = authors_env()
        self._dir = tempfile.TemporaryDirectory(prefix="srcp_twin_")
        address = os.path.join(self._dir.name, "socket")
        key = secrets.token_bytes(16)
        listener = Listener(address, family="AF_UNIX", authkey=key)
        env = {**os.environ, "OMP_NUM_THREADS": str(threads), "PYTHONPATH": "",
               "SRCP_TWIN_AUTHKEY": key.hex()}
        self.proc = subprocess.Popen([python, WORKER, "--serve", address], env=env,
                                     stdout=subprocess.DEVNULL)
        self.threads = threads
        # A worker that dies before connecting would leave accept() waiting for ever.
        listener._listener._socket.settimeout(300)  # type: ignore[attr-defined]
        try:
            self.conn = listener.accept()
        finally:
            listener.close()
        self.versions: dict[str, str] = {}
        self._pending = False

    def _call(self, **msg: Any) -> dict[str, Any]:
        self.send(**msg)
        return self.receive()

    def send(self, **msg: Any) -> None:
        """Send without waiting (``receive`` gets the reply): our update runs meanwhile."""
        if self._pending:
            raise RuntimeError("a reply is still pending")
        self.conn.send(msg)
        self._pending = True

    def receive(self) -> dict[str, Any]:
        reply = self.conn.recv()
        self._pending = False
        if "error" in reply:
            raise RuntimeError(f"the authors' worker failed:\n{reply['error']}")
        return reply

    def init(self, agent: str, obs_type: str, obs_shape: tuple[int, ...], sizes: dict[str, int],
             batch_size: int, seed: int, action_dim: int = ACTION_DIM) -> dict[str, np.ndarray]:
        """Build their agent (seeded); returns its initial state dict (numpy)."""
        job = dict(agent=agent, obs_type=obs_type, obs_shape=list(obs_shape),
                   action_dim=action_dim, sizes=dict(sizes), batch_size=batch_size, seed=seed,
                   threads=self.threads)
        reply = self._call(cmd="init", job=job)
        self.versions = reply["versions"]
        return reply["init"]

    def update(self, batch: dict[str, np.ndarray], step: int) -> dict[str, float]:
        return self._call(cmd="update", batch=authors_batch(batch), step=step)["metrics"]

    def save(self, path: str) -> None:
        self._call(cmd="save", path=os.path.abspath(path))

    def load(self, path: str) -> None:
        self._call(cmd="load", path=os.path.abspath(path))

    def act(self, obs: np.ndarray, z: np.ndarray) -> np.ndarray:
        return self._call(cmd="act", obs=obs, z=z)["action"]

    def infer(self, obs: np.ndarray, reward: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        return self._call(cmd="infer", obs=obs, reward=reward, next_obs=next_obs)["z"]

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                if not self._pending:
                    self._call(cmd="close")
            except (EOFError, OSError, RuntimeError):
                pass
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self._dir.cleanup()

    def __enter__(self) -> AuthorsAgent:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
