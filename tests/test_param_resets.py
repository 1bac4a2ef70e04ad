"""SBX's ``param_resets`` and ``qf_learning_rate`` for the SAC family.

A reset re-initialises what SBX's ``_maybe_reset_params`` rebuilds (actor, critics, targets, their optimizer states;
CrossQ's running statistics) and keeps the entropy coefficient; it happens inside the compiled training call (no
recompilation) at the first training call past each listed step, on the host driver, the device driver and in
train_seeds. ``qf_learning_rate`` reaches the critics' optimizer and nothing else.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sbx_fast import SAC, CrossQ
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.drivers.train_call import reset_due, reset_due_traced

TINY = dict(learning_starts=10, batch_size=16, buffer_size=200, policy_kwargs=dict(net_arch=[16]))
RESETS = [30, 40]


def adam_count(trainable) -> int:
    """The optimizer's step counter (optax's ``count``): how many updates since the optimizer state was made."""
    counts = [
        int(x) for path, x in jax.tree_util.tree_leaves_with_path(trainable.opt_state) if "count" in jax.tree_util.keystr(path)
    ]
    assert counts, "no count in the optimizer state"
    return counts[0]


def _moved(tree):
    """Every float leaf + 1 and int leaf + 3: a state that differs from any fresh initialisation everywhere."""
    return jax.tree_util.tree_map(lambda x: x + (1 if jnp.issubdtype(x.dtype, jnp.floating) else 3), tree)


def _leaves_equal(a, b) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True))


def _leaves_all_differ(a, b) -> bool:
    return all(
        not np.array_equal(x, y) for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True)
    )


# -- what a reset re-initialises ----------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", [SAC, CrossQ])  # TQC and DroQ: SAC's state and init
def test_reset_reinitialises_networks_and_keeps_the_entropy_coefficient(cls, make_env):
    model = cls("MlpPolicy", make_env("box"), seed=0, **TINY)
    fns, state = model._fns, model.state
    kept = ("log_ent_coef", "n_updates")
    fields = [f for f in state.__dataclass_fields__ if f != "key"]
    trained = state.replace(**{f: _moved(getattr(state, f)) for f in fields})
    after = jax.jit(fns.reset_networks)(trained)
    key, init_key = jax.random.split(trained.key)
    fresh = fns.init(init_key, model._sample_observation(), 1)
    assert jax.tree_util.tree_structure(after) == jax.tree_util.tree_structure(trained)
    reset = [f for f in fields if f not in kept]
    assert set(reset) == (
        {"actor", "actor_batch_stats", "critic", "critic_batch_stats"}
        if cls is CrossQ
        else {"actor", "critic", "critic_target"}
    )
    for name in reset:  # every leaf re-initialised, as init() draws it from the split key
        assert _leaves_all_differ(getattr(after, name), getattr(trained, name)), name
        assert _leaves_equal(getattr(after, name), getattr(fresh, name)), name
    for name in kept:
        assert _leaves_equal(getattr(after, name), getattr(trained, name)), name
    np.testing.assert_array_equal(after.key, key)
    assert adam_count(after.actor) == adam_count(after.critic) == 0
    if cls is not CrossQ:
        assert _leaves_equal(after.critic_target, after.critic.params)


def test_reset_rule_is_sbx_s():
    """At the first training call with num_timesteps >= the next listed step, one reset per call."""
    assert not reset_due(None, 0, 10**6) and not reset_due([], 0, 10**6)
    assert [reset_due([30, 40], 0, t) for t in (29, 30, 31)] == [False, True, True]
    assert reset_due([30, 40], 1, 45) and not reset_due([30, 40], 2, 10**6)
    for done, t in [(0, 29), (0, 30), (1, 35), (1, 40), (2, 10**6)]:
        assert bool(reset_due_traced((30, 40), jnp.int32(done), jnp.int32(t))) == reset_due([30, 40], done, t)


# -- in the drivers -----------------------------------------------------------------------------------------------


def _check_counts(model) -> None:
    """learn(70) with RESETS at train_freq 1: the last reset is the call at step 40, so 31 updates since (40..70)
    for the actor and the critics, and 60 for the entropy coefficient (steps 11..70), which is never reset."""
    assert model.reset_idx == 2
    assert adam_count(model.state.actor) == adam_count(model.state.critic) == 31
    assert adam_count(model.state.log_ent_coef) == 60


def test_host_driver_resets_inside_the_training_call_without_recompiling(make_env, count_compiles):
    model = SAC("MlpPolicy", make_env("box"), seed=0, param_resets=RESETS, **TINY)
    model.learn(20)  # compiles the training call (no reset due yet)
    assert model.reset_idx == 0 and adam_count(model.state.actor) == 10
    with count_compiles() as compiles:
        model.learn(50, reset_num_timesteps=False)
    assert sum(compiles.values()) == 0, f"a reset recompiled: {dict(compiles)}"
    assert model._driver.jit_train._cache_size() == 1
    _check_counts(model)


def test_device_driver_resets_at_the_same_steps(count_compiles):
    from sbx_fast.envs.pendulum import Pendulum

    model = SAC("MlpPolicy", Pendulum(), n_envs=1, seed=0, param_resets=RESETS, **TINY)
    model.device_chunk_steps = 16
    model.learn(35)
    assert model.reset_idx == 1
    with count_compiles() as compiles:
        model.learn(35, reset_num_timesteps=False)  # the count of resets done goes on from the model
    assert sum(compiles.values()) == 0, dict(compiles)
    _check_counts(model)


@pytest.mark.expensive
def test_train_seeds_resets_at_the_same_steps():
    from sbx_fast.drivers.seeds import train_seeds
    from sbx_fast.envs.pendulum import Pendulum

    result = train_seeds(SAC, Pendulum(), seeds=[1, 2], total_timesteps=70, chunk_steps=16, param_resets=RESETS, **TINY)
    for seeded in result.models:
        _check_counts(seeded)


class _Recorded(Exception):
    pass


def _training_call_text(model) -> str:
    """The StableHLO of the model's training call, lowered (not compiled) with the arguments of its first call."""
    driver, recorded = model._driver, {}
    original = driver.jit_train

    def spy(*args):
        recorded["args"] = args
        raise _Recorded  # the call itself is not needed (a throwaway model)

    driver.jit_train = spy
    with pytest.raises(_Recorded):
        model.learn(12)
    return original.lower(*recorded["args"]).as_text()


