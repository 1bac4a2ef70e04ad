"""The thesis's two elastic robots, each as a gymnasium env on CPU MuJoCo and as a functional JAX env on MJX.

Importing this package registers the gymnasium ids (and imports neither MuJoCo nor JAX; the classes load
on first use)::

    import gymnasium as gym
    import sbx_fast.envs  # noqa: F401  (registers the ids)

    env = gym.make("sbx_fast/ElasticQuadruped-v0")       # bert, trotting forward
    env = gym.make("sbx_fast/ElasticQuadrupedPronk-v0")  # bert, pronking in place
    env = gym.make("sbx_fast/TendonNeck-v0")             # David's neck reaching poses

Keyword arguments of ``gym.make`` reach the env: task options (``obs_noise_std``, ``action_latency``,
``randomization``, ...) and physical parameters (``spring_stiffness=3.1``, ``extra_mass=1.4``, ...).
``gym.make("sbx_fast/TendonNeck-v0", goal_conditioned=True)`` gives the goal-conditioned neck;
``pose_source="estimator"`` (the pose from the fault-tolerant estimator over the sensors), ``sensor_faults``
and ``thesis_observation`` (the 4-D goal) give the neck as the robot senses it (``neck.sensed_env``).

The batched forms: ``ElasticQuadrupedMJX`` and ``TendonNeckMJX`` (``reset(key)``, ``step(state, action)``,
vmappable over worlds). They need the ``mujoco`` extra: ``pip install "sbx_fast[mujoco]"``.
"""

from __future__ import annotations

import importlib
from typing import Any

from gymnasium.envs.registration import register, registry

_QUADRUPED = "sbx_fast.envs.quadruped.gym_env:ElasticQuadrupedEnv"
_IDS = {
    "sbx_fast/ElasticQuadruped-v0": dict(entry_point=_QUADRUPED, kwargs={"task": "trot"}),
    "sbx_fast/ElasticQuadrupedPronk-v0": dict(entry_point=_QUADRUPED, kwargs={"task": "pronk"}),
    "sbx_fast/TendonNeck-v0": dict(entry_point="sbx_fast.envs.neck.sensed_env:make_tendon_neck", kwargs={}),
}
for _env_id, _spec in _IDS.items():
    if _env_id not in registry:
        register(id=_env_id, **_spec)

# public name -> module that defines it, imported on first access (MuJoCo and JAX load only then)
_LAZY = {
    "ElasticQuadrupedEnv": "sbx_fast.envs.quadruped.gym_env",
    "ElasticQuadrupedMJX": "sbx_fast.envs.quadruped.mjx_env",
    "QuadrupedConfig": "sbx_fast.envs.quadruped.model",
    "TendonNeckEnv": "sbx_fast.envs.neck.gym_env",
    "TendonNeckGoalEnv": "sbx_fast.envs.neck.gym_env",
    "TendonNeckMJX": "sbx_fast.envs.neck.mjx_env",
    "NeckConfig": "sbx_fast.envs.neck.model",
    "SensedNeckEnv": "sbx_fast.envs.neck.sensed_env",
    "SensedNeckGoalEnv": "sbx_fast.envs.neck.sensed_env",
    "ResidualAction": "sbx_fast.envs.residual",
    "LowPassAction": "sbx_fast.envs.lowpass",
    "JaxEnv": "sbx_fast.envs.jax_env",
    "State": "sbx_fast.envs.jax_env",
    "AutoResetWrapper": "sbx_fast.envs.jax_env",
    "Randomization": "sbx_fast.envs.randomization",
    "BitFlippingEnv": "sbx_fast.envs.bit_flipping",
}

__all__ = [*_LAZY, "ENV_IDS"]
ENV_IDS = tuple(_IDS)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sbx_fast.envs' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
