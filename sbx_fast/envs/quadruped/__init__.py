"""Bert, the cat-sized quadruped with series elastic legs: MJCF model, task, CPU MuJoCo and MJX forms.

``model`` (parameters and MJCF) and ``task`` (observations, rewards) need only numpy; ``gym_env`` needs
MuJoCo, ``mjx_env`` MuJoCo, MJX and JAX. Nothing is imported here, so importing this package is free.
"""
