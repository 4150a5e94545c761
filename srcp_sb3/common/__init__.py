"""Torch building blocks of the SRCP agent and its baselines.

One module per paper component; losses are pure functions of modules and
tensors so the SB3 algorithm can compose them in any training-step order.
"""

from srcp_sb3.common.basic_features import (
    autoencoder_loss,
    contrastive_feature_loss,
    fdm_loss,
    laplacian_loss,
    lra_sr_loss,
)
from srcp_sb3.common.consistency_policy import (
    ConsistencyPolicy,
    actor_loss,
    consistency_loss,
    karras_sigmas,
)
from srcp_sb3.common.ddpg_actor import DDPGActor, truncated_normal_action
from srcp_sb3.common.diffusion_policy import DiffusionPolicy, denoising_loss_per_sample
from srcp_sb3.common.dynamics import ICM, representation_loss
from srcp_sb3.common.encoder import PixelEncoder, StateEncoder, fused_encode, random_shift
from srcp_sb3.common.forward_backward import BackwardMap, fb_loss, orthonormality_loss
from srcp_sb3.common.hilbert import (
    HilbertFeatures,
    expectile_value_loss,
    hilbert_feature_loss,
    hilbert_value,
    states_equal,
)
from srcp_sb3.common.saliency import (
    apply_saliency_mask,
    guided_attribution,
    saliency_mask,
    saliency_masked_obs,
)
from srcp_sb3.common.skills import (
    fb_infer_skill,
    goal_skill,
    infer_skill_from_rewards,
    mix_skills,
    mix_skills_from_features,
    normalize_skill,
    sample_skills,
)
from srcp_sb3.common.successor_features import (
    ForwardMap,
    min_q,
    sf_loss,
    sf_target,
    soft_update,
)
from srcp_sb3.common.temporal_contrastive import (
    TACOHeads,
    info_nce,
    premier_taco_loss,
    taco_loss,
)
from srcp_sb3.common.torch_utils import weight_init

__all__ = [
    "ICM",
    "BackwardMap",
    "ConsistencyPolicy",
    "DDPGActor",
    "DiffusionPolicy",
    "ForwardMap",
    "HilbertFeatures",
    "PixelEncoder",
    "StateEncoder",
    "TACOHeads",
    "autoencoder_loss",
    "contrastive_feature_loss",
    "denoising_loss_per_sample",
    "fdm_loss",
    "info_nce",
    "laplacian_loss",
    "lra_sr_loss",
    "premier_taco_loss",
    "taco_loss",
    "actor_loss",
    "apply_saliency_mask",
    "consistency_loss",
    "expectile_value_loss",
    "fb_infer_skill",
    "fb_loss",
    "fused_encode",
    "goal_skill",
    "guided_attribution",
    "hilbert_feature_loss",
    "hilbert_value",
    "infer_skill_from_rewards",
    "karras_sigmas",
    "min_q",
    "mix_skills",
    "mix_skills_from_features",
    "normalize_skill",
    "orthonormality_loss",
    "random_shift",
    "representation_loss",
    "saliency_mask",
    "saliency_masked_obs",
    "sample_skills",
    "sf_loss",
    "sf_target",
    "soft_update",
    "states_equal",
    "truncated_normal_action",
    "weight_init",
]
