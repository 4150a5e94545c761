"""SRCP (Saliency-guided Representation with Consistency Policy) as an offline SB3 algorithm.

``learn(total_timesteps)`` performs one gradient step per timestep on batches drawn
from an offline dataset (attached to the env, or passed as ``dataset=``); the env
is never reset or stepped. Each step follows the paper's Algorithm 1 (DESIGN §4):

1. sample a batch and the training skills z;
2. encode the augmented obs, next_obs and goals;
3. the encoder objective (SRCP: dynamics loss with saliency, updating encoder + ICM);
4. the representation's losses (ψ and φ, or FB) on detached encodings;
5. the actor loss;
6. soft-update the targets.

A method is a choice of three components (:mod:`srcp_sb3.srcp.components`): ``encoder_loss``
(``ENCODER_OBJECTIVES``), ``features`` (``"fb"`` or ψ over ``BASIC_FEATURES``) and ``actor``
(``ACTORS``); :data:`srcp_sb3.methods.PRESETS` names the paper's.
"""

from __future__ import annotations

import inspect
import io
import pathlib
import time
import warnings
import zipfile
import zlib
from collections import deque
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common import utils
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper
from torch import Tensor

from srcp_sb3.common.callbacks import OfflineProgressBarCallback
from srcp_sb3.common.compilation import compile_networks, compile_options
from srcp_sb3.common.precision import (
    autocast,
    check_precision,
    keep_fp32_boundaries,
    resolve_precision,
)
from srcp_sb3.common.prefetch import BatchPrefetcher
from srcp_sb3.common.torch_utils import param_dtype
from srcp_sb3.srcp.components.actors import ACTORS
from srcp_sb3.srcp.components.base import Loss, TrainStep
from srcp_sb3.srcp.components.basic_features import BASIC_FEATURES
from srcp_sb3.srcp.components.encoder_objectives import ENCODER_OBJECTIVES, EncoderObjective
from srcp_sb3.srcp.components.representations import REPRESENTATIONS
from srcp_sb3.srcp.policies import (
    CnnPolicy,
    MlpPolicy,
    SRCPPolicy,
    check_action_space,
    check_components,
    representation_name,
)

SelfSRCP = TypeVar("SelfSRCP", bound="SRCP")

_DEFAULT: Any = object()
#: Constructor arguments whose attribute has another name.
_ATTRIBUTE = {"features": "features_type", "actor": "actor_type"}
#: Version of the saved-model layout; 1 (no ``saved_format``): before the components.
FORMAT = 2


def _check_model_file(path: Any) -> Any:
    """The path SB3 will open, or a FileNotFoundError that names the file looked for."""
    if not isinstance(path, str | pathlib.Path):
        return path
    p = pathlib.Path(path)
    candidates = [p] if p.suffix == ".zip" else [p, p.with_name(p.name + ".zip")]
    for c in candidates:
        if c.is_file():
            return c
    raise FileNotFoundError(f"No model file at {' or '.join(map(str, candidates))}.")


def check_observation(obs: Any, space: spaces.Box) -> None:
    """Raise ValueError unless ``obs`` (one observation or a batch) fits ``space``."""
    arr = np.asarray(obs)
    shape = tuple(space.shape)
    if arr.shape != shape and (arr.ndim != len(shape) + 1 or arr.shape[1:] != shape):
        hint = ""
        if len(shape) == 3 and arr.shape[-3:] == (shape[1], shape[2], shape[0]):
            hint = " (these look channels-last: the env's frames are channels-first)"
        raise ValueError(f"Observations must have shape {shape} or (N, *{shape}), got "
                         f"{arr.shape}{hint}.")
    expected = f"{space.dtype} in [{np.min(space.low)}, {np.max(space.high)}]"
    if np.issubdtype(space.dtype, np.integer):
        if not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(
                f"Observations must be {expected} (pixels as stored by the env), got "
                f"{arr.dtype}{' in [0, 1]' if arr.size and arr.max() <= 1 else ''}: pass the "
                "env's uint8 frames, not normalised floats.")
    elif not np.issubdtype(arr.dtype, np.number) or not np.isfinite(arr).all():
        raise ValueError(f"Observations must be finite {expected}, got NaN, inf or "
                         f"{arr.dtype} values.")
    if arr.size and (np.any(arr < space.low) or np.any(arr > space.high)):
        raise ValueError(f"Observations must be {expected}; got values in "
                         f"[{arr.min()}, {arr.max()}].")


class NonFiniteLossError(FloatingPointError):
    """A loss became NaN or infinite; training stopped before applying the update."""


