#!/usr/bin/env python
"""Does sbx_fast's SAC update compute what Stable-Baselines3's does?

Builds an SB3 SAC and an sbx_fast SAC on Pendulum-v1 with the same hyperparameters,
copies SB3's initial weights into sbx_fast, feeds both the same batch and the same
Gaussian noise for the reparametrised actions, does one update (``--updates K`` for
more) in each, and compares every parameter, every parameter's change, and the losses.

Three parties, so a failure says where it is:
  SB3        stable_baselines3.SAC.train(), with its replay buffer's sample() and its
             action distribution's sample() patched to return our batch and noise;
  reference  the same update written out below as plain torch math (``reference_update``):
             the spec sbx_fast must follow, and a check on the harness itself;
  sbx_fast   its pure update function, called with SB3's initial weights (mapped into its
             flax layout), the same batch and the same noise.

SB3 vs reference must agree to float32 round-off (~1e-6). sbx_fast vs SB3: parameters
to ~1e-5 relative, losses to ~1e-5; parameter *changes* are compared too, since after
one Adam step every change is about lr * sign(grad), which a parameter-only check
would barely see.

    python bench/sb3_equivalence.py                 # SB3 vs reference, then sbx_fast if it is there
    python bench/sb3_equivalence.py --updates 3     # three updates (Adam state, target nets)
    python bench/sb3_equivalence.py --show-layout   # print both libraries' parameter names/shapes

Runs on CPU (JAX_PLATFORMS=cpu is set unless given) so float32 matmuls are full precision.
Exit status: 0 when everything that ran agreed, 1 when something disagreed.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from typing import Any

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np

ENV_ID = "Pendulum-v1"
BATCH_SIZE = 256
HYPERPARAMETERS = dict(
    batch_size=BATCH_SIZE,
    learning_starts=1000,
    buffer_size=1_000_000,
    train_freq=1,
    gradient_steps=1,
    policy_kwargs=dict(net_arch=[256, 256]),
)
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0  # SB3's clamp on the actor's log_std
SQUASH_EPS = 1e-6  # SB3's epsilon in log(1 - tanh(u)^2 + eps)

Flat = dict[str, np.ndarray]  # SB3 names ("actor.latent_pi.0.weight") -> arrays in torch layout
Batch = dict[str, np.ndarray]  # observations, actions (scaled to [-1, 1]), next_observations, rewards, dones: (B, dim)
Noise = dict[str, np.ndarray]  # "pi" (noise for actions at observations), "next" (at next_observations): (B, act_dim)


# ----------------------------------------------------------------------------- data


def make_batches(updates: int, seed: int, obs_dim: int = 3, act_dim: int = 1) -> list[Batch]:
    """Pendulum-shaped transitions: (cos, sin, theta_dot) observations, actions in [-1, 1]
    as SB3's buffer stores them (rescaled from [-2, 2]), some terminal."""
    rng = np.random.default_rng(seed)
    batches = []
    for _ in range(updates):

        def obs():
            theta = rng.uniform(-np.pi, np.pi, BATCH_SIZE)
            return np.stack([np.cos(theta), np.sin(theta), rng.uniform(-8, 8, BATCH_SIZE)], 1).astype(np.float32)

        batches.append(
            dict(
                observations=obs(),
                actions=rng.uniform(-1, 1, (BATCH_SIZE, act_dim)).astype(np.float32),
                next_observations=obs(),
                rewards=rng.uniform(-16, 0, (BATCH_SIZE, 1)).astype(np.float32),
                dones=(rng.uniform(size=(BATCH_SIZE, 1)) < 0.1).astype(np.float32),
            )
        )
    return batches


def make_noises(updates: int, seed: int, act_dim: int = 1) -> list[Noise]:
    rng = np.random.default_rng(seed + 1)
    return [
        dict(
            pi=rng.standard_normal((BATCH_SIZE, act_dim)).astype(np.float32),
            next=rng.standard_normal((BATCH_SIZE, act_dim)).astype(np.float32),
        )
        for _ in range(updates)
    ]


# ----------------------------------------------------------------------------- SB3


def build_sb3(seed: int):
    from stable_baselines3 import SAC
    from stable_baselines3.common.logger import configure

    model = SAC("MlpPolicy", ENV_ID, seed=seed, device="cpu", **HYPERPARAMETERS)
    model.set_logger(configure(None, []))
    return model


def sb3_flat(model) -> Flat:
    flat = {}
    for net in ("actor", "critic", "critic_target"):
        for name, tensor in getattr(model, net).state_dict().items():
            flat[f"{net}.{name}"] = tensor.detach().cpu().numpy().copy()
    flat["log_ent_coef"] = model.log_ent_coef.detach().cpu().numpy().copy()
    return flat


