"""One update of sbx_fast's SAC, TQC and CrossQ equals Stable-Baselines3's / sb3-contrib's from the same state.

Each test builds the reference model (SB3's SAC, sb3-contrib's TQC or CrossQ) and the sbx_fast model on Pendulum-v1
with the same hyperparameters, copies the reference's initial weights (for CrossQ also its BatchRenorm running
statistics) into sbx_fast, feeds both the same batch and the same Gaussian noise for the reparametrised actions,
runs the update(s) in each and compares every parameter, every parameter's change (after one Adam step every change
is about lr * sign(grad), which a parameter-only check would barely see) and the losses.

- reference: ``model.train(gradient_steps=1)`` with the replay buffer's ``sample()`` patched to return our batch and
  the action distribution's ``sample()`` to use our noise, in the order ``train()`` draws it;
- sbx_fast: its pure ``update(state, batch, key, lr, step)``, called eagerly, with ``squashed_gaussian_sample``
  (every draw of the SAC family goes through it) replaced by the same math on the given noise;
- SAC also against the update written out as plain torch math (:func:`reference_update`): the spec, and a check on
  the harness itself (float32 round-off, 1e-6).

Round-off gradients (TQC, CrossQ). Adam's first step is lr * g / (|g| + 1e-8): an element whose true gradient is
zero (in CrossQ, e.g. the bias of a unit that a BatchRenorm layer makes shift-invariant, or a unit dead on the whole
batch) gets float round-off for g and a step of up to lr with a random sign, different in every implementation. Such
elements (the reference's gradient below 1e-5 of its tensor's RMS gradient) are left out of their tensor's error.
CrossQ runs with Adam's epsilon 1e-4 in both libraries: its actor step reads the critic just updated, whose
round-off elements would otherwise move the actor loss by 1e-6 to 1e-4.

Needs the bench extra (torch, stable-baselines3, sb3-contrib): ``pytest -m bench tests/test_sb3_equivalence.py``.
What it reaches into, beyond sbx_fast's public API: ``model._fns.update`` (the pure update),
``sbx_fast.common.buffers.Transitions`` and ``sbx_fast.nets.distributions`` (the squashed Gaussian's math), and the
parameter layout of ``get_parameters()`` (the ``*_layout`` functions).
"""

from __future__ import annotations

import contextlib
import copy
import math
import sys
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.bench
th = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

ENV_ID = "Pendulum-v1"
BATCH_SIZE = 256
TOL_PARAM, TOL_DELTA, TOL_LOSS = 1e-5, 1e-2, 1e-5
ROUNDOFF = 1e-5
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0  # SB3's clamp on the actor's log_std
SQUASH_EPS = 1e-6  # SB3's epsilon in log(1 - tanh(u)^2 + eps)

Flat = dict[str, np.ndarray]  # reference names ("actor.latent_pi.0.weight") -> arrays in torch layout
# reference name -> (path into sbx_fast's get_parameters(), conversion, member of the critic ensemble or None)
Layout = dict[str, tuple[tuple[Any, ...], str, int | None]]


@pytest.fixture(autouse=True)
def _one_torch_thread():
    threads = th.get_num_threads()
    th.set_num_threads(1)  # deterministic reductions
    yield
    th.set_num_threads(threads)


# ----------------------------------------------------------------------------- data


def make_batches(updates: int, seed: int) -> list[dict[str, np.ndarray]]:
    """Pendulum-shaped transitions: (cos, sin, theta_dot) observations, actions in [-1, 1] as SB3's buffer stores
    them, some terminal."""
    rng = np.random.default_rng(seed)

    def obs() -> np.ndarray:
        theta = rng.uniform(-np.pi, np.pi, BATCH_SIZE)
        return np.stack([np.cos(theta), np.sin(theta), rng.uniform(-8, 8, BATCH_SIZE)], 1).astype(np.float32)

    return [
        dict(
            observations=obs(),
            actions=rng.uniform(-1, 1, (BATCH_SIZE, 1)).astype(np.float32),
            next_observations=obs(),
            rewards=rng.uniform(-16, 0, (BATCH_SIZE, 1)).astype(np.float32),
            dones=(rng.uniform(size=(BATCH_SIZE, 1)) < 0.1).astype(np.float32),
        )
        for _ in range(updates)
    ]


