"""train_population (sbx_fast/drivers/population.py): K hyperparameter configurations in one vmapped program.

A member must be the model its configuration and seed give alone (the device driver's learn()), its continuous
hyperparameters traced; members that differ in a structural one are grouped apart, or refused with group=False.
The budgets are tiny (the JAX Pendulum with 10-step episodes, 2 worlds, [16, 16] networks, 64 env steps).
"""

from __future__ import annotations

import numpy as np
import pytest

from sbx_fast import SAC, train_population
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.drivers.population import group_members
from sbx_fast.envs.pendulum import Pendulum

SHARED = dict(policy_kwargs=dict(net_arch=[16, 16]), batch_size=8, buffer_size=200, learning_starts=10)
N_ENVS, STEPS, CHUNK, SEED = 2, 64, 8, 5
CONFIGS = [
    dict(learning_rate=1e-3),
    # every continuous hyperparameter of the SAC family away from the first member's
    dict(learning_rate=3e-4, gamma=0.95, tau=0.02, ent_coef="auto_0.3", target_entropy=-0.5),
]


def short_pendulum() -> Pendulum:
    return Pendulum(max_episode_steps=10)


@pytest.fixture(scope="module")
def population():
    return train_population(
        SAC, short_pendulum(), CONFIGS, STEPS, seed=SEED, n_envs=N_ENVS, chunk_steps=CHUNK, **SHARED
    )  # fmt: skip


def test_members_match_their_configuration_trained_alone(population, assert_matches_alone):
    assert population.groups == [[0, 1]]  # one program
    assert population.traced == [["learning_rate", "gamma", "tau", "target_entropy"]]  # ent_coef: in the state
    member = population.models[1]
    alone = SAC("MlpPolicy", short_pendulum(), n_envs=N_ENVS, seed=SEED, **SHARED, **CONFIGS[1])
    alone.device_chunk_steps = CHUNK
    alone.learn(STEPS)
    # vmap batches the matrix products and 1 - tau rounds in float32 when tau is traced: close, not bitwise
    curve = population.curves[1]
    assert_matches_alone(alone, member, curve)
    assert member.tau == 0.02 and member.gamma == 0.95 and member.num_timesteps == STEPS
    assert float(np.exp(member.state.log_ent_coef.params)) != pytest.approx(
        float(np.exp(population.models[0].state.log_ent_coef.params))
    )
    assert population.final_returns(2)[1] == pytest.approx(np.mean(curve["ep_returns"][-2:]))
    member.learn(16, reset_num_timesteps=False)  # each member goes on alone
    assert member.num_timesteps == STEPS + 16


def test_structural_hyperparameters_group_or_refuse():
    configs = [dict(batch_size=8), dict(batch_size=16), dict(batch_size=8, tau=0.01), dict(batch_size=8, ent_coef=0.1)]
    shared = {k: v for k, v in SHARED.items() if k != "batch_size"}
    models = [SAC("MlpPolicy", short_pendulum(), n_envs=N_ENVS, seed=0, **shared, **c) for c in configs]
    # batch_size splits them; tau does not; a fixed ent_coef is another program than a learned one
    assert group_members(models, configs) == [[0, 2], [1], [3]]
    with pytest.raises(SbxFastInputError, match=r"batch_size differs .* \(8 vs 16\) and cannot be vectorized: .*shapes"):
        train_population(SAC, short_pendulum(), configs[:2], 10, n_envs=N_ENVS, group=False, **shared)
    with pytest.raises(SbxFastInputError, match="the population sets those"):
        train_population(SAC, short_pendulum(), [dict(seed=1)], 10)
