"""Runs the SRCP authors' own agents (``bofusun/SRCP``, ``srcp_zsrl/``) for the twin harness.

Run with the authors' python, never ours: ``$SRCP_AUTHORS_PYTHON authors_worker.py JOB OUT``
(the step test) or ``authors_worker.py --serve SOCKET`` (a persistent agent for training
runs: :class:`Trainer`, driven by ``twin_client.py``).
``JOB`` (``torch.save``) names the agent, its sizes, the batches and the tape of random
draws; the worker builds the agent from its dataclass config as their ``train_offline.py``
does (hydra ``instantiate``), runs ``agent.update`` once per batch with every random draw
taken from the tape, and writes the initial weights, the losses and the weights after each
update to ``OUT``. Only torch, numpy and the authors' code are imported here.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import random
import sys
import tempfile
from collections.abc import Callable, Iterator
from typing import Any

HERE = os.path.dirname(os.path.abspath(__file__))
STUBS = os.path.join(HERE, "stubs")  # torchvision stand-in

#: agent -> (module, config class, config overrides of the README's pixel runs)
AGENTS: dict[str, tuple[str, str, dict[str, Any]]] = {
    "srcp": ("url_benchmark.agent.srcp", "SRCPAgentConfig",
             dict(feature_learner="hilp", hilp_expectile=0.5, hilp_discount=0.96, q_loss=False)),
    "hilp": ("url_benchmark.agent.sf", "SFAgentConfig",
             dict(feature_learner="hilp", hilp_expectile=0.5, hilp_discount=0.96, q_loss=False)),
    "fb": ("url_benchmark.agent.fb_ddpg", "FBDDPGAgentConfig", {}),
}
#: The agents' networks whose state dicts are compared (those that exist on the agent).
NETWORKS = ("encoder", "icm", "successor_net", "successor_target_net", "feature_learner",
            "actor", "actor_target", "forward_net", "forward_target_net", "backward_net",
            "backward_target_net")


class Tape:
    """Pre-drawn random values, one queue per ``kind@context`` (e.g. ``randn@update``)."""

    def __init__(self, streams: dict[str, list[Any]]) -> None:
        self.streams = {k: list(v) for k, v in streams.items()}
        self.context: list[str] = ["top"]

    def pop(self, kind: str, shape: tuple[int, ...] | None = None) -> Any:
        key = f"{kind}@{self.context[-1]}"
        queue = self.streams.get(key)
        if not queue:
            raise RuntimeError(f"the authors' code drew {key} {shape}, which the tape lacks")
        value = queue.pop(0)
        if shape is not None and tuple(value.shape) != tuple(shape):
            raise RuntimeError(f"{key}: the tape holds shape {tuple(value.shape)}, the code "
                               f"asked for {tuple(shape)}")
        return value

    def leftover(self) -> list[str]:
        return [f"{k} ({len(v)} left)" for k, v in self.streams.items() if v]


def _shape(args: tuple, kwargs: dict) -> tuple[int, ...]:
    size = kwargs.get("size", args)
    if len(size) == 1 and isinstance(size[0], (tuple, list)):
        size = size[0]
    return tuple(int(s) for s in size)


@contextlib.contextmanager
def _patched(obj: Any, name: str, value: Any) -> Iterator[None]:
    old = getattr(obj, name)
    setattr(obj, name, value)
    try:
        yield
    finally:
        setattr(obj, name, old)


@contextlib.contextmanager
def tape_draws(tape: Tape, utils_mod: Any) -> Iterator[None]:
    """Every random function the authors' update calls takes its value from ``tape``."""
    import numpy as np
    import torch

    def float_dtype(kwargs: dict) -> Any:
        # sample_z asks for float32 explicitly; in a float64 run it gets float64 (a shim).
        dtype = kwargs.get("dtype") or torch.get_default_dtype()
        return torch.get_default_dtype() if dtype == torch.float32 else dtype

    def randn(*args: Any, **kwargs: Any) -> Any:
        shape = _shape(args, kwargs)
        return tape.pop("randn", shape).to(float_dtype(kwargs))

    def randn_like(x: Any, **kwargs: Any) -> Any:
        return tape.pop("randn_like", tuple(x.shape)).to(kwargs.get("dtype") or x.dtype)

    def randint(low: int, high: int | None = None, size: Any = None, **kwargs: Any) -> Any:
        value = tape.pop("randint", tuple(size))
        if int(value.min()) < (low if high is not None else 0) or int(value.max()) >= (
                high if high is not None else low):
            raise RuntimeError("a tape value for randint is out of range")
        return value.to(kwargs.get("dtype") or torch.int64)

    def randperm(n: int, **kwargs: Any) -> Any:
        return tape.pop("randperm", (n,)).to(torch.int64)

    def refuse(name: str) -> Callable[..., Any]:
        def draw(*args: Any, **kwargs: Any) -> Any:
            raise RuntimeError(f"the authors' code called {name} in {tape.context[-1]}, "
                               "which the harness does not tape")
        return draw

    def np_uniform(low: float = 0.0, high: float = 1.0, size: Any = None) -> Any:
        u = tape.pop("np_uniform", (size,) if isinstance(size, int) else tuple(size))
        return low + (high - low) * u.double().numpy()

    def py_uniform(a: Any, b: Any) -> Any:
        u = float(tape.pop("py_uniform", ()))
        return a + (b - a) * u  # random.uniform's own formula

    def standard_normal(shape: Any, dtype: Any, device: Any) -> Any:
        return tape.pop("standard_normal", tuple(shape)).to(dtype)

    with contextlib.ExitStack() as stack:
        for name, fn in (("randn", randn), ("randn_like", randn_like), ("randint", randint),
                         ("randperm", randperm), ("rand", refuse("torch.rand")),
                         ("rand_like", refuse("torch.rand_like")),
                         ("normal", refuse("torch.normal"))):
            stack.enter_context(_patched(torch, name, fn))
        stack.enter_context(_patched(np.random, "uniform", np_uniform))
        stack.enter_context(_patched(np.random, "rand", refuse("np.random.rand")))
        stack.enter_context(_patched(random, "uniform", py_uniform))
        stack.enter_context(_patched(random, "random", refuse("random.random")))
        stack.enter_context(_patched(utils_mod, "_standard_normal", standard_normal))
        yield