def make_noises(updates: int, seed: int) -> list[dict[str, np.ndarray]]:
    """The noise of the actor's draws: "pi" at observations, "next" at next_observations."""
    rng = np.random.default_rng(seed + 1)
    return [{k: rng.standard_normal((BATCH_SIZE, 1)).astype(np.float32) for k in ("pi", "next")} for _ in range(updates)]


# ----------------------------------------------------------------------------- comparison


def compare(a: Flat, b: Flat, init: Flat, masks: dict[str, np.ndarray] | None = None) -> list[tuple[str, float, float, bool]]:
    """(name, relative error of the parameter, relative error of its change from init, starts at zero) for every name
    of ``b``, leaving out the elements of ``masks`` (round-off gradients)."""
    rows = []
    for n in b:
        keep = ~masks[n].reshape(b[n].shape) if masks and n in masks else np.ones(b[n].shape, bool)
        x, y, x0 = (np.asarray(v[n], np.float64).reshape(b[n].shape)[keep] for v in (a, b, init))
        rel = np.linalg.norm(x - y) / max(np.linalg.norm(y), 1e-30)
        d_ref = y - x0
        # A target net moves by tau * lr ~ 1.5e-6 per step, close to float32's rounding of the weights themselves:
        # changes are measured against at least 1e-4 of the weights' norm.
        floor = max(1e-4 * np.linalg.norm(y), 1e-30)
        rel_delta = np.linalg.norm((x - x0) - d_ref) / max(np.linalg.norm(d_ref), floor)
        rows.append((n, float(rel), float(rel_delta), not np.any(x0)))
    return rows


def assert_close(
    title: str, rows: list, losses_a: list[dict], losses_b: list[dict], tol_param: float, tol_loss: float, zero_init=False
) -> None:
    """Every parameter within ``tol_param`` (with ``zero_init``, one that starts at exactly zero, BatchRenorm's shift
    say, is its own change and held to the change tolerance), every change within TOL_DELTA, every loss within
    ``tol_loss``."""

    def tol(starts_at_zero: bool) -> float:
        return TOL_DELTA if zero_init and starts_at_zero else tol_param

    bad = [f"{n}: {rel:.2e} / change {d:.2e}" for n, rel, d, z in rows if rel > tol(z) or d > TOL_DELTA]
    for step, (la, lb) in enumerate(zip(losses_a, losses_b, strict=True)):
        assert set(la) == set(lb), f"{title}, update {step}: logged losses differ: {sorted(la)} vs {sorted(lb)}"
        for k in la:
            rel = abs(la[k] - lb[k]) / max(abs(lb[k]), 1e-6)  # ent_coef_loss is exactly 0 at log_alpha = 0
            if rel > tol_loss:
                bad.append(f"update {step} {k}: {la[k]:.8e} vs {lb[k]:.8e} (rel {rel:.2e})")
    worst = max(r[1] for r in rows if not (zero_init and r[3])), max(r[2] for r in rows)
    assert not bad, f"{title} (worst parameter {worst[0]:.2e}, change {worst[1]:.2e}):\n" + "\n".join(bad)


# ----------------------------------------------------------------------------- sbx_fast side


def _get(tree: Any, path: tuple) -> Any:
    for key in path:
        tree = tree[key]
    return tree


def load_into_sbx_fast(model: Any, flat: Flat, layout: Layout) -> None:
    """Copy the reference's weights (and statistics) into the sbx_fast model through get/set_parameters."""
    params = copy.deepcopy(model.get_parameters())
    for name, (path, kind, member) in layout.items():
        holder, leaf = _get(params, path[:-1]), path[-1]
        current = np.array(holder[leaf])
        value = np.asarray(flat[name].T if kind == "kernel" else flat[name])
        if member is None:
            current = value.astype(current.dtype).reshape(current.shape)
        else:
            current[member] = value.astype(current.dtype).reshape(current[member].shape)
        holder[leaf] = current
    model.set_parameters(params)


