"""CrossQ (Bhatt et al., ICLR 2024, "CrossQ: Batch Normalization in Deep Reinforcement Learning for Greater
Sample Efficiency and Simplicity", https://openreview.net/forum?id=PczQtTsTIX).

SAC without target networks: the critics carry Batch Renormalization (:mod:`sbx_fast.nets.batch_renorm`) and
the current and next state-action pairs go through them in ONE forward pass, so that the normalization
statistics are those of the mixture of both distributions; the TD target is read off the next half of that
same pass (without gradient). Adam runs with beta1 = 0.5, the learning rate is 1e-3 and the actor and the
entropy coefficient are updated every third step.

The update follows sb3-contrib's ``CrossQ.train`` line by line, including which network runs in which mode:

1. next actions from the actor in evaluation mode (running statistics, not updated);
2. critics in training mode on [obs, next_obs] x [actions, next_actions]: batch statistics, running
   statistics updated once; loss 0.5 * sum_i mse(Q_i(s, a), r + (1 - d) * gamma * (min_i Q_i(s', a') - alpha log pi'));
   one Adam step;
3. on policy steps (every ``policy_delay``-th update): actions at obs from the actor in training mode (its
   statistics updated), the entropy coefficient's step on their log-probabilities, then the actor's step on
   mean(alpha * log pi - min_i Q_i(s, a_pi)) with the **updated** critics in evaluation mode. alpha is the
   value from the start of the step throughout.

Policy and critic-only steps are one compiled program (``lax.cond`` on the update counter), so a training
phase compiles once whatever its length and phase of the delay. ``predict`` runs the actor in evaluation mode.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import optax
from flax import struct

from sbx_fast.agents.sac import (
    SAC,
    SACFunctions,
    actor_loss_fn,
    critic_loss_fn,
    maybe_apply,
    policy_gradient_step,
    sample_actions,
    soft_td_target,
    temperature_update,
)
from sbx_fast.agents.state import Trainable, apply_gradients, create_trainable
from sbx_fast.common.buffers import ReplayBuffer, Transitions
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.noise import ActionNoise
from sbx_fast.common.preprocessing import action_dim
from sbx_fast.common.type_aliases import GymEnv, Schedule
from sbx_fast.nets.batch_renorm import BRNQEnsemble, BRNSquashedGaussianActor
from sbx_fast.nets.policies import OffPolicyNetSpec, parse_off_policy_kwargs


class CrossQState(struct.PyTreeNode):
    """Everything CrossQ learns: SAC's state without target critics, plus the BatchRenorm running statistics
    (flax "batch_stats": per layer mean, var and an int32 step counter; {} for a network without BatchRenorm)."""

    actor: Trainable
    actor_batch_stats: Any
    critic: Trainable
    critic_batch_stats: Any
    log_ent_coef: Trainable
    key: jax.Array
    n_updates: jax.Array


def _batch_stats(variables: Any) -> Any:
    return variables.get("batch_stats", {})


@dataclass(frozen=True)
class CrossQFunctions(SACFunctions):
    """CrossQ's init / act / update. ``actor`` and ``critic`` are BatchRenorm networks; ``config.tau`` and
    ``config.target_update_interval`` are unused (no target networks)."""

    def init(self, key: jax.Array, sample_obs: Any, n_actions: int) -> CrossQState:
        """Fresh parameters, running statistics and optimizer states.

        :param key: PRNG key.
        :param sample_obs: a batch of one observation (numpy), to shape the networks.
        :param n_actions: action dimension.
        :return: the state.
        """
        key, actor_key, critic_key = jax.random.split(key, 3)
        features = self.features(sample_obs)
        actor_vars = self.actor.init(actor_key, features)
        critic_vars = self.critic.init(critic_key, features, jnp.zeros((features.shape[0], n_actions)))
        log_ent_coef = jnp.asarray(self.init_log_ent_coef, jnp.float32)
        return CrossQState(
            actor=create_trainable({"params": actor_vars["params"]}, self.actor_tx),
            actor_batch_stats=_batch_stats(actor_vars),
            critic=create_trainable({"params": critic_vars["params"]}, self.critic_tx),
            critic_batch_stats=_batch_stats(critic_vars),
            log_ent_coef=create_trainable(log_ent_coef, self.ent_tx),
            key=key,
            n_updates=jnp.zeros((), jnp.int32),
        )

    def actor_variables(self, state: CrossQState) -> Any:
        """The actor's parameters and running statistics (what :meth:`act` needs).

        :param state: the state.
        :return: flax variables.
        """
        return {**state.actor.params, "batch_stats": state.actor_batch_stats}

    def critic_variables(self, state: CrossQState) -> Any:
        """The critics' parameters and running statistics.

        :param state: the state.
        :return: flax variables.
        """
        return {**state.critic.params, "batch_stats": state.critic_batch_stats}

    def update(self, state: CrossQState, batch: Transitions, key: jax.Array, learning_rate: jax.Array, step: jax.Array):
        """One gradient step in sb3-contrib's order: critics every step, then actor and alpha on policy steps.

        :param state: the current state.
        :param batch: a minibatch.
        :param key: PRNG key of the action samples.
        :param learning_rate: learning rate of all three optimizers (traced).
        :param step: index of this step within the training phase (unused: no target networks).
        :return: (new state, metrics dict of scalars; ``policy_update`` is 1 where the actor was updated).
        """
        del step
        cfg = self.config
        key_next, key_pi = jax.random.split(key)
        if self.sde is not None:
            key_next = key_pi  # gSDE: one exploration matrix per gradient step (sb3-contrib's reset_noise())
        obs = self.features(batch.observations)
        next_obs = self.features(batch.next_observations)
        batch_size = obs.shape[0]
        is_policy_step = (state.n_updates + 1) % cfg.policy_delay == 0
        ent_coef = jnp.exp(jax.lax.stop_gradient(state.log_ent_coef.params))

        # 1. Next actions from the actor in evaluation mode.
        next_actions, next_log_prob = self.policy_sample(self.actor.apply(self.actor_variables(state), next_obs), key_next)

        # 2. Critics, training mode, one joint pass over current and next pairs; the target is its second half.
        all_obs = jnp.concatenate([obs, next_obs], axis=0)
        all_actions = jnp.concatenate([batch.actions, next_actions], axis=0)

        def critic_objective(critic_params: Any) -> tuple[jax.Array, Any]:
            variables = {**critic_params, "batch_stats": state.critic_batch_stats}
            all_q, updates = self.critic.apply(variables, all_obs, all_actions, train=True, mutable=["batch_stats"])
            q_values, next_q = all_q[:, :batch_size], all_q[:, batch_size:]
            target = jax.lax.stop_gradient(
                soft_td_target(batch.rewards, batch.dones, batch.discounts, next_q, next_log_prob, ent_coef)
            )
            return critic_loss_fn(q_values, target), _batch_stats(updates)

        (critic_loss, critic_batch_stats), critic_grad = jax.value_and_grad(critic_objective, has_aux=True)(
            state.critic.params
        )
        critic = apply_gradients(state.critic, critic_grad, self.critic_tx, learning_rate)
        updated_critic = {**critic.params, "batch_stats": critic_batch_stats}

        # 3. Policy steps: actor in training mode, alpha's step, then the actor's through the critics in eval mode.
        def policy_step(operand: tuple[Trainable, Any, Trainable]) -> tuple[tuple[Trainable, Any, Trainable], tuple]:
            actor, actor_batch_stats, log_ent_coef = operand

            def apply_actor(actor_params: Any) -> tuple[tuple[jax.Array, ...], Any]:
                variables = {**actor_params, "batch_stats": actor_batch_stats}
                out, updates = self.actor.apply(variables, obs, train=True, mutable=["batch_stats"])
                return out, _batch_stats(updates)

            actions_pi, log_prob, actor_vjp, actor_batch_stats = sample_actions(
                apply_actor, actor.params, key_pi, has_aux=True, sample_fn=self.policy_sample
            )
            ent_loss = jnp.zeros(())
            if cfg.learn_ent_coef:
                log_ent_coef, ent_loss = temperature_update(
                    log_ent_coef, log_prob, cfg.target_entropy, self.ent_tx, learning_rate
                )

            def objective(actions: jax.Array, log_p: jax.Array) -> jax.Array:
                return actor_loss_fn(log_p, self.critic.apply(updated_critic, obs, actions), ent_coef)

            actor, actor_loss = policy_gradient_step(
                actor, actions_pi, log_prob, actor_vjp, objective, self.actor_tx, learning_rate
            )
            return (actor, actor_batch_stats, log_ent_coef), (actor_loss, ent_loss)

        operand = (state.actor, state.actor_batch_stats, state.log_ent_coef)
        (actor, actor_batch_stats, log_ent_coef), (actor_loss, ent_loss) = maybe_apply(
            is_policy_step, cfg.policy_delay, policy_step, operand, (jnp.zeros(()), jnp.zeros(()))
        )

        new_state = state.replace(
            actor=actor,
            actor_batch_stats=actor_batch_stats,
            critic=critic,
            critic_batch_stats=critic_batch_stats,
            log_ent_coef=log_ent_coef,
            n_updates=state.n_updates + 1,
        )
        metrics = {
            "actor_loss": actor_loss,
            "critic_loss": critic_loss,
            "ent_coef": ent_coef,
            "ent_coef_loss": ent_loss,
            "policy_update": is_policy_step.astype(jnp.float32),
        }
        return new_state, metrics


# ---------------------------------------------------------------------------------------------
# The SB3-shaped shell
# ---------------------------------------------------------------------------------------------

_BN_KEYS = ("batch_norm", "batch_norm_momentum", "batch_norm_eps", "renorm_warmup_steps", "actor_batch_norm")


def _is_adam(optimizer_class: Any) -> bool:
    if optimizer_class in (optax.adam, optax.adamw):
        return True
    return isinstance(optimizer_class, type) and optimizer_class.__name__ in ("Adam", "AdamW")


class CrossQ(SAC):
    """CrossQ: SAC with Batch Renormalization in the critics (and the actor), no target networks, and a joint
    forward pass of current and next states.

    Paper: https://openreview.net/forum?id=PczQtTsTIX. Same constructor, defaults and behaviour as
    ``sb3_contrib.CrossQ``: learning_rate 1e-3, policy_delay 3, Adam with beta1 = 0.5, critic [1024, 1024],
    actor [256, 256], BatchRenorm momentum 0.01 (sb3-contrib's convention: the weight of the new batch),
    epsilon 0.001 and 100 000 warm-up steps.

    :param policy: "MlpPolicy" or "MultiInputPolicy" (Dict observations).
    :param env: the environment: a gymnasium.Env, an env id (str), or a VecEnv.
    :param learning_rate: learning rate of all optimizers, a float or a schedule of progress_remaining.
    :param buffer_size: size of the replay buffer.
    :param learning_starts: how many env steps to collect (with random actions) before learning starts.
    :param batch_size: minibatch size of each gradient step (the critics see twice as many rows).
    :param gamma: discount factor.
    :param train_freq: update the model every ``train_freq`` steps; an int or ``(frequency, "step" | "episode")``.
    :param gradient_steps: gradient steps after each rollout; -1 means as many as env steps collected.
    :param action_noise: action noise for exploration (usually None).
    :param replay_buffer_class: replay buffer class (a subclass of sbx_fast's ReplayBuffer), or None.
    :param replay_buffer_kwargs: keyword arguments for the replay buffer.
    :param optimize_memory_usage: store each observation once in the buffer.
    :param n_steps: length of the n-step return (1: one-step targets).
    :param ent_coef: entropy coefficient: "auto", "auto_<init>" or a fixed float.
    :param target_entropy: target entropy when learning alpha; "auto" means -prod(action_space.shape).
    :param policy_delay: update the actor and the entropy coefficient every this many critic updates (default 3).
    :param use_sde: generalized State-Dependent Exploration (gSDE) instead of unstructured noise (see :class:`SAC`).
    :param sde_sample_freq: resample the gSDE exploration matrix every n steps (-1: only at the start of each rollout).
    :param use_sde_at_warmup: use gSDE instead of uniform random actions during warm-up.
    :param stats_window_size: number of episodes averaged for the rollout/* statistics.
    :param tensorboard_log: folder for tensorboard logs, or None.
    :param policy_kwargs: network options: those of SAC (net_arch default dict(pi=[256, 256], qf=[1024, 1024]);
        optimizer_kwargs default betas (0.5, 0.999) for Adam/AdamW) plus sb3-contrib's batch_norm (True),
        batch_norm_momentum (0.01), batch_norm_eps (0.001), renorm_warmup_steps (100 000), and
        actor_batch_norm (None: as batch_norm; False keeps BatchRenorm in the critics only).
    :param verbose: 0 no output, 1 info, 2 debug.
    :param seed: seed of the PRNG keys, the warm-up actions and the environment.
    :param device: accepted for compatibility; JAX runs on its default device.
    :param n_envs: number of worlds stepped together when ``env`` is a JAX env (a ``sbx_fast.envs.jax_env.JaxEnv``,
        trained by the device driver, :mod:`sbx_fast.agents.device`); None means 1. Only valid with a JAX env.
    :param _init_setup_model: build the networks at construction (False when loading).
    """

    policy_aliases: ClassVar[dict[str, str]] = {"MlpPolicy": "MlpPolicy", "MultiInputPolicy": "MultiInputPolicy"}
    algo_name: ClassVar[str] = "CrossQ"
    state: CrossQState

    def __init__(
        self,
        policy: str | type,
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 1e-3,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        ent_coef: str | float = "auto",
        target_entropy: str | float = "auto",
        policy_delay: int = 3,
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
            tau=1.0,  # no target networks (as sb3-contrib, which passes tau=1.0)
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            ent_coef=ent_coef,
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
        if _init_setup_model:
            self._setup_model()

    def _parse_policy_kwargs(self) -> OffPolicyNetSpec:
        kwargs = dict(self.policy_kwargs)
        if kwargs.get("net_arch") is None:
            kwargs["net_arch"] = {"pi": [256, 256], "qf": [1024, 1024]}
        spec = parse_off_policy_kwargs(kwargs, extra_keys=_BN_KEYS, use_sde=self.use_sde)
        if kwargs.get("optimizer_kwargs") is None and _is_adam(spec.optimizer_class):
            # sb3-contrib: beta1 = 0.5 as in the original CrossQ, unless the user passes optimizer_kwargs.
            torch_style = isinstance(spec.optimizer_class, type)
            spec = dataclasses.replace(spec, optimizer_kwargs={"betas": (0.5, 0.999)} if torch_style else {"b1": 0.5})
        return spec

    def _batch_renorm_options(self, spec: OffPolicyNetSpec) -> tuple[bool, bool, dict[str, Any]]:
        extra = spec.extra
        batch_norm = bool(extra.get("batch_norm", True))
        actor_batch_norm = extra.get("actor_batch_norm")
        actor_batch_norm = batch_norm if actor_batch_norm is None else bool(actor_batch_norm)
        momentum = float(extra.get("batch_norm_momentum", 0.01))
        eps = float(extra.get("batch_norm_eps", 0.001))
        warmup = extra.get("renorm_warmup_steps", 100_000)
        if not 0.0 < momentum <= 1.0:
            raise SbxFastInputError(f"policy_kwargs batch_norm_momentum must be in (0, 1], got {momentum!r}")
        if momentum > 0.5:
            warnings.warn(
                f"batch_norm_momentum={momentum} weighs each new batch by {momentum} (sb3-contrib's and PyTorch's convention, "
                "default 0.01); flax's and SBX's momentum 0.99 is batch_norm_momentum=0.01 here",
                stacklevel=3,
            )
        if not eps > 0.0:
            raise SbxFastInputError(f"policy_kwargs batch_norm_eps must be > 0, got {eps!r}")
        if not isinstance(warmup, int) or isinstance(warmup, bool) or warmup < 0:
            raise SbxFastInputError(f"policy_kwargs renorm_warmup_steps must be an int >= 0, got {warmup!r}")
        return batch_norm, actor_batch_norm, dict(momentum=1.0 - momentum, epsilon=eps, warmup_steps=warmup)

    def _build_functions(self, spec: OffPolicyNetSpec) -> CrossQFunctions:
        batch_norm, actor_batch_norm, brn = self._batch_renorm_options(spec)
        kwargs = self._function_kwargs(spec)
        n_actions = action_dim(self.action_space)
        kwargs["actor"] = BRNSquashedGaussianActor(
            spec.pi_arch,
            n_actions,
            spec.activation_fn,
            batch_norm=actor_batch_norm,
            dtype=spec.dtype,
            **brn,
            **spec.actor_sde_kwargs(),
        )
        kwargs["critic"] = BRNQEnsemble(
            spec.qf_arch, spec.n_critics, spec.activation_fn, batch_norm=batch_norm, dtype=spec.dtype, **brn
        )
        return CrossQFunctions(**kwargs)

    def _critic_params(self) -> Any:
        return self._fns.critic_variables(self.state)

    def learn(
        self,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 4,
        tb_log_name: str = "CrossQ",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> CrossQ:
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
