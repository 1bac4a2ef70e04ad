"""Truncated Quantile Critics (Kuznetsov et al. 2020, "Controlling Overestimation Bias with Truncated
Mixture of Continuous Distributional Quantile Critics", https://arxiv.org/abs/2005.04269).

SAC with distributional critics: each of the ``n_critics`` networks outputs ``n_quantiles`` quantiles of the
return. The target pools the target critics' quantiles at the next state and drops the
``top_quantiles_to_drop_per_net * n_critics`` largest (the truncation that controls overestimation); each
critic regresses all its quantiles onto all the kept target atoms with the quantile Huber loss; the actor
maximizes the mean over all quantiles of all critics. Everything else (order of the update, entropy
temperature, target networks) is SAC's, as in sb3-contrib's ``TQC.train``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from sbx_fast.agents.sac import SAC, SACFunctions
from sbx_fast.common.buffers import ReplayBuffer, Transitions
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.noise import ActionNoise
from sbx_fast.common.type_aliases import GymEnv, Schedule
from sbx_fast.nets.mlp import QEnsemble
from sbx_fast.nets.policies import OffPolicyNetSpec, parse_off_policy_kwargs

# ---------------------------------------------------------------------------------------------
# The math
# ---------------------------------------------------------------------------------------------


def truncated_quantile_target(
    rewards: jax.Array,
    dones: jax.Array,
    discounts: jax.Array,
    next_quantiles: jax.Array,
    next_log_prob: jax.Array,
    ent_coef: jax.Array,
    n_target_quantiles: int,
) -> tuple[jax.Array, jax.Array]:
    """The pooled target atoms r + (1 - done) * discount * (z - alpha * log pi(a'|s')) over all target critics'
    quantiles z at (s', a'), and which of them survive the truncation: the ``n_target_quantiles`` smallest z.

    sb3-contrib sorts the pooled atoms and keeps the first ``n_target_quantiles``. The loss is a mean over the
    kept atoms, so their order does not matter: here a mask marks them instead, found with ``top_k`` of the few
    largest (an XLA sort of 256 x 50 atoms costs ~10x more on a CPU). Exactly ``n_target_quantiles`` atoms per
    sample are kept; among tied values which copy is dropped does not change the loss.

    :param rewards: shape (batch,).
    :param dones: 1 for terminations only, shape (batch,).
    :param discounts: gamma (or gamma^k for n-step returns), shape (batch,).
    :param next_quantiles: target critics' quantiles, shape (n_critics, batch, n_quantiles).
    :param next_log_prob: log pi of the next actions, shape (batch,).
    :param ent_coef: alpha.
    :param n_target_quantiles: how many of the n_critics * n_quantiles pooled atoms are kept (static).
    :return: (atoms, shape (batch, n_critics * n_quantiles); keep, 1.0 for the kept atoms and 0.0 for the dropped).
    """
    n_critics, batch, n_quantiles = next_quantiles.shape
    pooled = jnp.transpose(next_quantiles, (1, 0, 2)).reshape(batch, n_critics * n_quantiles)
    n_drop = n_critics * n_quantiles - n_target_quantiles
    if n_drop > 0:
        _, dropped = jax.lax.top_k(pooled, n_drop)
        keep = 1.0 - jnp.sum(jax.nn.one_hot(dropped, pooled.shape[-1], dtype=pooled.dtype), axis=1)
    else:
        keep = jnp.ones_like(pooled)
    atoms = rewards[:, None] + ((1.0 - dones) * discounts)[:, None] * (pooled - ent_coef * next_log_prob[:, None])
    return atoms, keep


def _quantile_huber_sums(
    quantiles: jax.Array, target: jax.Array, keep: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """The loss and its slopes, summed over the pairs in one pass over every (critic, sample, quantile, atom).

    With delta = target - quantile and weight = |tau - 1[delta < 0]| (0 for dropped atoms):
    the loss sum(weight * huber(delta)) / count, and the derivative of the summed loss by each quantile,
    -sum over atoms of weight * clip(delta, -1, 1) (d huber / d delta = clip(delta, -1, 1); the weight's indicator
    has no gradient, as sb3-contrib detaches it), and by each target atom (the same sum over critics and quantiles,
    with the opposite sign).

    :return: (loss, d sum / d quantiles, d sum / d target, count: the number of pairs averaged over).
    """
    n_critics, _, n_quantiles = quantiles.shape
    tau = (jnp.arange(n_quantiles, dtype=quantiles.dtype) + 0.5) / n_quantiles
    # The atoms lead (n_target, n_critics, batch, n_quantiles), so that the sums over them run over the major
    # axis: contiguous, vectorized rows of n_critics * batch * n_quantiles (a sum over a minor axis of ~50 is not).
    delta = target.T[:, None, :, None] - quantiles[None]
    weight = jnp.where(delta < 0, 1.0 - tau, tau) * keep.T[:, None, :, None]
    abs_delta = jnp.abs(delta)
    huber = jnp.where(abs_delta > 1.0, abs_delta - 0.5, 0.5 * delta * delta)
    slope = weight * jnp.clip(delta, -1.0, 1.0)
    count = n_critics * n_quantiles * jnp.sum(keep)
    # Both sums over the atoms in one variadic reduce: one loop over the pairs with the elementwise math fused
    # into it. (Two jnp.sum calls go to XLA:CPU's library reductions, which take materialized inputs: three
    # (n_target, n_critics, batch, n_quantiles) arrays written and read back each step.) The target's sum is
    # dropped unused in training.
    loss_terms, slope_sum = jax.lax.reduce(
        (weight * huber, slope), (jnp.zeros((), delta.dtype),) * 2, lambda a, b: (a[0] + b[0], a[1] + b[1]), (0,)
    )
    return jnp.sum(loss_terms) / count, -slope_sum, jnp.sum(slope, axis=(1, 3)).T, count


@jax.custom_vjp
def _quantile_huber(quantiles: jax.Array, target: jax.Array, keep: jax.Array) -> jax.Array:
    return _quantile_huber_sums(quantiles, target, keep)[0]


def _quantile_huber_fwd(quantiles: jax.Array, target: jax.Array, keep: jax.Array) -> tuple[jax.Array, tuple]:
    # The slopes come out of the forward pass's own loop over the pairs: XLA's autodiff of the forward would
    # materialize the pairwise intermediates (~5x slower on a CPU), and a backward pass that recomputes delta
    # and weight is a second loop. Layout, variadic reduce and this fusion: TQC's gradient steps/s at UTD 20 on
    # this CPU 164 -> 185 -> 190 (in-process A/B); vs SBX 1.05x -> 1.14x at UTD 20, 1.12x -> 1.26x at UTD 1.
    loss, d_quantiles, d_target, count = _quantile_huber_sums(quantiles, target, keep)
    return loss, (d_quantiles / count, d_target / count, keep)


def _quantile_huber_bwd(residuals: tuple, g: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    d_quantiles, d_target, keep = residuals
    return d_quantiles * g, d_target * g, jnp.zeros_like(keep)


_quantile_huber.defvjp(_quantile_huber_fwd, _quantile_huber_bwd)


def quantile_huber_loss(quantiles: jax.Array, target: jax.Array, keep: jax.Array | None = None) -> jax.Array:
    """The quantile regression loss with a Huber kappa of 1, averaged (not summed) over the quantiles, as
    sb3-contrib's ``quantile_huber_loss(..., sum_over_quantiles=False)``:

    mean over (critic i, sample b, quantile j, kept target atom k) of
    |tau_j - 1[delta < 0]| * huber(delta), with delta = target_bk - quantile_ibj and tau_j = (j + 0.5) / n_quantiles.

    :param quantiles: the critics' quantiles at (s, a), shape (n_critics, batch, n_quantiles).
    :param target: target atoms, shape (batch, n_target).
    :param keep: 1.0 for the atoms that count, 0.0 for truncated ones, shape (batch, n_target); None: all count.
    :return: the scalar loss.
    """
    return _quantile_huber(quantiles, target, jnp.ones_like(target) if keep is None else keep)


def tqc_actor_loss(log_prob: jax.Array, quantiles: jax.Array, ent_coef: jax.Array) -> jax.Array:
    """mean(alpha * log pi(a|s) - mean over critics and quantiles of Z(s, a)).

    :param log_prob: shape (batch,).
    :param quantiles: the critics' quantiles at (s, a ~ pi), shape (n_critics, batch, n_quantiles).
    :param ent_coef: alpha.
    :return: the scalar loss.
    """
    return jnp.mean(ent_coef * log_prob - jnp.mean(quantiles, axis=(0, 2)))


@dataclass(frozen=True)
class TQCFunctions(SACFunctions):
    """SAC's functions with quantile critics (``critic`` outputs (n_critics, batch, n_quantiles)).

    :param n_target_quantiles: number of pooled target atoms kept after truncation.
    """

    n_target_quantiles: int = 46

    def td_target(self, batch: Transitions, next_q: jax.Array, next_log_prob: jax.Array, ent_coef: jax.Array) -> Any:
        """The pooled quantile target atoms and the mask of those kept by the truncation."""
        return truncated_quantile_target(
            batch.rewards, batch.dones, batch.discounts, next_q, next_log_prob, ent_coef, self.n_target_quantiles
        )

    def critic_loss(self, q_values: jax.Array, target: Any) -> jax.Array:
        """Quantile Huber loss of every critic's quantiles against the kept target atoms."""
        atoms, keep = target
        return quantile_huber_loss(q_values, atoms, keep)

    def actor_loss(self, log_prob: jax.Array, q_values: jax.Array, ent_coef: jax.Array) -> jax.Array:
        """alpha * log pi minus the mean of all quantiles of all critics."""
        return tqc_actor_loss(log_prob, q_values, ent_coef)


