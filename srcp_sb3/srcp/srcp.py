"""SRCP (Saliency-guided Representation with Consistency Policy) as an offline SB3 algorithm.

``learn(total_timesteps)`` performs one gradient step per timestep on batches drawn
from an offline dataset (attached to the env, or passed as ``dataset=``); the env
is never reset or stepped (:mod:`~srcp_sb3.srcp.offline`). Each step follows the paper's
Algorithm 1 (docs/design.md §4):

1. sample a batch and the training skills z;
2. encode the augmented obs, next_obs and goals;
3. the encoder objective (SRCP: dynamics loss with saliency, updating encoder + ICM);
4. the representation's losses (ψ and φ, or FB) on detached encodings;
5. the actor loss;
6. soft-update the targets.

A method is a choice of three components (:mod:`srcp_sb3.srcp.components`): ``encoder_loss``
(``ENCODER_OBJECTIVES``), ``features`` (the basic features, whose ``REPRESENTATIONS`` row is
the representation: ψ over ``BASIC_FEATURES``, or FB) and ``actor`` (``ACTORS``), each with
its frozen config; :data:`srcp_sb3.srcp.presets.PRESETS` names the paper's. Skill inference
is :mod:`~srcp_sb3.srcp.skills`, the dataset/env/model checks :mod:`~srcp_sb3.srcp.identity`.
"""

from __future__ import annotations

import copy
import difflib
import functools
import inspect
import io
import pathlib
import zipfile
import zlib
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from torch import Tensor

from srcp_sb3.common.compilation import compile_networks, compile_options
from srcp_sb3.common.precision import (
    autocast_factory,
    check_precision,
    keep_fp32_boundaries,
    resolve_precision,
)
from srcp_sb3.common.skills import REWARD_QUANTILE
from srcp_sb3.constants import DEFAULT_PRECISION
from srcp_sb3.srcp import identity
from srcp_sb3.srcp.components.actors import ActorConfig
from srcp_sb3.srcp.components.base import COUNT, DISCOUNT, POSITIVE, UNIT, Range, TrainStep
from srcp_sb3.srcp.components.basic_features import FeaturesConfig
from srcp_sb3.srcp.components.encoder_objectives import ObjectiveConfig
from srcp_sb3.srcp.components.representations import RepresentationConfig
from srcp_sb3.srcp.components.spec import SETTINGS, SWITCHES, ComponentSpec
from srcp_sb3.srcp.identity import IdentityMixin
from srcp_sb3.srcp.offline import FORMAT, NonFiniteLossError, OfflineAlgorithm
from srcp_sb3.srcp.policies import CnnPolicy, MlpPolicy, SRCPPolicy, check_action_space
from srcp_sb3.srcp.presets import PRESETS
from srcp_sb3.srcp.skills import _DEFAULT, SkillMixin

SelfSRCP = TypeVar("SelfSRCP", bound="SRCP")

#: Settings whose default changed, with the behaviour of the files saved before the setting
#: existed: such a file loads (and resumes) as it trained, not with today's default.
SETTINGS_BEFORE: dict[str, Any] = {"phi_targets_in_loss": False}

__all__ = ["FORMAT", "SRCP", "NonFiniteLossError"]