def sb3_update(model, batch: Batch, noise: Noise) -> dict[str, float]:
    """One SB3 SAC.train(gradient_steps=1) on ``batch`` with ``noise``; returns its losses."""
    import torch as th
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    samples = ReplayBufferSamples(**{k: th.as_tensor(v) for k, v in batch.items()})
    dist = model.actor.action_dist
    # train() samples the actor twice: at observations (actions_pi), then at next_observations.
    queue = [noise["pi"], noise["next"]]

    def sample():
        d = dist.distribution
        dist.gaussian_actions = d.mean + d.stddev * th.as_tensor(queue.pop(0))  # what rsample() does, our eps
        return th.tanh(dist.gaussian_actions)

    dist.sample = sample
    original_sample = model.replay_buffer.sample
    model.replay_buffer.sample = lambda *args, **kwargs: samples
    try:
        model.train(gradient_steps=1, batch_size=BATCH_SIZE)
    finally:
        model.replay_buffer.sample = original_sample
        del dist.sample
    assert not queue, "SB3's train() drew the actor's noise an unexpected number of times"
    logged = model.logger.name_to_value
    return {k: float(logged[f"train/{k}"]) for k in ("actor_loss", "critic_loss", "ent_coef_loss", "ent_coef")}


# ----------------------------------------------------------------------------- reference


class Adam:
    """torch.optim.Adam's defaults (betas 0.9/0.999, eps 1e-8 added to sqrt(v_hat))."""

    def __init__(self, names: list[str], lr: float = 3e-4):
        self.names, self.lr, self.t = names, lr, 0
        self.m: dict[str, Any] = {}
        self.v: dict[str, Any] = {}

    def step(self, params: dict[str, Any], grads: dict[str, Any]) -> None:
        import torch as th

        self.t += 1
        for n in self.names:
            g = grads[n]
            self.m[n] = 0.9 * self.m.get(n, th.zeros_like(g)) + 0.1 * g
            self.v[n] = 0.999 * self.v.get(n, th.zeros_like(g)) + 0.001 * g * g
            m_hat = self.m[n] / (1 - 0.9**self.t)
            v_hat = self.v[n] / (1 - 0.999**self.t)
            params[n] = (params[n] - self.lr * m_hat / (v_hat.sqrt() + 1e-8)).detach()


def reference_update(
    params: dict[str, Any], opts: dict[str, Adam], batch: Batch, noise: Noise, gamma=0.99, tau=0.005, target_entropy=-1.0
) -> dict[str, float]:
    """SB3's SAC update, in order, as plain math on a dict of torch tensors (SB3 names, torch layout).

    1. actor at obs with noise["pi"]: a_pi = tanh(mu + std * eps), log_prob with SB3's squash term
    2. entropy coefficient: alpha = exp(log_alpha) (value before this step, used by steps 3 and 5);
       loss -(log_alpha * (log_prob + target_entropy)).mean(); one Adam step
    3. critic: target y = r + (1 - done) * gamma * (min_i Q_target_i(s', a') - alpha * log_prob'),
       a' from the (not yet updated) actor at next_obs with noise["next"];
       loss 0.5 * sum_i mean((Q_i(s, a) - y)^2); one Adam step
    4. actor: loss mean(alpha * log_prob - min_i Q_i(s, a_pi)) with the critic *after* step 3,
       a_pi and log_prob from step 1; one Adam step on the actor only
    5. targets: Q_target <- (1 - tau) Q_target + tau Q
    """
    import torch as th

    T = {k: th.as_tensor(v) for k, v in batch.items()}

    def linear(x, prefix):
        return x @ params[prefix + ".weight"].T + params[prefix + ".bias"]

    def actor(obs, eps):
        h = th.relu(linear(th.relu(linear(obs, "actor.latent_pi.0")), "actor.latent_pi.2"))
        mu = linear(h, "actor.mu")
        log_std = linear(h, "actor.log_std").clamp(LOG_STD_MIN, LOG_STD_MAX)
        std = log_std.exp()
        u = mu + std * th.as_tensor(eps)
        a = th.tanh(u)
        gauss = -((u - mu) ** 2) / (2 * std**2) - log_std - 0.5 * math.log(2 * math.pi)
        log_prob = gauss.sum(1, keepdim=True) - th.log(1 - a**2 + SQUASH_EPS).sum(1, keepdim=True)
        return a, log_prob

    def q(net, i, obs, act):
        x = th.cat([obs, act], 1)
        p = f"{net}.qf{i}"
        return linear(th.relu(linear(th.relu(linear(x, p + ".0")), p + ".2")), p + ".4")

    def grads_of(loss, names):
        return dict(zip(names, th.autograd.grad(loss, [params[n] for n in names]), strict=True))

    for n in params:
        params[n] = params[n].detach().requires_grad_(True)

    a_pi, log_prob = actor(T["observations"], noise["pi"])
    alpha = params["log_ent_coef"].detach().exp()
    ent_loss = -(params["log_ent_coef"] * (log_prob + target_entropy).detach()).mean()
    opts["ent"].step(params, grads_of(ent_loss, opts["ent"].names))

    with th.no_grad():
        a_next, log_prob_next = actor(T["next_observations"], noise["next"])
        q_next = th.min(
            q("critic_target", 0, T["next_observations"], a_next), q("critic_target", 1, T["next_observations"], a_next)
        )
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
    return dict(
        actor_loss=actor_loss.item(), critic_loss=critic_loss.item(), ent_coef_loss=ent_loss.item(), ent_coef=alpha.item()
    )