# ---------------------------------------------------------------------------------------------
# The SB3-shaped shell
# ---------------------------------------------------------------------------------------------


class TQC(SAC):
    """Truncated Quantile Critics (TQC): SAC with distributional critics whose largest target quantiles are dropped.

    Paper: https://arxiv.org/abs/2005.04269. Same constructor, defaults and behaviour as
    ``sb3_contrib.TQC`` (plus ``policy_delay``, as in SBX's TQC); the update is one compiled JAX function.

    :param policy: "MlpPolicy" or "MultiInputPolicy" (Dict observations).
    :param env: the environment: a gymnasium.Env, an env id (str), or a VecEnv.
    :param learning_rate: learning rate of all optimizers, a float or a schedule of progress_remaining.
    :param buffer_size: size of the replay buffer.
    :param learning_starts: how many env steps to collect (with random actions) before learning starts.
    :param batch_size: minibatch size of each gradient step.
    :param tau: soft update coefficient of the target networks.
    :param gamma: discount factor.
    :param train_freq: update the model every ``train_freq`` steps; an int or ``(frequency, "step" | "episode")``.
    :param gradient_steps: gradient steps after each rollout; -1 means as many as env steps collected.
    :param action_noise: action noise for exploration (usually None).
    :param replay_buffer_class: replay buffer class (a subclass of sbx_fast's ReplayBuffer), or None.
    :param replay_buffer_kwargs: keyword arguments for the replay buffer.
    :param optimize_memory_usage: store each observation once in the buffer.
    :param n_steps: length of the n-step return (1: one-step targets).
    :param ent_coef: entropy coefficient: "auto", "auto_<init>" or a fixed float.
    :param target_update_interval: update the target networks every this many gradient steps.
    :param target_entropy: target entropy when learning alpha; "auto" means -prod(action_space.shape).
    :param top_quantiles_to_drop_per_net: how many of the largest target quantiles to drop per critic
        (``top_quantiles_to_drop_per_net * n_critics`` of the pooled ``n_quantiles * n_critics``).
    :param policy_delay: update the actor and the entropy coefficient every this many critic updates (default 1).
    :param use_sde: generalized State-Dependent Exploration (gSDE) instead of unstructured noise (see :class:`SAC`).
    :param sde_sample_freq: resample the gSDE exploration matrix every n steps (-1: only at the start of each rollout).
    :param use_sde_at_warmup: use gSDE instead of uniform random actions during warm-up.
    :param stats_window_size: number of episodes averaged for the rollout/* statistics.
    :param tensorboard_log: folder for tensorboard logs, or None.
    :param policy_kwargs: network options: those of SAC plus n_quantiles (25, quantiles per critic) and
        n_critics (2).
    :param verbose: 0 no output, 1 info, 2 debug.
    :param seed: seed of the PRNG keys, the warm-up actions and the environment.
    :param device: accepted for compatibility; JAX runs on its default device.
    :param n_envs: number of worlds stepped together when ``env`` is a JAX env (a ``sbx_fast.envs.jax_env.JaxEnv``,
        trained by the device driver, :mod:`sbx_fast.agents.device`); None means 1. Only valid with a JAX env.
    :param _init_setup_model: build the networks at construction (False when loading).
    """

    algo_name: ClassVar[str] = "TQC"

    def __init__(
        self,
        policy: str | type,
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        ent_coef: str | float = "auto",
        target_update_interval: int = 1,
        target_entropy: str | float = "auto",
        top_quantiles_to_drop_per_net: int = 2,
        policy_delay: int = 1,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        use_sde_at_warmup: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: str = "auto",
        n_envs: int | None = None,
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            ent_coef=ent_coef,
            target_update_interval=target_update_interval,
            target_entropy=target_entropy,
            policy_delay=policy_delay,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            use_sde_at_warmup=use_sde_at_warmup,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            n_envs=n_envs,
            _init_setup_model=False,
        )
        self.top_quantiles_to_drop_per_net = top_quantiles_to_drop_per_net
        if _init_setup_model:
            self._setup_model()

    def _parse_policy_kwargs(self) -> OffPolicyNetSpec:
        return parse_off_policy_kwargs(self.policy_kwargs, extra_keys=("n_quantiles",), use_sde=self.use_sde)

    def _build_functions(self, spec: OffPolicyNetSpec) -> TQCFunctions:
        n_quantiles = spec.extra.get("n_quantiles", 25)
        if not isinstance(n_quantiles, (int, np.integer)) or isinstance(n_quantiles, bool) or n_quantiles < 1:
            raise SbxFastInputError(f"policy_kwargs n_quantiles must be an int >= 1, got {n_quantiles!r}")
        drop = self.top_quantiles_to_drop_per_net
        if not isinstance(drop, (int, np.integer)) or isinstance(drop, bool) or not 0 <= drop < n_quantiles:
            raise SbxFastInputError(
                f"top_quantiles_to_drop_per_net must be an int in [0, n_quantiles) = [0, {n_quantiles}), got {drop!r}: "
                "at least one target quantile per critic must remain"
            )
        kwargs = self._function_kwargs(spec)
        kwargs["critic"] = QEnsemble(
            spec.qf_arch, spec.n_critics, spec.activation_fn, dtype=spec.dtype, n_outputs=int(n_quantiles)
        )
        return TQCFunctions(**kwargs, n_target_quantiles=int((n_quantiles - drop) * spec.n_critics))

    def learn(
        self,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 4,
        tb_log_name: str = "TQC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> TQC:
        """Train the model (see :meth:`OffPolicyAlgorithm.learn`).

        :param total_timesteps: number of env steps to train for.
        :param callback: a callback, a list of callbacks, or a function(locals, globals) -> bool.
        :param log_interval: dump the logs every this many episodes.
        :param tb_log_name: name of the tensorboard run.
        :param reset_num_timesteps: restart the timestep count (False continues it).
        :param progress_bar: show a progress bar (tqdm and rich).
        :return: the trained model.
        """
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
