"""DMC-GB visual distractions for evaluation: ``color_easy``/``color_hard``/``video_easy``/
``video_hard`` (Hansen & Wang 2021, `nicklashansen/dmcontrol-generalization-benchmark`).

Only pixels change: the physics, rewards and state observations are those of the clean env.

Colour modes (facts from DMC-GB ``src/env/wrappers.py`` ``ColorWrapper`` and its tables
``src/env/data/color_{easy,hard}.pt``): once per episode DMC-GB draws one of 100 stored colour
sets and rebuilds the model with it. A set holds ``skybox_rgb`` (the skybox gradient's top
colour; ``rgb2`` stays black, the stars stay white), ``grid_rgb1`` and ``grid_rgb2`` (the floor
checker; the edge marks keep their colour) and ``self_rgb`` (the ``self`` material, the agent's
body). We read the tables: every value is the DMC default plus independent per-channel noise,
clipped to [0, 1], with standard deviation about 0.1 (easy) and 0.2 (hard), and ``grid_rgb2``
is always ``grid_rgb1 + 0.1``. The tables are not shipped; instead each episode draws fresh
colours from that fitted distribution with the episode's seeded RNG.

Video modes (DMC-GB ``VideoWrapper``): DMC-GB paints the skybox (``video_hard``: also the floor)
green and green-screens a video frame into it, one frame per env step from frame 0, a new video
per episode, the frame resized to the observation. DAVIS cannot be shipped, so the videos come
from the user (``distraction_videos=DIR`` or ``$SRCP_VIDEOS``). Instead of a chroma key we
composite exactly: a segmentation render of the same camera marks the background pixels (no
geom) and, for ``video_hard``, the floor geoms' pixels, and those take the video frame.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from pathlib import Path

import numpy as np

DISTRACTIONS = ("color_easy", "color_hard", "video_easy", "video_hard")
VIDEOS_ENV_VAR = "SRCP_VIDEOS"
# Standard deviation of the per-channel colour noise fitted to DMC-GB's tables (see above).
COLOR_SIGMA = {"color_easy": 0.1, "color_hard": 0.2}
_SELF_MATERIAL = "self"
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".gif")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


def check_distraction(name: str | None) -> str | None:
    if name is None or name in DISTRACTIONS:
        return name
    raise ValueError(f"Unknown distraction {name!r}; valid values are None or "
                     f"{list(DISTRACTIONS)}.")


@dataclasses.dataclass(frozen=True)
class _TextureSpec:
    """A MuJoCo builtin texture as written in its MJCF (what its pixels are generated from)."""

    type: str
    builtin: str
    width: int
    height: int
    rgb1: tuple[float, float, float]
    rgb2: tuple[float, float, float]
    mark: str = "none"
    markrgb: tuple[float, float, float] = (0.0, 0.0, 0.0)


# The builtin textures of the domains (dm_control suite `common/{skybox,materials}.xml`, and the
# manipulation arena for Jaco), keyed by (type, width, height as compiled). MuJoCo keeps only the
# pixels, so these tell how to regenerate them with other colours.
_SKY = _TextureSpec("skybox", "gradient", 800, 800, (.4, .6, .8), (0, 0, 0), "random", (1, 1, 1))
_KNOWN_TEXTURES = {
    (2, 800, 4800): _SKY,
    (2, 100, 600): dataclasses.replace(_SKY, width=100, height=100, mark="none"),
    (0, 300, 300, "grid"): _TextureSpec("2d", "checker", 300, 300, (.1, .2, .3), (.2, .3, .4),
                                        "edge", (.2, .3, .4)),
    (0, 300, 300, "groundplane"): _TextureSpec("2d", "checker", 300, 300, (.2, .3, .4),
                                               (.1, .2, .3), "edge", (.8, .8, .8)),
}


@functools.lru_cache(maxsize=8)
def _texture_weights(spec: _TextureSpec) -> np.ndarray:
    """Per-pixel weights (N, 3) of rgb1, rgb2 and markrgb in ``spec``'s generated texture.

    MuJoCo's builtin textures mix those three colours with the same weights in every channel,
    so generating it once with rgb1 = red, rgb2 = green, markrgb = blue reads the weights off.
    """
    import mujoco

    xml = (f'<mujoco><asset><texture name="t" type="{spec.type}" builtin="{spec.builtin}" '
           f'width="{spec.width}" height="{spec.height}" mark="{spec.mark}" rgb1="1 0 0" '
           f'rgb2="0 1 0" markrgb="0 0 1"/></asset></mujoco>')
    model = mujoco.MjModel.from_xml_string(xml)
    return model.tex_data.reshape(-1, 3).astype(np.float32) / 255.0


def texture_data(spec: _TextureSpec, rgb1, rgb2, markrgb) -> np.ndarray:
    """The uint8 pixels (flat) that MuJoCo would generate for ``spec`` with these colours."""
    w = _texture_weights(spec)
    colors = np.asarray([rgb1, rgb2, markrgb], np.float32)
    return np.clip(np.rint(w @ colors * 255.0), 0, 255).astype(np.uint8).ravel()


class ColorDistraction:
    """Recolours skybox, floor and body of a live model once per episode (DMC-GB colours)."""

    def __init__(self, physics, mode: str):
        model = physics.model
        self.sigma = COLOR_SIGMA[mode]
        self._textures: list[tuple[int, str, _TextureSpec]] = []
        for i in range(model.ntex):
            name = model.id2name(i, "texture") or ""
            key = (int(model.tex_type[i]), int(model.tex_width[i]), int(model.tex_height[i]))
            spec = _KNOWN_TEXTURES.get(key) or _KNOWN_TEXTURES.get((*key, name))
            if spec is not None and int(model.tex_nchannel[i]) == 3:
                self._textures.append((i, "sky" if spec.type == "skybox" else "floor", spec))
        self._self = [i for i in range(model.nmat)
                      if model.id2name(i, "material") == _SELF_MATERIAL]
        self._self_default = model.mat_rgba[self._self, :3].copy()

    def apply(self, physics, rng: np.random.Generator) -> list[int]:
        """Draw this episode's colours into the model; returns the changed texture ids."""
        model = physics.model

        # One draw of all noise, in a fixed order, so a seed fixes every colour.
        z_sky, z_floor, z_body = rng.normal(0.0, self.sigma, (3, 3))
        for i, role, spec in self._textures:
            if role == "sky":
                top = np.clip(np.asarray(spec.rgb1) + z_sky, 0.0, 1.0)
                data = texture_data(spec, top, spec.rgb2, spec.markrgb)
            else:
                first = np.clip(np.asarray(spec.rgb1) + z_floor, 0.0, 1.0)
                # DMC-GB: grid_rgb2 = grid_rgb1 + 0.1 (the default's offset, kept).
                second = np.clip(first + np.subtract(spec.rgb2, spec.rgb1), 0.0, 1.0)
                data = texture_data(spec, first, second, spec.markrgb)
            adr = int(model.tex_adr[i])
            model.tex_data[adr:adr + data.size] = data
        if self._self:
            model.mat_rgba[self._self, :3] = np.clip(self._self_default + z_body, 0.0, 1.0)
        return [i for i, _, _ in self._textures]


