"""Sampling never waits: the next batch is drawn in a background thread while the current
gradient step runs.

Batches come from the one NumPy generator in the same order as without prefetching, so
training is unchanged. The draw of a pending batch has advanced that generator, so
:meth:`BatchPrefetcher.rewound` gives the state *before* it, which is what a checkpoint must
store for a resumed run to draw the same batches.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np


class BatchPrefetcher:
    """``next()`` returns ``draw()``'s next result; the one after it is drawn meanwhile."""

    def __init__(self, draw: Callable[[], Any], rng: np.random.Generator,
                 batch_size: int) -> None:
        self._draw, self._rng = draw, rng
        self.batch_size = batch_size  # what ``draw`` returns batches of
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="srcp-prefetch")
        self._pending: Future | None = None
        self._state_before: dict | None = None
        #: Seconds ``next()`` spent waiting for a batch (what prefetching did not hide).
        self.waited = 0.0

    def _submit(self) -> None:
        self._state_before = copy.deepcopy(self._rng.bit_generator.state)
        self._pending = self._pool.submit(self._draw)

    def next(self) -> Any:
        import time

        t = time.perf_counter()
        batch = self._draw() if self._pending is None else self._pending.result()
        self.waited += time.perf_counter() - t
        self._submit()
        return batch

    def rewound(self) -> dict | None:
        """The generator state before the pending draw (None when nothing is pending)."""
        if self._pending is None:
            return None
        self._pending.result()  # never read a state while the thread is drawing
        return self._state_before

    def close(self) -> None:
        """Drop the pending batch and give its draw back to the generator."""
        state = self.rewound()
        if state is not None:
            self._rng.bit_generator.state = state
        self._pending = None
        self._pool.shutdown(wait=True)
