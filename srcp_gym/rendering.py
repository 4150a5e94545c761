"""Headless rendering: GL backend selection and the two render looks."""

from __future__ import annotations

import os
import sys
import weakref

import numpy as np

RENDER_QUALITIES = ("default", "fast")

# GL state does not survive fork(): a child that renders on the display its parent rendered
# on hangs (Mesa's threads are gone). With EGL, every fork first releases the contexts and the
# display, and each process builds its own on its next render. Other backends refuse in the
# child (_GL_PID), with a message, instead of hanging.
_GL_PID: int | None = None
_LIVE: weakref.WeakSet[FrameRenderer] = weakref.WeakSet()
_EGL_USED = False  # a context was made on the display since it was initialised
_EGL_RELEASED = False  # the display was terminated before a fork: initialise it before use

# The fast look disables what costs most on a software rasteriser.
_FAST_FLAGS = {"shadow": False, "reflection": False}


def ensure_gl_backend() -> None:
    """Pick a headless GL backend when the user has not chosen one."""
    if not os.environ.get("MUJOCO_GL"):
        os.environ["MUJOCO_GL"] = "egl"
    if os.environ["MUJOCO_GL"] == "osmesa":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    elif os.environ["MUJOCO_GL"] == "egl":
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


def load_gl_backend() -> None:
    """Import dm_control's MuJoCo bindings (which load the GL backend) before any domain
    does, turning a broken GL stack into one message that says what to install."""
    ensure_gl_backend()
    try:
        import dm_control.mujoco  # noqa: F401
    except (ImportError, AttributeError, RuntimeError) as exc:
        raise RuntimeError(gl_help(exc)) from exc


def check_render_quality(quality: str) -> str:
    if quality not in RENDER_QUALITIES:
        raise ValueError(
            f"Unknown render_quality {quality!r}; valid values are {list(RENDER_QUALITIES)}."
        )
    return quality


def settings_diff(reference, other) -> dict:
    """``{key: (reference's, other's)}`` for the render settings both name and that differ
    (a model's or dataset's look against an env's)."""
    return {k: (reference[k], v) for k, v in dict(other).items()
            if k in reference and reference[k] != v}


def configure_model_for_quality(physics, quality: str) -> None:
    """Apply the model-side part of a render look (must happen before the first render)."""
    if check_render_quality(quality) == "fast":
        physics.model.vis.quality.offsamples = 0


def check_camera_and_size(physics, camera_id, image_size: int) -> None:
    """Raise ValueError for a camera the model lacks or a size its offscreen buffer cannot
    hold, before any OpenGL is touched."""
    model = physics.model
    names = [model.id2name(i, "camera") for i in range(model.ncam)]
    if isinstance(camera_id, str):
        if camera_id not in names:
            raise ValueError(f"The model has no camera {camera_id!r}; its cameras are "
                             f"{names} (ids 0..{model.ncam - 1}, or -1 for the free camera).")
    elif not -1 <= int(camera_id) < model.ncam:
        raise ValueError(f"camera_id {camera_id} does not exist: the model has {model.ncam} "
                         f"camera(s) {names}, ids 0..{model.ncam - 1} (or -1, the free camera).")
    limit = min(int(model.vis.global_.offwidth), int(model.vis.global_.offheight))
    if not 1 <= int(image_size) <= limit:
        raise ValueError(f"image_size must be between 1 and {limit} (the model's offscreen "
                         f"buffer), got {image_size}.")


class FrameRenderer:
    """Renders one camera of a physics at a fixed size, reusing the MuJoCo scene between frames."""

    def __init__(self, physics, height: int, width: int, camera_id, quality: str = "default"):
        self.height, self.width, self.camera_id = height, width, camera_id
        self.quality = check_render_quality(quality)
        self._flags = _FAST_FLAGS if quality == "fast" else None
        self._physics = None
        self._camera = None
        self.bind(physics)

    def bind(self, physics) -> None:
        if physics is self._physics and self._camera is not None:
            return
        from dm_control.mujoco.engine import Camera

        global _GL_PID, _EGL_RELEASED, _EGL_USED
        if _EGL_RELEASED:
            egl = _egl()
            egl.EGL.eglInitialize(egl.EGL_DISPLAY, None, None)
            _EGL_RELEASED = False
        if _GL_PID is not None and _GL_PID != os.getpid():
            raise RuntimeError(
                "This process was forked after its parent had rendered with OpenGL, and the GL "
                "driver cannot be used after fork() (it would hang). Start worker processes with "
                "'forkserver' or 'spawn': gymnasium.make_vec(..., vectorization_mode='async', "
                "vector_kwargs={'context': 'forkserver'}), or SB3's SubprocVecEnv (forkserver "
                "by default)."
            )
        self._physics = physics
        try:
            self._camera = Camera(physics, self.height, self.width, self.camera_id)
        except Exception as exc:  # the GL stack fails in many different exception types
            raise RuntimeError(gl_help(exc)) from exc
        if _egl() is None:
            _GL_PID = os.getpid()
        else:
            _EGL_USED = True
        _LIVE.add(self)

    def render(self, physics=None):
        """Return an (H, W, 3) uint8 frame of the current physics state."""
        if physics is not None or self._camera is None:  # None: released by a fork
            self.bind(physics if physics is not None else self._physics)
        # dm_control returns a view of a buffer it reuses: copy, or stacked frames alias.
        return self._camera.render(render_flag_overrides=self._flags).copy()

    def render_segmentation(self) -> np.ndarray:
        """(H, W, 2) int32 of the last bound physics: object id (-1: none) and object type."""
        if self._camera is None:
            self.bind(self._physics)
        return self._camera.render(segmentation=True).copy()

    def close(self) -> None:
        self._camera = None
        self._physics = None
        _LIVE.discard(self)

    def _release(self) -> None:
        """Free the GL context (the next render builds one); the physics stays bound."""
        self._camera = None
        if self._physics is not None and getattr(self._physics, "_contexts", None):
            self._physics._free_rendering_contexts()


def _egl():
    """dm_control's EGL renderer module if this process uses EGL, else None."""
    return sys.modules.get("dm_control._render.pyopengl.egl_renderer")


def _release_egl_before_fork() -> None:
    global _EGL_RELEASED, _EGL_USED
    egl = _egl()
    if egl is None or not _EGL_USED:
        return
    for renderer in list(_LIVE):
        renderer._release()
    egl.EGL.eglReleaseThread()
    egl.EGL.eglTerminate(egl.EGL_DISPLAY)
    _EGL_RELEASED, _EGL_USED = True, False


os.register_at_fork(before=_release_egl_before_fork)


def upload_textures(physics, texture_ids) -> None:
    """Send edited ``model.tex_data`` to the GPU; a context made later uploads it itself."""
    import mujoco

    if getattr(physics, "_contexts", None) is None:
        return
    contexts = physics.contexts
    with contexts.gl.make_current() as ctx:
        for tex_id in texture_ids:
            ctx.call(mujoco.mjr_uploadTexture, physics.model.ptr, contexts.mujoco.ptr, tex_id)


def gl_help(exc: BaseException) -> str:
    backend = os.environ.get("MUJOCO_GL", "")
    return (
        f"MuJoCo could not create a headless OpenGL context with MUJOCO_GL={backend!r} "
        f"({type(exc).__name__}: {exc}). Install the EGL runtime "
        "(Debian/Ubuntu: `apt-get install libegl1 libgl1`), or the software "
        "renderer and select it (`apt-get install libosmesa6`, then `export MUJOCO_GL=osmesa`)."
    )