def sbx_fast_flat(model: Any, layout: Layout) -> Flat:
    """sbx_fast's parameters under the reference's names and in its layout."""
    params = model.get_parameters()
    flat = {}
    for name, (path, kind, member) in layout.items():
        value = np.asarray(_get(params, path))
        if member is not None:
            value = value[member]
        flat[name] = (value.T if kind == "kernel" else value.reshape(-1)).astype(np.float64)
    return flat


@contextlib.contextmanager
def given_noise(pop: Callable[[], np.ndarray]) -> Iterator[None]:
    """``squashed_gaussian_sample`` replaced, wherever sbx_fast's modules hold it, by the same math on ``pop()``."""
    import jax.numpy as jnp

    from sbx_fast.nets import distributions

    original = distributions.squashed_gaussian_sample

    def sample_with_given_noise(key: Any, mean: Any, log_std: Any) -> tuple[Any, Any]:
        pre_tanh = mean + jnp.exp(log_std) * jnp.asarray(pop())
        log_prob = distributions.gaussian_log_prob(pre_tanh, mean, log_std)
        return jnp.tanh(pre_tanh), log_prob - distributions.tanh_log_det_jacobian(pre_tanh)

    loaded = [m for name, m in list(sys.modules.items()) if name.startswith("sbx_fast")]
    holders = [m for m in loaded if getattr(m, "squashed_gaussian_sample", None) is original]
    for module in holders:
        module.squashed_gaussian_sample = sample_with_given_noise
    try:
        yield
    finally:
        for module in holders:
            module.squashed_gaussian_sample = original


def sbx_fast_update(model: Any, batch: dict[str, np.ndarray], noises: list[np.ndarray], step: int) -> dict[str, float]:
    """One sbx_fast update (its pure update function, eagerly) on ``batch``, its draws taking ``noises`` in order."""
    import jax.numpy as jnp

    from sbx_fast.common.buffers import Transitions

    queue = list(noises)
    transitions = Transitions(
        observations=jnp.asarray(batch["observations"]),
        actions=jnp.asarray(batch["actions"]),
        next_observations=jnp.asarray(batch["next_observations"]),
        rewards=jnp.asarray(batch["rewards"][:, 0]),
        dones=jnp.asarray(batch["dones"][:, 0]),
        discounts=jnp.full((BATCH_SIZE,), model.gamma, jnp.float32),
    )
    with given_noise(lambda: queue.pop(0)):
        lr = jnp.asarray(model.lr_schedule(1.0), jnp.float32)
        model.state, metrics = model._fns.update(model.state, transitions, model.state.key, lr, jnp.asarray(step))
    assert not queue, "sbx_fast's update drew the actor's noise an unexpected number of times"
    out = {"critic_loss": float(metrics["critic_loss"]), "ent_coef": float(metrics["ent_coef"])}
    if float(metrics.get("policy_update", 1.0)) > 0:
        out.update(actor_loss=float(metrics["actor_loss"]), ent_coef_loss=float(metrics["ent_coef_loss"]))
    return out


# ----------------------------------------------------------------------------- reference side


def reference_flat(model: Any, nets: tuple[str, ...]) -> Flat:
    flat = {}
    for net in nets:
        for name, tensor in getattr(model, net).state_dict().items():
            flat[f"{net}.{name}"] = tensor.detach().cpu().numpy().astype(np.float64).reshape(tensor.shape)
    flat["log_ent_coef"] = model.log_ent_coef.detach().cpu().numpy().astype(np.float64)
    return flat


