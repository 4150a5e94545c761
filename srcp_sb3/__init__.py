"""Stable-Baselines3 side of srcp: the SRCP agent and its baselines."""

from srcp_sb3.methods import FB, HILP, METHODS, SRCPFB
from srcp_sb3.srcp import SRCP

__all__ = ["FB", "HILP", "METHODS", "SRCP", "SRCPFB"]
