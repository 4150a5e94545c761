"""Stable-Baselines3 side of srcp: the SRCP agent and its baselines."""
