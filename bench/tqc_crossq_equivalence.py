#!/usr/bin/env python
"""Do sbx_fast's TQC and CrossQ updates compute what sb3-contrib's do?

The approach of ``bench/sb3_equivalence.py`` (whose batch and noise generators it reuses): build the
sb3-contrib model and the sbx_fast model on Pendulum-v1 with the same hyperparameters, copy sb3-contrib's
initial weights (and, for CrossQ, its BatchRenorm running statistics) into sbx_fast, feed both the same batch
and the same Gaussian noise for the reparametrised actions, run the update(s) in each and compare every
parameter, every parameter's change, every running statistic and the losses.

  sb3-contrib  ``TQC.train`` / ``CrossQ.train`` with the replay buffer's ``sample()`` patched to return our
               batch and the action distribution's ``sample()`` to use our noise (in the order train()
               draws it: TQC at obs then next_obs; CrossQ at next_obs, then at obs on policy steps only);
               its optimizers' ``step()`` wrapped to record the gradients they apply;
  sbx_fast     its pure ``update(state, batch, key, lr, step)``, called eagerly, with
               ``squashed_gaussian_sample`` replaced by the same math on the given noise.

Round-off gradients. Adam's first step is lr * g / (|g| + 1e-8): an element whose true gradient is zero
(in CrossQ, e.g. the bias of a unit that a BatchRenorm layer makes shift-invariant, or a unit dead on the whole
batch) gets float round-off for g, of order 1e-8, and the step turns that noise into a step of up to lr with
a random sign, different in every implementation. Such elements (sb3-contrib's gradient below
``--roundoff`` (1e-5) times the RMS gradient of its tensor, in any compared update) are left out of the
error of their tensor and counted instead. After more than one update their difference propagates to
everything downstream, so the 1e-5 check is meant for one update from the same state.

Runs (defaults: one update each; parameters 1e-5 relative, changes 1e-2, losses 1e-5):

  TQC               sb3-contrib's TQC (net_arch [256, 256]);
  CrossQ            sb3-contrib's CrossQ defaults (actor [256, 256], critic [1024, 1024]) with policy_delay=1,
                    so that the one update has the critic, entropy and actor steps;
  CrossQ renorm     the same, after 20 training-mode forwards of both networks on other data and with every
                    BatchRenorm step counter set past the warm-up: the renormalization regime (r, d != 1, 0).

For CrossQ both libraries get Adam's epsilon 1e-4 (``--adam-eps``; otherwise sb3-contrib's exact optimizer,
torch's 1e-8): the actor's step reads the critic just updated, and with 1e-8 the round-off elements of that
critic step (a few thousand of 2.2 million, each off by up to lr) move the actor loss by ~1e-6 (warm-up) to
~1e-4 (renorm) relative. With 1e-8 the critic still agrees to ~1e-6 outside its round-off elements.

A parameter that starts at exactly zero (BatchRenorm's shift) is its own change: it is held to the change
tolerance.

    python bench/tqc_crossq_equivalence.py
    python bench/tqc_crossq_equivalence.py --algos crossq --adam-eps 1e-8       # sb3-contrib's optimizer exactly
    python bench/tqc_crossq_equivalence.py --algos crossq --crossq-policy-delay 3 --updates 3
                                             # the default delay: updates 1, 2 critic-only, 3 a policy step

Runs on CPU; exit status 0 when everything agreed.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
from typing import Any

os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np
from sb3_equivalence import BATCH_SIZE, ENV_ID, compare, make_batches, make_noises  # noqa: E402

Flat = dict[str, np.ndarray]
# SB3 name -> (path into sbx_fast's get_parameters(), conversion, ensemble member or None)
Layout = dict[str, tuple[tuple[Any, ...], str, int | None]]


# ----------------------------------------------------------------------------- layouts


def tqc_layout(n_critics: int = 2) -> Layout:
    layout: Layout = {}
    actor = {
        "latent_pi.0": ("MLP_0", "Linear_0"),
        "latent_pi.2": ("MLP_0", "Linear_1"),
        "mu": ("Linear_0",),
        "log_std": ("Linear_1",),
    }
    for sb3, path in actor.items():
        for leaf, kind in (("weight", "kernel"), ("bias", "vector")):
            flax_leaf = "kernel" if kind == "kernel" else "bias"
            layout[f"actor.{sb3}.{leaf}"] = (("actor", "params", "params", *path, flax_leaf), kind, None)
    critic = {"0": ("MLP_0", "Linear_0"), "2": ("MLP_0", "Linear_1"), "4": ("Linear_0",)}
    for net, root in (("critic", ("critic", "params", "params")), ("critic_target", ("critic_target", "params"))):
        for i in range(n_critics):
            for idx, path in critic.items():
                base = (*root, "VmapQNetwork_0", *path)
                layout[f"{net}.qf{i}.{idx}.weight"] = ((*base, "kernel"), "kernel", i)
                layout[f"{net}.qf{i}.{idx}.bias"] = ((*base, "bias"), "vector", i)
    layout["log_ent_coef"] = (("log_ent_coef", "params"), "scalar", None)
    return layout


def crossq_layout(n_hidden_actor: int = 2, n_hidden_critic: int = 2, n_critics: int = 2) -> Layout:
    """sb3-contrib's create_mlp with BatchRenorm as pre-linear module: [BRN, Linear, ReLU] per hidden layer
    (indices 3k, 3k+1, 3k+2), then the actor's extra BRN / the critic's BRN and output Linear."""
    layout: Layout = {}

    def brn(sb3: str, params_root: tuple, stats_root: tuple, k: int, member: int | None) -> None:
        layout[f"{sb3}.scale"] = ((*params_root, f"BatchRenorm_{k}", "scale"), "vector", member)
        layout[f"{sb3}.bias"] = ((*params_root, f"BatchRenorm_{k}", "bias"), "vector", member)
        layout[f"{sb3}.ra_mean"] = ((*stats_root, f"BatchRenorm_{k}", "mean"), "vector", member)
        layout[f"{sb3}.ra_var"] = ((*stats_root, f"BatchRenorm_{k}", "var"), "vector", member)
        layout[f"{sb3}.steps"] = ((*stats_root, f"BatchRenorm_{k}", "steps"), "scalar", member)

    def linear(sb3: str, root: tuple, k: int, member: int | None) -> None:
        layout[f"{sb3}.weight"] = ((*root, f"Linear_{k}", "kernel"), "kernel", member)
        layout[f"{sb3}.bias"] = ((*root, f"Linear_{k}", "bias"), "vector", member)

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


def _get(tree: Any, path: tuple) -> Any:
    for key in path:
        tree = tree[key]
    return tree


def load_into_sbx_fast(model: Any, flat: Flat, layout: Layout) -> None:
    """Copy sb3-contrib's weights and statistics into the sbx_fast model through get/set_parameters."""
    params = copy.deepcopy(model.get_parameters())
    for name, (path, kind, member) in layout.items():
        holder, leaf = _get(params, path[:-1]), path[-1]
        current = np.array(holder[leaf])
        value = flat[name].T if kind == "kernel" else flat[name]
        if member is None:
            current = np.asarray(value).astype(current.dtype).reshape(current.shape)
        else:
            current[member] = np.asarray(value).astype(current.dtype).reshape(current[member].shape)
        holder[leaf] = current
    model.set_parameters(params)


