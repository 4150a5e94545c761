"""Step-level equivalence of our SRCP, HILP and FB with the authors' own agents.

For each agent × observation type both sides are built at the same small sizes, the
authors' initial weights are loaded into ours (:data:`KEY_RULES`, checked key by key),
both get the same batches, and every random draw on both sides (augmentation shifts,
training skills, permutations, mixing picks, saliency fill, consistency noise and levels,
sampler noise, DDPG action noise) is taken from one pre-drawn tape. Every loss term of
each update and every parameter after it are compared, for ``--updates`` updates.

The authors' side runs in their own venv (``SRCP_AUTHORS_PYTHON``, code in
``SRCP_AUTHORS_SRC``; see README.md) through ``authors_worker.py``, exchanging tensors
through ``torch.save`` files in a temporary folder.

    python benchmarks/twin/equivalence.py                   # all 6 cases, fp32
    python benchmarks/twin/equivalence.py --dtype float64   # much sharper comparison
    python benchmarks/twin/equivalence.py --cases srcp:pixels --show-map
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import os
import platform
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
WORKER = os.path.join(HERE, "authors_worker.py")
AGENTS = ("srcp", "hilp", "fb")
OBS_TYPES = ("states", "pixels")
#: Pass thresholds (fp32): relative difference per loss and per parameter tensor.
LOSS_TOL = {"float32": 1e-4, "float64": 1e-6}
PARAM_TOL = {"float32": 1e-5, "float64": 1e-6}
#: Adam's ε on both sides. The authors' (and our) 1e-8 is kept in float64. In float32 a
#: gradient element that cancels exactly on one side is rounding noise (~1e-11) on the
#: other, and Adam's step g/(|g|+ε) makes a full step of it: ε = 1e-4 keeps such noise at
#: 1e-7 of a step, while real gradients still steer every parameter (see README.md).
ADAM_EPS = {"float32": 1e-4, "float64": 1e-8}
ACTION_DIM = 6  # walker
STATE_DIM = 24  # walker's state vector
PIXEL_SHAPE = (9, 64, 64)  # the authors' HILP/FB conv stack needs ≥ 64 px for 4 layers


@dataclasses.dataclass
class Sizes:
    """Network sizes shared by both sides (the authors' config names)."""

    hidden_dim: int = 32  # ψ, actor and ICM hidden layers
    feature_dim: int = 16  # ψ and actor embeddings
    phi_hidden_dim: int = 32  # HILP φ hidden layers
    backward_hidden_dim: int = 32  # FB's B hidden layers
    z_dim: int = 8
    batch_size: int = 8


# ----- the state-dict map ---------------------------------------------------------------
#: Authors' key prefix -> our key prefix (``None``: a tensor of theirs that no loss reads).
#: Applied to whole dotted components; the harness expands it to a key-by-key dict and
#: checks that every parameter and buffer of both sides is covered with equal shapes.
KEY_RULES: dict[str, list[tuple[str, str | None]]] = {
    "common": [
        ("encoder.convnet.", "encoder.convnet."),
        ("encoder.trunk.", "encoder.trunk."),
        ("icm.forward_net.", "objective.icm.forward_net."),
        ("icm.backward_net.", "objective.icm.inverse_net."),
        # ψ (sf.py / srcp.py) and F (fb_ddpg.py): the same ForwardMap class.
        ("successor_net.F1.", "representation.forward_map.heads.0."),
        ("successor_net.F2.", "representation.forward_map.heads.1."),
        ("successor_net.", "representation.forward_map."),
        ("successor_target_net.F1.", "representation.forward_map_target.heads.0."),
        ("successor_target_net.F2.", "representation.forward_map_target.heads.1."),
        ("successor_target_net.", "representation.forward_map_target."),
        ("forward_net.F1.", "representation.forward_map.heads.0."),
        ("forward_net.F2.", "representation.forward_map.heads.1."),
        ("forward_net.", "representation.forward_map."),
        ("forward_target_net.F1.", "representation.forward_map_target.heads.0."),
        ("forward_target_net.F2.", "representation.forward_map_target.heads.1."),
        ("forward_target_net.", "representation.forward_map_target."),
        ("backward_net.B.", "representation.backward_map.net."),
        ("backward_target_net.B.", "representation.backward_map_target.net."),
        # HILP φ (their targets start independent of φ: loading them keeps that).
        ("feature_learner.target_phi1.", "representation.features.phi1_target."),
        ("feature_learner.target_phi2.", "representation.features.phi2_target."),
        ("feature_learner.phi1.", "representation.features.phi1."),
        ("feature_learner.phi2.", "representation.features.phi2."),
        ("feature_learner.running_mean", "representation.features.running_mean"),
        # Theirs only: HILP's FeatureLearner base builds a feature_net that the HILP method
        # of the same name shadows; running_std is logged, never used.
        ("feature_learner.feature_net.", None),
        ("feature_learner.running_std", None),
        # srcp.py's actor_target is soft-updated every 10 steps but read by no loss.
        ("actor_target.", None),
    ],
    "consistency": [
        ("actor.cm.model.time_mlp.", "actor.time_mlp."),
        ("actor.cm.model.z_net.", "actor.skill_net."),
        ("actor.cm.model.z_t_net.", "actor.mix_net."),
        ("actor.cm.model.obs_net.", "actor.obs_net."),
        ("actor.cm.model.obs_z_net.", "actor.obs_z_net."),
        ("actor.cm.model.mid_layer.", "actor.trunk."),
        ("actor.cm.model.final_layer.", "actor.trunk.6."),
    ],
    "ddpg": [
        ("actor.obs_net.", "actor.obs_net."),
        ("actor.obs_z_net.", "actor.obs_z_net."),
        ("actor.policy.", "actor.policy."),
    ],
}
#: Our keys with no counterpart: non-persistent or non-tensor state.
OURS_ONLY = ("_extra_state",)
#: HILP φ's output biases have zero gradient in exact arithmetic (V = −‖φ(s) − φ(g)‖ and the
#: running mean cancel them), so Adam turns rounding noise (~1e-9 in fp32) into steps of
#: either sign on both sides: not compared (their largest absolute difference is printed).
ZERO_GRADIENT = tuple(f"representation.features.{n}.5.bias"
                      for n in ("phi1", "phi2", "phi1_target", "phi2_target"))
#: The one tensor whose layout differs: cm1.py's MLP6 feeds its first trunk layer
#: [x_t, t‖z', obs, obs‖z'], ours [obs, obs‖z', x_t, t‖z'] (same layer, columns permuted).
PERMUTED = "actor.cm.model.mid_layer.0.weight"


def key_map(theirs: list[str], agent: str) -> dict[str, str | None]:
    """Their key -> our key (or None: unused by any loss), key by key."""
    rules = KEY_RULES["common"] + KEY_RULES["consistency" if agent == "srcp" else "ddpg"]
    out: dict[str, str | None] = {}
    for key in theirs:
        for prefix, target in rules:
            if key == prefix or key.startswith(prefix):
                out[key] = None if target is None else target + key[len(prefix):]
                break
        else:
            raise KeyError(f"no rule maps the authors' {key!r}")
    return out


def to_ours(key: str, value: torch.Tensor, sizes: Sizes) -> torch.Tensor:
    if key != PERMUTED:
        return value
    a, t, e = ACTION_DIM, sizes.z_dim, sizes.feature_dim  # t_dim = z_dim in cm1.py
    x, tz, obs, obs_z = value.split([a, t, e, e], dim=1)
    return torch.cat([obs, obs_z, x, tz], dim=1)


def to_theirs(key: str, value: torch.Tensor, sizes: Sizes) -> torch.Tensor:
    """The inverse of :func:`to_ours` (our tensor in their layout)."""
    if key != PERMUTED:
        return value
    a, t, e = ACTION_DIM, sizes.z_dim, sizes.feature_dim
    obs, obs_z, x, tz = value.split([e, e, a, t], dim=1)
    return torch.cat([x, tz, obs, obs_z], dim=1)


def check_map(mapping: dict[str, str | None], theirs: dict[str, torch.Tensor],
              ours: dict[str, torch.Tensor], sizes: Sizes) -> None:
    """Every tensor of both sides covered once, shapes equal: else a ValueError."""
    targets = [v for v in mapping.values() if v is not None]
    dup = {k for k in targets if targets.count(k) > 1}
    missing = sorted(set(ours) - set(targets) - set(OURS_ONLY))
    unknown = sorted(set(targets) - set(ours))
    bad = [f"{k}: {tuple(to_ours(k, theirs[k], sizes).shape)} vs {tuple(ours[v].shape)}"
           for k, v in mapping.items() if v in ours
           and to_ours(k, theirs[k], sizes).shape != ours[v].shape]
    if dup or missing or unknown or bad:
        raise ValueError(f"state-dict map: duplicates {sorted(dup)}, ours not covered "
                         f"{missing}, targets we lack {unknown}, shape mismatches {bad}")


# ----- batches and the tape -------------------------------------------------------------
def obs_shape(obs_type: str) -> tuple[int, ...]:
    return PIXEL_SHAPE if obs_type == "pixels" else (STATE_DIM,)


def make_batches(obs_type: str, sizes: Sizes, n: int, rng: np.random.Generator,
                 dtype: str) -> list[dict[str, np.ndarray]]:
    """Synthetic batches; sample 0 has goal == obs (the HILP goal-reached branch)."""
    b, out = sizes.batch_size, []
    for _ in range(n):
        def obs() -> np.ndarray:
            if obs_type == "pixels":
                return rng.integers(0, 256, (b, *PIXEL_SHAPE), dtype=np.uint8)
            return rng.normal(size=(b, STATE_DIM)).astype(dtype)
        batch = dict(obs=obs(), next_obs=obs(), goal=obs(),
                     action=rng.uniform(-1, 1, (b, ACTION_DIM)).astype(dtype),
                     discount=np.ones(b, dtype))
        batch["goal"][0] = batch["obs"][0]
        out.append(batch)
    return out


def make_draws(agent: str, obs_type: str, sizes: Sizes, rng: np.random.Generator,
               dtype: str, pad: int) -> dict[str, np.ndarray]:
    """One update's random values, by meaning (shifts as (B, 2) = (column, row) + pad)."""
    b, d, a = sizes.batch_size, sizes.z_dim, ACTION_DIM
    f = np.dtype(dtype)
    draws: dict[str, np.ndarray] = {
        "z_gauss": rng.normal(size=(b, d)).astype(f),
        "perm_mix": rng.permutation(b),
        "mix_u": rng.uniform(size=b).astype(f),
    }
    if obs_type == "pixels":
        views = {"srcp": ("obs", "next", "goal", "sal"), "hilp": ("obs", "next", "goal"),
                 "fb": ("obs", "next", "future")}[agent]
        for v in views:
            draws[f"shift_{v}"] = rng.integers(0, 2 * pad + 1, (b, 2))
        if "goal" in views:  # s == g on sample 0: the same shift (see docs/fidelity.md)
            draws["shift_goal"][0] = draws["shift_obs"][0]
    if agent == "srcp":
        draws["fill_u"] = np.asarray(rng.uniform(), f)
        for name in ("xT_next", "xT_actor", "xT_target", "xT_rand"):
            draws[name] = rng.normal(size=(b, a)).astype(f)
        draws["perm_actor"] = rng.permutation(b)
        for branch in ("cond", "uncond"):
            draws[f"cl_n_{branch}"] = rng.integers(0, 39, b)
            draws[f"cl_eps_{branch}"] = rng.normal(size=(b, a)).astype(f)
    else:
        draws["noise_next"] = rng.normal(size=(b, a)).astype(f)
        draws["noise_actor"] = rng.normal(size=(b, a)).astype(f)
    return draws


def t(x: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.array(x))  # a copy: contiguous, 0-d kept


def authors_streams(agent: str, obs_type: str, d: dict[str, np.ndarray]) -> dict[str, list]:
    """The tape in the order the authors' code draws (``kind@context`` queues)."""
    s: dict[str, list] = {"randn@update": [t(d["z_gauss"])], "randperm@update": [t(d["perm_mix"])],
                          "np_uniform@update": [t(d["mix_u"])]}
    b = d["z_gauss"].shape[0]
    if obs_type == "pixels":
        if agent == "fb":  # fb_ddpg.py augments obs[perm] separately: give it obs's shifts
            views = [d["shift_obs"], d["shift_next"], d["shift_obs"][d["perm_mix"]],
                     d["shift_future"]]
        else:
            views = [d[f"shift_{v}"] for v in ("obs", "next", "goal", "sal") if f"shift_{v}" in d]
        s["randint@aug"] = [t(v.reshape(b, 1, 1, 2)) for v in views]
    if agent == "srcp":
        s["py_uniform@update"] = [t(d["fill_u"])]
        s["randn@actor_sample"] = [t(d["xT_next"]), t(d["xT_actor"]), t(d["xT_rand"])]
        s["randn@actor_target_sample"] = [t(d["xT_target"])]
        s["randperm@update_actor"] = [t(d["perm_actor"])]
        s["randn_like@cl"] = [t(d["cl_eps_cond"]), t(d["cl_eps_uncond"])]
        s["randint@cl"] = [t(d["cl_n_cond"]), t(d["cl_n_uncond"])]
    else:
        s["standard_normal@update_sr"] = [t(d["noise_next"])]
        s["standard_normal@update_actor"] = [t(d["noise_actor"])]
    return s


def our_streams(agent: str, obs_type: str, d: dict[str, np.ndarray]) -> dict[str, list]:
    """The tape in the order our code draws (``module.function`` queues)."""
    b = d["z_gauss"].shape[0]
    s: dict[str, list] = {"skills.randn": [t(d["z_gauss"])],
                          "representations.randperm": [t(d["perm_mix"])],
                          "skills.rand": [t(d["mix_u"].reshape(b, 1))]}
    if obs_type == "pixels":
        views = {"srcp": ("obs", "next", "goal", "sal"), "hilp": ("obs", "next", "goal"),
                 "fb": ("obs", "next")}[agent]
        # random_shift draws (2, B): row shifts then column shifts.
        s["encoder.randint"] = [t(d[f"shift_{v}"][:, ::-1].T) for v in views]
    if agent == "srcp":
        s["saliency.rand"] = [t(d["fill_u"])]
        s["consistency_policy.randn"] = [
            t(d["xT_next"]), t(d["xT_actor"]), t(d["xT_rand"]),
            t(np.concatenate([d["cl_eps_cond"], d["cl_eps_uncond"]]))]
        s["consistency_policy.randperm"] = [t(d["perm_actor"])]
        s["consistency_policy.randint"] = [t(np.concatenate([d["cl_n_cond"], d["cl_n_uncond"]]))]
    else:
        s["ddpg_actor.randn"] = [t(d["noise_next"]), t(d["noise_actor"])]
    return s


@contextlib.contextmanager
def our_tape(streams: dict[str, list]) -> Iterator[None]:
    """Replace the draw helpers our modules import by queues of the tape."""
    import importlib

    queues = {k: list(v) for k, v in streams.items()}
    modules = {"skills": "srcp_sb3.common.skills", "encoder": "srcp_sb3.common.encoder",
               "saliency": "srcp_sb3.common.saliency",
               "consistency_policy": "srcp_sb3.common.consistency_policy",
               "ddpg_actor": "srcp_sb3.common.ddpg_actor",
               "representations": "srcp_sb3.srcp.components.representations"}
    saved = []

    def drawer(key: str):
        def draw(*args: Any, **kwargs: Any) -> torch.Tensor:
            if not queues.get(key):
                raise RuntimeError(f"our code drew {key}{args}, which the tape lacks")
            value = queues[key].pop(0)
            fn = key.split(".")[1]
            shape = {"randint": lambda: args[2], "randperm": lambda: (args[0],)}.get(
                fn, lambda: args[0])()
            if tuple(value.shape) != tuple(shape):
                raise RuntimeError(f"{key}: tape shape {tuple(value.shape)}, asked {shape}")
            dtype = kwargs.get("dtype", torch.float32) if fn in ("randn", "rand") else torch.int64
            return value.to(device=kwargs["device"], dtype=dtype)
        return draw

    try:
        for mod_key, path in modules.items():
            module = importlib.import_module(path)
            for fn in ("randn", "rand", "randint", "randperm"):
                if hasattr(module, fn):
                    saved.append((module, fn, getattr(module, fn)))
                    setattr(module, fn, drawer(f"{mod_key}.{fn}"))
        yield
    finally:
        for module, fn, value in saved:
            setattr(module, fn, value)
    left = [f"{k} ({len(v)} left)" for k, v in queues.items() if v]
    if left:
        raise RuntimeError(f"our update did not use the tape's {left}")


# ----- our side -------------------------------------------------------------------------
class _Shapes:
    """The few dataset attributes SRCP reads to build its spaces (no data)."""

    def __init__(self, obs_type: str) -> None:
        self.obs_type = obs_type
        self.observation_shape = obs_shape(obs_type)
        self.action_dim = ACTION_DIM
        self.n_transitions = 0


def build_ours(agent: str, obs_type: str, sizes: Sizes, dtype: str) -> Any:
    from srcp_sb3 import SRCP
    from srcp_sb3.methods import PRESETS

    kwargs = dict(icm_hidden_dim=sizes.hidden_dim, sf_hidden_dim=sizes.hidden_dim,
                  sf_embed_dim=sizes.feature_dim, phi_hidden_dim=sizes.phi_hidden_dim,
                  backward_hidden_dim=sizes.backward_hidden_dim,
                  actor_hidden_dim=sizes.hidden_dim, actor_embed_dim=sizes.feature_dim,
                  t_dim=sizes.z_dim)
    if obs_type == "states":
        kwargs["encoder_identity"] = True  # the authors' states agents have no encoder
    policy = "CnnPolicy" if obs_type == "pixels" else "MlpPolicy"
    model = SRCP(policy, None, dataset=_Shapes(obs_type), learning_rate=1e-4,
                 batch_size=sizes.batch_size, z_dim=sizes.z_dim, seed=0, device="cpu",
                 prefetch=False, policy_kwargs=kwargs, **PRESETS[agent])
    if dtype == "float64":
        model.policy.to(torch.float64)
    return model


def set_adam_eps(model: Any, eps: float) -> None:
    """Every optimiser of ``model`` with Adam's ε = ``eps`` (the same on both sides)."""
    for opt in model.policy.optimizers.values():
        for group in opt.param_groups:
            group["eps"] = eps


@contextlib.contextmanager
def authors_behaviour(model: Any, agent: str) -> Iterator[list[str]]:
    """Switch documented deviations (docs/fidelity.md) of ours to the authors' behaviour."""
    switched: list[str] = []
    features = getattr(model.policy.representation, "features", None)
    moved = getattr(features, "targets_in_loss", None)
    if moved is False:
        # fidelity.md "when the feature learners' targets move": sf.py soft-updates the
        # φ targets inside the loss, before the optimiser step (phi_targets_in_loss=True).
        features.targets_in_loss = True
        switched.append("φ targets move before the step (phi_targets_in_loss=True; "
                        "fidelity.md: when the feature learners' targets move)")
    try:
        yield switched
    finally:
        if moved is False:
            features.targets_in_loss = False


def our_batch(batch: dict[str, np.ndarray], dtype: str) -> dict[str, torch.Tensor]:
    out = {k: t(v) for k, v in batch.items()}
    for k, v in out.items():
        if v.is_floating_point():
            out[k] = v.to(getattr(torch, dtype))
    return out


def our_params(model: Any) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in model.policy.state_dict().items()
            if torch.is_tensor(v)}