def reference_train(model: Any, batch: dict[str, np.ndarray], noises: list[np.ndarray], grads: dict[str, list]) -> dict:
    """One ``model.train(gradient_steps=1)`` on ``batch``, the actor's draws taking ``noises`` in order; the gradients
    each optimizer applies are appended to ``grads``; returns the logged losses."""
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    samples = ReplayBufferSamples(**{k: th.as_tensor(v) for k, v in batch.items()})
    dist = model.actor.action_dist
    queue = list(noises)

    def sample() -> Any:
        d = dist.distribution
        dist.gaussian_actions = d.mean + d.stddev * th.as_tensor(queue.pop(0))  # what rsample() does, our eps
        return th.tanh(dist.gaussian_actions)

    def recording(net: str) -> Any:
        module, optimizer = getattr(model, net), getattr(model, net).optimizer
        original_step = optimizer.step

        def step(*args: Any, **kwargs: Any) -> Any:
            for name, param in module.named_parameters():
                if param.grad is not None:
                    grads.setdefault(f"{net}.{name}", []).append(param.grad.detach().numpy().astype(np.float64).copy())
            return original_step(*args, **kwargs)

        optimizer.step = step
        return optimizer

    dist.sample = sample
    original = model.replay_buffer.sample
    model.replay_buffer.sample = lambda *args, **kwargs: samples
    optimizers = [recording("actor"), recording("critic")]
    model.logger.name_to_value.clear()
    try:
        model.train(gradient_steps=1, batch_size=BATCH_SIZE)
    finally:
        model.replay_buffer.sample = original
        del dist.sample
        for optimizer in optimizers:
            del optimizer.step
    assert not queue, "the reference's train() drew the actor's noise an unexpected number of times"
    logged = model.logger.name_to_value
    keys = ("actor_loss", "critic_loss", "ent_coef_loss", "ent_coef")
    return {k: float(logged[f"train/{k}"]) for k in keys if f"train/{k}" in logged}


def roundoff_masks(grads: dict[str, list[np.ndarray]]) -> dict[str, np.ndarray]:
    """True where an element's reference gradient was at round-off level (zero included) in any recorded step."""
    masks = {}
    for name, steps in grads.items():
        mask = np.zeros(steps[0].shape, bool)
        for g in steps:
            mask |= np.abs(g) <= ROUNDOFF * np.sqrt(np.mean(g**2))
        masks[name] = mask
    return masks


def build(ref_cls: Any, fast_cls: Any, **kwargs: Any) -> tuple[Any, Any]:
    from stable_baselines3.common.logger import configure

    ref = ref_cls("MlpPolicy", ENV_ID, seed=0, device="cpu", **kwargs)
    ref.set_logger(configure(None, []))
    return ref, fast_cls("MlpPolicy", ENV_ID, seed=0, **kwargs)


HYPERPARAMETERS = dict(batch_size=BATCH_SIZE, learning_starts=1000, buffer_size=100_000, train_freq=1, gradient_steps=1)


# ----------------------------------------------------------------------------- layouts


def _actor_layout(layout: Layout) -> None:
    actor = {"latent_pi.0": ("MLP_0", "Linear_0"), "latent_pi.2": ("MLP_0", "Linear_1")}
    actor.update({"mu": ("Linear_0",), "log_std": ("Linear_1",)})
    for name, path in actor.items():
        layout[f"actor.{name}.weight"] = (("actor", "params", "params", *path, "kernel"), "kernel", None)
        layout[f"actor.{name}.bias"] = (("actor", "params", "params", *path, "bias"), "vector", None)


def sac_layout(n_critics: int = 2) -> Layout:
    """SB3's SAC / sb3-contrib's TQC names -> sbx_fast's get_parameters() paths (critics: an nn.vmap ensemble whose
    leaves carry a leading axis of n_critics)."""
    layout: Layout = {}
    _actor_layout(layout)
    critic = {"0": ("MLP_0", "Linear_0"), "2": ("MLP_0", "Linear_1"), "4": ("Linear_0",)}
    for net, root in (("critic", ("critic", "params", "params")), ("critic_target", ("critic_target", "params"))):
        for i in range(n_critics):
            for idx, path in critic.items():
                base = (*root, "VmapQNetwork_0", *path)
                layout[f"{net}.qf{i}.{idx}.weight"] = ((*base, "kernel"), "kernel", i)
                layout[f"{net}.qf{i}.{idx}.bias"] = ((*base, "bias"), "vector", i)
    layout["log_ent_coef"] = (("log_ent_coef", "params"), "scalar", None)
    return layout