def run_reference(init: Flat, batches: list[Batch], noises: list[Noise]) -> tuple[Flat, list[dict[str, float]]]:
    import torch as th

    params = {k: th.as_tensor(v.copy()) for k, v in init.items()}
    names = list(params)
    opts = {
        "actor": Adam([n for n in names if n.startswith("actor.")]),
        "critic": Adam([n for n in names if n.startswith("critic.")]),
        "ent": Adam(["log_ent_coef"]),
    }
    losses = [reference_update(params, opts, b, z) for b, z in zip(batches, noises, strict=True)]
    return {k: v.numpy().copy() for k, v in params.items()}, losses


# ----------------------------------------------------------------------------- sbx_fast
#
# The sbx_fast side: its state is one flax pytree; get_parameters() is that pytree as nested
# dicts (flax.serialization.to_state_dict), critics an nn.vmap ensemble whose kernels carry a
# leading axis of n_critics. The layout below was read off sbx_fast's SAC with --show-layout;
# if sbx_fast's module names change, --show-layout prints the new paths to put here.


def build_sbx_fast(seed: int):
    from sbx_fast import SAC

    return SAC("MlpPolicy", ENV_ID, seed=seed, **HYPERPARAMETERS)


def _layout() -> dict[str, tuple[tuple[Any, ...], str]]:
    """SB3 name -> (path into sbx_fast's get_parameters(), conversion).

    Conversions: "kernel" (torch weight (out, in) <-> flax kernel (in, out)), "bias",
    "scalar" (log_ent_coef: shape (1,) in SB3, () in sbx_fast). A trailing int in a path
    picks one member of the critic ensemble (the leading axis).
    """
    layout: dict[str, tuple[tuple[Any, ...], str]] = {}
    actor_layers = {
        "latent_pi.0": ("MLP_0", "Linear_0"),
        "latent_pi.2": ("MLP_0", "Linear_1"),
        "mu": ("Linear_0",),
        "log_std": ("Linear_1",),
    }
    for sb3, flax_path in actor_layers.items():
        layout[f"actor.{sb3}.weight"] = (("actor", "params", "params", *flax_path, "kernel"), "kernel")
        layout[f"actor.{sb3}.bias"] = (("actor", "params", "params", *flax_path, "bias"), "bias")
    critic_layers = {"0": ("MLP_0", "Linear_0"), "2": ("MLP_0", "Linear_1"), "4": ("Linear_0",)}
    for net, root in (("critic", ("critic", "params", "params")), ("critic_target", ("critic_target", "params"))):
        for i in (0, 1):
            for sb3_idx, flax_path in critic_layers.items():
                base = (*root, "VmapQNetwork_0", *flax_path)
                layout[f"{net}.qf{i}.{sb3_idx}.weight"] = ((*base, "kernel", i), "kernel")
                layout[f"{net}.qf{i}.{sb3_idx}.bias"] = ((*base, "bias", i), "bias")
    layout["log_ent_coef"] = (("log_ent_coef", "params"), "scalar")
    return layout


SBX_FAST_LAYOUT = _layout()


def _get(tree, path):
    for key in path:
        tree = tree[key]
    return tree


def flatten_tree(tree, prefix=()) -> dict[tuple, np.ndarray]:
    if hasattr(tree, "items"):
        out = {}
        for k, v in tree.items():
            out.update(flatten_tree(v, prefix + (k,)))
        return out
    return {prefix: np.asarray(tree)}