def test_without_resets_the_training_call_has_no_reset_branch(make_env):
    """param_resets=None compiles the training call as before (its one reset branch exists only with resets)."""

    def branches(text: str) -> int:
        return text.count("stablehlo.case") + text.count("stablehlo.if")

    plain = SAC("MlpPolicy", make_env("box"), seed=0, **TINY)
    assert plain.param_resets is None
    with_resets = SAC("MlpPolicy", make_env("box"), seed=0, param_resets=RESETS, **TINY)
    assert branches(_training_call_text(with_resets)) == branches(_training_call_text(plain)) + 1
    assert plain.reset_idx == 0


# -- qf_learning_rate ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", [SAC, pytest.param(CrossQ, marks=pytest.mark.expensive)])
def test_qf_learning_rate_reaches_the_critic_optimizer_only(cls, make_env):
    """learning_rate 0 freezes the actor and the entropy coefficient; the critics still learn at qf_learning_rate."""
    model = cls("MlpPolicy", make_env("box"), seed=0, learning_rate=0.0, qf_learning_rate=1e-2, **TINY)
    before = model.state
    model.learn(30)
    after = model.state
    assert _leaves_equal(after.actor.params, before.actor.params)
    assert _leaves_equal(after.log_ent_coef.params, before.log_ent_coef.params)
    assert not _leaves_equal(after.critic.params, before.critic.params)
    assert float(after.critic.opt_state.hyperparams["learning_rate"]) == pytest.approx(1e-2)
    assert float(after.actor.opt_state.hyperparams["learning_rate"]) == 0.0
    assert float(after.log_ent_coef.opt_state.hyperparams["learning_rate"]) == 0.0