def resolve_video_dir(mode: str, videos: str | os.PathLike | None) -> Path:
    """The folder of videos for a video mode: the option, else ``$SRCP_VIDEOS``."""
    chosen = videos if videos is not None else os.environ.get(VIDEOS_ENV_VAR)
    if not chosen:
        raise ValueError(
            f"distraction={mode!r} needs background videos, which cannot be shipped (DMC-GB uses "
            f"DAVIS): pass distraction_videos=DIR (e.g. gymnasium.make(id, distraction_videos="
            f"DIR), `srcp eval --distraction-videos DIR`) or set ${VIDEOS_ENV_VAR}. DIR holds "
            f"videos {list(VIDEO_SUFFIXES)}, .npy arrays (T, H, W, 3) uint8, or folders of images.")
    path = Path(chosen).expanduser()
    if not path.is_dir():
        raise FileNotFoundError(f"Distraction video folder {str(path)!r} does not exist.")
    return path


def find_videos(folder: Path) -> list[Path]:
    """Video sources in ``folder``, sorted: video files, ``.npy`` arrays, image subfolders
    (e.g. DAVIS ``JPEGImages/480p/<name>/``), and loose images in ``folder`` as one video."""
    found = []
    for p in sorted(folder.iterdir()):
        if p.is_file() and p.suffix.lower() in (*VIDEO_SUFFIXES, ".npy"):
            found.append(p)
        elif p.is_dir() and _images(p):
            found.append(p)
    if _images(folder):
        found.append(folder)
    if not found:
        raise FileNotFoundError(
            f"No videos in {str(folder)!r}: expected video files {list(VIDEO_SUFFIXES)}, .npy "
            f"arrays (T, H, W, 3) uint8, or folders of images {list(IMAGE_SUFFIXES)}.")
    return found