def in_context(tape: Tape, obj: Any, name: str, context: str,
               record: list | None = None) -> None:
    """Wrap ``obj.name`` (instance attribute) so the draws inside it read ``context``'s
    queues; ``record`` collects its return values."""
    original = getattr(obj, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        tape.context.append(context)
        try:
            out = original(*args, **kwargs)
        finally:
            tape.context.pop()
        if record is not None:
            record.append(float(out.detach()))
        return out

    setattr(obj, name, wrapper)


def build_agent(job: dict[str, Any]) -> Any:
    import hydra
    import omegaconf
    import torch

    module_name, config_name, overrides = AGENTS[job["agent"]]
    module = importlib.import_module(module_name)
    root = omegaconf.OmegaConf.create({"device": "cpu", "use_tb": True, "use_wandb": False,
                                       "update_encoder": True})
    root.agent = omegaconf.OmegaConf.structured(getattr(module, config_name))
    cfg = root.agent
    obs_shape = list(job["obs_shape"])
    cfg.obs_type = job["obs_type"]
    cfg.image_wh = obs_shape[-1] if job["obs_type"] == "pixels" else 64
    cfg.obs_shape = obs_shape
    cfg.action_shape = [job["action_dim"]]
    cfg.num_expl_steps = 0
    for key, value in {**overrides, **job["sizes"], "batch_size": job["batch_size"]}.items():
        if key in cfg:
            setattr(cfg, key, value)
    if job["agent"] == "srcp" and job["obs_type"] == "states":
        # Shim: srcp.py reads encoder.repr_dim, which its states encoder (nn.Identity) lacks.
        torch.nn.Identity.repr_dim = obs_shape[0]  # type: ignore[attr-defined]
    return hydra.utils.instantiate(cfg), module


def state_of(agent: Any) -> dict[str, Any]:
    out = {}
    for net in NETWORKS:
        module = getattr(agent, net, None)
        if isinstance(module, __import__("torch").nn.Module):
            for key, value in module.state_dict().items():
                out[f"{net}.{key}"] = value.detach().clone()
    return out


def states_attribution_mask(obs_grad: Any, quantile: float = 0.9) -> Any:
    """Shim for states: srcp.py's mask assumes 9 pixel channels. Keep the state dimensions
    whose |attribution| is ≥ the sample's ``quantile`` (our states mask, docs/design.md §4)."""
    import torch

    score = obs_grad.abs()
    return (score >= torch.quantile(score, quantile, dim=1, keepdim=True)).to(obs_grad.dtype)


def _recording(forward: Callable[[Any], Any], inputs: list[Any]) -> Callable[[Any], Any]:
    def record(x: Any) -> Any:
        inputs.append(x.detach().clone())
        return forward(x)
    return record


def seed_all(seed: int) -> None:
    """torch, numpy and ``random``: the agent's initial weights, and a training run's draws."""
    import numpy as np
    import torch

    torch.manual_seed(seed)
    np.random.seed(seed)
    random.seed(seed)


def run(job: dict[str, Any]) -> dict[str, Any]:
    import numpy as np
    import torch

    torch.set_num_threads(int(job.get("threads", 1)))
    dtype = getattr(torch, job["dtype"])
    torch.set_default_dtype(dtype)
    # The step test's draws all come from its tapes; the seed fixes the initial weights
    # (which ours loads), so a case is the same computation in every run.
    seed_all(int(job["seed"]))
    agent, module = build_agent(job)
    from url_benchmark import utils as utils_mod
    from url_benchmark.in_memory_replay_buffer import EpisodeBatch

    shims = []
    if job["agent"] == "srcp" and job["obs_type"] == "states":
        module.compute_attribution_mask = states_attribution_mask
        shims.append("srcp states: nn.Identity.repr_dim and a per-dimension saliency mask")
    if job["obs_type"] == "pixels":
        # RandomShiftsAug shifts integer pixels by whole pixels with a float32 grid_sample
        # (x.float()): rounding its output removes the interpolation's rounding error
        # (up to ~1e-5 of a pixel value), which float32 gradients that cancel over
        # thousands of terms (conv biases) would otherwise amplify; cast for float64.
        aug_forward = agent.aug.forward
        agent.aug.forward = lambda x: aug_forward(x).round().to(dtype)
        shims.append("RandomShiftsAug's output is rounded (exact integer shifts)"
                     + ("" if dtype == torch.float32 else " and cast to float64"))
    if dtype != torch.float32:
        shims.append("float64: sample_z's float32 draw is given in float64")
        # sf.py/srcp.py build HILP's rewards and masks with .float(), so γ_h·mask is
        # float32(0.96) in a float64 run: a 2e-8 relative change of every TD target that
        # their float32 runs (and ours) do not have. In float64 .float() keeps float64.
        torch.Tensor.float = lambda self, *a, **k: self.to(dtype)
        shims.append("float64: Tensor.float() keeps float64 (HILP's γ_h·mask)")

    # The same Adam ε on both sides (the harness's --adam-eps; the authors' is 1e-8).
    for opt in vars(agent).values():
        if isinstance(opt, torch.optim.Optimizer):
            for group in opt.param_groups:
                group["eps"] = float(job["adam_eps"])
    init = state_of(agent)
    updates = []
    for step, (batch, streams) in enumerate(zip(job["batches"], job["tapes"], strict=True), 1):
        tape = Tape(streams)
        bc_losses: list[float] = []
        # Per-update wrappers (instance attributes), removed after the update.
        wrapped = [(agent, "update", "update")]
        if job["agent"] == "srcp":
            wrapped += [(agent, "update_actor", "update_actor"),
                        (agent.actor.cm, "sample_onestep", "actor_sample"),
                        (agent.actor_target.cm, "sample_onestep", "actor_target_sample")]
        else:
            wrapped += [(agent, "update_actor", "update_actor"),
                        (agent, "update_sf" if job["agent"] == "hilp" else "update_fb",
                         "update_sr")]
        if job["obs_type"] == "pixels":
            wrapped.append((agent.aug, "forward", "aug"))
        # What each wrapped name was as an instance attribute (restored after the update).
        before = [(obj, name, vars(obj).get(name)) for obj, name, _ in wrapped]
        for obj, name, context in wrapped:
            in_context(tape, obj, name, context)
        if job["agent"] == "srcp":
            in_context(tape, agent.actor.cm, "consistency_losses", "cl", record=bc_losses)
            before.append((agent.actor.cm, "consistency_losses", None))

        class Loader:
            def __init__(self, arrays: dict[str, Any]) -> None:
                self.arrays = arrays

            def sample(self, batch_size: int, **kwargs: Any) -> Any:
                return EpisodeBatch(meta={}, reward=np.zeros((batch_size, 1)), **self.arrays)

        if job.get("debug"):  # record every encoder input (the masked o_α is one of them)
            enc_inputs: list[Any] = []
            agent.encoder.forward = _recording(agent.encoder.forward, enc_inputs)
        with tape_draws(tape, utils_mod):
            metrics = agent.update(Loader({k: v.numpy() for k, v in batch.items()}), step)
        for obj, name, value in reversed(before):
            if value is None:
                delattr(obj, name)
            else:
                setattr(obj, name, value)
        left = tape.leftover()
        if left:
            raise RuntimeError(f"update {step} did not use the tape's {left}")
        extra = {"bc_losses": bc_losses}
        if job.get("debug"):
            del agent.encoder.forward
            extra["encoder_inputs"] = enc_inputs
        # A long run records the parameters every ``record_every`` updates (and the last):
        # every update's full state would take gigabytes.
        every = int(job.get("record_every", 1))
        keep = step % every == 0 or step == len(job["batches"])
        updates.append({"metrics": {k: float(v) for k, v in metrics.items()}, "extra": extra,
                        "params": state_of(agent) if keep else None})
    import captum
    import hydra
    return {"init": init, "updates": updates, "shims": shims,
            "versions": {"torch": torch.__version__, "numpy": np.__version__,
                         "captum": captum.__version__, "hydra": hydra.__version__}}


# ----- serve mode: a persistent agent for training runs ----------------------------------
class Trainer:
    """One authors' agent kept alive across updates, driven by :func:`serve`'s messages.

    Every array crosses the socket as numpy (the two venvs share no objects). Random draws
    are the agent's own (torch, numpy and ``random`` seeded with the job's seed): a training
    run, not the step test.
    """

    def __init__(self, job: dict[str, Any]) -> None:
        import torch

        torch.set_num_threads(int(job.get("threads", 1)))
        torch.set_default_dtype(torch.float32)
        seed_all(int(job["seed"]))
        self.job = job
        self.agent, self.module = build_agent(job)
        if job["agent"] == "srcp" and job["obs_type"] == "states":
            self.module.compute_attribution_mask = states_attribution_mask
        from url_benchmark.in_memory_replay_buffer import EpisodeBatch

        self.batch_class = EpisodeBatch
        self.extra: dict[str, list[float]] = {"bc_losses": [], "q": []}
        self._instrument()

    def _instrument(self) -> None:
        """Record what their metrics lack: the unconditional consistency loss (the second
        ``consistency_losses`` call) and the actor's Q (min over the two heads of F·z)."""
        import torch

        agent, extra = self.agent, self.extra
        if self.job["agent"] == "srcp":
            losses = agent.actor.cm.consistency_losses

            def consistency_losses(*args: Any, **kwargs: Any) -> Any:
                out = losses(*args, **kwargs)
                extra["bc_losses"].append(float(out.detach()))
                return out

            agent.actor.cm.consistency_losses = consistency_losses
        net = agent.successor_net if hasattr(agent, "successor_net") else agent.forward_net
        update_actor, forward = agent.update_actor, net.forward
        in_actor = [False]

        def actor_update(*args: Any, **kwargs: Any) -> Any:
            in_actor[0] = True
            try:
                return update_actor(*args, **kwargs)
            finally:
                in_actor[0] = False

        def net_forward(obs: Any, z: Any, action: Any) -> Any:
            f1, f2 = forward(obs, z, action)
            if in_actor[0]:
                with torch.no_grad():
                    q = torch.minimum((f1 * z).sum(-1), (f2 * z).sum(-1)).mean()
                extra["q"].append(float(q))
            return f1, f2

        agent.update_actor, net.forward = actor_update, net_forward

    def optimizers(self) -> dict[str, Any]:
        import torch

        return {k: v for k, v in vars(self.agent).items() if isinstance(v, torch.optim.Optimizer)}

    def init(self) -> dict[str, Any]:
        return {k: v.numpy() for k, v in state_of(self.agent).items()}

    def update(self, batch: dict[str, Any], step: int) -> dict[str, float]:
        import numpy as np

        arrays, n = dict(batch), len(batch["obs"])
        arrays.setdefault("reward", np.zeros((n, 1), np.float32))
        batch_class = self.batch_class

        class Loader:
            def sample(self, batch_size: int, **kwargs: Any) -> Any:
                if batch_size != n:
                    raise RuntimeError(f"the agent asked for {batch_size} samples, the batch "
                                       f"holds {n}")
                return batch_class(meta={}, **arrays)

        for v in self.extra.values():
            v.clear()
        metrics = {k: float(v) for k, v in self.agent.update(Loader(), step).items()}
        if len(self.extra["bc_losses"]) == 2:
            metrics["bc_uncond_loss"] = self.extra["bc_losses"][1]
        if self.extra["q"]:
            metrics["q"] = self.extra["q"][-1]
        return metrics

    def save(self, path: str) -> None:
        import numpy as np
        import torch

        nets = {n: getattr(self.agent, n).state_dict() for n in NETWORKS
                if isinstance(getattr(self.agent, n, None), torch.nn.Module)}
        state = {"networks": nets,
                 "optimizers": {k: o.state_dict() for k, o in self.optimizers().items()},
                 "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state(),
                         "random": random.getstate()}}
        tmp = path + ".tmp"
        torch.save(state, tmp)
        os.replace(tmp, path)  # a checkpoint is whole or absent

    def load(self, path: str) -> None:
        import numpy as np
        import torch

        state = torch.load(path, weights_only=False)
        for n, sd in state["networks"].items():
            getattr(self.agent, n).load_state_dict(sd)
        for k, sd in state["optimizers"].items():
            getattr(self.agent, k).load_state_dict(sd)
        torch.set_rng_state(state["rng"]["torch"])
        np.random.set_state(state["rng"]["numpy"])
        random.setstate(state["rng"]["random"])

    def act(self, obs: Any, z: Any, step: int = 0) -> Any:
        """Their ``act`` in eval mode for each observation (their act takes one)."""
        import numpy as np
        import torch

        with torch.no_grad():
            return np.stack([self.agent.act(o, {"z": z}, step, eval_mode=True) for o in obs])

    def infer(self, obs: Any, reward: Any, next_obs: Any) -> Any:
        """Their reward-based skill inference (``infer_meta_from_obs_and_rewards``)."""
        import torch

        agent = self.agent
        with torch.no_grad():
            meta = agent.infer_meta_from_obs_and_rewards(
                torch.as_tensor(obs).to(agent.cfg.device, _obs_dtype(obs)),
                torch.as_tensor(reward, dtype=torch.float32).reshape(-1, 1),
                torch.as_tensor(next_obs).to(agent.cfg.device, _obs_dtype(next_obs)))
        return meta["z"]