def sbx_fast_flat(model: Any, layout: Layout) -> Flat:
    params = model.get_parameters()
    flat = {}
    for name, (path, kind, member) in layout.items():
        value = np.asarray(_get(params, path))
        if member is not None:
            value = value[member]
        flat[name] = (value.T if kind == "kernel" else value.reshape(-1)).astype(np.float64)
    return flat


def sb3c_flat(model: Any, nets: tuple[str, ...]) -> Flat:
    flat = {}
    for net in nets:
        for name, tensor in getattr(model, net).state_dict().items():
            flat[f"{net}.{name}"] = tensor.detach().cpu().numpy().astype(np.float64).reshape(tensor.shape)
    flat["log_ent_coef"] = model.log_ent_coef.detach().cpu().numpy().astype(np.float64)
    return flat


# ----------------------------------------------------------------------------- sb3-contrib side


def sb3c_update(
    model: Any, batch: dict[str, np.ndarray], noise_queue: list[np.ndarray], grads: dict[str, list[np.ndarray]]
) -> dict[str, float]:
    """One sb3-contrib train(gradient_steps=1) on ``batch``, drawing the actor's noise from ``noise_queue``;
    the gradients each optimizer applies are appended to ``grads`` (SB3 names)."""
    import torch as th
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    samples = ReplayBufferSamples(**{k: th.as_tensor(v) for k, v in batch.items()})
    dist = model.actor.action_dist
    queue = list(noise_queue)

    def sample() -> Any:
        d = dist.distribution
        dist.gaussian_actions = d.mean + d.stddev * th.as_tensor(queue.pop(0))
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
    assert not queue, "sb3-contrib's train() drew the actor's noise an unexpected number of times"
    logged = model.logger.name_to_value
    keys = ("actor_loss", "critic_loss", "ent_coef_loss", "ent_coef")
    return {k: float(logged[f"train/{k}"]) for k in keys if f"train/{k}" in logged}