class SRCP(OffPolicyAlgorithm):
    """SRCP: offline zero-shot RL from a reward-free dataset (CVPR 2026).

    Defaults are the authors' released code (DESIGN §4); where the paper's text
    differs, the paper's value is an option (noted below).

    :param policy: ``"CnnPolicy"`` (pixels), ``"MlpPolicy"`` (states) or a policy class.
    :param env: env (or id) carrying the dataset (``env.get_wrapper_attr("dataset")``);
        may be ``None`` when ``dataset`` is given.
    :param learning_rate: Adam learning rate (float or SB3 schedule), 1e-4.
    :param batch_size: batch size, 512.
    :param dataset: offline dataset (``OfflineDataset`` interface); overrides the env's.
    :param z_dim: skill dimension d, 50.
    :param features: ``"fb"`` (forward-backward) or the basic features under successor
        features ψ: ``"hilp"`` (HILP), ``"lap"``, ``"contrastive"``, ``"autoencoder"``,
        ``"svd_sr"`` (LRA-SR), ``"transition"`` (FDM).
    :param encoder_loss: what trains the encoder: ``"saliency_dynamics"`` (SRCP's SE: ICM on
        o and on the saliency-masked o_α), ``"dynamics"`` (ICM, no saliency), ``"sr"`` (the
        SR losses, "w/o SE"/HILP/FB/SF-*), ``"saliency_dynamics+sr"`` (both, the authors'
        cheetah variant), ``"taco"`` / ``"ptaco"`` (TACO's / Premier-TACO's temporal
        contrastive loss) or ``"none"`` (frozen encoder).
    :param actor: ``"consistency"`` (consistency policy with CFG), ``"ddpg"`` ("w/o CP") or
        ``"diffusion"`` (a diffusion policy sampled in ``diffusion_steps``).
    :param encoder_trunk: pixel encoder with the 512-d ``Linear-LN-Tanh`` trunk. ``None``:
        the authors' choice, i.e. no trunk for the pure baselines (a DDPG actor over an
        encoder trained without the dynamics loss: HILP, FB, SF-*, HILP-TACO) and a trunk
        otherwise.
    :param sf_discount: successor-feature (and FB) discount, 0.98 (the paper states 0.99).
    :param hilp_discount: HILP value discount γ_h, 0.96.
    :param expectile: HILP expectile τ, 0.5.
    :param p_randomgoal: probability of a random dataset goal for HILP, 0.375.
    :param future_discount: geometric offset discount of future goals, 0.99.
    :param mix_ratio: share of training skills taken from features of next states, 0.5.
    :param saliency_beta: weight β of the saliency-masked dynamics terms, 0.5.
    :param saliency_quantile: pixels ≥ this per-frame quantile of saliency are kept, 0.9.
    :param squared_rep_error: squared L2 dynamics errors (paper text) instead of plain norms.
    :param cfg_omega: classifier-free guidance weight ω, 3.
    :param cfg_mix: where guidance mixes the two branches: ``"raw"`` (authors' ``cm1.py``:
        unclamped outputs, one clamp after) or ``"clamped"`` (paper text: clamp, mix, clamp).
    :param lambda_cond: weight λ1 of the conditional consistency (BC) loss, 0.2.
    :param lambda_uncond: weight λ2 of the unconditional consistency loss, 0.2.
    :param tau: soft-update rate of the ψ/F (and B) targets, 0.01.
    :param phi_tau: soft-update rate of the HILP φ targets, 0.005.
    :param phi_lr_scale: learning-rate multiplier of HILP φ, 5.
    :param phi_mean_momentum: EMA momentum of the φ running mean, 0.995.
    :param sf_q_loss_only: regress only Q = ψ·z instead of all of ψ's dimensions.
    :param use_dataset_discount: multiply the SF/FB discount by the dataset's ``discount``.
    :param n_noise_levels: consistency noise levels N, 40.
    :param sigma_data, sigma_min, sigma_max, rho: Karras schedule (0.5, 0.002, 80, 7).
    :param augment_pad: DrQ random-shift padding for pixels (0 disables), 3.
    :param ddpg_noise_std, ddpg_noise_clip: DDPG training action noise (0.2, 0.3).
    :param fb_ortho_coef: weight of FB's orthonormality loss, 1.
    :param diffusion_steps: denoiser calls per action of the diffusion actor, 1.
    :param taco_horizon: TACO's K (the action sequence a_t..a_{t+K−1} and o_{t+K}), 3.
    :param taco_window: Premier-TACO's negative window W (± steps around o_{t+K}), 5.
    :param reward_quantile: HILP-feature skill inference keeps rewards ≥ this quantile;
        ``None`` uses every labelled transition. Default: the authors' choice per agent,
        0.9 for the SRCP agents (``srcp.py``/``srcpc.py``) and ``None`` for the pure
        baselines (their ``sf.py``: HILP). FB inference never filters.
    :param phi_detach_goal: detach the goal encoding in the φ loss, so the SR losses reach
        the encoder only through the observation (the authors' ``srcpc.py``), False.
    :param inference_samples: labelled transitions used by ``infer_skill(task=...)``, 10,000.
    :param check_finite: raise :class:`NonFiniteLossError` when a loss is NaN/inf.
    :param precision: ``"fp32"``, ``"bf16"`` (CPU with AVX512-BF16/AMX, or CUDA; elsewhere
        emulated, many times slower, with a warning), ``"fp16"`` (CUDA, with a gradient
        scaler), or ``"auto"`` (bf16 where the device has it natively, else fp32; the model
        keeps what it resolved to): autocast over the convolutions and linear layers;
        normalisations, network outputs, losses, linear algebra and the optimiser stay fp32
        (:mod:`srcp_sb3.common.precision`). Saved with the model; a resumed run keeps it.
    :param compile: ``torch.compile`` the networks (each MLP and the encoder, in place);
        ``True`` for torch's defaults or a dict of ``torch.compile`` options. For CUDA: on
        a 2-core CPU it did not pay (README). Saved with the model; ``load`` recompiles.
    :param prefetch: draw the next batch in a background thread during each step of
        ``learn`` (the same batches, in the same order).
    :param policy_kwargs: network sizes etc. for the policy (see ``SRCPPolicy``).
    :param tensorboard_log, verbose, seed, device: as in SB3.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "CnnPolicy": CnnPolicy,
        "MlpPolicy": MlpPolicy,
    }
    policy: SRCPPolicy

    def __init__(
        self,
        policy: str | type[SRCPPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 1e-4,
        batch_size: int = 512,
        *,
        dataset: Any = None,
        z_dim: int = 50,
        features: str = "hilp",
        encoder_loss: str = "saliency_dynamics",
        actor: str = "consistency",
        encoder_trunk: bool | None = None,
        sf_discount: float = 0.98,
        hilp_discount: float = 0.96,
        expectile: float = 0.5,
        p_randomgoal: float = 0.375,
        future_discount: float = 0.99,
        mix_ratio: float = 0.5,
        saliency_beta: float = 0.5,
        saliency_quantile: float = 0.9,
        squared_rep_error: bool = False,
        cfg_omega: float = 3.0,
        cfg_mix: str = "raw",
        lambda_cond: float = 0.2,
        lambda_uncond: float = 0.2,
        tau: float = 0.01,
        phi_tau: float = 0.005,
        phi_lr_scale: float = 5.0,
        phi_mean_momentum: float = 0.995,
        sf_q_loss_only: bool = False,
        use_dataset_discount: bool = True,
        n_noise_levels: int = 40,
        sigma_data: float = 0.5,
        sigma_min: float = 0.002,
        sigma_max: float = 80.0,
        rho: float = 7.0,
        augment_pad: int = 3,
        ddpg_noise_std: float = 0.2,
        ddpg_noise_clip: float = 0.3,
        fb_ortho_coef: float = 1.0,
        diffusion_steps: int = 1,
        taco_horizon: int = 3,
        taco_window: int = 5,
        reward_quantile: float | None = _DEFAULT,
        phi_detach_goal: bool = False,
        inference_samples: int = 10_000,
        check_finite: bool = True,
        precision: str = "fp32",
        compile: bool | dict[str, Any] = False,
        prefetch: bool = True,
        policy_kwargs: dict[str, Any] | None = None,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: torch.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        # Checked before SB3 builds anything, so a typo fails fast with the valid choices.
        check_components(features, encoder_loss, actor)
        from srcp_sb3.common.consistency_policy import CFG_MIXES

        if cfg_mix not in CFG_MIXES:
            raise ValueError(f"cfg_mix must be one of {CFG_MIXES}, got {cfg_mix!r}")
        if batch_size < 2:
            raise ValueError(f"batch_size must be at least 2, got {batch_size}")
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size=0,
            learning_starts=0,
            batch_size=batch_size,
            tau=tau,
            gamma=sf_discount,
            train_freq=1,
            gradient_steps=1,
            policy_kwargs=policy_kwargs,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            support_multi_env=True,
            seed=seed,
            sde_support=False,
        )
        self.z_dim = z_dim
        self.features_type = features
        self.encoder_loss = encoder_loss
        self.actor_type = actor
        # The authors' pure baselines (HILP, FB, SF-*: an encoder trained without the dynamics
        # loss, DDPG actor) differ from their SRCP agents in the encoder trunk and the filter.
        baseline = actor == "ddpg" and ENCODER_OBJECTIVES.get(encoder_loss).baseline_encoder
        if encoder_trunk is None:
            encoder_trunk = not baseline
        self.encoder_trunk = bool(encoder_trunk)
        if reward_quantile is _DEFAULT:
            reward_quantile = None if baseline else 0.9
        self.sf_discount = sf_discount
        self.hilp_discount = hilp_discount
        self.expectile = expectile
        self.p_randomgoal = p_randomgoal
        self.future_discount = future_discount
        self.mix_ratio = mix_ratio
        self.saliency_beta = saliency_beta
        self.saliency_quantile = saliency_quantile
        self.squared_rep_error = squared_rep_error
        self.cfg_omega = cfg_omega
        self.cfg_mix = cfg_mix
        self.lambda_cond = lambda_cond
        self.lambda_uncond = lambda_uncond
        self.phi_tau = phi_tau
        self.phi_lr_scale = phi_lr_scale
        self.phi_mean_momentum = phi_mean_momentum
        self.sf_q_loss_only = sf_q_loss_only
        self.use_dataset_discount = use_dataset_discount
        self.n_noise_levels = n_noise_levels
        self.sigma_data = sigma_data
        self.sigma_min = sigma_min
        self.sigma_max = sigma_max
        self.rho = rho
        self.augment_pad = augment_pad
        self.ddpg_noise_std = ddpg_noise_std
        self.ddpg_noise_clip = ddpg_noise_clip
        self.fb_ortho_coef = fb_ortho_coef
        self.diffusion_steps = diffusion_steps
        self.taco_horizon = taco_horizon
        self.taco_window = taco_window
        self.reward_quantile = reward_quantile
        self.phi_detach_goal = phi_detach_goal
        self.inference_samples = inference_samples
        self.check_finite = check_finite
        self.precision = precision
        self.compile = compile
        compile_options(compile)  # a bad value fails here, before anything is built
        self.prefetch = prefetch
        self._prefetcher: BatchPrefetcher | None = None

        self._dataset: Any = None
        #: What the model was trained for (from its dataset or env): ``load`` and ``set_env``
        #: refuse an env of another domain or render look.
        self.domain: str | None = None
        self.tasks: tuple[str, ...] | None = None
        self.render_settings: dict[str, Any] | None = None
        self._generator: torch.Generator | None = None
        self._np_rng: np.random.Generator | None = None
        self._last_dump_step = -1
        #: Scalar losses/diagnostics of the latest gradient step (also logged as ``train/*``).
        self.last_losses: dict[str, float] = {}

        self._record_env_identity(self._local_env(self.env))
        if self.env is None and dataset is not None:
            self._spaces_from_dataset(dataset)
        if getattr(self, "observation_space", None) is not None:
            self._check_spaces()
        found = dataset if dataset is not None else self._dataset_from_env(self.env)
        if found is not None:
            self.set_dataset(found)
        if _init_setup_model:
            self._setup_model()

    # ----- switches -------------------------------------------------------------------
    @property
    def _objective_class(self) -> type[EncoderObjective]:
        return ENCODER_OBJECTIVES.get(self.encoder_loss)

    @property
    def uses_saliency(self) -> bool:
        return self._objective_class.uses_saliency

    @property
    def uses_dynamics(self) -> bool:
        return self._objective_class.uses_dynamics

    @property
    def sr_trains_encoder(self) -> bool:
        return self._objective_class.sr_trains_encoder

    # ----- spaces and dataset ---------------------------------------------------------
    def _spaces_from_dataset(self, dataset: Any) -> None:
        shape = tuple(int(s) for s in dataset.observation_shape)
        if dataset.obs_type == "pixels":
            self.observation_space = spaces.Box(0, 255, shape, np.uint8)
        else:
            self.observation_space = spaces.Box(-np.inf, np.inf, shape, np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (int(dataset.action_dim),), np.float32)
        self.n_envs = 1

    def _check_spaces(self) -> None:
        check_action_space(self.action_space)
        if isinstance(self.policy_class, type) and issubclass(self.policy_class, SRCPPolicy):
            self.policy_class.check_observation_space(self.observation_space)

    @staticmethod
    def _local_env(env: VecEnv | None) -> Any:
        """The first gymnasium env of a (wrapped) DummyVecEnv, else None."""
        while isinstance(env, VecEnvWrapper):
            env = env.venv
        if isinstance(env, DummyVecEnv):
            return env.envs[0]
        return None

    @classmethod
    def _dataset_from_env(cls, env: VecEnv | None) -> Any:
        local = cls._local_env(env)
        if local is None:
            return None
        try:
            return local.get_wrapper_attr("dataset")
        except AttributeError:
            return None

    @property
    def dataset(self) -> Any:
        """The offline dataset ``learn`` and ``infer_skill(task=...)`` sample from."""
        return self._dataset

    def set_dataset(self, dataset: Any) -> None:
        """Attach an offline dataset after checking it against the spaces and the env.

        Raises ValueError when its observations or actions do not match.
        """
        if dataset is None:
            self._dataset = None
            return
        action_dim = int(np.prod(self.action_space.shape))
        if int(dataset.action_dim) != action_dim:
            raise ValueError(
                f"The dataset's actions have {dataset.action_dim} dimensions but the env's "
                f"action space {self.action_space} has {action_dim}: "
                f"dataset ({getattr(dataset, 'domain', '?')}) and env do not match."
            )
        if tuple(dataset.observation_shape) != tuple(self.observation_space.shape):
            raise ValueError(
                f"The dataset's observations have shape {tuple(dataset.observation_shape)} "
                f"but the observation space is {self.observation_space}."
            )
        is_pixel_policy = isinstance(self.policy_class, type) and issubclass(
            self.policy_class, CnnPolicy
        )
        obs_type = getattr(dataset, "obs_type", None)
        if obs_type is not None and (obs_type == "pixels") != is_pixel_policy:
            raise ValueError(
                f"A {obs_type!r} dataset needs "
                f"{'CnnPolicy' if obs_type == 'pixels' else 'MlpPolicy'}, "
                f"got {getattr(self.policy_class, '__name__', self.policy_class)}."
            )
        local = self._local_env(self.env)
        if local is not None and hasattr(dataset, "check_env"):
            dataset.check_env(local)
        self._check_identity(getattr(dataset, "domain", None),
                             getattr(dataset, "render_settings", None), "dataset")
        self._dataset = dataset
        self.domain = getattr(dataset, "domain", None) or self.domain
        if self.domain is not None and self.tasks is None:
            self.tasks = tuple(getattr(dataset, "tasks", ()) or ()) or None
        self.render_settings = getattr(dataset, "render_settings", None) or self.render_settings

    def _record_env_identity(self, env: Any) -> None:
        base = getattr(env, "unwrapped", None)
        domain = getattr(base, "domain", None)
        if domain is None or not hasattr(domain, "name"):
            return
        self._check_identity(domain.name, getattr(base, "render_settings", None)
                             if getattr(base, "obs_type", None) == "pixels" else None, "env")
        self.domain, self.tasks = domain.name, tuple(domain.tasks)
        if getattr(base, "obs_type", None) == "pixels":
            self.render_settings = dict(base.render_settings)

    def _check_identity(self, domain: str | None, render_settings: Any, what: str) -> None:
        """Refuse data or an env of another domain or render look than the model's."""
        mine = getattr(self, "domain", None)
        if domain is not None and mine is not None and domain != mine:
            raise ValueError(f"This model was trained on {mine!r}; the {what} is {domain!r}. "
                             f"Use a {mine} {what}, or train a model for {domain}.")
        look = getattr(self, "render_settings", None)
        if render_settings and look:
            from srcp_gym.rendering import settings_diff

            diff = settings_diff(look, render_settings)
            if diff:
                raise ValueError(
                    f"This model was trained on pixels rendered with {look}; the {what} "
                    f"renders with {dict(render_settings)} ({diff}). Make the {what} with the "
                    "model's settings.")

    def _require_dataset(self) -> Any:
        if self._dataset is None:
            raise RuntimeError(
                "SRCP trains offline and needs a dataset: create the env with one "
                "(gymnasium.make(..., dataset=...)) or pass SRCP(..., dataset=...) / "
                "model.set_dataset(...)."
            )
        return self._dataset

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        super().set_env(env, force_reset)
        self._record_env_identity(self._local_env(self.env))
        found = self._dataset_from_env(self.env)
        if found is not None:
            self.set_dataset(found)

    # ----- model setup ----------------------------------------------------------------
    def _component_options(self) -> dict[str, dict[str, Any]]:
        """Each component's hyperparameters, from this model's (saved) attributes."""
        def pick(cls: type, **names: str) -> dict[str, Any]:
            accepted = inspect.signature(cls.__init__).parameters
            return {k: getattr(self, a) for k, a in names.items() if k in accepted}

        features_cls = BASIC_FEATURES.get(self.features_type) if self.features_type != "fb" \
            else None
        rep_cls = REPRESENTATIONS.get(representation_name(self.features_type))
        return {
            "objective": pick(self._objective_class, squared="squared_rep_error",
                              beta="saliency_beta", quantile="saliency_quantile",
                              horizon="taco_horizon", window="taco_window"),
            "representation": pick(rep_cls, discount="sf_discount", tau="tau",
                                   mix_ratio="mix_ratio", q_loss_only="sf_q_loss_only",
                                   detach_goal="phi_detach_goal", ortho_coef="fb_ortho_coef"),
            "features": pick(features_cls, discount="hilp_discount", expectile="expectile",
                             target_tau="phi_tau", mean_momentum="phi_mean_momentum")
            if features_cls is not None else {},
            "actor": pick(ACTORS.get(self.actor_type), cfg_omega="cfg_omega",
                          cfg_mix="cfg_mix", lambda_cond="lambda_cond",
                          lambda_uncond="lambda_uncond", diffusion_steps="diffusion_steps",
                          noise_std="ddpg_noise_std", noise_clip="ddpg_noise_clip"),
        }

    def _policy_config(self) -> dict[str, Any]:
        return dict(
            z_dim=self.z_dim,
            features=self.features_type,
            encoder_loss=self.encoder_loss,
            actor=self.actor_type,
            component_options=self._component_options(),
            encoder_trunk=self.encoder_trunk,
            n_noise_levels=self.n_noise_levels,
            sigma_data=self.sigma_data,
            sigma_min=self.sigma_min,
            sigma_max=self.sigma_max,
            rho=self.rho,
        )

    def _setup_model(self) -> None:
        saved = getattr(self, "saved_format", FORMAT)
        if saved > FORMAT:
            raise ValueError(
                f"This model was saved by srcp {getattr(self, 'saved_by', '?')} (model format "
                f"{saved}); this srcp reads formats up to {FORMAT}: upgrade srcp to load it.")
        # No replay buffer: the data is the offline dataset.
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        config = self._policy_config()
        user = dict(self.policy_kwargs)
        clash = sorted(set(config) & set(user))
        if clash:
            raise ValueError(
                f"Set {clash} as SRCP constructor arguments, not in policy_kwargs."
            )
        # Channels-last convolutions are much faster on CPU (oneDNN); keep NCHW elsewhere.
        user.setdefault("channels_last", self.device.type == "cpu")
        scales = {"features": 1.0 if self.features_type == "fb" else self.phi_lr_scale}
        scales.update(user.pop("lr_scales", None) or {})
        self.policy = self.policy_class(  # type: ignore[assignment]
            self.observation_space,
            self.action_space,
            self.lr_schedule,
            lr_scales=scales,
            **config,
            **user,
        )
        self.policy = self.policy.to(self.device)
        self.actor = self.policy.actor
        self.precision = resolve_precision(self.precision, self.device)  # saved resolved
        check_precision(self.precision, self.device)
        if self.precision != "fp32":
            keep_fp32_boundaries(self.policy, self.policy.encoder)
        self._scaler = torch.amp.GradScaler("cuda") if self.precision == "fp16" else None
        options = compile_options(getattr(self, "compile", False))  # older files: absent
        if options is not None:
            compile_networks(self.policy, options, (self.policy.encoder,))
        self._generator = torch.Generator(device=self.device)
        saved = getattr(self, "_generator_state", None)
        if saved is not None and saved[0] == self.device.type:
            self._generator.set_state(saved[1])  # a resumed run continues the same noise
        elif self.seed is not None:
            self._generator.manual_seed(int(self.seed))
        else:
            self._generator.seed()
        if self._np_rng is None:
            self._np_rng = np.random.default_rng(self.seed)

    def save(self, path, exclude=None, include=None,  # type: ignore[override]
             include_optimizer: bool = True) -> None:
        """SB3 ``save``, plus the training noise generator so ``learn`` resumes exactly.

        ``include_optimizer=False`` leaves out the optimisers' states (Adam's two moments,
        about two thirds of a model file): the file acts, infers skills and evaluates, but
        ``learn`` refuses to resume from it.
        """
        self._generator_state = (self.device.type, self._generator.get_state())
        from srcp_sb3 import __version__

        self.saved_format, self.saved_by = FORMAT, __version__
        was_inference_only = self.inference_only
        self.inference_only = was_inference_only or not include_optimizer
        rewound = self._prefetcher.rewound() if self._prefetcher is not None else None
        ahead = self._np_rng.bit_generator.state
        if rewound is not None:  # a batch is drawn ahead: store the state before that draw
            self._np_rng.bit_generator.state = rewound
        try:
            super().save(path, exclude=exclude, include=include)
        finally:
            self._np_rng.bit_generator.state = ahead
            self.inference_only = was_inference_only

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_dataset", "_generator", "actor", "_scaler",
                "_prefetcher"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        if self.inference_only:
            return ["policy"], []
        return ["policy", *(f"policy.{n}" for n in self.policy.optimizers)], []

    #: True for a model loaded from a file saved with ``include_optimizer=False``.
    inference_only: bool = False

    def _check_trainable(self) -> None:
        if self.inference_only:
            raise ValueError("This model was saved without its optimiser states "
                             "(save(..., include_optimizer=False)): it acts and infers skills "
                             "but cannot train; resume from a full model file or checkpoint.")

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfSRCP],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: torch.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        dataset: Any = None,
        **kwargs: Any,
    ) -> SelfSRCP:
        """SB3 ``load``; ``dataset=`` attaches a dataset (else the env's is used).

        Loading runs code stored in the file (SB3's cloudpickle): load only models you trust.
        An env or dataset of another domain or render look than the model's is refused.
        """
        path = _check_model_file(path)
        try:
            model = super().load(
            path,
            env=env,
            device=device,
            custom_objects=custom_objects,
            print_system_info=print_system_info,
            force_reset=force_reset,
            **kwargs,
            )
        except (AssertionError, KeyError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
            raise ValueError(f"{path} is not a complete SRCP model file ({type(exc).__name__}: "
                             f"{exc}); it may be truncated: save or copy it again.") from exc
        model._record_env_identity(model._local_env(model.env))
        if dataset is not None:
            model.set_dataset(dataset)
        return model

    # ----- acting -----------------------------------------------------------------------
    def predict(  # type: ignore[override]
        self,
        observation: Any,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3 ``predict``, after checking the observations against the observation space
        (dtype, bounds, finiteness): a wrong input is an error, never a wrong action."""
        check_observation(observation, self.observation_space)
        return super().predict(observation, state, episode_start, deterministic)

    # ----- learning -------------------------------------------------------------------
    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        # BaseAlgorithm._setup_learn without resetting the env (training is offline).
        self.start_time = time.time_ns()
        if self.ep_info_buffer is None or reset_num_timesteps:
            self.ep_info_buffer = deque(maxlen=self._stats_window_size)
            self.ep_success_buffer = deque(maxlen=self._stats_window_size)
        if reset_num_timesteps:
            self.num_timesteps = 0
            self._episode_num = 0
        else:
            total_timesteps += self.num_timesteps
        self._total_timesteps = total_timesteps
        self._num_timesteps_at_start = self.num_timesteps
        self._last_dump_step = self.num_timesteps
        if not self._custom_logger:
            self._logger = utils.configure_logger(
                self.verbose, self.tensorboard_log, tb_log_name, reset_num_timesteps
            )
        return total_timesteps, self._init_callback(callback, progress_bar)

    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> BaseCallback:
        if isinstance(callback, list):
            callback = CallbackList(callback)
        if not isinstance(callback, BaseCallback):
            callback = ConvertCallback(callback)
        if progress_bar:
            callback = CallbackList([callback, OfflineProgressBarCallback()])
        callback.init_callback(self)
        return callback

    def learn(  # type: ignore[override]
        self: SelfSRCP,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1000,
        tb_log_name: str = "SRCP",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfSRCP:
        """Train offline for ``total_timesteps`` gradient steps.

        :param callback: SB3 callback(s); ``on_step`` runs after every gradient step and
            returning False stops training.
        :param log_interval: dump the logger every this many gradient steps (0: never).
        :param reset_num_timesteps: False continues the step count (and LR schedule).
        """
        self._check_trainable()
        self._check_dataset_sampling(self._require_dataset())
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        if self.prefetch:
            batch_size = self.batch_size
            self._prefetcher = BatchPrefetcher(lambda: self._draw_batch(batch_size),
                                               self._np_rng, batch_size)
        try:
            self._learn_loop(total_timesteps, callback, log_interval)
        finally:
            if self._prefetcher is not None:
                self._prefetcher.close()  # the unused batch's draw goes back to the generator
                self._prefetcher = None
        return self

    def _learn_loop(self, total_timesteps: int, callback: BaseCallback,
                    log_interval: int) -> None:
        callback.on_training_start(locals(), globals())
        while self.num_timesteps < total_timesteps:
            self._update_current_progress_remaining(self.num_timesteps, total_timesteps)
            self.train(gradient_steps=1, batch_size=self.batch_size)
            self.num_timesteps += 1
            callback.update_locals(locals())
            if not callback.on_step():
                break
            if log_interval > 0 and self.num_timesteps % log_interval == 0:
                self.dump_logs()
                self._last_dump_step = self.num_timesteps
        if log_interval > 0 and self.num_timesteps != self._last_dump_step:
            self.dump_logs()
            self._last_dump_step = self.num_timesteps
        callback.on_training_end()

    def _update_learning_rate(
        self, optimizers: list[torch.optim.Optimizer] | torch.optim.Optimizer
    ) -> None:
        """Apply the schedule, keeping each optimizer's ``lr_scale`` (φ learns ×5)."""
        lr = self.lr_schedule(self._current_progress_remaining)
        self.logger.record("train/learning_rate", lr)
        if not isinstance(optimizers, list):
            optimizers = [optimizers]
        for opt in optimizers:
            for group in opt.param_groups:
                group["lr"] = lr * group.get("lr_scale", 1.0)

    def train(self, gradient_steps: int, batch_size: int = 512) -> None:
        """``gradient_steps`` SRCP updates on fresh dataset batches of ``batch_size``.

        Inside ``learn`` the next batch is drawn in a background thread meanwhile
        (:class:`~srcp_sb3.common.prefetch.BatchPrefetcher`); the batches are the same.
        """
        self._check_trainable()
        self._require_dataset()
        self.policy.set_training_mode(True)
        self._update_learning_rate(list(self.policy.optimizers.values()))
        for _ in range(gradient_steps):
            if self._prefetcher is not None and self._prefetcher.batch_size == batch_size:
                data = self._prefetcher.next()
            else:
                data = self._draw_batch(batch_size)
            batch = self._batch_to_tensors(data)
            self.last_losses = self.train_step(batch)
            self._n_updates += 1
            for key, value in self.last_losses.items():
                self.logger.record_mean(f"train/{key}", value)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")

    def _check_dataset_sampling(self, dataset: Any) -> None:
        needed = self.policy.objective.sample_options
        accepted = inspect.signature(dataset.sample).parameters
        missing = [k for k in needed if k not in accepted] if not any(
            p.kind is p.VAR_KEYWORD for p in accepted.values()) else []
        if missing:
            raise ValueError(
                f"encoder_loss={self.encoder_loss!r} samples with {missing}, which "
                f"{type(dataset).__name__}.sample does not take: use an OfflineDataset "
                "(srcp_gym.datasets) or add those options to its sample().")

    def _draw_batch(self, batch_size: int) -> dict[str, np.ndarray]:
        return self._require_dataset().sample(batch_size, self._np_rng,
                                              p_randomgoal=self.p_randomgoal,
                                              future_discount=self.future_discount,
                                              **self.policy.objective.sample_options)

    def _batch_to_tensors(self, data: dict[str, np.ndarray]) -> dict[str, Tensor]:
        """The batch as tensors on the device; floats in the policy's dtype (fp32, or float64
        for a ``policy.double()`` model), integer frames as they are."""
        shape = tuple(self.observation_space.shape)
        dtype = param_dtype(self.policy)
        out: dict[str, Tensor] = {}
        extra = tuple(self.policy.objective.batch_views.values())
        for key in ("obs", "next_obs", "goal", *extra):
            if key not in data:
                if key == "goal" and not self.policy.representation.uses_goal:
                    continue
                raise KeyError(f"the dataset batch has no {key!r} entry")
            arr = np.asarray(data[key])
            if arr.shape[1:] != shape:
                raise ValueError(
                    f"dataset batch {key!r} has shape {arr.shape}; expected (B, *{shape})"
                )
            t = torch.as_tensor(arr).to(self.device)
            out[key] = t if not t.is_floating_point() else t.to(dtype)
        action = np.asarray(data["action"], dtype=np.float32)
        low, high = self.action_space.low, self.action_space.high
        if not (np.all(low == -1.0) and np.all(high == 1.0)):
            action = self.policy.scale_action(action).astype(np.float32)
        out["action"] = torch.as_tensor(action).to(self.device, dtype)
        if "action_seq" in data:
            seq = np.asarray(data["action_seq"], dtype=np.float32)
            if not (np.all(low == -1.0) and np.all(high == 1.0)):
                seq = self.policy.scale_action(seq).astype(np.float32)
            out["action_seq"] = torch.as_tensor(seq).to(self.device, dtype)
        n = out["obs"].shape[0]
        discount = data.get("discount")
        if discount is None:
            out["discount"] = torch.ones(n, device=self.device, dtype=dtype)
        else:
            out["discount"] = torch.as_tensor(np.asarray(discount, np.float32)).reshape(n)
            out["discount"] = out["discount"].to(self.device, dtype)
        return out

    # ----- one gradient step (Algorithm 1) ----------------------------------------------
    def train_step(self, batch: dict[str, Tensor]) -> dict[str, float]:
        """One SRCP update on a tensor batch; returns the scalar losses and diagnostics."""
        with autocast(self.precision, self.device):
            logs = self._train_step(batch)
        if self._scaler is not None:
            self._scaler.update()
        return logs

    def _backward(self, loss: Tensor, retain_graph: bool = False) -> None:
        scaled = self._scaler.scale(loss) if self._scaler is not None else loss
        scaled.backward(retain_graph=retain_graph)

    def _step(self, optimizer: torch.optim.Optimizer) -> None:
        if self._scaler is not None:
            self._scaler.step(optimizer)
        else:
            optimizer.step()

    def _train_step(self, batch: dict[str, Tensor]) -> dict[str, float]:
        """Algorithm 1 over the policy's components (no method names here)."""
        p = self.policy
        objective, rep, actor = p.objective, p.representation, p.actor
        step = TrainStep(batch, self._generator,
                         batch["discount"] if self.use_dataset_discount else None,
                         augment=lambda x: p.augment(x, self._generator, self.augment_pad))
        logs: dict[str, Tensor] = {}
        for opt in p.optimizers.values():
            opt.zero_grad(set_to_none=True)

        # 1-2. Training skills z and the encodings (one fused pass for those with gradient).
        self._encode(step)

        # 3. The encoder objective; with SR losses that also train f, f's step waits for them.
        encoder_opt = [p.encoder_optimizer] if p.encoder_optimizer is not None else []
        loss = objective.loss(step)
        if loss is not None:
            deferred = objective.sr_trains_encoder
            self._update(objective.loss_name, loss, [] if deferred else encoder_opt, batch,
                         retain_graph=deferred)
            logs.update({objective.loss_name: loss.total.detach()}, **loss.logs)

        # 4. The representation (ψ and φ, or F and B) on detached encodings unless SR trains f.
        if not objective.sr_trains_encoder:
            step.h = {k: v.detach() for k, v in step.h.items()}
        with torch.no_grad():
            step.next_action = actor.act(step.h["next"], step.z, step.generator)
        loss = rep.loss(step)
        opts = [o for o in (p.sf_optimizer, p.features_optimizer) if o is not None]
        self._update("representation loss", loss,
                     opts + (encoder_opt if objective.sr_trains_encoder else []), batch)
        rep.after_update()
        logs.update(loss.logs)

        # 5. The actor, on detached encodings, climbing the representation's Q.
        loss = actor.loss(step.h["obs"].detach(), step.z, step.action, rep.q, step.generator)
        self._update("actor_loss", loss, [p.actor_optimizer], batch)
        logs.update(loss.logs, actor_loss=loss.total.detach())

        # 6. Targets.
        for component in (objective, rep, actor):
            component.update_targets()

        names = list(logs)
        values = torch.stack([logs[k].detach().float().reshape(()) for k in names]).tolist()
        return dict(zip(names, values, strict=True))

    def _encode(self, step: TrainStep) -> None:
        """Fill ``step.views``, ``step.h`` and ``step.z``. Encodings without encoder gradient
        come first: z needs the representation's features (φ(s'), B(o)) before o_α exists."""
        p = self.policy
        objective, rep = p.objective, p.representation
        sources = {"obs": "obs", "next": "next_obs", **({"goal": "goal"} if rep.uses_goal else {}),
                   **objective.batch_views}
        views = step.views = {k: step.augment(step.batch[src]) for k, src in sources.items()}
        trained = set(objective.grad_views())
        if objective.sr_trains_encoder:
            trained.update(rep.encoder_views())
        grad_keys = [k for k in views if k in trained]
        free_keys = [k for k in views if k not in trained]
        with torch.no_grad():
            h = dict(zip(free_keys, p.encode(*(views[k] for k in free_keys)), strict=True))
        if rep.skill_view in trained:  # z from a trained encoding: encode it first, alone
            h[rep.skill_view] = p.encode(views[rep.skill_view])[0]
            grad_keys.remove(rep.skill_view)
        step.h = h
        step.z = rep.training_skills(h[rep.skill_view].detach(), step.generator)
        inputs = [(k, views[k]) for k in grad_keys]
        inputs += list(objective.extra_views(step, p).items())
        if inputs:
            h.update(zip([k for k, _ in inputs], p.encode(*(v for _, v in inputs)), strict=True))

    def _update(self, name: str, loss: Loss, optimizers: list[torch.optim.Optimizer],
                batch: dict[str, Tensor], retain_graph: bool = False) -> None:
        """Check the loss is finite, backpropagate it and step ``optimizers``."""
        self._check(name, loss, batch)
        self._backward(loss.total, retain_graph=retain_graph)
        for opt in optimizers:
            self._step(opt)
            opt.zero_grad(set_to_none=True)

    def _check(self, name: str, loss: Loss, batch: dict[str, Tensor]) -> None:
        if not self.check_finite or bool(torch.isfinite(loss.total).all()):
            return
        parts = [f"{k}={v.item():.4g}" for k, v in loss.logs.items() if v.numel() == 1]
        bad = [
            k for k, v in batch.items() if v.is_floating_point() and not torch.isfinite(v).all()
        ]
        where = (
            f" The batch has non-finite values in {bad}: check the dataset."
            if bad
            else " The batch is finite: the networks diverged (try a lower learning rate)."
        )
        raise NonFiniteLossError(
            f"SRCP: {name} is {loss.total.item()} ({', '.join(parts)}) at gradient step "
            f"{self._n_updates + 1}; training stopped before applying it.{where}"
        )

    # ----- skills ---------------------------------------------------------------------
    @property
    def skill(self) -> np.ndarray | None:
        """The skill ``predict`` uses (``None`` until ``set_skill``)."""
        return self.policy.skill

    @property
    def method(self) -> str:
        """The name in ``PRESETS`` of this model's switches ("custom" if none matches)."""
        from srcp_sb3.methods import PRESETS

        keys = {k for switches in PRESETS.values() for k in switches}
        params = inspect.signature(SRCP.__init__).parameters
        current = {k: getattr(self, _ATTRIBUTE.get(k, k)) for k in keys}
        defaults = {k: params[k].default for k in keys}
        for name, switches in PRESETS.items():
            if {**defaults, **switches} == current:
                return name
        return "custom"

    @property
    def eval_deterministic(self) -> bool:
        """The actor's evaluation mode in its authors' protocol (DDPG: mean; consistency:
        stochastic sampler). Evaluation uses it unless told otherwise."""
        return self.policy.eval_deterministic

    def set_skill(self: SelfSRCP, z: np.ndarray | Tensor | None,
                  n_envs: int | None = None) -> SelfSRCP:
        """Condition ``predict`` on skill ``z`` of shape ``(z_dim,)`` or ``(n_envs, z_dim)``.

        ``n_envs`` is the number of rows allowed (default: the model's env count), e.g. for
        a batch of evaluation envs that is not the model's own.
        """
        if n_envs is None and self.env is not None:
            n_envs = self.n_envs
        self.policy.set_skill(z, n_envs=n_envs)
        skill = self.policy.skill
        if skill is not None:
            norms = np.linalg.norm(np.atleast_2d(skill), axis=1)
            target = np.sqrt(self.z_dim)
            off = (norms > 0) & ((norms < 0.5 * target) | (norms > 2 * target))
            if off.any():
                warnings.warn(
                    f"The skill's norm is {norms[off][0]:.3g}, far from √z_dim = {target:.3g}, "
                    "the sphere every training skill lies on: the policy never saw such a z. "
                    "Normalise it (z·√d/‖z‖) unless that is what you mean.", stacklevel=2)
        return self

    def _as_obs_batch(self, obs: Any, name: str) -> tuple[np.ndarray, bool]:
        shape = tuple(self.observation_space.shape)
        arr = np.asarray(obs)
        single = arr.shape == shape
        if not single and arr.shape[1:] != shape:
            raise ValueError(f"{name} must have shape {shape} or (N, *{shape}), got {arr.shape}")
        return arr.reshape((-1, *shape)), single

    @torch.no_grad()
    def basic_features(self, obs: Any, chunk_size: int = 1024) -> Tensor:
        """φ(f(obs)) (ψ's basic features) or B(f(obs)) (FB) of a batch of obs, (N, z_dim)."""
        arr, _ = self._as_obs_batch(obs, "obs")
        self.policy.set_training_mode(False)
        out = []
        for i in range(0, len(arr), chunk_size):
            t = torch.as_tensor(arr[i : i + chunk_size]).to(self.device)
            out.append(self.policy.basic_features(self.policy.encoder(t)))
        return torch.cat(out, dim=0)

    def infer_skill(
        self,
        task: str | None = None,
        *,
        rewards: Any = None,
        obs: Any = None,
        n_samples: int | None = None,
        quantile: float | None = _DEFAULT,
        seed: int | None = None,
    ) -> np.ndarray:
        """Zero-shot skill z_r for a reward, shape ``(z_dim,)``.

        Either ``task=`` (``n_samples`` transitions, default ``inference_samples`` or the
        whole dataset if it is smaller, drawn from the dataset and relabelled for the task) or
        ``rewards=`` with ``obs=``, the observations the rewards were received in (the
        transitions' next observations).
        ψ over φ (HILP, SF-*): ``√d·normalize(lstsq(φ(f(obs)), r))`` over rewards ≥ the
        ``quantile`` (default ``reward_quantile``); FB: ``√d·normalize(mean(r·B(f(obs))))``.
        ``seed`` seeds the dataset draw (default: the model's seed).
        """
        if task is not None:
            if rewards is not None or obs is not None:
                raise ValueError("give either task= or rewards= with obs=, not both")
            rng = np.random.default_rng(self.seed if seed is None else seed)
            dataset = self._require_dataset()
            if n_samples is None:  # the default never asks for more than the dataset holds
                n_samples = min(self.inference_samples, dataset.n_transitions)
                if n_samples < self.inference_samples:
                    warnings.warn(
                        f"infer_skill: the dataset holds {dataset.n_transitions} transitions, "
                        f"fewer than inference_samples={self.inference_samples}; z is inferred "
                        f"from all {n_samples}.", UserWarning, stacklevel=2)
            data = dataset.sample_labelled(n_samples, task, rng)
            obs, rewards = data["next_obs"], data["reward"]
        elif rewards is None or obs is None:
            raise ValueError("infer_skill needs task=..., or rewards=... together with obs=...")
        r = np.asarray(rewards, dtype=np.float32).reshape(-1)
        arr, _ = self._as_obs_batch(obs, "obs")
        if len(arr) != len(r):
            raise ValueError(f"got {len(r)} rewards for {len(arr)} observations")
        if len(r) == 0 or not np.all(np.isfinite(r)):
            raise ValueError("rewards must be a non-empty array of finite values")
        if np.ptp(r) == 0:
            # lstsq / mean(r·B) would give z = 0, the CFG null skill: a silent non-answer.
            raise ValueError(
                f"All {len(r)} rewards are equal ({r[0]:g}): the reward never varies on these "
                "transitions, so they say nothing about the task. Use more transitions "
                "(n_samples / --inference-transitions) or data that reaches the task."
            )
        # The regression runs on the CPU: CUDA's lstsq needs full-rank, tall systems.
        phi = self.basic_features(arr).cpu()
        r_t = torch.as_tensor(r)
        q = self.reward_quantile if quantile is _DEFAULT else quantile
        z = self.policy.representation.infer_skill(phi, r_t, q)
        return z.cpu().numpy().astype(np.float32)

    def skill_for_goal(self, goal_obs: Any, obs: Any = None) -> np.ndarray:
        """Goal-reaching skill: HILP ``√d·normalize(φ(g) − φ(s))`` (needs ``obs`` = s),
        FB ``B(g)``. Batched goals give ``(N, z_dim)``; a single goal ``(z_dim,)``."""
        goals, single = self._as_obs_batch(goal_obs, "goal_obs")
        phi_g = self.basic_features(goals)
        phi_s = None
        if obs is not None and self.features_type != "fb":
            phi_s = self.basic_features(obs)
            if phi_s.shape[0] not in (1, phi_g.shape[0]):
                raise ValueError(f"got {phi_s.shape[0]} observations for {phi_g.shape[0]} goals")
        z = self.policy.representation.skill_for_goal(phi_s, phi_g)
        z_np = z.cpu().numpy().astype(np.float32)
        return z_np[0] if single else z_np
