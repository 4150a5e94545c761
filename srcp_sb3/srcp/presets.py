"""The paper's methods as rows of switches (docs/design.md §5): pure data, imported by the
algorithm (to name a model's method) and by :mod:`srcp_sb3.methods` (the classes)."""

from __future__ import annotations

from typing import Any

#: The paper's methods, each one line: its three components (and any other switch).
#: ``SRCP(policy, env, **PRESETS[m])``. Saved models are matched to these names.
PRESETS: dict[str, dict[str, Any]] = {
    "srcp": dict(features="hilp", encoder_loss="saliency_dynamics", actor="consistency"),
    "srcp_fb": dict(features="fb", encoder_loss="saliency_dynamics", actor="consistency"),
    "srcp_no_se": dict(features="hilp", encoder_loss="sr", actor="consistency"),
    "srcp_no_cp": dict(features="hilp", encoder_loss="saliency_dynamics", actor="ddpg"),
    "hilp": dict(features="hilp", encoder_loss="sr", actor="ddpg"),
    "fb": dict(features="fb", encoder_loss="sr", actor="ddpg"),
    "sf_lap": dict(features="lap", encoder_loss="sr", actor="ddpg"),
    "sf_cl": dict(features="contrastive", encoder_loss="sr", actor="ddpg"),
    "sf_ae": dict(features="autoencoder", encoder_loss="sr", actor="ddpg"),
    "sf_lra_sr": dict(features="svd_sr", encoder_loss="sr", actor="ddpg"),
    "sf_fdm": dict(features="transition", encoder_loss="sr", actor="ddpg"),
    "hilp_taco": dict(features="hilp", encoder_loss="taco", actor="ddpg"),
    "hilp_ptaco": dict(features="hilp", encoder_loss="ptaco", actor="ddpg"),
    "srcp_diffusion1": dict(features="hilp", encoder_loss="saliency_dynamics",
                            actor="diffusion", diffusion_steps=1),
    "srcp_diffusion40": dict(features="hilp", encoder_loss="saliency_dynamics",
                             actor="diffusion", diffusion_steps=40),
    # The authors' cheetah runs (srcpc.py): encoder trained by dynamics and SR losses (1:1),
    # the goal encoding detached in the φ loss.
    "srcp_cheetah": dict(features="hilp", encoder_loss="saliency_dynamics+sr",
                         actor="consistency", phi_detach_goal=True),
}
METHODS = PRESETS

#: Each preset's name in the paper's tables (the ablations by what they change).
PAPER_NAMES: dict[str, str] = {
    "srcp": "SRCP", "srcp_fb": "SRCP with FB features", "srcp_no_se": "SRCP w/o SE",
    "srcp_no_cp": "SRCP w/o CP", "hilp": "HILP", "fb": "FB", "sf_lap": "SF-LAP",
    "sf_cl": "SF-CL", "sf_ae": "SF-AE", "sf_lra_sr": "SF-LRA-SR", "sf_fdm": "SF-FDM",
    "hilp_taco": "HILP-TACO", "hilp_ptaco": "HILP-PTACO",
    "srcp_diffusion1": "SRCP, diffusion actor (1 step)",
    "srcp_diffusion40": "SRCP, diffusion actor (40 steps)",
    "srcp_cheetah": "SRCP, the authors' cheetah variant",
}


#: Per-domain settings, by preset name. ``hilp_authors``: the HILP authors' README runs pixel
#: HILP with γ_h = 0.98 on cheetah, quadruped and jaco and Q-only ψ regression on quadruped
#: and jaco (not known to be what the SRCP paper's HILP numbers used; off by default).
DOMAIN_PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "hilp_authors": {
        "cheetah": {"hilp_discount": 0.98},
        "quadruped": {"hilp_discount": 0.98, "sf_q_loss_only": True},
        "jaco": {"hilp_discount": 0.98, "sf_q_loss_only": True},
    },
}


def domain_preset(name: str | None, domain: str) -> dict[str, Any]:
    """The constructor arguments preset ``name`` sets on ``domain`` ({} for ``None``)."""
    if name is None:
        return {}
    if name not in DOMAIN_PRESETS:
        raise ValueError(f"Unknown domain preset {name!r}; valid: {list(DOMAIN_PRESETS)}.")
    return dict(DOMAIN_PRESETS[name].get(domain, {}))


def method_kwargs(method: str) -> dict[str, Any]:
    try:
        return dict(METHODS[method])
    except KeyError:
        raise ValueError(f"Unknown method {method!r}; valid methods are {list(METHODS)}.") from None
