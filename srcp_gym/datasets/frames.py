"""Pixels rendered from stored physics: a memory-mapped frame store and its resumable renderer.

Layout, beside the buffer::

    <dataset>/pixels/<key>/frames.npy    (n_frames, 3, H, W) uint8, every step's frame once
    <dataset>/pixels/<key>/meta.json     render settings + the episodes (name, size, offset)

``<key>`` names the look (e.g. ``64px-cam0-default``); ``meta.json`` also records the hash of
the domain's model (:func:`~srcp_gym.domains.model_hash`), and a store rendered from another
model (or before hashes were recorded) is refused until ``srcp render --force`` replaces it.
The frame of step ``s`` of the dataset
(episodes concatenated in buffer order, reset step included) is row ``offset + s``. Frame
stacks are assembled when sampling, so each frame is stored once.

Rendering writes into ``<key>.partial/`` and logs each finished episode in ``done.log`` only
after its frames are flushed, so an interrupted render (Ctrl-C, a killed worker, a crash)
resumes where it stopped; the finished store is moved into place with one atomic directory
rename, so a half-written store is never taken for a complete one.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import holder_lock, write_json_atomic
from ._pool import resolve_workers, run_jobs
from .errors import DatasetError, DatasetMismatchError, FramesNotRenderedError
from .exorl import EpisodeFile, load_buffer, read_episode, require_key

STORE_VERSION = 1
FRAMES_FILE, META_FILE, DONE_FILE = "frames.npy", "meta.json", "done.log"
SETTINGS_KEYS = ("domain", "image_size", "camera_id", "render_quality")


# -- settings ----------------------------------------------------------------------------------
def normalize_settings(settings: Mapping[str, Any]) -> dict[str, Any]:
    """The four values that decide the pixels, checked and in a canonical form."""
    from ..domains import get_domain_class
    from ..rendering import check_render_quality

    missing = [k for k in SETTINGS_KEYS if k not in settings]
    if missing:
        raise ValueError(f"Render settings need {list(SETTINGS_KEYS)}; missing {missing}.")
    domain = str(settings["domain"])
    cls = get_domain_class(domain)
    camera = settings["camera_id"]
    camera = cls.camera_id if camera is None else camera
    camera = int(camera) if isinstance(camera, (int, np.integer)) else str(camera)
    return {"domain": domain, "image_size": int(settings["image_size"]), "camera_id": camera,
            "render_quality": check_render_quality(str(settings["render_quality"]))}


def default_settings(domain: str, image_size: int = 64, camera_id: int | str | None = None,
                     render_quality: str = "default") -> dict[str, Any]:
    return normalize_settings({"domain": domain, "image_size": image_size,
                               "camera_id": camera_id, "render_quality": render_quality})


def store_key(settings: Mapping[str, Any]) -> str:
    s = normalize_settings(settings)
    camera = re.sub(r"[^\w-]+", "-", str(s["camera_id"]))
    return f"{s['image_size']}px-cam{camera}-{s['render_quality']}"


def describe(settings: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={settings.get(k)!r}" for k in SETTINGS_KEYS)


def current_model_hash(settings: Mapping[str, Any]) -> str:
    """The hash of the model the renderer builds for ``settings`` (the domain's first task)."""
    from ..domains import model_hash

    return model_hash(settings["domain"])


def model_mismatch(directory: Path, meta: Mapping[str, Any],
                   settings: Mapping[str, Any]) -> str | None:
    """Why the store in ``directory`` may show another model than the domain's (None if not)."""
    current, recorded = current_model_hash(settings), meta.get("model_hash")
    if recorded == current:
        return None
    was = f"model {recorded}" if recorded else "a model that was not recorded (an older srcp)"
    return (f"Frames in {directory} were rendered from {was}, but the {settings['domain']} model "
            f"is now {current}, so they may not look like the environment: replace them with "
            f"`srcp render --force` and the options they were rendered with.")


# -- reading -----------------------------------------------------------------------------------
class ArrayFrames:
    """Frames held in memory, (n_frames, 3, H, W) uint8 (for tests and small datasets)."""

    def __init__(self, frames: np.ndarray, settings: Mapping[str, Any] | None = None):
        frames = np.asarray(frames)
        if frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[1] != 3:
            raise ValueError(f"Frames must be (n, 3, H, W) uint8, got {frames.shape} "
                             f"{frames.dtype}.")
        self.array = frames
        self.settings = dict(settings) if settings is not None else None

    def __len__(self) -> int:
        return len(self.array)

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        return tuple(self.array.shape[1:])  # type: ignore[return-value]

    def gather(self, index: np.ndarray) -> np.ndarray:
        return self.array[index]

    def close(self) -> None:
        pass


class FrameStore(ArrayFrames):
    """A complete, read-only frame store on disk (a memory-mappable ``.npy``).

    :meth:`gather` reads the requested frames with positioned reads (``preadv``), coalescing
    consecutive rows, straight into the output array. The resident set is then the batch, not
    the file: through a memory map, the kernel maps whole page-cache folios around each touched
    frame (measured: 2,048 random frames of a 2.3 GiB store put 1.9 GiB in RSS), so RSS would
    grow towards the file size. The file still lives in the page cache when RAM allows, so
    re-reading is cheap. ``array`` is a read-only ``np.memmap`` for bulk, sequential access.
    """

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory)
        meta = read_meta(self.directory)
        if meta is None or not meta.get("complete"):
            raise FramesNotRenderedError(f"{self.directory} is not a complete frame store.")
        self.meta = meta
        self.path = self.directory / FRAMES_FILE
        size = int(meta["settings"]["image_size"])
        self._n = int(meta["n_frames"])
        self._frame_shape = (3, size, size)
        self._frame_bytes = 3 * size * size
        self.settings = dict(meta["settings"])
        fd = os.open(self.path, os.O_RDONLY)
        try:
            with open(fd, "rb", closefd=False) as f:
                shape, fortran, dtype, offset = _read_npy_header(f)
            if fortran or dtype != np.uint8 or tuple(shape) != (self._n, *self._frame_shape):
                raise DatasetError(f"{self.path}: header {shape} {dtype} does not match its "
                                   f"meta.json ({self._n} frames of 3x{size}x{size} uint8).")
            if os.fstat(fd).st_size < offset + self._n * self._frame_bytes:
                raise DatasetError(f"{self.path} is shorter than its header says: truncated.")
        except BaseException:
            os.close(fd)
            raise
        self._fd: int | None = fd
        self._offset = offset
        self._array: np.ndarray | None = None

    def __reduce__(self):
        return (type(self), (self.directory,))

    def __len__(self) -> int:
        return self._n

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        return self._frame_shape  # type: ignore[return-value]

    @property
    def episodes(self) -> list[dict[str, Any]]:
        return self.meta["episodes"]

    @property
    def array(self) -> np.ndarray:
        if self._array is None:
            self._array = np.load(self.path, mmap_mode="r")
        return self._array

    @array.setter
    def array(self, value) -> None:  # ArrayFrames.__init__ is not used here
        self._array = value

    def read(self, start: int, stop: int) -> np.ndarray:
        """Rows ``start:stop`` as a new array."""
        out = np.empty((stop - start, *self._frame_shape), np.uint8)
        self._read_into(out, start)
        return out

    def _read_into(self, out: np.ndarray, row: int) -> None:
        if self._fd is None:
            raise ValueError(f"{self.path} is closed.")
        view = memoryview(out).cast("B")
        pos, done = self._offset + row * self._frame_bytes, 0
        while done < len(view):
            n = os.preadv(self._fd, [view[done:]], pos + done)
            if n <= 0:
                raise DatasetError(f"{self.path}: unexpected end of file (truncated?).")
            done += n

    def gather(self, index: np.ndarray) -> np.ndarray:
        """``frames[index]`` for an integer array of any shape."""
        index = np.asarray(index, dtype=np.int64)
        flat = index.reshape(-1)
        if flat.size and (flat.min() < 0 or flat.max() >= self._n):
            raise IndexError(f"Frame index out of range [0, {self._n}).")
        rows, inverse = np.unique(flat, return_inverse=True)
        buf = self._scratch(len(rows))
        if len(rows):
            breaks = np.flatnonzero(np.diff(rows) != 1) + 1
            firsts = np.concatenate([[0], breaks])
            lasts = np.concatenate([breaks, [len(rows)]])
            for a, b in zip(firsts.tolist(), lasts.tolist()):
                self._read_into(buf[a:b], int(rows[a]))
        return buf[inverse.reshape(-1)].reshape(*index.shape, *self._frame_shape)

    def _scratch(self, n: int) -> np.ndarray:
        """A per-thread read buffer, reused between batches (fresh pages cost page faults)."""
        local = self.__dict__.setdefault("_local", threading.local())
        buf = getattr(local, "buf", None)
        if buf is None or len(buf) < n:
            buf = local.buf = np.empty((max(n, 1), *self._frame_shape), np.uint8)
        return buf[:n]

    def close(self) -> None:
        self._array = None
        self.__dict__.pop("_local", None)
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