class SRCP(SkillMixin, IdentityMixin, OfflineAlgorithm):
    """SRCP: offline zero-shot RL from a reward-free dataset (CVPR 2026).

    Defaults are the authors' released code (docs/design.md §4); where the paper's text
    differs, the paper's value is an option (``docs/fidelity.md``).

    :param policy: ``"CnnPolicy"`` (pixels), ``"MlpPolicy"`` (states) or a policy class.
    :param env: env (or id) carrying the dataset (``env.get_wrapper_attr("dataset")``);
        may be ``None`` when ``dataset`` is given.
    :param learning_rate: Adam learning rate (float or SB3 schedule), 1e-4.
    :param batch_size: batch size, 512.
    :param dataset: offline dataset (``OfflineDataset`` interface); overrides the env's.
    :param z_dim: skill dimension d, 50.
    :param features: the basic features, whose ``REPRESENTATIONS`` row is the
        representation: ``"fb"`` (forward-backward) or successor features ψ over
        ``"hilp"`` (HILP), ``"lap"``, ``"contrastive"``, ``"autoencoder"``, ``"svd_sr"``
        (LRA-SR) or ``"transition"`` (FDM).
    :param encoder_loss: what trains the encoder: ``"saliency_dynamics"`` (SRCP's SE: ICM on
        o and on the saliency-masked o_α), ``"dynamics"`` (ICM, no saliency), ``"sr"`` (the
        SR losses, "w/o SE"/HILP/FB/SF-*), ``"saliency_dynamics+sr"`` (both, the authors'
        cheetah variant), ``"taco"`` / ``"ptaco"`` (TACO's / Premier-TACO's temporal
        contrastive loss) or ``"none"`` (frozen encoder).
    :param actor: ``"consistency"`` (consistency policy with CFG), ``"ddpg"`` ("w/o CP") or
        ``"diffusion"`` (a diffusion policy sampled in ``diffusion_steps``).
    :param encoder_trunk: pixel encoder with the 512-d ``Linear-LN-Tanh`` trunk. ``None``:
        the authors' choice, i.e. no trunk for their pure baselines (a DDPG actor over an
        encoder trained without the dynamics loss: HILP, FB, SF-*, HILP-TACO), else a trunk.
    :param sf_discount ... taco_window, phi_detach_goal: the components' settings, each
        documented on the field of its config (:class:`~.components.encoder_objectives.
        ObjectiveConfig`, :class:`~.components.representations.RepresentationConfig`,
        :class:`~.components.basic_features.FeaturesConfig`,
        :class:`~.components.actors.ActorConfig`), whose default is the keyword's.
        ``model.<setting>`` reads them; they are fixed once the model is built.
    :param p_randomgoal: probability of a random dataset goal for HILP, 0.375.
    :param future_discount: geometric offset discount of future goals, 0.99.
    :param augment_pad: DrQ random-shift padding for pixels (0 disables), 3.
    :param reward_quantile: HILP-feature skill inference keeps rewards ≥ this quantile;
        ``None`` uses every labelled transition. Default: the authors' choice per agent,
        0.9 for the SRCP agents (``srcp.py``/``srcpc.py``) and ``None`` for the pure
        baselines (their ``sf.py``: HILP). FB inference never filters.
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
    #: The components and their settings; ``model.cfg_omega`` etc. read it.
    components: ComponentSpec

    def __new__(cls, *args: Any, **kwargs: Any) -> SRCP:
        # Python's own error names the bad keyword only: add the close match and the choices.
        valid = [k for k in inspect.signature(SRCP.__init__).parameters if k != "self"]
        unknown = sorted(set(kwargs) - set(valid))
        if unknown:
            close = difflib.get_close_matches(unknown[0], valid, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise TypeError(f"{cls.__name__} got unknown arguments {unknown}{hint}; valid: "
                            f"{valid}.")
        return super().__new__(cls)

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
        sf_discount: float = RepresentationConfig.sf_discount,
        hilp_discount: float = FeaturesConfig.hilp_discount,
        expectile: float = FeaturesConfig.expectile,
        p_randomgoal: float = 0.375,
        future_discount: float = 0.99,
        mix_ratio: float = RepresentationConfig.mix_ratio,
        saliency_beta: float = ObjectiveConfig.saliency_beta,
        saliency_quantile: float = ObjectiveConfig.saliency_quantile,
        squared_rep_error: bool = ObjectiveConfig.squared_rep_error,
        encoder_std_floor: float = ObjectiveConfig.encoder_std_floor,
        cfg_omega: float = ActorConfig.cfg_omega,
        cfg_mix: str = ActorConfig.cfg_mix,
        lambda_cond: float = ActorConfig.lambda_cond,
        lambda_uncond: float = ActorConfig.lambda_uncond,
        tau: float = RepresentationConfig.tau,
        phi_tau: float = FeaturesConfig.phi_tau,
        phi_lr_scale: float = FeaturesConfig.phi_lr_scale,
        phi_targets_in_loss: bool = FeaturesConfig.phi_targets_in_loss,
        phi_input_norm: bool = FeaturesConfig.phi_input_norm,
        phi_mean_momentum: float = FeaturesConfig.phi_mean_momentum,
        sf_q_loss_only: bool = RepresentationConfig.sf_q_loss_only,
        use_dataset_discount: bool = RepresentationConfig.use_dataset_discount,
        n_noise_levels: int = ActorConfig.n_noise_levels,
        sigma_data: float = ActorConfig.sigma_data,
        sigma_min: float = ActorConfig.sigma_min,
        sigma_max: float = ActorConfig.sigma_max,
        rho: float = ActorConfig.rho,
        augment_pad: int = 3,
        ddpg_noise_std: float = ActorConfig.ddpg_noise_std,
        ddpg_noise_clip: float = ActorConfig.ddpg_noise_clip,
        fb_ortho_coef: float = RepresentationConfig.fb_ortho_coef,
        diffusion_steps: int = ActorConfig.diffusion_steps,
        taco_horizon: int = ObjectiveConfig.taco_horizon,
        taco_window: int = ObjectiveConfig.taco_window,
        reward_quantile: float | None = _DEFAULT,
        phi_detach_goal: bool = RepresentationConfig.phi_detach_goal,
        inference_samples: int = 10_000,
        check_finite: bool = True,
        precision: str = DEFAULT_PRECISION,
        compile: bool | dict[str, Any] = False,
        prefetch: bool = True,
        policy_kwargs: dict[str, Any] | None = None,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: torch.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        # The one place the keywords become the components' configs; built before SB3 builds
        # anything, so a typo fails fast with the valid choices.
        self.components = ComponentSpec.from_settings(
            encoder_loss, features, actor,
            squared_rep_error=squared_rep_error, saliency_beta=saliency_beta,
            saliency_quantile=saliency_quantile, encoder_std_floor=encoder_std_floor,
            taco_horizon=taco_horizon,
            taco_window=taco_window,
            sf_discount=sf_discount, tau=tau, mix_ratio=mix_ratio, sf_q_loss_only=sf_q_loss_only,
            use_dataset_discount=use_dataset_discount, phi_detach_goal=phi_detach_goal,
            fb_ortho_coef=fb_ortho_coef,
            hilp_discount=hilp_discount, expectile=expectile, phi_tau=phi_tau,
            phi_mean_momentum=phi_mean_momentum, phi_lr_scale=phi_lr_scale,
            phi_targets_in_loss=phi_targets_in_loss, phi_input_norm=phi_input_norm,
            cfg_omega=cfg_omega, cfg_mix=cfg_mix, lambda_cond=lambda_cond,
            lambda_uncond=lambda_uncond, diffusion_steps=diffusion_steps,
            ddpg_noise_std=ddpg_noise_std, ddpg_noise_clip=ddpg_noise_clip,
            n_noise_levels=n_noise_levels, sigma_data=sigma_data, sigma_min=sigma_min,
            sigma_max=sigma_max, rho=rho,
        )
        _check_keywords(learning_rate=learning_rate, batch_size=batch_size,
                        p_randomgoal=p_randomgoal, future_discount=future_discount,
                        augment_pad=augment_pad, inference_samples=inference_samples,
                        reward_quantile=reward_quantile)
        device = check_device(device)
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
        # The authors ran their pure baselines without the trunk and the reward filter.
        baseline = self.components.authors_baseline
        self.encoder_trunk = bool(not baseline if encoder_trunk is None else encoder_trunk)
        if reward_quantile is _DEFAULT:
            reward_quantile = None if baseline else REWARD_QUANTILE
        self.p_randomgoal = p_randomgoal
        self.future_discount = future_discount
        self.augment_pad = augment_pad
        self.reward_quantile = reward_quantile
        self.inference_samples = inference_samples
        self.check_finite = check_finite
        self.precision = precision
        self.compile = compile
        compile_options(compile)  # a bad value fails here, before anything is built
        self.prefetch = prefetch
        self._prefetcher = None

        self._dataset = None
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

        self._record_env_identity(identity.local_env(self.env))
        if self.env is None and dataset is not None:
            self.observation_space, self.action_space = identity.spaces_from_dataset(dataset)
            self.n_envs = 1
        if getattr(self, "observation_space", None) is not None:
            self._check_spaces()
        found = dataset if dataset is not None else identity.dataset_from_env(self.env)
        if found is not None:
            self.set_dataset(found)
        if _init_setup_model:
            self._setup_model()
        else:  # SB3's load: a file's own saved_format replaces this (format 1 has none)
            self.saved_format = 1

    # ----- switches -------------------------------------------------------------------
    @property
    def uses_saliency(self) -> bool:
        return self.components.objective_class.uses_saliency

    @property
    def uses_dynamics(self) -> bool:
        return self.components.objective_class.uses_dynamics

    @property
    def sr_trains_encoder(self) -> bool:
        return self.components.objective_class.sr_trains_encoder

    @property
    def method(self) -> str:
        """The name in ``PRESETS`` of this model's switches ("custom" if none matches)."""
        keys = {k for switches in PRESETS.values() for k in switches}
        params = inspect.signature(SRCP.__init__).parameters
        current = {k: getattr(self, SWITCHES.get(k, k)) for k in keys}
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

    # ----- spaces -------------------------------------------------------------------------
    def _check_spaces(self) -> None:
        check_action_space(self.action_space)
        if isinstance(self.policy_class, type) and issubclass(self.policy_class, SRCPPolicy):
            self.policy_class.check_observation_space(self.observation_space)

    def _pixel_policy(self) -> bool:
        return isinstance(self.policy_class, type) and issubclass(self.policy_class, CnnPolicy)

    # ----- model setup ----------------------------------------------------------------
    def _adopt_flat_settings(self) -> None:
        """Settings found as plain attributes (a file saved before format 3, or
        ``SRCP.load(path, cfg_omega=...)``) move into the component spec; a setting a loaded
        file does not store takes the value it trained with (:data:`SETTINGS_BEFORE`)."""
        flat = {k: self.__dict__.pop(k) for k in [*SETTINGS, *SWITCHES.values()]
                if k in self.__dict__}
        saved = getattr(self, "saved_format", None)
        if saved is not None:  # loaded from a file
            for key, value in SETTINGS_BEFORE.items():
                # A config unpickled without the field reads the class's (today's) default.
                stored = saved >= 3 and key in vars(getattr(self.components, SETTINGS[key]))
                if not stored:
                    flat.setdefault(key, value)
        if flat:
            self.components = self.components.replace(**flat)

    def _setup_model(self) -> None:
        saved = getattr(self, "saved_format", FORMAT)
        self._built = False  # the attributes of BUILT_FROM may be set until the end
        if saved > FORMAT:
            raise ValueError(
                f"This model was saved by srcp {getattr(self, 'saved_by', '?')} (model format "
                f"{saved}); this srcp reads formats up to {FORMAT}: upgrade srcp to load it.")
        self._adopt_flat_settings()
        # No replay buffer: the data is the offline dataset.
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        config = dict(z_dim=self.z_dim, components=self.components,
                      encoder_trunk=self.encoder_trunk)
        user = dict(self.policy_kwargs)
        clash = sorted(set(user) & {*config, *SETTINGS, *SWITCHES})
        if clash:
            raise ValueError(
                f"Set {clash} as SRCP constructor arguments, not in policy_kwargs."
            )
        # Channels-last convolutions are much faster on CPU (oneDNN); keep NCHW elsewhere.
        user.setdefault("channels_last", self.device.type == "cpu")
        self.policy = self.policy_class(  # type: ignore[assignment]
            self.observation_space,
            self.action_space,
            self.lr_schedule,
            **config,
            **user,
        )
        self.policy = self.policy.to(self.device)
        self.actor = self.policy.actor
        self.precision = resolve_precision(self.precision, self.device)  # saved resolved
        check_precision(self.precision, self.device)
        if self.precision != "fp32":
            keep_fp32_boundaries(self.policy, self.policy.encoder)
        self._autocast = autocast_factory(self.precision, self.device)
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
        # A copy of its own: the caller's dict, edited for the next model, must not relabel
        # this one's networks (its saved file would no longer load).
        self.__dict__["policy_kwargs"] = _FixedKwargs(copy.deepcopy(dict(self.policy_kwargs)))
        self._built = True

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
        path = identity.check_model_file(path)
        device = check_device(device)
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
        model._record_env_identity(identity.local_env(model.env))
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
        listed = isinstance(observation, list | tuple)
        if listed:  # as elsewhere in SB3; its predict itself needs an array
            observation = np.asarray(observation)
        identity.check_observation(observation, self.observation_space)
        if listed:  # checked in range first: the cast cannot wrap
            observation = observation.astype(self.observation_space.dtype)
        return super().predict(observation, state, episode_start, deterministic)

    # ----- one gradient step (Algorithm 1) ----------------------------------------------
    def train_step(self, batch: dict[str, Tensor]) -> dict[str, float]:
        """One SRCP update on a tensor batch; returns the scalar losses and diagnostics."""
        with self._autocast():
            logs = self._train_step(batch)
        if self._scaler is not None:
            self._scaler.update()
        return logs

    def _train_step(self, batch: dict[str, Tensor]) -> dict[str, float]:
        """Algorithm 1 over the policy's components (no method names here)."""
        p = self.policy
        objective, rep, actor = p.objective, p.representation, p.actor
        step = TrainStep(batch, self._generator, batch["discount"],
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

        # One transfer for all logs, in fp32 or wider: a float64 run logs its float64 losses.
        names = list(logs)
        wide = functools.reduce(torch.promote_types, (v.dtype for v in logs.values()),
                                torch.float32)
        values = torch.stack([logs[k].detach().to(wide).reshape(()) for k in names]).tolist()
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
        try:
            step.z = rep.training_skills(h[rep.skill_view].detach(), step.generator)
        except torch.linalg.LinAlgError as exc:  # pinv(φᵀφ) of non-finite features
            if not self.check_finite:
                raise
            self._stop_non_finite("the training skills could not be drawn from the basic "
                                  f"features ({str(exc).rstrip('.')})", step.batch)
        inputs = [(k, views[k]) for k in grad_keys]
        inputs += list(objective.extra_views(step, p).items())
        if inputs:
            h.update(zip([k for k, _ in inputs], p.encode(*(v for _, v in inputs)), strict=True))


#: The ranges of the keywords that are not component settings (those check themselves).
_KEYWORD_RANGES = {"learning_rate": POSITIVE, "batch_size": Range(2, integer=True),
                   "p_randomgoal": UNIT, "future_discount": DISCOUNT,
                   "augment_pad": Range(0, integer=True), "inference_samples": COUNT,
                   "reward_quantile": UNIT}


def _check_keywords(**values: Any) -> None:
    for name, value in values.items():
        if callable(value) or value is None or value is _DEFAULT:  # a schedule; the defaults
            continue
        _KEYWORD_RANGES[name].check(name, value)


def check_device(device: torch.device | str) -> torch.device | str:
    """``device`` if torch can run on it here: an unknown name, or CUDA without a GPU (which
    SB3 would quietly replace by the CPU, and the run record as "cuda"), is a ValueError."""
    if isinstance(device, str) and device == "auto":
        return device
    try:
        resolved = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise ValueError(f"Unknown device {device!r}: use auto, cpu, cuda or cuda:N.") from exc
    if resolved.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device!r} was asked for, but torch sees no CUDA GPU here: "
                         "use auto or cpu.")
    return device


