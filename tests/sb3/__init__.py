"""Stable-Baselines3's tests, vendored (see README.md here)."""