def crossq_layout(n_hidden_actor: int, n_hidden_critic: int, n_critics: int = 2) -> Layout:
    """sb3-contrib's create_mlp with BatchRenorm before each Linear: [BRN, Linear, ReLU] per hidden layer (indices
    3k, 3k+1, 3k+2), then the actor's extra BRN / the critic's BRN and output Linear."""
    layout: Layout = {}

    def brn(name: str, params_root: tuple, stats_root: tuple, k: int, member: int | None) -> None:
        layout[f"{name}.scale"] = ((*params_root, f"BatchRenorm_{k}", "scale"), "vector", member)
        layout[f"{name}.bias"] = ((*params_root, f"BatchRenorm_{k}", "bias"), "vector", member)
        for ours, theirs in (("mean", "ra_mean"), ("var", "ra_var"), ("steps", "steps")):
            layout[f"{name}.{theirs}"] = ((*stats_root, f"BatchRenorm_{k}", ours), "vector", member)

    def linear(name: str, root: tuple, k: int, member: int | None) -> None:
        layout[f"{name}.weight"] = ((*root, f"Linear_{k}", "kernel"), "kernel", member)
        layout[f"{name}.bias"] = ((*root, f"Linear_{k}", "bias"), "vector", member)

    a_params, a_stats = ("actor", "params", "params"), ("actor_batch_stats",)
    for k in range(n_hidden_actor + 1):
        brn(f"actor.latent_pi.{3 * k}", a_params, a_stats, k, None)
        if k < n_hidden_actor:
            linear(f"actor.latent_pi.{3 * k + 1}", a_params, k, None)
    linear("actor.mu", a_params, n_hidden_actor, None)
    linear("actor.log_std", a_params, n_hidden_actor + 1, None)
    c_params, c_stats = ("critic", "params", "params", "VmapBRNQNetwork_0"), ("critic_batch_stats", "VmapBRNQNetwork_0")
    for i in range(n_critics):
        for k in range(n_hidden_critic + 1):
            brn(f"critic.qf{i}.{3 * k}", c_params, c_stats, k, i)
            linear(f"critic.qf{i}.{3 * k + 1}", c_params, k, i)
    layout["log_ent_coef"] = (("log_ent_coef", "params"), "scalar", None)
    return layout


# ----------------------------------------------------------------------------- SAC: the spec written out


class Adam:
    """torch.optim.Adam's defaults (betas 0.9/0.999, eps 1e-8 added to sqrt(v_hat))."""

    def __init__(self, names: list[str], lr: float = 3e-4):
        self.names, self.lr, self.t = names, lr, 0
        self.m: dict[str, Any] = {}
        self.v: dict[str, Any] = {}

    def step(self, params: dict[str, Any], grads: dict[str, Any]) -> None:
        self.t += 1
        for n in self.names:
            g = grads[n]
            self.m[n] = 0.9 * self.m.get(n, th.zeros_like(g)) + 0.1 * g
            self.v[n] = 0.999 * self.v.get(n, th.zeros_like(g)) + 0.001 * g * g
            m_hat, v_hat = self.m[n] / (1 - 0.9**self.t), self.v[n] / (1 - 0.999**self.t)
            params[n] = (params[n] - self.lr * m_hat / (v_hat.sqrt() + 1e-8)).detach()


