"""David's tendon-driven elastic neck: MJCF model, reaching task, CPU MuJoCo and MJX forms.

``model`` (parameters and MJCF) and ``task`` (observations, rewards, reachable targets) need only numpy
(and MuJoCo to compute the targets); ``gym_env`` needs MuJoCo, ``mjx_env`` MuJoCo, MJX and JAX. Nothing
is imported here, so importing this package is free.
"""
