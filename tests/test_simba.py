"""SimbaPolicy (SBX's residual networks, sbx_fast/nets/simba.py) for SAC, TQC, DroQ and CrossQ.

The forward passes against NumPy (default run) and against SBX's own modules from the same weights (``-m bench``),
the kwargs and errors SimbaPolicy takes, and a learning test of SAC + SimbaPolicy on Pendulum.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from sbx_fast import SAC, TQC, CrossQ, DroQ
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.nets.simba import BRNOptions, SimbaActor, SimbaQEnsemble

OBS_DIM, ACT_DIM, BATCH = 5, 2, 7


@jax.jit
def _perturbed(variables, seed: int):
    """Every parameter moved off its initial value (zero biases, unit layer-norm scales would hide a misplaced layer)."""
    leaves, treedef = jax.tree_util.tree_flatten(variables)
    keys = jax.random.split(jax.random.PRNGKey(seed), len(leaves))
    moved = [
        x + 0.3 * jax.random.normal(k, x.shape, x.dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x
        for x, k in zip(leaves, keys, strict=True)
    ]
    return jax.tree_util.tree_unflatten(treedef, moved)


def _inputs(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.normal(size=(BATCH, OBS_DIM)).astype(np.float32), rng.uniform(-1, 1, (BATCH, ACT_DIM)).astype(np.float32)


# -- NumPy reference ------------------------------------------------------------------------------------------------


def _np_layer_norm(x: np.ndarray, p: dict) -> np.ndarray:
    mean, var = x.mean(-1, keepdims=True), x.var(-1, keepdims=True)
    return (x - mean) / np.sqrt(var + 1e-6) * np.asarray(p["scale"]) + np.asarray(p["bias"])


def _np_dense(x: np.ndarray, p: dict) -> np.ndarray:
    return x @ np.asarray(p["kernel"], np.float64) + np.asarray(p["bias"], np.float64)


def _np_trunk(x: np.ndarray, enc: dict, n_blocks: int) -> np.ndarray:
    """Dense -> per block x + W2 relu(W1 LN(x)) -> LN, the SimBa trunk as the paper and SBX write it."""
    x = _np_dense(x, enc["embed"])
    for i in range(n_blocks):
        block = enc[f"block_{i}"]
        h = np.maximum(_np_dense(_np_layer_norm(x, block["norm"]["layer_norm"]), block["hidden"]), 0.0)
        x = x + _np_dense(h, block["out"])
    return _np_layer_norm(x, enc["final_norm"]["layer_norm"])


@pytest.fixture(scope="module")
def actor_init():
    """A SimbaActor of two blocks of 256 and its initial variables (one compile for the tests below)."""
    obs, _ = _inputs()
    actor = SimbaActor((256, 256), ACT_DIM)
    return actor, jax.jit(actor.init)(jax.random.PRNGKey(0), obs)


def test_actor_forward_matches_numpy(actor_init):
    obs, _ = _inputs()
    actor, variables = actor_init
    variables = _perturbed(variables, 1)
    mean, log_std = jax.jit(actor.apply)(variables, obs)
    p = jax.tree_util.tree_map(np.asarray, variables["params"])
    latent = _np_trunk(obs.astype(np.float64), p["encoder"], 2)
    np.testing.assert_allclose(mean, _np_dense(latent, p["mean"]), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(log_std, np.clip(_np_dense(latent, p["log_std"]), -20, 2), rtol=1e-4, atol=1e-4)


def test_initialisation_follows_sbx(actor_init):
    """He-normal kernels inside the blocks, LeCun-normal elsewhere, zero biases, unit layer-norm scales (SBX's nn.Dense)."""
    params = actor_init[1]["params"]
    enc = params["encoder"]
    np.testing.assert_allclose(np.std(enc["block_0"]["hidden"]["kernel"]), np.sqrt(2.0 / 256), rtol=0.05)
    np.testing.assert_allclose(np.std(enc["block_1"]["out"]["kernel"]), np.sqrt(2.0 / 1024), rtol=0.05)
    np.testing.assert_allclose(np.std(enc["embed"]["kernel"]), np.sqrt(1.0 / OBS_DIM), rtol=0.15)
    np.testing.assert_allclose(np.std(params["mean"]["kernel"]), np.sqrt(1.0 / 256), rtol=0.15)
    assert all(not np.any(b) for b in (enc["embed"]["bias"], enc["block_0"]["hidden"]["bias"], params["mean"]["bias"]))
    np.testing.assert_array_equal(enc["final_norm"]["layer_norm"]["scale"], 1.0)


def test_critic_ensemble_forward_matches_numpy_per_critic():
    obs, actions = _inputs(1)
    critic = SimbaQEnsemble((16,), n_critics=3, n_outputs=4)  # TQC's shape: quantiles per critic
    variables = _perturbed(jax.jit(critic.init)(jax.random.PRNGKey(2), obs, actions), 3)
    q = np.asarray(jax.jit(critic.apply)(variables, obs, actions))
    assert q.shape == (3, BATCH, 4)
    stacked = jax.tree_util.tree_map(np.asarray, variables["params"]["VmapSimbaQNetwork_0"])
    x = np.concatenate([obs, actions], axis=-1).astype(np.float64)
    for i in range(3):
        own = jax.tree_util.tree_map(lambda a, i=i: a[i], stacked)
        np.testing.assert_allclose(q[i], _np_dense(_np_trunk(x, own["encoder"], 1), own["q"]), rtol=2e-5, atol=2e-5)
    assert not np.allclose(q[0], q[1])  # each critic has its own parameters


# -- the algorithms ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", [SAC, TQC, DroQ, CrossQ])
def test_simba_policy_builds_simba_networks_with_adamw(cls, make_env):
    arch = dict(pi=[16], qf=[16]) if cls is CrossQ else [16]
    model = cls(
        "SimbaPolicy",
        make_env("box"),
        learning_starts=10,
        batch_size=8,
        buffer_size=100,
        policy_kwargs=dict(net_arch=arch),
        seed=0,
    )
    assert isinstance(model._fns.actor, SimbaActor) and isinstance(model._fns.critic, SimbaQEnsemble)
    assert "weight_decay" in model.state.actor.opt_state.hyperparams  # optax.adamw, SBX's SimbaPolicy default
    brn = model._fns.critic.brn
    assert (brn is not None) == (cls is CrossQ)
    if cls is CrossQ:
        assert brn == BRNOptions(0.99, 0.001, 100_000) and model._fns.actor.brn == brn
        assert float(model.state.critic.opt_state.hyperparams["b1"]) == 0.5  # CrossQ's beta1 = 0.5, as SBX sets it
    if cls is TQC:
        assert model.critic(np.zeros((1, 3), np.float32), np.zeros((1, 1), np.float32)).shape == (2, 1, 25)
    if cls is DroQ:
        assert model._fns.critic.dropout_rate == 0.01


def test_simba_policy_keeps_a_given_optimizer(make_env):
    model = SAC("SimbaPolicy", make_env("box"), policy_kwargs=dict(net_arch=[16], optimizer_class=optax.adam), seed=0)
    assert "weight_decay" not in model.state.actor.opt_state.hyperparams


def test_simba_policy_errors(make_env):
    with pytest.raises(SbxFastInputError, match="one width"):
        SAC("SimbaPolicy", make_env("box"), policy_kwargs=dict(net_arch=[32, 16]))
    with pytest.raises(SbxFastInputError, match="one width"):
        SAC("SimbaPolicy", make_env("box"), policy_kwargs=dict(net_arch=dict(pi=[16], qf=[])))
    with pytest.raises(SbxFastInputError, match="layer normalisation"):
        DroQ("SimbaPolicy", make_env("box"), policy_kwargs=dict(net_arch=[16], layer_norm=False))
    with pytest.raises(SbxFastInputError, match="SimbaPolicy"):
        SAC("CnnPolicy", make_env("box"))  # the error lists the policies, SimbaPolicy among them


def test_droq_simba_critics_drop_out_in_training_only(make_env):
    model = DroQ("SimbaPolicy", make_env("box"), policy_kwargs=dict(net_arch=[16], dropout_rate=0.5), seed=0)
    fns, params = model._fns, model.state.critic.params
    obs, actions = jnp.ones((4, 3)), jnp.zeros((4, 1))
    a, b = (fns.critic_values(params, obs, actions, jax.random.PRNGKey(k)) for k in (0, 1))
    assert not np.allclose(a, b)
    np.testing.assert_array_equal(model.critic(obs, actions), fns.critic.apply(params, obs, actions))


@pytest.mark.expensive
def test_sac_simba_learns_pendulum(seeded_eval_env):
    """SAC + SimbaPolicy on the JAX Pendulum (the device driver: the whole run is one compiled loop)."""
    from sbx_fast.common.evaluation import evaluate_policy
    from sbx_fast.envs.pendulum import Pendulum

    start = time.perf_counter()
    model = SAC(
        "SimbaPolicy",
        Pendulum(),
        n_envs=1,
        learning_rate=1e-3,
        learning_starts=1000,
        seed=0,
        policy_kwargs=dict(net_arch=[64]),
    )
    model.learn(5000)
    mean_reward, _ = evaluate_policy(model, seeded_eval_env("Pendulum-v1"), n_eval_episodes=10, deterministic=True)
    assert mean_reward > -400, (
        f"SAC + SimbaPolicy did not learn Pendulum: mean return {mean_reward:.1f} ({time.perf_counter() - start:.0f} s)"
    )


# -- against SBX (bench: needs sbx-rl) --------------------------------------------------------------------------------


def _to_sbx_trunk(enc: dict, n_blocks: int, norm: str) -> dict:
    """Our trunk's parameters (or running statistics) under SBX's names; ``norm``: "layer_norm" or "BatchRenorm_0"."""
    sbx_norm = "LayerNorm_0" if norm == "layer_norm" else "BatchRenorm_0"
    out = {}
    for i in range(n_blocks):
        block = enc[f"block_{i}"]
        out[f"SimbaResidualBlock_{i}"] = {sbx_norm: block["norm"][norm]}
        if "hidden" in block:
            out[f"SimbaResidualBlock_{i}"].update({"Dense_0": block["hidden"], "Dense_1": block["out"]})
    if norm == "layer_norm":
        out["LayerNorm_0"] = enc["final_norm"][norm]
    else:  # CrossQ's SimbaPolicy: BatchRenorm on the input, then after the blocks
        out["BatchRenorm_0"], out["BatchRenorm_1"] = enc["input_norm"][norm], enc["final_norm"][norm]
    if "embed" in enc:
        out["Dense_0"] = enc["embed"]
    return out


def _with_sbx_extras(ours: dict, theirs: dict) -> dict:
    """SBX's tree with our values wherever we have the leaf (SBX's BatchRenorm also stores r_max, d_max as variables)."""
    if not isinstance(theirs, dict):
        return ours if ours is not None else theirs
    return {k: _with_sbx_extras(ours.get(k) if ours else None, v) for k, v in theirs.items()}


def _random_stats(stats, seed: int):
    """Running statistics away from their initial 0 / 1, so that evaluation mode really uses them."""
    leaves, treedef = jax.tree_util.tree_flatten_with_path(stats)
    rng = np.random.default_rng(seed)
    out = []
    for path, x in leaves:
        name = str(path[-1])
        if "mean" in name:
            x = jnp.asarray(rng.normal(size=x.shape), jnp.float32)
        elif "var" in name:
            x = jnp.asarray(rng.uniform(0.5, 2.0, x.shape), jnp.float32)
        out.append(x)
    return jax.tree_util.tree_unflatten(treedef, out)


@pytest.mark.bench
@pytest.mark.parametrize("crossq", [False, True])
def test_actor_equals_sbx_from_the_same_weights(crossq):
    pytest.importorskip("sbx")
    from sbx.common.policies import SimbaSquashedGaussianActor
    from sbx.crossq.policies import SimbaActor as SbxCrossQActor

    obs, _ = _inputs(2)
    arch = (16, 16)
    ours = SimbaActor(arch, ACT_DIM, brn=BRNOptions() if crossq else None)
    theirs = (
        SbxCrossQActor(net_arch=list(arch), action_dim=ACT_DIM)
        if crossq
        else SimbaSquashedGaussianActor(net_arch=list(arch), action_dim=ACT_DIM)
    )
    variables = _perturbed(ours.init(jax.random.PRNGKey(0), obs), 4)
    if crossq:
        variables = {**variables, "batch_stats": _random_stats(variables["batch_stats"], 5)}
    norm = "BatchRenorm_0" if crossq else "layer_norm"
    params = variables["params"]
    mapped = {"params": {**_to_sbx_trunk(params["encoder"], 2, norm), "Dense_1": params["mean"], "Dense_2": params["log_std"]}}
    if crossq:
        mapped["batch_stats"] = _to_sbx_trunk(variables["batch_stats"]["encoder"], 2, norm)
    sbx_variables = _with_sbx_extras(mapped, theirs.init(jax.random.PRNGKey(1), obs))
    mean, log_std = ours.apply(variables, obs)
    dist = theirs.apply(sbx_variables, obs).distribution  # the Gaussian under SBX's tanh (evaluation mode for CrossQ)
    np.testing.assert_allclose(mean, dist.mean(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.exp(log_std), dist.stddev(), rtol=1e-5, atol=1e-6)


@pytest.mark.bench
@pytest.mark.parametrize("crossq", [False, True])
def test_critics_equal_sbx_from_the_same_weights(crossq):
    pytest.importorskip("sbx")
    from sbx.common.policies import SimbaVectorCritic
    from sbx.crossq.policies import SimbaVectorCritic as SbxCrossQCritic

    obs, actions = _inputs(3)
    arch = (16, 16)
    ours = SimbaQEnsemble(arch, n_critics=2, brn=BRNOptions() if crossq else None)
    theirs = (
        SbxCrossQCritic(net_arch=list(arch), n_critics=2) if crossq else SimbaVectorCritic(net_arch=list(arch), n_critics=2)
    )
    variables = _perturbed(ours.init(jax.random.PRNGKey(0), obs, actions), 6)
    if crossq:
        variables = {**variables, "batch_stats": _random_stats(variables["batch_stats"], 7)}
    norm = "BatchRenorm_0" if crossq else "layer_norm"
    params = variables["params"]["VmapSimbaQNetwork_0"]
    top = "VmapSimbaCritic_0" if crossq else "VmapSimbaContinuousCritic_0"
    mapped = {"params": {top: {**_to_sbx_trunk(params["encoder"], 2, norm), "Dense_1": params["q"]}}}
    if crossq:
        mapped["batch_stats"] = {top: _to_sbx_trunk(variables["batch_stats"]["VmapSimbaQNetwork_0"]["encoder"], 2, norm)}
    sbx_variables = _with_sbx_extras(mapped, theirs.init(jax.random.PRNGKey(1), obs, actions))
    np.testing.assert_allclose(
        ours.apply(variables, obs, actions), theirs.apply(sbx_variables, obs, actions)[..., 0], rtol=1e-5, atol=1e-5
    )