def reference_update(params: dict[str, Any], opts: dict[str, Adam], batch: dict, noise: dict, gamma=0.99, tau=0.005):
    """SB3's SAC update, in order, as plain math on a dict of torch tensors (SB3 names, torch layout).

    1. actor at obs with noise["pi"]: a_pi = tanh(mu + std * eps), log_prob with SB3's squash term
    2. entropy coefficient: alpha = exp(log_alpha) (the value before this step, used by steps 3 and 4);
       loss -(log_alpha * (log_prob + target_entropy)).mean(); one Adam step
    3. critic: y = r + (1 - done) * gamma * (min_i Q_target_i(s', a') - alpha * log_prob'), a' from the (not yet
       updated) actor at next_obs with noise["next"]; loss 0.5 * sum_i mean((Q_i(s, a) - y)^2); one Adam step
    4. actor: loss mean(alpha * log_prob - min_i Q_i(s, a_pi)) with the critic after step 3; one Adam step
    5. targets: Q_target <- (1 - tau) Q_target + tau Q
    """
    target_entropy = -1.0
    T = {k: th.as_tensor(v) for k, v in batch.items()}

    def linear(x: Any, prefix: str) -> Any:
        return x @ params[prefix + ".weight"].T + params[prefix + ".bias"]

    def actor(obs: Any, eps: np.ndarray) -> tuple[Any, Any]:
        h = th.relu(linear(th.relu(linear(obs, "actor.latent_pi.0")), "actor.latent_pi.2"))
        mu = linear(h, "actor.mu")
        log_std = linear(h, "actor.log_std").clamp(LOG_STD_MIN, LOG_STD_MAX)
        std = log_std.exp()
        u = mu + std * th.as_tensor(eps)
        a = th.tanh(u)
        gauss = -((u - mu) ** 2) / (2 * std**2) - log_std - 0.5 * math.log(2 * math.pi)
        return a, gauss.sum(1, keepdim=True) - th.log(1 - a**2 + SQUASH_EPS).sum(1, keepdim=True)

    def q(net: str, i: int, obs: Any, act: Any) -> Any:
        p = f"{net}.qf{i}"
        return linear(th.relu(linear(th.relu(linear(th.cat([obs, act], 1), p + ".0")), p + ".2")), p + ".4")

    def grads_of(loss: Any, names: list[str]) -> dict[str, Any]:
        return dict(zip(names, th.autograd.grad(loss, [params[n] for n in names]), strict=True))

    for n in params:
        params[n] = params[n].detach().requires_grad_(True)
    a_pi, log_prob = actor(T["observations"], noise["pi"])
    alpha = params["log_ent_coef"].detach().exp()
    ent_loss = -(params["log_ent_coef"] * (log_prob + target_entropy).detach()).mean()
    opts["ent"].step(params, grads_of(ent_loss, opts["ent"].names))
    with th.no_grad():
        a_next, log_prob_next = actor(T["next_observations"], noise["next"])
        obs2 = T["next_observations"]
        q_next = th.min(q("critic_target", 0, obs2, a_next), q("critic_target", 1, obs2, a_next))
        y = T["rewards"] + (1 - T["dones"]) * gamma * (q_next - alpha * log_prob_next)
    critic_loss = 0.5 * sum(((q("critic", i, T["observations"], T["actions"]) - y) ** 2).mean() for i in (0, 1))
    opts["critic"].step(params, grads_of(critic_loss, opts["critic"].names))
    for n in opts["critic"].names:
        params[n].requires_grad_(True)
    q_pi = th.min(q("critic", 0, T["observations"], a_pi), q("critic", 1, T["observations"], a_pi))
    actor_loss = (alpha * log_prob - q_pi).mean()
    opts["actor"].step(params, grads_of(actor_loss, opts["actor"].names))
    with th.no_grad():
        for n in opts["critic"].names:
            t = n.replace("critic.", "critic_target.", 1)
            params[t] = (1 - tau) * params[t] + tau * params[n]
    for n in params:
        params[n] = params[n].detach()
    losses = dict(actor_loss=actor_loss, critic_loss=critic_loss, ent_coef_loss=ent_loss, ent_coef=alpha)
    return {k: v.item() for k, v in losses.items()}