#: Our loss name -> the authors' (their metrics, plus the recorded consistency losses).
LOSS_NAMES = {
    "srcp": {"rep_loss": "icm_loss", "sf_loss": "sf_loss", "phi_loss": "phi_loss",
             "phi_advantage": "hilp/adv_mean", "bc_loss": "bc_loss",
             "bc_uncond_loss": "bc_uncond_loss", "actor_loss": "actor_loss"},
    "hilp": {"sf_loss": "sf_loss", "phi_loss": "phi_loss", "phi_advantage": "hilp/adv_mean",
             "actor_loss": "actor_loss"},
    "fb": {"fb_loss": "fb_diag+fb_offdiag", "ortho_loss": "orth_loss", "q": "q",
           "actor_loss": "actor_loss"},
}


def their_losses(agent: str, update: dict[str, Any]) -> dict[str, float]:
    m = dict(update["metrics"])
    if agent == "srcp":
        m["bc_uncond_loss"] = update["extra"]["bc_losses"][1]
    if agent == "fb":
        m["fb_diag+fb_offdiag"] = m["fb_diag"] + m["fb_offdiag"]
    return m


def rel(a: torch.Tensor | float, b: torch.Tensor | float) -> float:
    a, b = torch.as_tensor(a, dtype=torch.float64), torch.as_tensor(b, dtype=torch.float64)
    return float((a - b).norm() / b.norm().clamp(min=1e-12))


