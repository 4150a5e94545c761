"""SRCP as a Stable-Baselines3 algorithm (layout as in sb3-contrib)."""

from srcp_sb3.srcp.policies import CnnPolicy, MlpPolicy, SRCPPolicy
from srcp_sb3.srcp.srcp import ENCODER_LOSSES, PRESETS, SRCP, NonFiniteLossError

__all__ = [
    "ENCODER_LOSSES",
    "PRESETS",
    "SRCP",
    "CnnPolicy",
    "MlpPolicy",
    "NonFiniteLossError",
    "SRCPPolicy",
]