# ----------------------------------------------------------------------------- sbx_fast side


def sbx_fast_update(
    model: Any, batch: dict[str, np.ndarray], noise: dict[str, np.ndarray], step: int, by_role: bool
) -> dict[str, float]:
    """One sbx_fast update with the given noise.

    ``by_role`` (CrossQ): the next-action sample (drawn first in crossq.py) gets noise["next"], the policy-step
    sample (drawn by sac.sample_actions, inside a lax.cond whose both branches are traced) gets noise["pi"].
    Otherwise (TQC, no delay: no branch) the draws take the noise in call order, pi then next, as SB3's SAC.
    Every draw of the SAC family goes through ``sac.squashed_gaussian_sample`` (``SACFunctions.policy_sample``),
    which is replaced for the update's tracing.
    """
    import jax.numpy as jnp

    import sbx_fast.agents.sac as sac_module
    from sbx_fast.common.buffers import Transitions
    from sbx_fast.nets import distributions

    def sampler(pop: Any) -> Any:
        def sample_with_given_noise(key, mean, log_std):
            pre_tanh = mean + jnp.exp(log_std) * jnp.asarray(pop())
            log_prob = distributions.gaussian_log_prob(pre_tanh, mean, log_std)
            return jnp.tanh(pre_tanh), log_prob - distributions.tanh_log_det_jacobian(pre_tanh)

        return sample_with_given_noise

    queue = [noise["next"], noise["pi"]] if by_role else [noise["pi"], noise["next"]]
    original = sac_module.squashed_gaussian_sample
    sac_module.squashed_gaussian_sample = sampler(lambda: queue.pop(0))
    transitions = Transitions(
        observations=jnp.asarray(batch["observations"]),
        actions=jnp.asarray(batch["actions"]),
        next_observations=jnp.asarray(batch["next_observations"]),
        rewards=jnp.asarray(batch["rewards"][:, 0]),
        dones=jnp.asarray(batch["dones"][:, 0]),
        discounts=jnp.full((BATCH_SIZE,), model.gamma, jnp.float32),
    )
    try:
        lr = jnp.asarray(model.lr_schedule(1.0), jnp.float32)
        model.state, metrics = model._fns.update(model.state, transitions, model.state.key, lr, jnp.asarray(step))
    finally:
        sac_module.squashed_gaussian_sample = original
    assert not queue, "sbx_fast's update drew the actor's noise an unexpected number of times"
    out = {"critic_loss": float(metrics["critic_loss"]), "ent_coef": float(metrics["ent_coef"])}
    if float(metrics["policy_update"]) > 0:
        out.update(actor_loss=float(metrics["actor_loss"]), ent_coef_loss=float(metrics["ent_coef_loss"]))
    return out


# ----------------------------------------------------------------------------- runs


HYPERPARAMETERS = dict(batch_size=BATCH_SIZE, learning_starts=1000, buffer_size=100_000, train_freq=1, gradient_steps=1)


def roundoff_masks(grads: dict[str, list[np.ndarray]], threshold: float) -> tuple[dict[str, np.ndarray], int]:
    """True where an element's gradient was at round-off level (zero included) in any recorded step (see the
    module docstring); and how many of those were exactly zero in sb3-contrib (dead units)."""
    masks, exact_zeros = {}, 0
    for name, steps in grads.items():
        mask = np.zeros(steps[0].shape, bool)
        zero = np.zeros(steps[0].shape, bool)
        for g in steps:
            rms = np.sqrt(np.mean(g**2))
            mask |= np.abs(g) <= threshold * rms
            zero |= g == 0
        masks[name] = mask
        exact_zeros += int(zero.sum())
    return masks, exact_zeros


def compare_masked(a: Flat, b: Flat, init: Flat, names: list[str], masks: dict[str, np.ndarray]) -> list[tuple]:
    """compare() of sb3_equivalence on the elements outside ``masks``; rows get the number of elements left out."""
    rows = []
    for n in names:
        keep = ~masks[n].reshape(b[n].shape) if n in masks else np.ones(b[n].shape, bool)
        sub = {k: {n: np.asarray(v[n]).reshape(b[n].shape)[keep]} for k, v in (("a", a), ("b", b), ("init", init))}
        ((_, rel, rel_delta),) = compare(sub["a"], sub["b"], sub["init"], [n])
        rows.append((n, rel, rel_delta, int((~keep).sum()), int(keep.size), not np.any(init[n])))
    return rows