def _layout_error(sb3_name: str, path, exc: Exception) -> NotImplementedError:
    return NotImplementedError(
        f"sbx_fast's parameter layout changed: no {'/'.join(map(str, path))} for {sb3_name} ({exc!r}); "
        "run bench/sb3_equivalence.py --show-layout and update _layout()"
    )


def sbx_fast_load_sb3(model, flat: Flat) -> None:
    """Copy SB3's weights (``flat``) into the sbx_fast model through get/set_parameters."""
    import copy

    params = copy.deepcopy(model.get_parameters())
    for sb3_name, (path, kind) in SBX_FAST_LAYOUT.items():
        member = path[-1] if isinstance(path[-1], int) else None
        leaf_path = path[:-1] if member is not None else path
        try:
            holder, leaf = _get(params, leaf_path[:-1]), leaf_path[-1]
            current = np.array(holder[leaf])
        except (KeyError, IndexError, TypeError) as exc:
            raise _layout_error(sb3_name, path, exc) from exc
        value = flat[sb3_name].T if kind == "kernel" else flat[sb3_name]
        if member is not None:
            current[member] = value
        else:
            current = np.asarray(value, current.dtype).reshape(current.shape)
        holder[leaf] = current
    model.set_parameters(params)


def sbx_fast_flat(model) -> Flat:
    """sbx_fast's parameters in SB3's names and layout, for comparison."""
    params = model.get_parameters()
    flat = {}
    for sb3_name, (path, kind) in SBX_FAST_LAYOUT.items():
        try:
            value = np.asarray(_get(params, path))
        except (KeyError, IndexError, TypeError) as exc:
            raise _layout_error(sb3_name, path, exc) from exc
        flat[sb3_name] = value.T.copy() if kind == "kernel" else value.reshape(-1).copy()
    return flat


def sbx_fast_update(model, batch: Batch, noise: Noise) -> dict[str, float]:
    """One sbx_fast SAC update (its pure ``update(state, batch, key, lr, step)``) on ``batch``
    with ``noise``; returns its losses under SB3's names.

    The noise goes in by replacing ``squashed_gaussian_sample`` (the only place SAC's update
    draws Gaussian noise, once at observations, then at next_observations) with the same
    math on the given noise, for an eager (untraced-by-jit) call of the update.
    """
    import jax.numpy as jnp

    import sbx_fast.agents.sac as sac_module
    from sbx_fast.common.buffers import Transitions
    from sbx_fast.nets import distributions

    queue = [noise["pi"], noise["next"]]

    def sample_with_given_noise(key, mean, log_std):
        pre_tanh = mean + jnp.exp(log_std) * jnp.asarray(queue.pop(0))
        log_prob = distributions.gaussian_log_prob(pre_tanh, mean, log_std) - distributions.tanh_log_det_jacobian(pre_tanh)
        return jnp.tanh(pre_tanh), log_prob

    transitions = Transitions(
        observations=jnp.asarray(batch["observations"]),
        actions=jnp.asarray(batch["actions"]),
        next_observations=jnp.asarray(batch["next_observations"]),
        rewards=jnp.asarray(batch["rewards"][:, 0]),
        dones=jnp.asarray(batch["dones"][:, 0]),
        discounts=jnp.full((BATCH_SIZE,), model.gamma, jnp.float32),
    )
    original = sac_module.squashed_gaussian_sample
    sac_module.squashed_gaussian_sample = sample_with_given_noise
    try:
        key = model.state.key  # unused by the replaced sampler
        lr = jnp.asarray(model.lr_schedule(1.0), jnp.float32)
        model.state, metrics = model._fns.update(model.state, transitions, key, lr, jnp.asarray(0))
    finally:
        sac_module.squashed_gaussian_sample = original
    assert not queue, "sbx_fast's update drew the actor's noise an unexpected number of times"
    return {k: float(metrics[k]) for k in ("actor_loss", "critic_loss", "ent_coef_loss", "ent_coef")}


# ----------------------------------------------------------------------------- compare


def compare(a: Flat, b: Flat, init: Flat, names: list[str]) -> list[tuple[str, float, float]]:
    """(name, relative error of the parameter, relative error of its change from init)."""
    rows = []
    for n in names:
        x, y, x0 = a[n].astype(np.float64), b[n].astype(np.float64), init[n].astype(np.float64)
        rel = np.linalg.norm(x - y) / max(np.linalg.norm(y), 1e-30)
        d_ref = y - x0
        # A target net moves by tau * lr ~ 1.5e-6 per step, close to float32's rounding of
        # the weights themselves: measure changes against at least 1e-4 of the weights' norm.
        floor = max(1e-4 * np.linalg.norm(y), 1e-30)
        rel_delta = np.linalg.norm((x - x0) - d_ref) / max(np.linalg.norm(d_ref), floor)
        rows.append((n, float(rel), float(rel_delta)))
    return rows


