"""The state as flat buffers (sbx_fast/common/flat_state.py) and the host driver that holds it so."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sbx_fast import SAC, CrossQ
from sbx_fast.common.flat_state import StateHolder, flat_spec, flatten, unflatten


def _tree():
    return {
        "w": jnp.arange(6, dtype=jnp.float32).reshape(2, 3),
        "count": jnp.int32(7),
        "key": jax.random.PRNGKey(3),
        "nested": (jnp.ones((4,), jnp.float32) * 2.5, jnp.array([1, 2], jnp.int32), jnp.float32(-1.0)),
        "typed_key": jax.random.key(5),
    }


def test_flatten_groups_by_dtype_and_round_trips_bitwise() -> None:
    tree = _tree()
    spec = flat_spec(tree)
    buffers = flatten(tree, spec)
    # float32 (6 + 4 + 1), int32 (1 + 2), uint32 (the raw key), and the typed key on its own
    sizes = sorted((str(b.dtype), b.size) for b in buffers if not jax.dtypes.issubdtype(b.dtype, jax.dtypes.extended))
    assert sizes == [("float32", 11), ("int32", 3), ("uint32", 2)]
    assert len(buffers) == 4
    back = unflatten(buffers, spec)
    assert jax.tree_util.tree_structure(back) == jax.tree_util.tree_structure(tree)
    for a, b in zip(jax.tree_util.tree_leaves(back), jax.tree_util.tree_leaves(tree), strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape
        if jax.dtypes.issubdtype(a.dtype, jax.dtypes.extended):
            np.testing.assert_array_equal(jax.random.key_data(a), jax.random.key_data(b))
        else:
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # the same inside a compiled call
    back = jax.jit(lambda t: unflatten(flatten(t, spec), spec))(tree)
    np.testing.assert_array_equal(np.asarray(back["nested"][0]), np.asarray(tree["nested"][0]))


def test_large_leaves_keep_a_buffer_of_their_own() -> None:
    tree = {"kernel": jnp.arange(12.0).reshape(3, 4), "bias": jnp.ones((4,)), "count": jnp.int32(2)}
    spec = flat_spec(tree, min_own_size=12)
    buffers = flatten(tree, spec)
    shapes = sorted(b.shape for b in buffers)
    assert shapes == [(1,), (3, 4), (4,)]  # count, the kernel as it is, bias
    back = unflatten(buffers, spec)
    for name in tree:
        np.testing.assert_array_equal(np.asarray(back[name]), np.asarray(tree[name]))
    assert len(flatten(tree, flat_spec(tree))) == 2  # default threshold: float32 shared, int32 shared


def test_spec_is_equal_for_equal_layouts_and_differs_otherwise() -> None:
    a, b = flat_spec(_tree()), flat_spec(_tree())
    assert a == b and hash(a) == hash(b)
    other = _tree()
    other["w"] = jnp.zeros((3, 2), jnp.float32)
    assert flat_spec(other) != a
    other = _tree()
    other["count"] = jnp.float32(7)
    assert flat_spec(other) != a


def test_holder_builds_each_form_from_the_other_only_when_stale() -> None:
    tree = _tree()
    holder = StateHolder(tree)
    assert holder.tree is tree
    buffers, spec = holder.flat()
    assert holder.flat()[0] is buffers  # cached
    assert holder.tree is tree  # both forms valid
    new = tuple(b + 1 if b.dtype == jnp.float32 else b for b in buffers)
    holder.set_flat(new, spec)
    rebuilt = holder.tree
    assert rebuilt is not tree
    np.testing.assert_array_equal(np.asarray(rebuilt["w"]), np.asarray(tree["w"]) + 1)
    assert holder.tree is rebuilt  # cached
    holder.set_tree(tree)
    assert holder.tree is tree
    np.testing.assert_array_equal(np.asarray(holder.flat()[0][0]), np.asarray(buffers[0]))


@pytest.mark.parametrize("cls", [SAC, pytest.param(CrossQ, marks=pytest.mark.expensive)])  # CrossQ: ~25 s more
def test_driver_keeps_the_state_flat_between_training_calls(cls) -> None:
    model = cls("MlpPolicy", "Pendulum-v1", learning_starts=50, policy_kwargs=dict(net_arch=[16, 16]), seed=0)
    model.learn(120)
    holder = model._state
    assert holder._tree is None and holder._flat is not None  # training never built the pytree
    n_leaves = len(jax.tree_util.tree_leaves(model.state))
    assert len(holder._flat) < 5 < n_leaves  # one buffer per dtype
    # Reading the state, predicting and assigning it all see the same values.
    state = model.state
    assert model.state is state
    obs = np.zeros((3,), np.float32)
    action, _ = model.predict(obs, deterministic=True)
    model.state = jax.tree_util.tree_map(lambda x: x, state)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], action)
    # Training continues from an assigned state (the holder flattens it again).
    model.learn(20, reset_num_timesteps=False)
    assert int(model.state.n_updates) == int(state.n_updates) + 20


# CrossQ's case compiles two more phase programs (~20 s on 2 CPU cores): expensive; SAC's runs by default
@pytest.mark.parametrize("cls, policy_delay", [pytest.param(CrossQ, 3, marks=pytest.mark.expensive), (SAC, 2)])
def test_action_drawn_ahead_of_critic_only_phases_is_the_one_the_phase_draws(cls, policy_delay) -> None:
    """With the next action drawn before a critic-only phase (the CPU default) training is the same, bit for bit, as
    with every action drawn at the end of its phase: same actor, same key."""

    def run(ahead: bool):
        model = cls(
            "MlpPolicy",
            "Pendulum-v1",
            learning_starts=30,
            policy_delay=policy_delay,
            policy_kwargs=dict(net_arch=[16, 16]),
            seed=1,
        )
        model._driver.act_ahead = ahead
        calls = []
        if ahead:
            jitted = model._driver.jit_act_ahead
            model._driver.jit_act_ahead = lambda *a: calls.append(1) or jitted(*a)
        model.learn(90)
        return model, len(calls)

    with_ahead, n_ahead = run(True)
    without, n_without = run(False)
    # 60 phases of one update, policy steps every policy_delay-th: the others draw ahead
    assert n_without == 0 and n_ahead == 60 - 60 // policy_delay
    np.testing.assert_array_equal(with_ahead.replay_buffer.actions, without.replay_buffer.actions)
    for a, b in zip(jax.tree_util.tree_leaves(with_ahead.state), jax.tree_util.tree_leaves(without.state), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
