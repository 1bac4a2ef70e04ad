"""Proximal Policy Optimization (Schulman et al. 2017, https://arxiv.org/abs/1707.06347), clip version.

Same constructor, defaults and behaviour as ``stable_baselines3.PPO``; the math lives in pure functions
(:mod:`sbx_fast.agents.ppo.core`) that any driver can call. Their API, for a driver other than the host
driver below (``fns = model._fns``, a :class:`PPOFunctions`; all arguments are arrays or pytrees):

- ``state = fns.init(key, sample_obs)``: a :class:`PPOState` (``policy``: params + optimizer state; ``key``).
- ``fns.act(state.policy.params, obs, key, deterministic) -> actions`` (Box: unclipped Gaussian sample or mean).
- ``fns.act_value_log_prob(params, obs, key) -> (actions, values, log_probs)``: one collection step (SB3's
  ``policy.forward``).
- ``fns.value(params, obs) -> values``; ``fns.evaluate_actions(params, obs, actions) -> (values, log_prob, entropy)``.
- ``compute_gae(rewards, values, episode_starts, last_values, last_dones, gamma, gae_lambda) -> (advantages, returns)``
  over (T, n_envs) arrays; ``bootstrap_timeouts(rewards, timeouts, timeout_values, gamma)`` adds SB3's
  gamma * V(terminal obs) to truncated steps first.
- ``batch = fns.make_batch(obs, actions, rewards, episode_starts, values, log_probs, last_values, last_dones)``:
  GAE, then the flat :class:`PPOBatch`.
- ``state, metrics = fns.train_epochs(state, batch, hp)``: all n_epochs x minibatches (``lax.scan``, permutations
  from ``state.key``, SB3's truncated last minibatch and target_kl early stop); ``hp`` is a :class:`PPOHyperparams`
  of traced scalars (learning rate, clip ranges, coefficients, target_kl = inf for none).
- ``state, metrics = fns.train_on_rollout(state, rollout, last_obs, last_dones, hp)``: the host driver's update
  from a :class:`~sbx_fast.common.rollout_buffer.RolloutData` (values and log-probabilities recomputed with the
  collecting parameters, time-outs bootstrapped, GAE, epochs, explained variance) in one call.
- ``fns.update(policy, minibatch, mask, hp) -> (policy, metrics, stopped)``: one minibatch step;
  ``fns.loss(params, minibatch, mask, hp)``: its loss.
"""

from __future__ import annotations

import warnings
from typing import Any, ClassVar

import numpy as np

from sbx_fast.agents.ppo.core import PPOBatch, PPOConfig, PPOFunctions, PPOHyperparams, PPOState
from sbx_fast.agents.ppo.losses import bootstrap_timeouts, compute_gae, make_ppo_optimizer
from sbx_fast.common.errors import SbxFastInputError, check, is_int
from sbx_fast.common.host_transfer import compute_platform
from sbx_fast.common.on_policy_algorithm import OnPolicyAlgorithm
from sbx_fast.common.signature import extends, keep_arguments
from sbx_fast.common.type_aliases import Schedule
from sbx_fast.common.utils import as_schedule, check_schedule
from sbx_fast.drivers.train_log import record_train_metrics
from sbx_fast.nets.actor_critic import build_actor_critic, parse_on_policy_kwargs

__all__ = ["PPO", "PPOBatch", "PPOFunctions", "PPOHyperparams", "PPOState", "bootstrap_timeouts", "compute_gae"]


def actor_critic_functions(model: OnPolicyAlgorithm, functions: type, config: Any) -> Any:
    """The functions of PPO or A2C (``functions(..., config, ...)``) on the network, the action distribution and the
    optimizer that ``model.policy_kwargs`` describes.

    :param model: the PPO or A2C model.
    :param functions: :class:`PPOFunctions` or A2C's.
    :param config: their static configuration.
    :return: the functions.
    """
    spec = parse_on_policy_kwargs(model.policy_kwargs)
    network, dist, gsde_config = build_actor_critic(spec, model.observation_space, model.action_space, model.use_sde)
    tx = make_ppo_optimizer(spec.optimizer_class, spec.optimizer_kwargs, model.lr_schedule(1.0), float(model.max_grad_norm))
    return functions(model.observation_space, spec.normalize_images, network, dist, tx, config, gsde_config)


