"""Helpers for the bridge's tests: tiny environments (``envs``) and a reference rollout
(``reference``) that steps envs directly in Python for comparison with the bridge."""