# ----- one case -------------------------------------------------------------------------
def authors_env() -> tuple[str, str]:
    src, py = os.environ.get("SRCP_AUTHORS_SRC"), os.environ.get("SRCP_AUTHORS_PYTHON")
    if not src or not py:
        raise SystemExit("Set SRCP_AUTHORS_SRC and SRCP_AUTHORS_PYTHON (benchmarks/twin/README.md)")
    if not os.path.isdir(os.path.join(src, "url_benchmark")) or not os.access(py, os.X_OK):
        raise SystemExit(f"SRCP_AUTHORS_SRC={src} or SRCP_AUTHORS_PYTHON={py} does not exist")
    return src, py


def case_inputs(agent: str, obs_type: str, sizes: Sizes, n_updates: int, dtype: str,
                seed: int) -> tuple[list[dict[str, np.ndarray]], list[dict[str, np.ndarray]]]:
    """A case's batches and random draws, one of each per update, from ``seed``."""
    rng = np.random.default_rng(seed)
    pad = PIXEL_SHAPE[-1] // 21  # the authors' RandomShiftsAug(pad=image_wh // 21)
    batches = make_batches(obs_type, sizes, n_updates, rng, dtype)
    return batches, [make_draws(agent, obs_type, sizes, rng, dtype, pad)
                     for _ in range(n_updates)]