def test_qf_learning_rate_none_is_the_schedule(make_env):
    model = SAC("MlpPolicy", make_env("box"), seed=0, **TINY)
    assert model.qf_learning_rate is None and model._fns.config.qf_learning_rate is None
    lr = jnp.float32(0.125)
    assert model._fns.config.critic_learning_rate(lr) is lr


def test_bad_arguments_are_clear_errors(make_env):
    env = make_env("box")
    for bad in ("100", 5, [10, 5], [10, 10], [-1], [1.5], [True]):
        with pytest.raises(SbxFastInputError, match="param_resets"):
            SAC("MlpPolicy", env, param_resets=bad)
    for bad in (lambda progress: 1e-3, -1e-3, float("nan"), "fast", True):
        with pytest.raises(SbxFastInputError, match="qf_learning_rate"):
            SAC("MlpPolicy", env, qf_learning_rate=bad)


def test_saved_models_keep_their_resets(make_env, tmp_path):
    model = SAC("MlpPolicy", make_env("box"), seed=0, param_resets=RESETS, qf_learning_rate=1e-3, **TINY)
    model.reset_idx = 1
    model.save(tmp_path / "model.zip")
    loaded = SAC.load(tmp_path / "model.zip", env=make_env("box"))
    assert loaded.param_resets == RESETS and loaded.reset_idx == 1 and loaded.qf_learning_rate == 1e-3
    assert loaded._fns.config.qf_learning_rate == 1e-3


# -- against SBX (bench: needs sbx-rl) ------------------------------------------------------------------------------


def _sbx_groups(model, crossq: bool) -> dict:
    policy = model.policy
    groups = {
        "actor.params": policy.actor_state.params,
        "actor.opt_state": policy.actor_state.opt_state,
        "critic.params": policy.qf_state.params,
        "critic.opt_state": policy.qf_state.opt_state,
        "log_ent_coef.params": model.ent_coef_state.params,
        "log_ent_coef.opt_state": model.ent_coef_state.opt_state,
    }
    if crossq:
        groups["actor_batch_stats"], groups["critic_batch_stats"] = policy.actor_state.batch_stats, policy.qf_state.batch_stats
    else:
        groups["critic_target"] = policy.qf_state.target_params
    return jax.tree_util.tree_map(np.asarray, groups)


def _our_groups(state, crossq: bool) -> dict:
    groups = {
        "actor.params": state.actor.params,
        "actor.opt_state": state.actor.opt_state,
        "critic.params": state.critic.params,
        "critic.opt_state": state.critic.opt_state,
        "log_ent_coef.params": state.log_ent_coef.params,
        "log_ent_coef.opt_state": state.log_ent_coef.opt_state,
    }
    if crossq:
        groups["actor_batch_stats"], groups["critic_batch_stats"] = state.actor_batch_stats, state.critic_batch_stats
    else:
        groups["critic_target"] = state.critic_target
    return jax.tree_util.tree_map(np.asarray, groups)


def _changed(before: dict, after: dict) -> set[str]:
    return {name for name in before if not _leaves_equal(before[name], after[name])}


@pytest.mark.bench
@pytest.mark.parametrize("name", ["SAC", "CrossQ"])
def test_a_reset_changes_what_sbx_s_changes(name):
    sbx = pytest.importorskip("sbx")
    import sbx_fast

    crossq = name == "CrossQ"
    kwargs = dict(learning_starts=50, batch_size=16, buffer_size=500, seed=0, param_resets=[100_000])
    kwargs["policy_kwargs"] = dict(net_arch=dict(pi=[16], qf=[16]))
    theirs = getattr(sbx, name)("MlpPolicy", "Pendulum-v1", **kwargs).learn(80)
    before = _sbx_groups(theirs, crossq)
    theirs.num_timesteps = 100_000
    theirs._maybe_reset_params()
    sbx_changed = _changed(before, _sbx_groups(theirs, crossq))

    ours = getattr(sbx_fast, name)("MlpPolicy", "Pendulum-v1", **kwargs).learn(80)
    state = ours.state
    our_changed = _changed(_our_groups(state, crossq), _our_groups(jax.jit(ours._fns.reset_networks)(state), crossq))
    assert our_changed == sbx_changed
    assert not any(group.startswith("log_ent_coef") for group in our_changed)