def report(title: str, rows, losses_a, losses_b, tol_param: float, tol_delta: float, tol_loss: float) -> bool:
    print(f"\n== {title}")
    print(f"{'parameter (SB3 name)':34s} {'rel err':>10s} {'rel err of change':>18s}")
    ok = True
    for n, rel, rel_delta in rows:
        bad = rel > tol_param or rel_delta > tol_delta
        ok &= not bad
        print(f"{n:34s} {rel:10.2e} {rel_delta:18.2e}{'   <-- MISMATCH' if bad else ''}")
    for step, (la, lb) in enumerate(zip(losses_a, losses_b, strict=True)):
        for k in la:
            rel = abs(la[k] - lb[k]) / max(abs(lb[k]), 1e-6)  # ent_coef_loss is exactly 0 at log_alpha = 0
            bad = rel > tol_loss
            ok &= not bad
            print(f"update {step} {k:20s} {la[k]: .8e} vs {lb[k]: .8e}  rel {rel:.2e}{'   <-- MISMATCH' if bad else ''}")
    worst = max((r[1] for r in rows), default=0.0), max((r[2] for r in rows), default=0.0)
    verdict = "OK" if ok else "MISMATCH"
    print(f"worst: parameter {worst[0]:.2e} (tol {tol_param:g}), change {worst[1]:.2e} (tol {tol_delta:g}) -> {verdict}")
    return ok


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--updates", type=int, default=1, help="updates to compare, each on a fresh batch (default 1)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tol-param", type=float, default=1e-5, help="relative error allowed on parameters")
    p.add_argument("--tol-delta", type=float, default=1e-2, help="relative error allowed on parameter changes")
    p.add_argument("--tol-loss", type=float, default=1e-5, help="relative error allowed on losses")
    p.add_argument("--show-layout", action="store_true", help="print both libraries' parameter names and shapes, then exit")
    args = p.parse_args(argv)

    import torch as th

    th.set_num_threads(1)  # deterministic reductions
    sb3 = build_sb3(args.seed)
    init = sb3_flat(sb3)

    if args.show_layout:
        print("SB3 (torch layout, weight = (out, in)):")
        for n, v in init.items():
            print(f"  {n:34s} {v.shape}")
        try:
            fast = build_sbx_fast(args.seed)
            print("sbx_fast get_parameters():")
            for path, v in flatten_tree(fast.get_parameters()).items():
                print(f"  {'/'.join(map(str, path)):60s} {v.shape} {v.dtype}")
        except Exception as exc:
            print(f"sbx_fast: not available ({type(exc).__name__}: {exc})")
        return 0

    batches = make_batches(args.updates, args.seed)
    noises = make_noises(args.updates, args.seed)
    names = list(init)

    sb3_losses = [sb3_update(sb3, b, z) for b, z in zip(batches, noises, strict=True)]
    after_sb3 = sb3_flat(sb3)
    after_ref, ref_losses = run_reference(init, batches, noises)
    ok = report(
        "SB3 vs reference (the harness and the spec)",
        compare(after_ref, after_sb3, init, names),
        ref_losses,
        sb3_losses,
        1e-6,
        1e-2,
        1e-6,
    )

    try:
        fast = build_sbx_fast(args.seed)
    except ImportError as exc:
        print(f"\n== sbx_fast vs SB3: SKIPPED (sbx_fast's SAC not importable: {exc})")
        return 0 if ok else 1
    try:
        sbx_fast_load_sb3(fast, init)
        loaded = sbx_fast_flat(fast)
        load_rows = compare(loaded, init, init, names)
        worst = max(r[1] for r in load_rows)
        print(f"\nweights copied into sbx_fast and read back: worst relative error {worst:.2e}")
        fast_losses = [sbx_fast_update(fast, b, z) for b, z in zip(batches, noises, strict=True)]
    except NotImplementedError as exc:
        print(f"\n== sbx_fast vs SB3: NOT WIRED YET ({exc})")
        return 0 if ok else 1
    ok &= report(
        "sbx_fast vs SB3",
        compare(sbx_fast_flat(fast), after_sb3, init, names),
        fast_losses,
        sb3_losses,
        args.tol_param,
        args.tol_delta,
        args.tol_loss,
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