def run_case(agent: str, obs_type: str, sizes: Sizes, n_updates: int = 3,
             dtype: str = "float32", seed: int = 0, threads: int = 1,
             show_map: bool = False, adam_eps: float | None = None,
             record_every: int = 1, control_nudge: float | None = None) -> dict[str, Any]:
    """Run both sides; returns the maxima, the worst entries and what was switched. The
    losses are compared at every update, the parameters every ``record_every`` updates
    (and after the last). With ``control_nudge``, a second copy of ours trains beside it
    from the same loaded weights scaled by ``1 + control_nudge``, on the same batches and
    draws: ``control_by_update`` holds its relative difference from ours per tensor (how
    fast this very trajectory amplifies a rounding-sized difference)."""
    _, python = authors_env()
    if adam_eps is None:
        adam_eps = ADAM_EPS[dtype]
    torch.set_num_threads(threads)
    batches, draws = case_inputs(agent, obs_type, sizes, n_updates, dtype, seed)
    job = dict(agent=agent, obs_type=obs_type, obs_shape=obs_shape(obs_type), adam_eps=adam_eps,
               seed=seed,
               action_dim=ACTION_DIM, batch_size=sizes.batch_size, dtype=dtype, threads=threads,
               sizes={k: v for k, v in dataclasses.asdict(sizes).items() if k != "batch_size"},
               batches=[{"obs": t(b["obs"]), "next_obs": t(b["next_obs"]),
                         "future_obs": t(b["goal"]), "action": t(b["action"]),
                         # their replay buffer returns γ·discount
                         "discount": t((0.98 * b["discount"]).astype(dtype)[:, None])}
                        for b in batches],
               tapes=[authors_streams(agent, obs_type, d) for d in draws],
               record_every=record_every)
    with tempfile.TemporaryDirectory() as tmp:
        job_path, out_path = os.path.join(tmp, "job.pt"), os.path.join(tmp, "out.pt")
        torch.save(job, job_path)
        env = {**os.environ, "OMP_NUM_THREADS": str(threads), "PYTHONPATH": ""}
        proc = subprocess.run([python, WORKER, job_path, out_path], env=env,
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"the authors' worker failed:\n{proc.stderr[-4000:]}")
        theirs = torch.load(out_path, weights_only=False)

    model = build_ours(agent, obs_type, sizes, dtype)
    set_adam_eps(model, adam_eps)
    mapping = key_map(list(theirs["init"]), agent)
    ours0 = our_params(model)
    check_map(mapping, theirs["init"], ours0, sizes)
    if show_map:
        for k, v in mapping.items():
            print(f"  {k:55s} -> {v}")
    loaded = {v: to_ours(k, theirs["init"][k], sizes).to(ours0[v].dtype)
              for k, v in mapping.items() if v is not None}
    model.policy.load_state_dict({**model.policy.state_dict(), **loaded})
    if dtype == "float64":
        model.policy.to(torch.float64)
    control = None
    if control_nudge is not None:
        control = build_ours(agent, obs_type, sizes, dtype)
        control.policy.load_state_dict(model.policy.state_dict())
        with torch.no_grad():
            for p in control.policy.parameters():
                p.mul_(1.0 + control_nudge)
        set_adam_eps(control, adam_eps)

    names = LOSS_NAMES[agent]
    result: dict[str, Any] = dict(agent=agent, obs_type=obs_type, loss_max=0.0, param_max=0.0,
                                  loss_worst="", param_worst="", rows=[], shims=theirs["shims"],
                                  params_by_update=[], zero_grad_abs=0.0,
                                  control_by_update=[], seed=seed)
    with contextlib.ExitStack() as stack:
        switched = stack.enter_context(authors_behaviour(model, agent))
        if control is not None:
            stack.enter_context(authors_behaviour(control, agent))
        result["switched"] = switched
        for i in range(n_updates):
            if control is not None:
                with our_tape(our_streams(agent, obs_type, draws[i])):
                    control.train_step(our_batch(batches[i], dtype))
            with our_tape(our_streams(agent, obs_type, draws[i])):
                logs = model.train_step(our_batch(batches[i], dtype))
            ref = their_losses(agent, theirs["updates"][i])
            for ours_name, their_name in names.items():
                r = rel(logs[ours_name], ref[their_name])
                result["rows"].append((i + 1, ours_name, logs[ours_name], ref[their_name], r))
                if r >= result["loss_max"]:
                    result["loss_max"], result["loss_worst"] = r, f"{ours_name} (update {i + 1})"
            if theirs["updates"][i]["params"] is None:
                continue
            params = our_params(model)
            if control is not None:
                nudged = our_params(control)
                result["control_by_update"].append((i + 1, {
                    k: rel(nudged[k], params[k]) for k in params
                    if k not in ZERO_GRADIENT and params[k].is_floating_point()}))
            per_param = []
            for k, v in mapping.items():
                if v is None:
                    continue
                theirs_v = to_ours(k, theirs["updates"][i]["params"][k], sizes)
                if v in ZERO_GRADIENT:
                    diff = float((params[v].double() - theirs_v.double()).abs().max())
                    result["zero_grad_abs"] = max(result["zero_grad_abs"], diff)
                    continue
                r = rel(params[v], theirs_v)
                per_param.append((r, v))
                if r >= result["param_max"]:
                    result["param_max"], result["param_worst"] = r, f"{v} (update {i + 1})"
            result["params_by_update"].append((i + 1, sorted(per_param, reverse=True)))
    result["passed"] = (result["loss_max"] <= LOSS_TOL[dtype]
                        and result["param_max"] <= PARAM_TOL[dtype])
    result["versions"] = theirs["versions"]
    return result