def _read_npy_header(f) -> tuple[tuple[int, ...], bool, np.dtype, int]:
    version = np.lib.format.read_magic(f)
    if version == (1, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
    else:
        shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
    return shape, fortran, dtype, f.tell()


def read_meta(directory: Path) -> dict[str, Any] | None:
    try:
        with open(directory / META_FILE) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def _write_json_atomic(path: Path, data: Any) -> None:
    write_json_atomic(path, data, fsync=True)


def available_stores(pixels_dir: Path) -> list[tuple[Path, dict[str, Any]]]:
    """Complete stores under ``<dataset>/pixels`` with their settings."""
    out = []
    if pixels_dir.is_dir():
        for d in sorted(pixels_dir.iterdir()):
            if d.is_dir() and not d.name.endswith(".partial"):
                meta = read_meta(d)
                if meta and meta.get("complete"):
                    out.append((d, meta["settings"]))
    return out


def open_store(pixels_dir: str | os.PathLike, settings: Mapping[str, Any],
               render_hint: str = "") -> FrameStore:
    """The complete store rendered with ``settings``; a clear error when there is none."""
    pixels_dir = Path(pixels_dir)
    settings = normalize_settings(settings)
    target = pixels_dir / store_key(settings)
    _finalize_if_complete(target)
    meta = read_meta(target)
    if meta and meta.get("complete"):
        recorded = normalize_settings(meta["settings"])
        if recorded != settings:
            raise DatasetMismatchError(
                f"Frames in {target} were rendered with {describe(recorded)}, but the "
                f"environment renders with {describe(settings)}. Training on other pixels than "
                f"the environment shows would be silently wrong; render again.{render_hint}")
        stale = model_mismatch(target, meta, settings)
        if stale:
            raise DatasetMismatchError(stale)
        return FrameStore(target)
    others = available_stores(pixels_dir)
    partial = target.with_name(target.name + ".partial")
    if partial.is_dir():
        state = "A render with these settings was interrupted"
        todo = "continue it"
    else:
        state = "The frames have not been rendered for these settings"
        todo = "render them"
    msg = f"{state} ({describe(settings)}; expected {target}). Run{render_hint} to {todo}."
    if others:
        msg += " Frames exist for other settings only, which would not match the environment: " \
            + "; ".join(describe(s) for _, s in others) + "."
    raise FramesNotRenderedError(msg)


# -- rendering ---------------------------------------------------------------------------------
@dataclass
class RenderReport:
    store: Path
    complete: bool
    n_frames: int
    rendered_episodes: int = 0
    reused_episodes: int = 0
    remaining_episodes: int = 0
    rendered_frames: int = 0
    seconds: float = 0.0  # wall-clock time of this call's rendering, worker start-up included
    worker_seconds: float = 0.0  # summed time workers spent rendering (start-up excluded)
    skipped_files: list[Path] = field(default_factory=list)

    @property
    def frames_per_second(self) -> float:
        """Rendered frames per wall-clock second of this call (worker start-up included)."""
        return self.rendered_frames / self.seconds if self.seconds > 0 else float("nan")

    @property
    def frames_per_worker_second(self) -> float:
        """Rendering speed of one worker process (start-up excluded)."""
        w = self.worker_seconds
        return self.rendered_frames / w if w > 0 else float("nan")


_worker: dict[str, Any] = {}


def _make_renderer(settings: dict[str, Any]):
    """(domain, renderer) for a store's look, in this process."""
    from .. import rendering
    from ..domains import make_domain

    rendering.ensure_gl_backend()
    domain = make_domain(settings["domain"])
    rendering.configure_model_for_quality(domain.physics, settings["render_quality"])
    size = settings["image_size"]
    renderer = rendering.FrameRenderer(domain.physics, size, size, settings["camera_id"],
                                       settings["render_quality"])
    return domain, renderer


def _init_render_worker(settings: dict[str, Any], frames_path: str,
                        single_thread_gl: bool = False) -> None:
    if single_thread_gl:
        # Mesa's llvmpipe rasterises with one thread per core by default; with one process
        # per core, extra threads only contend (measured: 2 processes, 52 -> 65 frames/s).
        os.environ.setdefault("LP_NUM_THREADS", "1")
    domain, renderer = _make_renderer(settings)
    size = settings["image_size"]
    with open(frames_path, "rb") as f:
        offset = _read_npy_header(f)[3]
    _close_worker()
    fd = os.open(frames_path, os.O_RDWR)
    _worker.update(domain=domain, renderer=renderer, fd=fd, data_offset=offset,
                   frame_bytes=3 * size * size)


def _close_worker() -> None:
    if "fd" in _worker:
        os.close(_worker["fd"])
    _worker.clear()


def _render_physics(domain, renderer, path: str, physics: np.ndarray | None,
                    n_steps: int) -> np.ndarray:
    """The (n_steps, 3, H, W) frames of one episode's physics states, checked."""
    if physics is None:
        raise DatasetError(f"{path} has no 'physics' array, so it cannot be rendered.")
    if len(physics) != n_steps:
        raise DatasetError(f"{path} changed while rendering (now {len(physics)} steps).")
    expected = domain.get_state().shape
    if physics.shape[1:] != expected:
        raise DatasetMismatchError(
            f"{path}: physics states have {physics.shape[1]} values but {domain.name!r} has "
            f"{expected[0]}: these episodes are not from this domain (or its model differs).")
    out = np.empty((n_steps, *renderer_shape(renderer)), np.uint8)
    for i, state in enumerate(physics):
        domain.set_state(state)
        out[i] = renderer.render(domain.physics).transpose(2, 0, 1)
    return out


def _write_frames(fd: int, data_offset: int, frame_bytes: int, offset: int,
                  frames: np.ndarray) -> None:
    """One positioned write per episode, synced before the episode is reported done."""
    data = memoryview(np.ascontiguousarray(frames)).cast("B")
    pos, written = data_offset + offset * frame_bytes, 0
    while written < len(data):
        written += os.pwrite(fd, data[written:], pos + written)
    os.fdatasync(fd)


def _render_job(job: tuple[str, int, int]) -> tuple[str, int, float]:
    path, offset, n_steps = job
    start = time.perf_counter()
    physics = read_episode(path, ["physics"]).get("physics")
    out = _render_physics(_worker["domain"], _worker["renderer"], path, physics, n_steps)
    _write_frames(_worker["fd"], _worker["data_offset"], _worker["frame_bytes"], offset, out)
    return path, n_steps, time.perf_counter() - start


class _RayRenderActor:
    """A Ray actor holding one renderer; it gets physics and returns frames, so a cluster
    needs no shared file system (the driver writes the store)."""

    def __init__(self, settings: dict[str, Any]):
        os.environ.setdefault("LP_NUM_THREADS", "1")
        self.domain, self.renderer = _make_renderer(settings)

    def render(self, path: str, physics: np.ndarray, n_steps: int):
        start = time.perf_counter()
        frames = _render_physics(self.domain, self.renderer, path, physics, n_steps)
        return frames, time.perf_counter() - start


def run_render_jobs_on_ray(jobs, settings: dict[str, Any], frames_path: str, record,
                           actors: int | None = None, address: str | None = None) -> None:
    """Render ``jobs`` on Ray actors (``actors``: default one per cluster CPU, at most one
    per job); each finished episode is written and ``record``-ed here, one at a time."""
    try:
        import ray
    except ImportError as exc:
        raise ImportError("srcp render --ray needs Ray: pip install 'srcp[sweep]'.") from exc
    if not jobs:
        return
    if not ray.is_initialized():
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    n = actors or max(1, int(ray.cluster_resources().get("CPU", 1)))
    remote = ray.remote(num_cpus=1)(_RayRenderActor)
    pool = [remote.remote(settings) for _ in range(min(n, len(jobs)))]
    size = settings["image_size"]
    with open(frames_path, "rb") as f:
        data_offset = _read_npy_header(f)[3]
    fd = os.open(frames_path, os.O_RDWR)
    try:
        queue, running, idle = list(jobs), {}, list(pool)
        while queue or running:
            while queue and idle:  # two episodes in flight per actor at most
                job = queue.pop(0)
                path, _, n_steps = job
                physics = read_episode(path, ["physics"]).get("physics")
                actor = idle.pop(0)
                running[actor.render.remote(path, physics, n_steps)] = (job, actor)
            ready, _ = ray.wait(list(running), num_returns=1)
            job, actor = running.pop(ready[0])
            frames, seconds = ray.get(ready[0])
            _write_frames(fd, data_offset, 3 * size * size, job[1], frames)
            record(job, (job[0], job[2], seconds))
            idle.append(actor)
    finally:
        os.close(fd)
        for actor in pool:
            ray.kill(actor)


def renderer_shape(renderer) -> tuple[int, int, int]:
    return (3, renderer.height, renderer.width)


def _plan(files: Sequence[EpisodeFile]) -> list[dict[str, Any]]:
    plan, offset = [], 0
    for f in files:
        plan.append({"name": f.name, "size": f.size, "n_steps": f.n_steps, "offset": offset})
        offset += f.n_steps
    return plan


def _finalize_if_complete(target: Path) -> bool:
    """Move a finished ``.partial`` into place (also recovers a crash during the move)."""
    partial = target.with_name(target.name + ".partial")
    meta = read_meta(partial)
    if not (meta and meta.get("complete")):
        return False
    old = None
    if target.exists():
        old = target.with_name(f"{target.name}.old-{os.getpid()}")
        os.replace(target, old)
    os.replace(partial, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return True


def _stale_store(target: Path, settings: Mapping[str, Any]) -> str | None:
    """The refusal for a complete store at ``target`` with these settings but another model."""
    meta = read_meta(target)
    if meta and meta.get("complete") and normalize_settings(meta["settings"]) == settings:
        return model_mismatch(target, meta, settings)
    return None


def discard_stale_store(pixels_dir: str | os.PathLike, settings: Mapping[str, Any]) -> bool:
    """Remove the store of ``settings`` if it was rendered from another model than the
    domain's (what ``srcp render --force`` does first); True if one was removed."""
    settings = normalize_settings(settings)
    pixels_dir = Path(pixels_dir)
    target = pixels_dir / store_key(settings)
    if not pixels_dir.is_dir():
        return False
    with store_lock(pixels_dir / f"{target.name}.lock"):
        _finalize_if_complete(target)
        if _stale_store(target, settings) is None:
            return False
        old = target.with_name(f"{target.name}.stale-{os.getpid()}")
        os.replace(target, old)  # out of sight at once, however long the removal takes
        shutil.rmtree(old, ignore_errors=True)
        return True


def store_lock(path: Path):
    """One renderer per store (:func:`~srcp_gym.atomic.holder_lock` on ``path``)."""
    return holder_lock(path, lambda holder: DatasetError(
        f"The frame store {path.with_suffix('')} is being rendered by {holder}. Wait "
        "for it to finish (then this command finds the frames), or stop it and rerun "
        "to continue its work."))


def _check_settings_render(settings: Mapping[str, Any]) -> None:
    from ..env import SRCPEnv

    SRCPEnv(settings["domain"], obs_type="pixels", image_size=settings["image_size"],
            camera_id=settings["camera_id"], render_quality=settings["render_quality"]).close()


def render_frames(buffer_dir: str | os.PathLike, pixels_dir: str | os.PathLike,
                  settings: Mapping[str, Any], workers: int | None = None,
                  max_episodes: int | None = None, on_corrupt: str = "warn",
                  progress: bool = True, ray: bool = False,
                  ray_address: str | None = None) -> RenderReport:
    """Render every stored physics state of a buffer into a frame store (resumable).

    ``ray=True`` renders on Ray actors instead of local processes (``workers`` of them,
    default one per CPU of the cluster; ``ray_address`` e.g. ``"auto"``), with the same
    per-episode durable writes.

    ``workers`` processes render in parallel (default: one per core; 0 renders in this
    process). ``max_episodes`` stops after rendering that many episodes in this call, leaving a
    resumable partial store (``report.complete`` is then False). Episodes already rendered in
    an earlier complete store (same file name and size) are copied, not re-rendered. A store
    rendered from another model of the domain is refused (:func:`discard_stale_store` removes
    it); a partial one is started again.
    """
    settings = normalize_settings(settings)
    model = current_model_hash(settings)
    pixels_dir = Path(pixels_dir)
    _check_settings_render(settings)  # a bad camera or size fails here, before any folder
    # Read the physics once here to apply the corrupt-file policy and check it is there.
    buffer = load_buffer(buffer_dir, ["physics"], on_corrupt=on_corrupt, required=(),
                         progress=progress, keep=False, domain=settings["domain"])
    require_key(buffer, "physics", "rendered to pixels")
    plan = _plan(buffer.files)
    n_frames = sum(e["n_steps"] for e in plan)
    size = settings["image_size"]
    target = pixels_dir / store_key(settings)
    partial = target.with_name(target.name + ".partial")
    report = RenderReport(target, False, n_frames, skipped_files=[p for p, _ in buffer.skipped])
    pixels_dir.mkdir(parents=True, exist_ok=True)

    def same_look(meta: dict[str, Any] | None) -> bool:
        return bool(meta and normalize_settings(meta["settings"]) == settings
                    and meta.get("model_hash") == model)

    def complete(meta: dict[str, Any] | None) -> bool:
        return bool(meta and meta.get("complete") and meta["episodes"] == plan and same_look(meta))

    # A complete store is only read: runs sharing a dataset may all start at once.
    if complete(read_meta(target)):
        report.complete = True
        return report
    with store_lock(pixels_dir / f"{target.name}.lock"):
        _finalize_if_complete(target)
        old_meta = read_meta(target)
        if complete(old_meta):
            report.complete = True
            return report
        stale_store = _stale_store(target, settings)
        if stale_store:
            raise DatasetMismatchError(stale_store)

        meta = read_meta(partial)
        fresh = not (meta and meta.get("version") == STORE_VERSION and meta["episodes"] == plan
                     and same_look(meta) and (partial / FRAMES_FILE).exists())
        stale = None
        if fresh:
            # A partial render of another episode list (the buffer changed meanwhile): keep its
            # finished episodes as a source to copy from, then start a partial for this list.
            if meta and meta.get("version") == STORE_VERSION and (partial / FRAMES_FILE).exists() \
                    and same_look(meta):
                stale = partial.with_name(f"{partial.name}.stale-{os.getpid()}")
                os.replace(partial, stale)
            shutil.rmtree(partial, ignore_errors=True)
            partial.mkdir(parents=True)
            frames = np.lib.format.open_memmap(partial / FRAMES_FILE, mode="w+", dtype=np.uint8,
                                               shape=(n_frames, 3, size, size))
            meta = {"version": STORE_VERSION, "complete": False, "settings": settings,
                    "model_hash": model, "n_frames": n_frames, "episodes": plan,
                    "created": time.time()}
            _write_json_atomic(partial / META_FILE, meta)
            (partial / DONE_FILE).touch()
            del frames
        done_log = partial / DONE_FILE
        done = _read_done(done_log) & {e["name"] for e in plan}

        # Copy what an older complete store, or an outdated partial one, of this look already has.
        sources = []
        if old_meta and old_meta.get("complete") and same_look(old_meta):
            sources.append((target, old_meta["episodes"]))
        if stale is not None:
            finished = _read_done(stale / DONE_FILE)
            stale_meta = read_meta(stale) or {"episodes": []}
            sources.append((stale, [e for e in stale_meta["episodes"] if e["name"] in finished]))
        for source, episodes in sources:
            report.reused_episodes += _copy_episodes(source, episodes, plan, partial, done)
        if stale is not None:
            shutil.rmtree(stale, ignore_errors=True)

        todo = [e for e in plan if e["name"] not in done]
        if max_episodes is not None:
            todo = todo[:max(0, int(max_episodes))]
        workers = resolve_workers(workers, sum(e["n_steps"] for e in todo), 1000)
        by_name = {f.name: f for f in buffer.files}
        jobs = [(str(by_name[e["name"]].path), e["offset"], e["n_steps"]) for e in todo]
        bar = None
        if progress:
            from tqdm.auto import tqdm

            done_frames = sum(e["n_steps"] for e in plan if e["name"] in done)
            bar = tqdm(total=n_frames, initial=done_frames, unit="frame", desc="rendering",
                       smoothing=0.05)
        start = time.perf_counter()

        with open(done_log, "a") as log:
            def record(job, result):
                name = Path(result[0]).name
                log.write(name + "\n")
                log.flush()
                os.fsync(log.fileno())
                done.add(name)
                report.rendered_episodes += 1
                report.rendered_frames += result[1]
                report.worker_seconds += result[2]
                if bar is not None:
                    bar.update(result[1])

            try:
                if ray:
                    run_render_jobs_on_ray(jobs, settings, str(partial / FRAMES_FILE), record,
                                           actors=workers or None, address=ray_address)
                else:
                    run_jobs(jobs, _render_job, workers, record, _init_render_worker,
                             (settings, str(partial / FRAMES_FILE), workers > 1))
            finally:
                if bar is not None:
                    bar.close()
                if workers == 0 and not ray:
                    _close_worker()
        report.seconds = time.perf_counter() - start
        report.remaining_episodes = len(plan) - len(done)
        if report.remaining_episodes == 0:
            meta = dict(meta, complete=True, finished=time.time())
            _write_json_atomic(partial / META_FILE, meta)
            _finalize_if_complete(target)
            (target / DONE_FILE).unlink(missing_ok=True)
            report.complete = True
        return report


def build_store(directory: str | os.PathLike, settings: Mapping[str, Any],
                episode_steps: Sequence[int], fill, chunk: int = 4096) -> FrameStore:
    """Write a complete store from ``fill(start, stop) -> (stop - start, 3, H, W) uint8`` (no
    rendering: for synthetic data, imports and benchmarks), with plain file writes so this
    process's memory stays small, and open it."""
    settings = normalize_settings(settings)
    directory = Path(directory)
    partial = directory.with_name(directory.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    size = settings["image_size"]
    n = int(sum(episode_steps))
    plan, offset = [], 0
    for i, steps in enumerate(episode_steps):
        plan.append({"name": f"synthetic_{i}_{steps - 1}.npz", "size": 0, "n_steps": int(steps),
                     "offset": offset})
        offset += int(steps)
    with open(partial / FRAMES_FILE, "wb") as f:
        header = {"descr": "|u1", "fortran_order": False, "shape": (n, 3, size, size)}
        np.lib.format.write_array_header_2_0(f, header)
        for start in range(0, n, chunk):
            block = np.ascontiguousarray(fill(start, min(n, start + chunk)), dtype=np.uint8)
            if block.shape != (min(n, start + chunk) - start, 3, size, size):
                raise ValueError(f"fill returned {block.shape}.")
            f.write(block.data)
    meta = {"version": STORE_VERSION, "complete": True, "settings": settings,
            "model_hash": current_model_hash(settings), "n_frames": n, "episodes": plan,
            "created": time.time(), "synthetic": True}
    _write_json_atomic(partial / META_FILE, meta)
    _finalize_if_complete(directory)
    return FrameStore(directory)


def _copy_episodes(source: Path, episodes: Sequence[Mapping[str, Any]],
                   plan: Sequence[Mapping[str, Any]], partial: Path, done: set[str]) -> int:
    """Copy the frames of plan episodes found in ``source`` (same name, size and length) into
    the partial store, logging them done. Returns how many were copied."""
    rows = {(e["name"], e["size"], e["n_steps"]): e["offset"] for e in episodes}
    reuse = [(e, rows[(e["name"], e["size"], e["n_steps"])]) for e in plan
             if e["name"] not in done and (e["name"], e["size"], e["n_steps"]) in rows]
    if not reuse:
        return 0
    src = np.load(source / FRAMES_FILE, mmap_mode="r")
    dst = np.lib.format.open_memmap(partial / FRAMES_FILE, mode="r+")
    for e, offset in reuse:
        dst[e["offset"]:e["offset"] + e["n_steps"]] = src[offset:offset + e["n_steps"]]
    dst.flush()
    del src, dst
    with open(partial / DONE_FILE, "a") as log:
        for e, _ in reuse:
            log.write(e["name"] + "\n")
            done.add(e["name"])
        log.flush()
        os.fsync(log.fileno())
    return len(reuse)


def _read_done(path: Path) -> set[str]:
    try:
        text = path.read_text()
    except OSError:
        return set()
    lines = text.split("\n")
    # A line without its newline was being written when the process stopped: not done.
    return {line for line in lines[:-1] if line.endswith(".npz")}
