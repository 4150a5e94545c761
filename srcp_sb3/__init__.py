"""Stable-Baselines3 side of srcp: the SRCP agent and its baselines."""

from srcp_sb3.srcp import SRCP

__all__ = ["SRCP"]
