"""A model's initial state is built by one compiled program (common/compiled_init.py) with the same bits as
flax's eager init: the parameters a seed gives did not change."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from sbx_fast import DQN, PPO, SAC, CrossQ


@pytest.mark.parametrize(
    ("algo", "env_id"), [(SAC, "Pendulum-v1"), (CrossQ, "Pendulum-v1"), (PPO, "CartPole-v1"), (DQN, "CartPole-v1")]
)
def test_compiled_init_equals_the_eager_init(algo: type, env_id: str) -> None:
    model = algo("MlpPolicy", env_id, policy_kwargs=dict(net_arch=[8]), seed=3)
    args = [model._key_from_seed(), model._sample_observation()]
    if algo in (SAC, CrossQ, DQN):
        args.append(int(model.action_space.shape[0]) if algo is not DQN else int(model.action_space.n))
    eager = model._fns.init(*args)
    compiled, reference = jax.tree_util.tree_flatten(model.state), jax.tree_util.tree_flatten(eager)
    assert compiled[1] == reference[1]
    for got, want in zip(compiled[0], reference[0], strict=True):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))


def test_models_of_the_same_networks_share_one_compiled_init() -> None:
    from sbx_fast.common import compiled_init

    first = SAC("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[8]), seed=3)
    key, program = next(reversed(compiled_init._COMPILED.items()))
    second = SAC("MlpPolicy", "Pendulum-v1", policy_kwargs=dict(net_arch=[8]), seed=4)
    assert next(reversed(compiled_init._COMPILED.items())) == (key, program)  # read back, not compiled again
    eager = second._fns.init(second._key_from_seed(), second._sample_observation(), 1)
    for got, want in zip(jax.tree_util.tree_leaves(second.state), jax.tree_util.tree_leaves(eager), strict=True):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
    kernel = lambda model: np.asarray(model.state.actor.params["params"]["MLP_0"]["Linear_0"]["kernel"])  # noqa: E731
    assert not np.array_equal(kernel(first), kernel(second))  # the seed is an argument of the shared program
