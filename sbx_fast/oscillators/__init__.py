"""Open-loop oscillators for locomotion (thesis chapter 6): joint-space (eq. 6.1, 6.2) and task-space (eq. 6.3)
oscillators with phase-dependent frequencies, the legs' kinematics, and a policy with SB3's ``predict``.

Every computation is a pure function over the array module ``xp`` (``numpy`` for the gymnasium envs,
``jax.numpy`` under ``jit``/``vmap`` for the MJX ones), so the same code drives both forms::

    from sbx_fast.oscillators import OscillatorPolicy, TaskSpaceOscillator

    policy = OscillatorPolicy.for_env(env)           # task-space trot, hand-tuned parameters
    action, phase = policy.predict(obs, state=phase, episode_start=start)

Nothing heavy is imported here (numpy only).
"""

from __future__ import annotations

from sbx_fast.oscillators.gaits import GAITS
from sbx_fast.oscillators.joint_space import JointSpaceOscillator
from sbx_fast.oscillators.policy import OscillatorPolicy, load_oscillator_policy
from sbx_fast.oscillators.task_space import TaskSpaceOscillator

__all__ = ["GAITS", "JointSpaceOscillator", "TaskSpaceOscillator", "OscillatorPolicy", "load_oscillator_policy"]