def report(
    title: str, rows: list[tuple], losses_a: list[dict], losses_b: list[dict], args: argparse.Namespace, exact_zeros: int
) -> bool:
    print(f"\n== {title}")
    header = f"{'parameter (sb3-contrib name)':34s} {'rel err':>10s} {'rel err of change':>18s}"
    print(f"{header} {'round-off elements left out':>28s}")
    ok = True
    for n, rel, rel_delta, left_out, size, zero_init in rows:
        bad = rel > (args.tol_delta if zero_init else args.tol_param) or rel_delta > args.tol_delta
        ok &= not bad
        note = f"{left_out} of {size}" if left_out else ""
        print(f"{n:34s} {rel:10.2e} {rel_delta:18.2e} {note:>28s}{'   <-- MISMATCH' if bad else ''}")
    worst_loss = 0.0
    for step, (la, lb) in enumerate(zip(losses_a, losses_b, strict=True)):
        if set(la) != set(lb):
            print(f"update {step}: logged losses differ: {sorted(la)} vs {sorted(lb)}   <-- MISMATCH")
            ok = False
        for k in sorted(set(la) & set(lb)):
            rel = abs(la[k] - lb[k]) / max(abs(lb[k]), 1e-6)  # ent_coef_loss is exactly 0 at log_alpha = 0
            worst_loss = max(worst_loss, rel)
            bad = rel > args.tol_loss
            ok &= not bad
            print(f"update {step} {k:20s} {la[k]: .8e} vs {lb[k]: .8e}  rel {rel:.2e}{'   <-- MISMATCH' if bad else ''}")
    worst = max((r[1] for r in rows if not r[5]), default=0.0), max(r[2] for r in rows)
    left_out = sum(r[3] for r in rows)
    total = sum(r[4] for r in rows)
    print(
        f"worst: parameter {worst[0]:.2e} (tol {args.tol_param:g}), change {worst[1]:.2e} (tol {args.tol_delta:g}), "
        f"loss {worst_loss:.2e} (tol {args.tol_loss:g}); {left_out} of {total} elements left out as round-off "
        f"({exact_zeros} of them with a gradient of exactly 0 in sb3-contrib) -> {'OK' if ok else 'MISMATCH'}"
    )
    return ok


def run_tqc(args: argparse.Namespace) -> bool:
    import sb3_contrib
    from stable_baselines3.common.logger import configure

    import sbx_fast

    kwargs = dict(HYPERPARAMETERS, policy_kwargs=dict(net_arch=[256, 256]))
    ref = sb3_contrib.TQC("MlpPolicy", ENV_ID, seed=args.seed, device="cpu", **kwargs)
    ref.set_logger(configure(None, []))
    fast = sbx_fast.TQC("MlpPolicy", ENV_ID, seed=args.seed, **kwargs)
    layout = tqc_layout()
    nets = ("actor", "critic", "critic_target")
    init = sb3c_flat(ref, nets)
    load_into_sbx_fast(fast, init, layout)
    worst = max(r[1] for r in compare(sbx_fast_flat(fast, layout), init, init, list(layout)))
    print(f"\nTQC: weights copied into sbx_fast and read back: worst relative error {worst:.2e}")
    batches, noises = make_batches(args.updates, args.seed), make_noises(args.updates, args.seed)
    grads: dict[str, list[np.ndarray]] = {}
    ref_losses = [sb3c_update(ref, b, [z["pi"], z["next"]], grads) for b, z in zip(batches, noises, strict=True)]
    fast_losses = [sbx_fast_update(fast, b, z, k, by_role=False) for k, (b, z) in enumerate(zip(batches, noises, strict=True))]
    masks, exact_zeros = roundoff_masks(grads, args.roundoff)
    masks.update({n.replace("critic.", "critic_target.", 1): m for n, m in masks.items() if n.startswith("critic.")})
    rows = compare_masked(sbx_fast_flat(fast, layout), sb3c_flat(ref, nets), init, list(layout), masks)
    return report(f"TQC: sbx_fast vs sb3-contrib, {args.updates} update(s)", rows, fast_losses, ref_losses, args, exact_zeros)


