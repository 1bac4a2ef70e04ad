"""What a driver needs from an algorithm: the typed contract between ``agents/<algo>/core.py`` and ``drivers/``.

An algorithm is a frozen dataclass of static configuration whose methods are pure functions of arrays and
pytrees. The drivers call only the methods named here and read only :class:`MetricSpec`; they know nothing
else of the algorithm (no loss names, no entropy coefficient, no critic). An algorithm never knows which driver
runs it. ``typing.Protocol`` makes the contract checkable by a type checker and readable in one place; nothing
has to inherit from it.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, runtime_checkable

import jax

from sbx_fast.common.buffers import Transitions

__all__ = ["LearnCall", "MetricSpec", "OffPolicyCore", "OnPolicyCore", "PopulationCore"]


class LearnCall(NamedTuple):
    """The arguments of ``model.learn()`` as a driver receives them (their meaning: :meth:`BaseAlgorithm.learn`)."""

    total_timesteps: int
    callback: Any
    log_interval: int | None
    tb_log_name: str
    reset_num_timesteps: bool
    progress_bar: bool


@dataclass(frozen=True)
class MetricSpec:
    """The training metrics an algorithm's ``update`` returns and how the drivers log them.

    :param keys: metric name (as ``update`` returns it) -> logger key (``"train/critic_loss"``); metrics not named
        here are computed but not logged.
    :param policy_step: the metrics that only policy steps compute (averaged over those steps, not logged for a
        phase without one), e.g. the actor's loss under ``policy_delay``.
    :param policy_delay: every this many updates is a policy step (1: all), counted on the 1-based update index.
    :param policy_flag: name of the 0/1 metric saying whether a step was a policy step (summed to count them);
        None when every step is one.
    """

    keys: Mapping[str, str]
    policy_step: frozenset[str] = field(default_factory=frozenset)
    policy_delay: int = 1
    policy_flag: str | None = "policy_update"


@runtime_checkable
class OffPolicyCore(Protocol):
    """A replay-buffer algorithm (SAC, TQC, DroQ, CrossQ, TD3, DDPG, DQN) as the off-policy drivers see it."""

    @property
    def metrics(self) -> MetricSpec:
        """What ``update`` returns and how it is logged."""
        ...

    def init(self, key: jax.Array, sample_obs: Any, n_actions: int) -> Any:
        """A fresh state pytree (parameters, optimizer states, targets, ``key``, ``n_updates``).

        :param key: PRNG key.
        :param sample_obs: a batch of one observation (numpy), to shape the networks.
        :param n_actions: the action dimension (the number of actions for Discrete).
        """
        ...

    def actor_variables(self, state: Any) -> Any:
        """The variables ``act`` needs, taken out of the state."""
        ...

    def act(
        self, actor_variables: Any, obs: Any, key: jax.Array, deterministic: bool, exploration_mat: jax.Array | None = None
    ) -> jax.Array:
        """Actions in the policy's space ([-1, 1] for Box) for a batch of observations.

        :param actor_variables: as :meth:`actor_variables` returns them.
        :param obs: a batch of observations.
        :param key: PRNG key of the exploration noise (unused if deterministic).
        :param deterministic: the mode instead of a sample.
        :param exploration_mat: gSDE's matrices held by the driver, or None.
        """
        ...

    def update(
        self, state: Any, batch: Transitions, key: jax.Array, learning_rate: jax.Array, step: jax.Array
    ) -> tuple[Any, dict[str, jax.Array]]:
        """One gradient step.

        :param state: the state.
        :param batch: a minibatch sampled from the replay buffer.
        :param key: PRNG key of this step.
        :param learning_rate: the learning rate (traced: schedules never recompile).
        :param step: the index of this step within its training phase (traced).
        :return: (new state, scalar metrics named as in :attr:`metrics`).
        """
        ...

    def sample_exploration_noise(self, actor_variables: Any, key: jax.Array, n_envs: int) -> jax.Array:
        """gSDE only: fresh exploration matrices, one per env."""
        ...

    def reset_networks(self, state: Any) -> Any:
        """``param_resets`` only (the model's attribute): the state with re-initialised networks, same structure
        (traced inside the training call, under a ``lax.cond`` on the reset flag)."""
        ...


@runtime_checkable
class PopulationCore(Protocol):
    """What an off-policy core offers to be trained as a population (:mod:`sbx_fast.drivers.population`): members
    of one vmapped program, each with its own values of some continuous hyperparameters. Optional: without it only
    the learning rate, gamma and what the state holds may differ between the members of one program."""

    #: constructor arguments that enter only the initial state (each member's own state holds its value)
    STATE_HYPERPARAMETERS: tuple[str, ...]

    def traceable_hyperparameters(self) -> dict[str, float]:
        """Name (a constructor argument's) -> value of the update's hyperparameters that may be traced."""
        ...

    def with_hyperparameters(self, values: Mapping[str, Any]) -> Any:
        """The same functions with these values (traced scalars inside the population's program)."""
        ...

    def static_hyperparameters(self) -> Hashable:
        """What members must share to run as one program (the rest of the static configuration)."""
        ...


@runtime_checkable
class OnPolicyCore(Protocol):
    """A rollout algorithm (PPO, A2C) as the on-policy drivers see it."""

    @property
    def metrics(self) -> MetricSpec:
        """What ``train_on_rollout`` / ``train_epochs`` return and how it is logged."""
        ...

    def init(self, key: jax.Array, sample_obs: Any) -> Any:
        """A fresh state pytree (``policy``: parameters and optimizer state; ``key``)."""
        ...

    def act(self, params: Any, obs: Any, key: jax.Array, deterministic: bool) -> jax.Array:
        """Actions for a batch of observations (Box: the unclipped Gaussian sample or its mean)."""
        ...

    def act_value_log_prob(self, params: Any, obs: Any, key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        """One collection step: (actions, values, log-probabilities)."""
        ...

    def train_on_rollout(
        self, state: Any, rollout: Any, last_obs: Any, last_dones: jax.Array, hp: Any
    ) -> tuple[Any, dict[str, jax.Array]]:
        """The host driver's update from a rollout: advantages, then every epoch and minibatch, in one call."""
        ...