def _images(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)


def _read_frames(path: Path, first_only: bool = False) -> list[np.ndarray]:
    """The frames of one video source; an unreadable one is a one-line ValueError."""
    from PIL import Image

    try:
        if path.is_dir():
            images = _images(path)[:1] if first_only else _images(path)
            return [np.asarray(Image.open(p).convert("RGB")) for p in images]
        if path.suffix.lower() == ".npy":
            arr = np.load(path, allow_pickle=False, mmap_mode="r" if first_only else None)
            return list(arr[:1] if first_only else arr)
        import imageio.v3 as iio

        frames = []
        for frame in iio.imiter(path):
            frames.append(frame)
            if first_only:
                break
        return frames
    except Exception as exc:  # ffmpeg, PIL and numpy each raise their own
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        if len(first) > 120:  # cut at a word, marked, not mid-word
            first = first[:120].rsplit(" ", 1)[0] + " …"
        raise ValueError(f"{path} cannot be read as a video ({type(exc).__name__}"
                         f"{': ' + first if first else ''}): remove or replace it.") from None


def check_videos(folder: Path) -> list[Path]:
    """The video sources of ``folder``, each checked by reading its first frame, so a bad
    file stops an evaluation before any work instead of in the middle of it."""
    sources = find_videos(folder)
    for path in sources:
        if not _read_frames(path, first_only=True):
            raise ValueError(f"{path}: the video has no frames.")
    return sources


def load_video(path: Path, size: int) -> np.ndarray:
    """Frames (T, size, size, 3) uint8 of one video source, resized bilinearly (as DMC-GB)."""
    from PIL import Image

    frames = _read_frames(path)
    out = []
    for f in frames:
        f = np.asarray(f)
        if f.ndim != 3 or f.shape[-1] < 3:
            raise ValueError(f"{path}: frames must be (H, W, 3), got {f.shape}.")
        f = f[..., :3]
        if f.dtype != np.uint8:
            f = np.clip(f, 0, 255).astype(np.uint8)
        out.append(np.asarray(Image.fromarray(f).resize((size, size), Image.BILINEAR)))
    if not out:
        raise ValueError(f"{path}: the video has no frames.")
    return np.stack(out)


class VideoDistraction:
    """Composites a video behind the scene (and, for ``video_hard``, over the floor)."""

    def __init__(self, physics, mode: str, videos: str | os.PathLike | None, size: int):
        import mujoco

        self.sources = check_videos(resolve_video_dir(mode, videos))
        self.size = size
        model = physics.model
        floor_mats = {int(model.geom_matid[g]) for g in range(model.ngeom)
                      if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE}
        floor_mats.discard(-1)
        # The floor: every plane geom drawn with a floor material (point-mass maze: its walls).
        self.floor_geoms = np.array(
            [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
             and (not floor_mats or int(model.geom_matid[g]) in floor_mats)], np.int32)
        self.hard = mode == "video_hard"
        self._cache: dict[int, np.ndarray] = {}
        self.frames: np.ndarray | None = None

    def start_episode(self, rng: np.random.Generator) -> None:
        index = int(rng.integers(len(self.sources)))
        if index not in self._cache:
            self._cache[index] = load_video(self.sources[index], self.size)
        self.frames = self._cache[index]

    def composite(self, rgb: np.ndarray, segmentation: np.ndarray, t: int) -> np.ndarray:
        import mujoco

        obj_id, obj_type = segmentation[..., 0], segmentation[..., 1]
        mask = obj_id < 0  # no object: the skybox
        if self.hard:
            mask |= (obj_type == mujoco.mjtObj.mjOBJ_GEOM) & np.isin(obj_id, self.floor_geoms)
        out = rgb.copy()
        out[mask] = self.frames[t % len(self.frames)][mask]
        return out
