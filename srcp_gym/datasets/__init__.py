"""Offline datasets for srcp_gym: ExORL's format, pixels rendered from physics, relabelling,
collection, an episode-aware sampler and the offline-dataset Gymnasium wrapper.

Typical use::

    ds = load_dataset("rnd", "walker", "pixels")          # <root>/walker/rnd/buffer/*.npz
    batch = ds.sample(512, np.random.default_rng(0))       # obs (512, 9, 64, 64) uint8, ...
    rewards = ds.relabel("walk")                           # (n_transitions,) float32

    env = gymnasium.make("SRCP/WalkerPixels-v0", dataset="rnd")
    ds = env.get_wrapper_attr("dataset")

The dataset root is ``$SRCP_DATA`` or ``~/.srcp/datasets``; a path can always be given.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._lazy import lazy_attributes

# Imported on first use (PEP 562): the CLI's parsers import this package, and its modules load
# numpy, dm_control or Ray.
_LAZY = {
    **dict.fromkeys(("AGENTS", "RandomAgent", "RandomSkillAgent", "make_agent", "register_agent"),
                    "agents"),
    **dict.fromkeys(("CollectReport", "collect"), "collect"),
    **dict.fromkeys(("OfflineDataset", "StackedFrames", "load_dataset", "not_found_message"),
                    "dataset"),
    **dict.fromkeys(("CorruptEpisodeError", "CorruptEpisodeWarning", "DatasetError",
                     "DatasetMismatchError", "DatasetNotFoundError", "FramesNotRenderedError"),
                    "errors"),
    **dict.fromkeys(("read_episode", "scan_buffer", "write_episode"), "exorl"),
    **dict.fromkeys(("FrameStore", "RenderReport", "default_settings", "render_frames"),
                    "frames"),
    **dict.fromkeys(("dataset_name", "default_root", "locate"), "paths"),
    "OfflineDatasetWrapper": "wrapper",
}
_LAZY = {name: f"srcp_gym.datasets.{module}" for name, module in _LAZY.items()}

if TYPE_CHECKING:  # for type checkers and the API docs (griffe), which read no __getattr__
    from .agents import AGENTS, RandomAgent, RandomSkillAgent, make_agent, register_agent
    from .collect import CollectReport, collect
    from .dataset import OfflineDataset, StackedFrames, load_dataset
    from .dataset import not_found_message as not_found_message  # not in __all__
    from .errors import (
        CorruptEpisodeError,
        CorruptEpisodeWarning,
        DatasetError,
        DatasetMismatchError,
        DatasetNotFoundError,
        FramesNotRenderedError,
    )
    from .exorl import read_episode, write_episode
    from .exorl import scan_buffer as scan_buffer
    from .frames import FrameStore, RenderReport, default_settings, render_frames
    from .paths import dataset_name as dataset_name
    from .paths import default_root, locate
    from .wrapper import OfflineDatasetWrapper


def render_dataset(name_or_path, domain: str, *, root=None, render_settings=None,
                   image_size: int = 64, camera_id=None, render_quality: str = "default",
                   workers: int | None = None, max_episodes: int | None = None,
                   on_corrupt: str = "warn", progress: bool = True,
                   work_dir=None, ray: bool = False, ray_address: str | None = None
                   ) -> RenderReport:
    """Render (or finish rendering) the frames of a dataset given by name or path
    (``work_dir``: write the frames there instead of beside the buffer; ``ray``: on a Ray
    cluster, see :func:`render_frames`)."""
    from .dataset import not_found_message
    from .errors import DatasetNotFoundError
    from .exorl import scan_buffer
    from .frames import default_settings, render_frames
    from .paths import dataset_name, locate

    loc = locate(name_or_path, domain, root, work_dir)
    dataset_name(loc.directory.name)  # the rule collect and pretrain apply
    settings = render_settings or default_settings(domain, image_size, camera_id,
                                                   render_quality)
    if not scan_buffer(loc.buffer):
        raise DatasetNotFoundError(not_found_message(loc, domain, str(name_or_path)))
    return render_frames(loc.buffer, loc.pixels, settings, workers=workers,
                         max_episodes=max_episodes, on_corrupt=on_corrupt, progress=progress,
                         ray=ray, ray_address=ray_address)


__all__ = [
    "AGENTS", "CollectReport", "CorruptEpisodeError", "CorruptEpisodeWarning", "DatasetError",
    "DatasetMismatchError", "DatasetNotFoundError", "FrameStore", "FramesNotRenderedError",
    "OfflineDataset", "OfflineDatasetWrapper", "RandomAgent", "RandomSkillAgent",
    "RenderReport", "StackedFrames", "collect", "default_root", "default_settings",
    "load_dataset", "locate", "make_agent", "read_episode", "register_agent", "render_dataset",
    "render_frames", "write_episode",
]

__getattr__, __dir__ = lazy_attributes(globals(), _LAZY, __all__)
