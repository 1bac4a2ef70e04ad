"""Advantage Actor Critic (Mnih et al. 2016, https://arxiv.org/abs/1602.01783), synchronous version.

Same constructor, defaults and behaviour as ``stable_baselines3.A2C``; the math lives in pure functions
(:mod:`sbx_fast.agents.a2c.core`), PPO's with A2C's update, so the drivers run it as they run PPO. Their API
(``fns = model._fns``, an :class:`~sbx_fast.agents.a2c.core.A2CFunctions`) is PPO's (see
:mod:`sbx_fast.agents.ppo.model`), except:

- ``state, metrics = fns.train_epochs(state, batch, hp)``: ONE gradient step on the whole flat rollout (no
  minibatches, epochs or clipping); ``hp`` is an :class:`~sbx_fast.agents.a2c.core.A2CHyperparams` of traced
  scalars (learning rate, ent_coef, vf_coef).
- ``fns.loss(params, batch, mask, hp)``: policy_loss + ent_coef * entropy_loss + vf_coef * value_loss.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import optax

from sbx_fast.agents.a2c.core import A2CConfig, A2CFunctions, A2CHyperparams, A2CState, torch_rmsprop_kwargs
from sbx_fast.agents.ppo.model import actor_critic_functions
from sbx_fast.common.on_policy_algorithm import OnPolicyAlgorithm
from sbx_fast.common.signature import extends
from sbx_fast.common.type_aliases import Schedule
from sbx_fast.drivers.train_log import record_train_metrics

__all__ = ["A2C"]


class A2C(OnPolicyAlgorithm):
    """Advantage Actor Critic (A2C).

    Paper: https://arxiv.org/abs/1602.01783. Code borrowed from Stable-Baselines3's A2C (the contract) with the
    update compiled by JAX: time-out bootstrap, GAE and the gradient step of one rollout run in a single call.

    :param policy: "MlpPolicy" (Box, Discrete, MultiDiscrete, MultiBinary observations) or
        "MultiInputPolicy" (Dict observations).
    :param env: the environment: a gymnasium.Env, an env id (str), or a VecEnv (ours or SB3's).
    :param learning_rate: learning rate, a float or a schedule of progress_remaining (1 at the start, 0 at the end).
    :param n_steps: steps to run in each environment per update (the update's batch is n_steps * n_envs).
    :param gamma: discount factor.
    :param gae_lambda: bias-variance trade-off of Generalized Advantage Estimation; 1 gives the classic advantage
        (n-step returns minus values).
    :param ent_coef: entropy coefficient of the loss.
    :param vf_coef: value function coefficient of the loss.
    :param max_grad_norm: maximum global norm of the gradient (clipping).
    :param rms_prop_eps: RMSprop's epsilon, added to the root of the squared-gradient average (stabilizes the
        denominator of the update).
    :param use_rms_prop: RMSprop (the original A2C's optimizer, as PyTorch's ``RMSprop(alpha=0.99,
        eps=rms_prop_eps)``) instead of Adam; ignored when ``policy_kwargs`` names an ``optimizer_class``.
    :param use_sde: generalized State-Dependent Exploration (gSDE, Box actions) instead of action noise.
    :param sde_sample_freq: sample a new gSDE noise matrix every n steps (-1: only at the start of each rollout).
    :param rollout_buffer_class: rollout buffer class (sbx_fast's RolloutBuffer or a subclass); chosen from the
        observation space if None.
    :param rollout_buffer_kwargs: keyword arguments for the rollout buffer.
    :param normalize_advantage: normalize the advantages over the rollout (not in the original A2C).
    :param stats_window_size: number of episodes averaged for the rollout/* statistics.
    :param tensorboard_log: folder for tensorboard logs (needs tensorboardX), or None.
    :param policy_kwargs: network options: net_arch (list, or dict(pi=..., vf=...)), activation_fn (default tanh),
        ortho_init, log_std_init, optimizer_class, optimizer_kwargs (an optax factory and its arguments, or a
        PyTorch optimizer class and its arguments), normalize_images, dtype, and gSDE's full_std, use_expln.
    :param verbose: 0 no output, 1 info (training logs), 2 debug.
    :param seed: seed of the PRNG keys and the environment.
    :param device: accepted for compatibility; JAX runs on its default device (set JAX_PLATFORMS to choose).
    :param n_envs: number of worlds stepped together when ``env`` is a JAX env (a ``sbx_fast.envs.jax_env.JaxEnv``,
        trained by the device driver, :mod:`sbx_fast.drivers.device_on_policy`); None means 1. Only valid with a JAX env.
    :param _init_setup_model: build the networks at construction (False when loading).
    """

    algo_name: ClassVar[str] = "A2C"
    default_log_interval: ClassVar[int] = 100  # SB3's A2C.learn
    state: A2CState

    @extends(OnPolicyAlgorithm.__init__, hide=OnPolicyAlgorithm.internal_arguments)
    def __init__(
        self,
        *,
        learning_rate: float | Schedule = 7e-4,
        n_steps: int = 5,
        gae_lambda: float = 1.0,
        rms_prop_eps: float = 1e-5,
        use_rms_prop: bool = True,
        normalize_advantage: bool = False,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            learning_rate=learning_rate,
            n_steps=n_steps,
            gae_lambda=gae_lambda,
            supported_action_spaces=self.actor_critic_spaces,
            **kwargs,
        )
        self.normalize_advantage = normalize_advantage
        # As SB3: RMSprop (the original implementation) unless the policy names its own optimizer. The optimizer
        # lives in policy_kwargs, so a saved model keeps it (and loading, which finds it there, keeps it too).
        if use_rms_prop and "optimizer_class" not in self.policy_kwargs:
            self.policy_kwargs["optimizer_class"] = optax.rmsprop
            self.policy_kwargs["optimizer_kwargs"] = torch_rmsprop_kwargs(alpha=0.99, eps=rms_prop_eps)
        if self.env is not None:  # loading checks nothing: the saved model passed these checks
            self._check_hyperparameters()
        if _init_setup_model:
            self._setup_model()

    # -- setup -----------------------------------------------------------------------------------
    def _build_functions(self) -> A2CFunctions:
        config = A2CConfig(
            gamma=float(self.gamma), gae_lambda=float(self.gae_lambda), normalize_advantage=bool(self.normalize_advantage)
        )
        return actor_critic_functions(self, A2CFunctions, config)

    # -- training --------------------------------------------------------------------------------
    def _hyperparams(self) -> A2CHyperparams:
        progress = self._current_progress_remaining
        values = (self.lr_schedule(progress), self.ent_coef, self.vf_coef)
        return A2CHyperparams(*(np.float32(v) for v in values))

    def _record_update(self, hp: A2CHyperparams, metrics: dict[str, Any]) -> None:
        """Count and log one update as SB3's ``A2C.train`` does (the host driver and the device driver).

        :param hp: the update's hyperparameters.
        :param metrics: its metrics (host or device arrays).
        """
        self.logger.record("train/learning_rate", float(hp.learning_rate))
        self._n_updates += 1
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        record_train_metrics(self.logger, self._fns.metrics, metrics)