def _fill_running_statistics(ref: Any, warmup: int, seed: int) -> None:
    """Training-mode forwards of sb3-contrib's actor and critic on other data (running statistics away from
    0 / 1), then every BatchRenorm step counter set past the warm-up."""
    import torch as th
    from sb3_contrib.common.torch_layers import BatchRenorm

    rng = np.random.default_rng(seed + 100)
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


def run_crossq(args: argparse.Namespace, renorm: bool) -> bool:
    import sb3_contrib
    from stable_baselines3.common.logger import configure

    import sbx_fast

    policy_kwargs: dict[str, Any] = {}
    if args.crossq_net_arch:
        policy_kwargs["net_arch"] = [int(n) for n in args.crossq_net_arch.split(",")]
    if args.adam_eps != 1e-8:
        import torch as th

        # The same torch optimizer spec for both (sbx_fast translates it to optax.adam(b1=0.5, b2=0.999, eps=...)).
        policy_kwargs.update(optimizer_class=th.optim.Adam, optimizer_kwargs=dict(betas=(0.5, 0.999), eps=args.adam_eps))
    kwargs = dict(HYPERPARAMETERS, policy_kwargs=policy_kwargs, policy_delay=args.crossq_policy_delay)
    ref = sb3_contrib.CrossQ("MlpPolicy", ENV_ID, seed=args.seed, device="cpu", **kwargs)
    ref.set_logger(configure(None, []))
    fast = sbx_fast.CrossQ("MlpPolicy", ENV_ID, seed=args.seed, **kwargs)
    pi_arch, qf_arch = fast._fns.actor.net_arch, fast._fns.critic.net_arch
    if renorm:
        _fill_running_statistics(ref, fast._fns.critic.warmup_steps, args.seed)
    layout = crossq_layout(len(pi_arch), len(qf_arch))
    nets = ("actor", "critic")
    init = sb3c_flat(ref, nets)
    load_into_sbx_fast(fast, init, layout)
    worst = max(r[1] for r in compare(sbx_fast_flat(fast, layout), init, init, list(layout)))
    regime = "renormalization regime (step counters past the warm-up)" if renorm else "warm-up regime"
    print(
        f"\nCrossQ (actor {list(pi_arch)}, critic {list(qf_arch)}, {regime}): weights and statistics copied into "
        f"sbx_fast and read back: worst relative error {worst:.2e}"
    )
    delay = ref.policy_delay
    batches, noises = make_batches(args.updates, args.seed), make_noises(args.updates, args.seed)
    grads: dict[str, list[np.ndarray]] = {}
    ref_losses, fast_losses = [], []
    for k, (b, z) in enumerate(zip(batches, noises, strict=True)):
        policy_step = (k + 1) % delay == 0
        ref_losses.append(sb3c_update(ref, b, [z["next"], z["pi"]] if policy_step else [z["next"]], grads))
        fast_losses.append(sbx_fast_update(fast, b, z, k, by_role=True))
    masks, exact_zeros = roundoff_masks(grads, args.roundoff)
    rows = compare_masked(sbx_fast_flat(fast, layout), sb3c_flat(ref, nets), init, list(layout), masks)
    title = f"CrossQ ({regime}): sbx_fast vs sb3-contrib, {args.updates} update(s), policy_delay {delay}"
    return report(title, rows, fast_losses, ref_losses, args, exact_zeros)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algos", default="tqc,crossq,crossq_renorm", help="subset of tqc,crossq,crossq_renorm")
    p.add_argument("--updates", type=int, default=1, help="updates to compare (default 1)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--crossq-policy-delay", type=int, default=1, help="CrossQ's policy_delay in both (default 1)")
    p.add_argument("--crossq-net-arch", default="", help="e.g. 256,256 (default: sb3-contrib's pi [256,256], qf [1024,1024]")
    p.add_argument(
        "--adam-eps",
        type=float,
        default=1e-4,
        help="CrossQ: Adam's epsilon in both (default 1e-4; 1e-8 is torch's, sb3-contrib's optimizer exactly)",
    )
    p.add_argument("--roundoff", type=float, default=1e-5, help="round-off gradient threshold, relative to the tensor's RMS")
    p.add_argument("--tol-param", type=float, default=1e-5)
    p.add_argument("--tol-delta", type=float, default=1e-2)
    p.add_argument("--tol-loss", type=float, default=1e-5)
    args = p.parse_args(argv)

    import torch as th

    th.set_num_threads(1)  # deterministic reductions
    ok = True
    for algo in args.algos.split(","):
        ok &= run_tqc(args) if algo == "tqc" else run_crossq(args, renorm=algo == "crossq_renorm")
    print("\nALL OK" if ok else "\nMISMATCH")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
