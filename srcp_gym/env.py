"""`SRCPEnv`: one ExORL/URLB task as a Gymnasium environment, with pixel or state observations."""

from __future__ import annotations

from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np

from .distractions import ColorDistraction, VideoDistraction, check_distraction
from .domains import Domain, make_domain
from .rendering import (
    FrameRenderer,
    check_camera_and_size,
    check_render_quality,
    configure_model_for_quality,
    upload_textures,
)

OBS_TYPES = ("pixels", "states")


class SRCPEnv(gym.Env):
    """A URLB/ExORL task.

    Pixel observations are ``(3 * frame_stack, H, W)`` uint8, channel-first, oldest frame
    first; at reset the first frame is repeated. Actions live in ``[-1, 1]``; values outside
    are clipped (as dm_control's action-scale wrapper in URLB does). Episodes end by
    truncation at the domain's time limit, never by termination.

    ``info`` at every step and at reset holds ``task_rewards`` (all tasks of the domain, from
    the same physics state) and ``physics`` (the state vector of ``physics.get_state()``);
    domains with goal states (point-mass maze) add ``goal_distance`` per task.

    ``distraction`` (None, ``"color_easy"``, ``"color_hard"``, ``"video_easy"``,
    ``"video_hard"``) renders DMC-GB's evaluation distractions (see `srcp_gym.distractions`);
    video modes take their videos from ``distraction_videos`` or ``$SRCP_VIDEOS``. Physics,
    rewards and state observations are unchanged, and a reset seed fixes the distraction too.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        domain: str = "walker",
        task: str | None = None,
        obs_type: str = "pixels",
        frame_stack: int = 3,
        image_size: int = 64,
        camera_id: int | str | None = None,
        action_repeat: int = 1,
        render_quality: str = "default",
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
        distraction: str | None = None,
        distraction_videos: str | None = None,
    ):
        if obs_type not in OBS_TYPES:
            raise ValueError(f"Unknown obs_type {obs_type!r}; valid values are {list(OBS_TYPES)}.")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"Unsupported render_mode {render_mode!r}; use 'rgb_array' or None.")
        for name, value in (("frame_stack", frame_stack), ("image_size", image_size),
                            ("action_repeat", action_repeat)):
            if int(value) != value or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}.")
        self.domain: Domain = make_domain(domain, task)
        self.task = self.domain.task
        self.obs_type = obs_type
        self.frame_stack = int(frame_stack)
        self.image_size = int(image_size)
        self.action_repeat = int(action_repeat)
        self.render_quality = check_render_quality(render_quality)
        self.render_mode = render_mode
        self.camera_id = self.domain.camera_id if camera_id is None else camera_id
        full = -(-self.domain.episode_steps // self.action_repeat)
        if max_episode_steps is not None and (int(max_episode_steps) != max_episode_steps
                                              or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be a positive integer (or None for the "
                             f"domain's {full}), got {max_episode_steps!r}.")
        self.max_episode_steps = int(max_episode_steps or full)
        if obs_type == "pixels" or render_mode is not None:
            check_camera_and_size(self.domain.physics, self.camera_id, self.image_size)

        configure_model_for_quality(self.domain.physics, self.render_quality)
        self._renderer: FrameRenderer | None = None
        self._low, self._high = self.domain.action_bounds
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.domain.action_dim,), np.float32)
        if obs_type == "pixels":
            shape = (3 * self.frame_stack, self.image_size, self.image_size)
            self.observation_space = gym.spaces.Box(0, 255, shape, np.uint8)
        else:
            dim = self.domain.observation().shape[0]
            self.observation_space = gym.spaces.Box(-np.inf, np.inf, (dim,), np.float32)
        self._frames: deque[np.ndarray] = deque(maxlen=self.frame_stack)
        self.distraction = check_distraction(distraction)
        self._color = self._video = None
        if self.distraction in ("color_easy", "color_hard"):
            self._color = ColorDistraction(self.domain.physics, self.distraction)
        elif self.distraction is not None:
            self._video = VideoDistraction(self.domain.physics, self.distraction,
                                           distraction_videos, self.image_size)
        self._elapsed = 0
        self._was_reset = False

    # -- Gymnasium API ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        # dm_control's initialisers expect a RandomState; derive it from the env's own RNG.
        episode_seed = int(self.np_random.integers(2**31))
        self.domain.reset(np.random.RandomState(episode_seed))
        # The distraction's RNG derives from the same draw: the env's RNG stream (and so every
        # later episode's physics) stays that of the clean env.
        self._start_distraction(np.random.default_rng((episode_seed, 0xD15)))
        self._elapsed = 0
        self._was_reset = True
        if self.obs_type == "pixels":
            frame = self._render_obs_frame()
            self._frames.clear()
            self._frames.extend([frame] * self.frame_stack)
        return self._observation(), self._info()

    def step(self, action):
        if not self._was_reset:
            raise gym.error.ResetNeeded("Call reset() before step() (gymnasium.make does this "
                                        "check for you).")
        control = self._to_control(action)
        reward = 0.0
        for _ in range(self.action_repeat):
            self.domain.step(control)
            reward += self.domain.reward()
        self._elapsed += 1
        if self.obs_type == "pixels":
            self._frames.append(self._render_obs_frame())
        truncated = self._elapsed >= self.max_episode_steps
        return self._observation(), float(reward), False, truncated, self._info()

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self._render_obs_frame()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- physics access (used by datasets and relabelling) ------------------------------------
    @property
    def physics(self):
        return self.domain.physics

    def get_physics_state(self) -> np.ndarray:
        return self.domain.get_state()

    def set_physics_state(self, state: np.ndarray) -> None:
        """Restore a stored physics state; observations then render that state."""
        self.domain.set_state(state)
        self._was_reset = True
        if self.obs_type == "pixels":
            frame = self._render_obs_frame()
            self._frames.clear()
            self._frames.extend([frame] * self.frame_stack)

    def goal_observation(self, task: str | None = None) -> np.ndarray:
        """The observation at ``task``'s goal (default: this env's task), at rest.

        Only domains with goal states have one (point-mass maze). The env's own state and
        frame stack are left as they were. Pixel goals show this env's target marker, so
        make the env with the goal's task.
        """
        goal = self.domain.goal_state(task or self.task)
        saved, frames = self.domain.get_state(), list(self._frames)
        self.set_physics_state(goal)
        obs = self._observation()
        self.domain.set_state(saved)
        self._frames.clear()
        self._frames.extend(frames)
        return obs

    def render_frame(self) -> np.ndarray:
        """The current observation camera image, (H, W, 3) uint8."""
        return self._render_obs_frame()

    @property
    def render_settings(self) -> dict[str, Any]:
        """What decides the pixels: datasets and evaluation compare these."""
        return {
            "domain": self.domain.name,
            "image_size": self.image_size,
            "camera_id": self.camera_id,
            "render_quality": self.render_quality,
        }

    # -- helpers ------------------------------------------------------------------------------
    def _to_control(self, action) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(
                f"Action must have shape {self.action_space.shape} for {self.domain.name}, "
                f"got {a.shape}."
            )
        if not np.all(np.isfinite(a)):
            raise ValueError(f"Action contains NaN or inf: {a}.")
        a = np.clip(a, -1.0, 1.0)
        return self._low + (a + 1.0) * 0.5 * (self._high - self._low)

    def _start_distraction(self, rng: np.random.Generator) -> None:
        if self._color is not None:
            changed = self._color.apply(self.domain.physics, rng)
            upload_textures(self.domain.physics, changed)
        elif self._video is not None:
            self._video.start_episode(rng)

    def _render_obs_frame(self) -> np.ndarray:
        if self._renderer is None:
            self._renderer = FrameRenderer(
                self.domain.physics, self.image_size, self.image_size, self.camera_id,
                self.render_quality,
            )
        frame = self._renderer.render(self.domain.physics)
        if self._video is not None and self._video.frames is not None:
            # The video advances one frame per env step, from frame 0 at reset (as DMC-GB).
            frame = self._video.composite(frame, self._renderer.render_segmentation(),
                                          self._elapsed)
        return frame

    def _observation(self) -> np.ndarray:
        if self.obs_type == "pixels":
            return np.concatenate([f.transpose(2, 0, 1) for f in self._frames], axis=0)
        return self.domain.observation()

    def _info(self) -> dict[str, Any]:
        info = {"task_rewards": self.domain.task_rewards(), "physics": self.domain.get_state()}
        distances = self.domain.goal_distances()
        if distances is not None:
            info["goal_distance"] = distances
        return info
