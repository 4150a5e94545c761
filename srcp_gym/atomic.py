"""Atomic file writes: a reader sees the old file or the new one, never half of one."""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, keep_suffix: bool = False,
                fsync: bool = False) -> Iterator[Path]:
    """A hidden temporary path beside ``path``, renamed onto it when the block succeeds and
    removed when it raises. ``keep_suffix`` ends the temporary name with ``path``'s suffix,
    for writers that choose the format from it (``savefig``, ``np.savez``, SB3's ``save``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pid = os.getpid()
    tmp = path.with_name(f".{path.stem}.{pid}.tmp{path.suffix}" if keep_suffix
                         else f".{path.name}.{pid}.tmp")
    try:
        yield tmp
        if fsync:
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_json_atomic(path: str | os.PathLike, data: Any, fsync: bool = False) -> Path:
    with atomic_path(path, fsync=fsync) as tmp:
        with open(tmp, "w") as f:
            json.dump(data, f, indent=1)
    return Path(path)


def save_figure(fig: Any, path: str | os.PathLike, dpi: int = 110) -> Path:
    """``fig.savefig`` atomically (a reader never sees half a PNG), then close the figure."""
    import matplotlib.pyplot as plt

    with atomic_path(path, keep_suffix=True) as tmp:
        fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
    return Path(path)


@contextlib.contextmanager
def holder_lock(path: str | os.PathLike, busy: Callable[[str], Exception]) -> Iterator[None]:
    """An exclusive ``flock`` on the file ``path``, which names its holder (pid, host, since
    when). A second taker gets ``busy(holder)`` raised at once. The kernel drops the lock
    when its holder dies, so a crashed holder's lock is taken over. (No locks on Windows.)"""
    try:
        import fcntl
    except ImportError:
        yield
        return
    import socket
    import time

    f = open(path, "a+")
    try:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            raise busy(f.read().strip() or "another process") from None
        f.seek(0)
        f.truncate()
        f.write(f"pid {os.getpid()} on {socket.gethostname()} since "
                f"{time.strftime('%Y-%m-%d %H:%M:%S')}")
        f.flush()
        yield
    finally:
        f.close()