class PPO(OnPolicyAlgorithm):
    """Proximal Policy Optimization (PPO), clip version.

    Paper: https://arxiv.org/abs/1707.06347. Code borrowed from Stable-Baselines3's PPO (the contract)
    with the update compiled by JAX: all epochs and minibatches of one update run in a single call.

    :param policy: "MlpPolicy" (Box, Discrete, MultiDiscrete, MultiBinary observations) or
        "MultiInputPolicy" (Dict observations).
    :param env: the environment: a gymnasium.Env, an env id (str), or a VecEnv (ours or SB3's).
    :param learning_rate: learning rate, a float or a schedule of progress_remaining (1 at the start, 0 at the end).
    :param n_steps: steps to run in each environment per update (the rollout buffer holds n_steps * n_envs).
    :param batch_size: minibatch size.
    :param n_epochs: passes over the rollout buffer per update.
    :param gamma: discount factor.
    :param gae_lambda: bias-variance trade-off of Generalized Advantage Estimation.
    :param clip_range: clipping parameter of the policy ratio, a float or a schedule of progress_remaining.
    :param clip_range_vf: clipping parameter of the value function (a float or a schedule), or None for no
        clipping. It depends on the reward scaling, unlike clip_range.
    :param normalize_advantage: normalize the advantages within each minibatch.
    :param ent_coef: entropy coefficient of the loss.
    :param vf_coef: value function coefficient of the loss.
    :param max_grad_norm: maximum global norm of the gradient (clipping).
    :param use_sde: generalized State-Dependent Exploration instead of action noise.
    :param sde_sample_freq: sample a new gSDE noise matrix every n steps (-1: only at the start of each rollout).
    :param rollout_buffer_class: rollout buffer class (sbx_fast's RolloutBuffer or a subclass); chosen from the
        observation space if None.
    :param rollout_buffer_kwargs: keyword arguments for the rollout buffer.
    :param target_kl: limit of the KL divergence between updates: an epoch loop stops (SB3's early stop) once a
        minibatch's approx_kl exceeds 1.5 * target_kl; None for no limit (the update then has no early stop
        compiled in; setting ``model.target_kl`` later rebuilds it with one).
    :param stats_window_size: number of episodes averaged for the rollout/* statistics.
    :param tensorboard_log: folder for tensorboard logs (needs tensorboardX), or None.
    :param policy_kwargs: network options: net_arch (list, or dict(pi=..., vf=...)), activation_fn (default tanh),
        ortho_init, log_std_init, optimizer_class, optimizer_kwargs (default Adam with eps=1e-5),
        normalize_images, dtype, and gSDE's full_std, use_expln.
    :param verbose: 0 no output, 1 info (training logs), 2 debug.
    :param seed: seed of the PRNG keys and the environment.
    :param device: accepted for compatibility; JAX runs on its default device (set JAX_PLATFORMS to choose).
    :param n_envs: number of worlds stepped together when ``env`` is a JAX env (a ``sbx_fast.envs.jax_env.JaxEnv``,
        trained by the device driver, :mod:`sbx_fast.drivers.device_on_policy`); None means 1. Only valid with a JAX env.
    :param _init_setup_model: build the networks at construction (False when loading).
    """

    algo_name: ClassVar[str] = "PPO"
    state: PPOState

    @extends(OnPolicyAlgorithm.__init__, hide=OnPolicyAlgorithm.internal_arguments)
    def __init__(
        self,
        *,
        learning_rate: float | Schedule = 3e-4,
        batch_size: int = 64,
        n_epochs: int = 10,
        clip_range: float | Schedule = 0.2,
        clip_range_vf: float | Schedule | None = None,
        normalize_advantage: bool = True,
        target_kl: float | None = None,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        arguments = dict(locals())
        super().__init__(learning_rate=learning_rate, supported_action_spaces=self.actor_critic_spaces, **kwargs)
        keep_arguments(self, arguments, "learning_rate")
        if self.env is not None:  # loading checks nothing: the saved model passed these checks
            self._check_hyperparameters()
        if _init_setup_model:
            self._setup_model()

    def _check_hyperparameters(self) -> None:
        super()._check_hyperparameters()
        check(is_int(self.batch_size) and self.batch_size >= 1, f"batch_size must be an int >= 1, got {self.batch_size!r}")
        check(is_int(self.n_epochs) and self.n_epochs >= 1, f"n_epochs must be an int >= 1, got {self.n_epochs!r}")
        if self.target_kl is not None:
            check(float(self.target_kl) > 0, f"target_kl must be > 0 or None, got {self.target_kl!r}")
        # Sanity check, otherwise advantage normalization gives noisy gradients and NaN (SB3 issue #440).
        if self.normalize_advantage:
            check(
                self.batch_size > 1,
                "`batch_size` must be greater than 1 with normalize_advantage=True. "
                "See https://github.com/DLR-RM/stable-baselines3/issues/440",
            )
        buffer_size = self.n_envs * self.n_steps
        check(
            buffer_size > 1 or not self.normalize_advantage,
            f"`n_steps * n_envs` must be greater than 1. Currently n_steps={self.n_steps} and n_envs={self.n_envs}",
        )
        untruncated_batches = buffer_size // self.batch_size
        if buffer_size % self.batch_size > 0:
            warnings.warn(
                f"You have specified a mini-batch size of {self.batch_size},"
                f" but because the `RolloutBuffer` is of size `n_steps * n_envs = {buffer_size}`,"
                f" after every {untruncated_batches} untruncated mini-batches,"
                f" there will be a truncated mini-batch of size {buffer_size % self.batch_size}\n"
                f"We recommend using a `batch_size` that is a factor of `n_steps * n_envs`.\n"
                f"Info: (n_steps={self.n_steps} and n_envs={self.n_envs})",
                stacklevel=3,
            )
        if self.clip_range_vf is not None and isinstance(self.clip_range_vf, (float, int)):
            check(self.clip_range_vf > 0, "`clip_range_vf` must be positive, pass `None` to deactivate vf clipping")

    # -- setup -----------------------------------------------------------------------------------
    def _setup_model(self) -> None:
        self.clip_range = as_schedule(self.clip_range, "clip_range")
        check_schedule(self.clip_range, "clip_range", strictly_positive=True)
        if self.clip_range_vf is not None:
            self.clip_range_vf = as_schedule(self.clip_range_vf, "clip_range_vf")
            check_schedule(self.clip_range_vf, "clip_range_vf", strictly_positive=True)
        super()._setup_model()

    def _build_functions(self) -> PPOFunctions:
        config = PPOConfig(
            n_epochs=int(self.n_epochs),
            batch_size=int(self.batch_size),
            gamma=float(self.gamma),
            gae_lambda=float(self.gae_lambda),
            normalize_advantage=bool(self.normalize_advantage),
            clip_vf=self.clip_range_vf is not None,
            early_stop=self.target_kl is not None,
            branch_early_stop=compute_platform() == "cpu",
        )
        return actor_critic_functions(self, PPOFunctions, config)

    # -- training --------------------------------------------------------------------------------
    def _hyperparams(self) -> PPOHyperparams:
        if (self.target_kl is not None) != self._fns.config.early_stop:
            # target_kl was set or cleared after the programs were built: rebuild them with (or without) the early stop.
            self._fns = self._build_functions()
            self._compile()
        progress = self._current_progress_remaining
        clip_vf = self.clip_range_vf(progress) if self.clip_range_vf is not None else 0.0
        target_kl = np.inf if self.target_kl is None else float(self.target_kl)
        return PPOHyperparams(
            *(
                np.float32(v)
                for v in (
                    self.lr_schedule(progress),
                    self.clip_range(progress),
                    clip_vf,
                    self.ent_coef,
                    self.vf_coef,
                    target_kl,
                )
            )
        )

    def _record_update(self, hp: PPOHyperparams, metrics: dict[str, Any]) -> None:
        """Count and log one update as SB3's ``PPO.train`` does (the host driver and the device driver).

        :param hp: the update's hyperparameters.
        :param metrics: its metrics (host or device arrays; ``n_epochs_run`` read only with a target_kl).
        """
        self.logger.record("train/learning_rate", float(hp.learning_rate))
        if self.target_kl is None:
            epochs_run = self.n_epochs  # known on the host: no device sync
        else:
            epochs_run = int(metrics["n_epochs_run"])
            if epochs_run < self.n_epochs and self.verbose >= 1:
                print(f"Early stopping at step {epochs_run - 1} due to reaching max kl: {float(metrics['approx_kl']):.2f}")
        self._n_updates += epochs_run
        record_train_metrics(self.logger, self._fns.metrics, metrics)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", float(hp.clip_range))
        if self.clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", float(hp.clip_range_vf))

    def _check_n_envs(self, n_envs: int) -> None:
        super()._check_n_envs(n_envs)
        if n_envs * self.n_steps <= 1 and self.normalize_advantage:
            raise SbxFastInputError(
                f"`n_steps * n_envs` must be greater than 1. Currently n_steps={self.n_steps} and n_envs={n_envs}"
            )
