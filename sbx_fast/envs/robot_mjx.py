"""What the elastic robots' MJX forms share: the model on the device, per-world randomization factors, the
physics substeps of a control step, and the state entries every episode carries."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from sbx_fast.envs.jax_env import JaxEnv

__all__ = ["RobotMJX"]


class RobotMJX(JaxEnv):
    """
    Base of ``ElasticQuadrupedMJX`` and ``TendonNeckMJX``: the MuJoCo model of ``task.xml`` put on the
    device (``impl`` ``"jax"`` or ``"warp"``), float32 unless ``jax_enable_x64``.

    A subclass calls ``_setup`` from its ``__init__`` and sets ``OBS_SIZE`` and ``ACTION_SIZE``.
    """

    OBS_SIZE = 0
    ACTION_SIZE = 0

    def _setup(self, task: Any, impl: str) -> None:
        self.task = task
        self.impl = impl
        self.mj_model = mujoco.MjModel.from_xml_string(task.xml)
        self.mjx_model = mjx.put_model(self.mj_model, impl=impl)
        self._data_template = mjx.make_data(self.mj_model, impl=impl)
        self._dtype = self._data_template.qpos.dtype  # float32, unless jax_enable_x64

    @property
    def observation_size(self) -> int:
        return self.OBS_SIZE

    @property
    def action_size(self) -> int:
        return self.ACTION_SIZE

    def _sample_params(self, rng: jax.Array) -> dict[str, jax.Array]:
        """One stiffness and one friction factor for the world, and one mass factor per body."""
        r = self.task.randomization
        k_stiff, k_mass, k_fric = jax.random.split(rng, 3)
        return {
            "stiffness": jax.random.uniform(k_stiff, (), minval=r.stiffness[0], maxval=r.stiffness[1]),
            "mass": jax.random.uniform(k_mass, (self.mj_model.nbody,), minval=r.mass[0], maxval=r.mass[1]),
            "friction": jax.random.uniform(k_fric, (), minval=r.friction[0], maxval=r.friction[1]),
        }

    def _params(self, sim_state: Mapping[str, Any]) -> dict[str, jax.Array]:
        """The factors of ``sim_state`` (missing: nominal), as arrays of the model's dtype."""
        params = sim_state.get("params") or {"stiffness": 1.0, "mass": np.ones(self.mj_model.nbody), "friction": 1.0}
        return {k: jnp.asarray(v, dtype=self._dtype) for k, v in params.items()}

    def _common_info(self, rng: jax.Array, sim_state: Mapping[str, Any], params: dict[str, jax.Array]) -> dict[str, Any]:
        """The ``info`` entries both robots carry: key, step count, truncation flag, latency buffer, factors."""
        latency = (self.task.action_latency, self.ACTION_SIZE)
        return {
            "rng": rng,
            "steps": jnp.asarray(sim_state.get("steps", 0), dtype=jnp.int32),
            "truncation": jnp.float32(0.0),
            "action_buffer": jnp.asarray(sim_state.get("action_buffer", np.zeros(latency)), self._dtype),
            "params": params,
        }

    def _physics_step(self, params: Mapping[str, jax.Array], data: mjx.Data) -> mjx.Data:
        """One control step of physics (``n_substeps`` MJX steps) in the world of ``params``."""
        model = self.world_model(params)
        return jax.lax.fori_loop(0, self.task.config.n_substeps, lambda _, d: mjx.step(model, d), data)

    def world_model(self, params: Mapping[str, jax.Array]) -> mjx.Model:
        """The MJX model of one world, with its randomized parameters."""
        raise NotImplementedError