def _obs_dtype(x: Any) -> Any:
    import torch

    # Their replay buffer hands the encoder float tensors (pixels 0..255 unscaled).
    return torch.float32 if x.dtype.kind in "uif" else None


def serve(address: str) -> None:
    """Answer the driver's messages on ``address`` (a unix socket; key in
    ``SRCP_TWIN_AUTHKEY``) until ``close``. Each message is a dict with a ``cmd``:
    ``init`` (job) -> the initial state dict, ``load`` / ``save`` (path), ``update``
    (batch, step) -> metrics, ``act`` (obs, z) -> actions, ``infer`` (obs, reward,
    next_obs) -> z, ``close``. An error is sent back as ``{"error": traceback}``."""
    import traceback
    from multiprocessing.connection import Client

    conn = Client(address, family="AF_UNIX",
                  authkey=bytes.fromhex(os.environ["SRCP_TWIN_AUTHKEY"]))
    trainer: Trainer | None = None
    with tempfile.TemporaryDirectory() as scratch:
        os.chdir(scratch)  # their SRCPAgent makes "<domain>_<obs>_pretrain/..." folders here
        while True:
            msg = conn.recv()
            cmd = msg["cmd"]
            try:
                if cmd == "close":
                    conn.send({"ok": True})
                    break
                if cmd == "init":
                    trainer = Trainer(msg["job"])
                    reply: dict[str, Any] = {"init": trainer.init(), "versions": _versions()}
                elif trainer is None:
                    raise RuntimeError(f"{cmd} before init")
                elif cmd == "update":
                    reply = {"metrics": trainer.update(msg["batch"], int(msg["step"]))}
                elif cmd == "save":
                    trainer.save(msg["path"])
                    reply = {"ok": True}
                elif cmd == "load":
                    trainer.load(msg["path"])
                    reply = {"ok": True}
                elif cmd == "act":
                    reply = {"action": trainer.act(msg["obs"], msg["z"])}
                elif cmd == "infer":
                    reply = {"z": trainer.infer(msg["obs"], msg["reward"], msg["next_obs"])}
                else:
                    raise RuntimeError(f"unknown command {cmd!r}")
            except Exception:  # the driver raises it with the worker's traceback
                reply = {"error": traceback.format_exc()}
            conn.send(reply)
    conn.close()


def _versions() -> dict[str, str]:
    import captum
    import hydra
    import numpy as np
    import torch

    return {"torch": torch.__version__, "numpy": np.__version__,
            "captum": captum.__version__, "hydra": hydra.__version__}


def _authors_path() -> None:
    src = os.environ.get("SRCP_AUTHORS_SRC")
    if not src or not os.path.isdir(os.path.join(src, "url_benchmark")):
        raise SystemExit("SRCP_AUTHORS_SRC must name the exported srcp_zsrl/ folder")
    # train_offline.py puts both the source root and url_benchmark/ on the path.
    for path in (STUBS, os.path.join(src, "url_benchmark"), src):
        sys.path.insert(0, path)


def main() -> None:
    _authors_path()
    if sys.argv[1] == "--serve":
        serve(sys.argv[2])
        return
    job_path, out_path = sys.argv[1], sys.argv[2]
    import torch

    job = torch.load(job_path, weights_only=False)
    with tempfile.TemporaryDirectory() as scratch:
        os.chdir(scratch)  # their SRCPAgent makes "<domain>_<obs>_pretrain/..." folders here
        result = run(job)
    torch.save(result, out_path)


if __name__ == "__main__":
    main()