def _setting_property(name: str) -> property:
    """``model.<name>``: one setting or switch, read from the component spec (its one home);
    it is fixed once the networks are built."""
    key = next((k for k, v in SWITCHES.items() if v == name), name)

    def get(self: SRCP) -> Any:
        return self.components.setting(key)

    def refuse(self: SRCP, value: Any) -> None:
        if value != get(self):  # SB3's own __init__ stores tau: the same value
            raise AttributeError(
                f"{name} is fixed once the model is built (its components read it): pass "
                f"SRCP(..., {key}=...) or SRCP.load(path, {key}=...).")

    return property(get, refuse, doc=f"The ``{key}`` setting (read-only).")


for _name in [*SETTINGS, *SWITCHES.values()]:
    setattr(SRCP, _name, _setting_property(_name))
del _name


#: Attributes the networks are built from (their shapes, sizes and numerics): a saved model
#: whose value differs from its weights' would not load.
BUILT_FROM = ("z_dim", "encoder_trunk", "observation_space", "action_space", "policy_kwargs",
              "precision", "compile")


class _BuiltFrom:
    """An attribute kept in the instance dict (so save and load see it as SB3 does), which
    cannot change once ``_setup_model`` has built the networks."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        if obj is None:
            return self
        try:
            return obj.__dict__[self.name]
        except KeyError:
            raise AttributeError(self.name) from None

    def __set__(self, obj: Any, value: Any) -> None:
        if obj.__dict__.get("_built") and not _same(value, obj.__dict__.get(self.name)):
            raise AttributeError(
                f"{self.name} is fixed once the model is built (its networks are shaped by "
                f"it): build a new model, SRCP(...) with the {self.name} you want.")
        obj.__dict__[self.name] = value


class _FixedKwargs(dict):
    """A built model's ``policy_kwargs``: a dict that refuses edits in place (its networks are
    shaped by it) and pickles as a plain dict."""

    def _refuse(self, *args: Any, **kwargs: Any) -> None:
        raise AttributeError(
            "policy_kwargs is fixed once the model is built (its networks are shaped by it): "
            "build a new model, SRCP(..., policy_kwargs=...) with the sizes you want.")

    __setitem__ = __delitem__ = update = pop = popitem = setdefault = clear = _refuse
    __ior__ = _refuse

    def __reduce__(self) -> tuple:
        return dict, (dict(self),)

    def __deepcopy__(self, memo: dict) -> dict:
        return copy.deepcopy(dict(self), memo)


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(a == b)
    except (TypeError, ValueError):  # arrays and the like: only the same object is the same
        return a is b


for _name in BUILT_FROM:
    _attr = _BuiltFrom()
    setattr(SRCP, _name, _attr)
    _attr.__set_name__(SRCP, _name)
del _name, _attr