# ----------------------------------------------------------------------------- the tests

SAC_UPDATES = 3  # Adam's state and the target nets after more than one step


def test_sac_reference_math_is_sb3():
    """The harness and the spec: SB3's train() against the update written out as plain torch math."""
    from stable_baselines3 import SAC as SB3SAC
    from stable_baselines3.common.logger import configure

    sb3 = SB3SAC("MlpPolicy", ENV_ID, seed=0, device="cpu", policy_kwargs=dict(net_arch=[256, 256]), **HYPERPARAMETERS)
    sb3.set_logger(configure(None, []))
    nets = ("actor", "critic", "critic_target")
    init = reference_flat(sb3, nets)
    batches, noises = make_batches(SAC_UPDATES, 0), make_noises(SAC_UPDATES, 0)
    sb3_losses = [reference_train(sb3, b, [z["pi"], z["next"]], {}) for b, z in zip(batches, noises, strict=True)]
    params = {k: th.as_tensor(v.astype(np.float32)) for k, v in init.items()}
    opts = {
        "actor": Adam([n for n in params if n.startswith("actor.")]),
        "critic": Adam([n for n in params if n.startswith("critic.")]),
        "ent": Adam(["log_ent_coef"]),
    }
    ref_losses = [reference_update(params, opts, b, z) for b, z in zip(batches, noises, strict=True)]
    after_ref = {k: v.numpy().astype(np.float64) for k, v in params.items()}
    rows = compare(after_ref, reference_flat(sb3, nets), init)
    assert_close("plain math vs SB3", rows, ref_losses, sb3_losses, 1e-6, 1e-6)


def test_sac_update_equals_sb3():
    from stable_baselines3 import SAC as SB3SAC

    from sbx_fast import SAC

    sb3, fast = build(SB3SAC, SAC, policy_kwargs=dict(net_arch=[256, 256]), **HYPERPARAMETERS)
    layout = sac_layout()
    nets = ("actor", "critic", "critic_target")
    init = reference_flat(sb3, nets)
    load_into_sbx_fast(fast, init, layout)
    loaded = max(r[1] for r in compare(sbx_fast_flat(fast, layout), init, init))
    assert loaded < 1e-6, f"the weights did not survive the copy into sbx_fast: {loaded:.2e}"
    batches, noises = make_batches(SAC_UPDATES, 0), make_noises(SAC_UPDATES, 0)
    sb3_losses, fast_losses = [], []
    for k, (b, z) in enumerate(zip(batches, noises, strict=True)):
        sb3_losses.append(reference_train(sb3, b, [z["pi"], z["next"]], {}))
        fast_losses.append(sbx_fast_update(fast, b, [z["pi"], z["next"]], k))
    rows = compare(sbx_fast_flat(fast, layout), reference_flat(sb3, nets), init)
    assert_close(f"SAC: sbx_fast vs SB3, {SAC_UPDATES} updates", rows, fast_losses, sb3_losses, TOL_PARAM, TOL_LOSS)


def test_tqc_update_equals_sb3_contrib():
    sb3_contrib = pytest.importorskip("sb3_contrib")
    import sbx_fast

    ref, fast = build(sb3_contrib.TQC, sbx_fast.TQC, policy_kwargs=dict(net_arch=[256, 256]), **HYPERPARAMETERS)
    layout = sac_layout()
    nets = ("actor", "critic", "critic_target")
    init = reference_flat(ref, nets)
    load_into_sbx_fast(fast, init, layout)
    (batch,), (noise,) = make_batches(1, 0), make_noises(1, 0)
    grads: dict[str, list[np.ndarray]] = {}
    ref_losses = [reference_train(ref, batch, [noise["pi"], noise["next"]], grads)]
    fast_losses = [sbx_fast_update(fast, batch, [noise["pi"], noise["next"]], 0)]
    masks = roundoff_masks(grads)
    masks.update({n.replace("critic.", "critic_target.", 1): m for n, m in masks.items() if n.startswith("critic.")})
    rows = compare(sbx_fast_flat(fast, layout), reference_flat(ref, nets), init, masks)
    assert_close("TQC: sbx_fast vs sb3-contrib", rows, fast_losses, ref_losses, TOL_PARAM, TOL_LOSS, zero_init=True)