def machine() -> str:
    model = platform.processor() or "?"
    with contextlib.suppress(OSError):
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    return (f"{model}; torch {torch.__version__}, cpu capability "
            f"{torch.backends.cpu.get_cpu_capability()}, {torch.get_num_threads()} thread(s); "
            f"{datetime.date.today().isoformat()}")


#: What a result file keeps of a case (``run_case``'s record has every loss and tensor too).
CASE_FIELDS = ("agent", "obs_type", "loss_max", "param_max", "loss_worst", "param_worst",
               "passed")


def case_record(r: dict) -> dict:
    return {k: r[k] for k in CASE_FIELDS}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", nargs="+", default=[f"{a}:{o}" for a in AGENTS
                                                       for o in OBS_TYPES],
                        help="agent:obs_type pairs (default: all six)")
    parser.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    parser.add_argument("--updates", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--verbose", action="store_true", help="every loss of every update")
    parser.add_argument("--adam-eps", type=float, default=None,
                        help="Adam's ε on both sides (default: 1e-4 in float32, 1e-8 in float64)")
    parser.add_argument("--top", type=int, default=0,
                        help="print the N most different parameters after each update")
    parser.add_argument("--show-map", action="store_true", help="print the state-dict map")
    parser.add_argument("--record-every", type=int, default=1,
                        help="compare the parameters every N updates (and after the last)")
    parser.add_argument("--control-nudge", type=float, default=None, metavar="REL",
                        help="also train ours from the same weights scaled by 1 + REL and "
                        "print, per compared update, how far it parts from ours beside how "
                        "far the sides part (the long check's control uses 1e-15)")
    parser.add_argument("--json", type=Path, default=None,
                        help="also write each case's result, the torch CPU capability and the "
                        "authors' versions to this file")
    for field in dataclasses.fields(Sizes):
        parser.add_argument(f"--{field.name.replace('_', '-')}", type=int, default=field.default)
    args = parser.parse_args(argv)
    sizes = Sizes(**{f.name: getattr(args, f.name) for f in dataclasses.fields(Sizes)})
    authors_env()
    torch.set_num_threads(args.threads)
    print(f"# {machine()}")
    eps = args.adam_eps if args.adam_eps is not None else ADAM_EPS[args.dtype]
    print(f"# {args.dtype}, Adam ε {eps:g}, {args.updates} updates, {sizes}; pass: loss ≤ "
          f"{LOSS_TOL[args.dtype]:g}, parameters ≤ {PARAM_TOL[args.dtype]:g} (relative)")
    results = []
    for case in args.cases:
        agent, obs_type = case.split(":")
        r = run_case(agent, obs_type, sizes, args.updates, args.dtype, args.seed,
                     args.threads, args.show_map, args.adam_eps, args.record_every,
                     args.control_nudge)
        results.append(r)
        control = dict(r["control_by_update"])
        for update, per_param in r["params_by_update"] if control else []:
            print(f"  {case:13s} after update {update}: sides {per_param[0][0]:.2e}, control "
                  f"{max(control[update].values()):.2e}")
        if args.verbose:
            for update, name, ours, theirs, d in r["rows"]:
                print(f"  {case:13s} update {update} {name:15s} ours {ours:+.8e} "
                      f"theirs {theirs:+.8e} rel {d:.2e}")
        for update, per_param in r["params_by_update"][:args.top and None]:
            for d, name in per_param[:args.top]:
                print(f"  {case:13s} after update {update} {name:55s} rel {d:.2e}")
        for s in r["switched"]:
            print(f"  {case}: switched to the authors' behaviour: {s}")
        for s in r["shims"]:
            print(f"  {case}: shim on the authors' side: {s}")
        if r["zero_grad_abs"]:
            print(f"  {case}: not compared (zero gradient): HILP φ output biases, largest "
                  f"absolute difference {r['zero_grad_abs']:.2e}")
    print(f"\n{'agent':6s} {'obs':7s} {'max loss rel':>13s} {'max param rel':>14s}  result  "
          "worst loss / worst parameter")
    for r in results:
        print(f"{r['agent']:6s} {r['obs_type']:7s} {r['loss_max']:13.2e} {r['param_max']:14.2e}"
              f"  {'PASS' if r['passed'] else 'FAIL':6s}  {r['loss_worst']} / {r['param_worst']}")
    if results:
        print(f"# authors' venv: {results[0]['versions']}")
    if args.json is not None:
        from srcp_gym.atomic import write_json_atomic

        write_json_atomic(args.json, {
            "capability": torch.backends.cpu.get_cpu_capability(),
            "cases": [case_record(r) for r in results],
            "authors_versions": results[0]["versions"] if results else None})
    return 0 if all(r["passed"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