def _fill_running_statistics(ref: Any, warmup: int) -> None:
    """Training-mode forwards of sb3-contrib's actor and critic on other data (running statistics away from 0 / 1),
    then every BatchRenorm step counter set past the warm-up: the renormalization regime (r, d != 1, 0)."""
    from sb3_contrib.common.torch_layers import BatchRenorm

    rng = np.random.default_rng(100)
    with th.no_grad():
        for _ in range(20):
            obs = th.as_tensor(rng.normal(0.3, 2.0, (BATCH_SIZE, 3)).astype(np.float32))
            act = th.as_tensor(rng.uniform(-1, 1, (BATCH_SIZE, 1)).astype(np.float32))
            ref.actor.set_bn_training_mode(True)
            ref.critic.set_bn_training_mode(True)
            ref.actor.action_log_prob(obs)
            ref.critic(obs, act)
    ref.actor.set_bn_training_mode(False)
    ref.critic.set_bn_training_mode(False)
    for module in list(ref.actor.modules()) + list(ref.critic.modules()):
        if isinstance(module, BatchRenorm):
            module.steps.fill_(warmup + 1)


RENORM_XFAIL = pytest.mark.xfail(
    strict=False,
    reason="on the project's CPU machine of 2026-12-21, 20-30 units of the first critic's second BatchRenorm layer step "
    "differently (parameters 3e-4, changes 2e-2, actor loss 3.6e-5); the same with sbx_fast as of before the "
    "hand-written BatchRenorm backward (bd704bb~1), where the run of 2026-12-13 had 7.2e-7: not understood yet",
)


@pytest.mark.parametrize("renorm", [False, pytest.param(True, marks=RENORM_XFAIL)], ids=["warmup_regime", "renorm_regime"])
def test_crossq_update_equals_sb3_contrib(renorm):
    """sb3-contrib's CrossQ defaults (actor [256, 256], critic [1024, 1024]) with policy_delay 1, so that the one
    update has the critic, entropy and actor steps; Adam's epsilon 1e-4 in both (the module docstring says why)."""
    sb3_contrib = pytest.importorskip("sb3_contrib")
    import sbx_fast

    optimizer = dict(optimizer_class=th.optim.Adam, optimizer_kwargs=dict(betas=(0.5, 0.999), eps=1e-4))
    ref, fast = build(sb3_contrib.CrossQ, sbx_fast.CrossQ, policy_kwargs=optimizer, policy_delay=1, **HYPERPARAMETERS)
    if renorm:
        _fill_running_statistics(ref, fast._fns.critic.warmup_steps)
    layout = crossq_layout(len(fast._fns.actor.net_arch), len(fast._fns.critic.net_arch))
    nets = ("actor", "critic")
    init = reference_flat(ref, nets)
    load_into_sbx_fast(fast, init, layout)
    (batch,), (noise,) = make_batches(1, 0), make_noises(1, 0)
    grads: dict[str, list[np.ndarray]] = {}
    # sb3-contrib draws at next_obs first, then at obs on policy steps; so does sbx_fast's CrossQ
    ref_losses = [reference_train(ref, batch, [noise["next"], noise["pi"]], grads)]
    fast_losses = [sbx_fast_update(fast, batch, [noise["next"], noise["pi"]], 0)]
    rows = compare(sbx_fast_flat(fast, layout), reference_flat(ref, nets), init, roundoff_masks(grads))
    title = f"CrossQ ({'renorm' if renorm else 'warm-up'} regime): sbx_fast vs sb3-contrib"
    assert_close(title, rows, fast_losses, ref_losses, TOL_PARAM, TOL_LOSS, zero_init=True)
