"""Host driver for rollout algorithms (PPO).

The envs step on the host; each env step makes ONE compiled policy call (numpy observations in, numpy
actions out: the values and log-probabilities are not needed until training and are recomputed there in
one batched pass with the same parameters). Each training phase is ONE compiled call: GAE and all
epochs x minibatches (see :meth:`sbx_fast.agents.ppo.core.PPOFunctions.train_on_rollout`).
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import numpy as np
from gymnasium import spaces

from sbx_fast.common.base_class import BaseAlgorithm
from sbx_fast.common.bound_networks import Policy
from sbx_fast.common.compiled_init import compiled_init
from sbx_fast.common.errors import SbxFastInputError, check, is_int
from sbx_fast.common.finite import check_host_values
from sbx_fast.common.preprocessing import batch_observation
from sbx_fast.common.rollout_buffer import DictRolloutBuffer, RolloutBuffer
from sbx_fast.common.signature import extends, keep_arguments
from sbx_fast.drivers import select_driver


class OnPolicyPolicy(Policy):
    """``model.policy`` of on-policy algorithms: Gaussian actions are clipped to the bounds, not squashed.

    :param model: the algorithm that owns the parameters.
    """

    def __init__(self, model: BaseAlgorithm) -> None:
        super().__init__(model)
        self.squash_output = False

    def __repr__(self) -> str:
        return f"ActorCriticPolicy({self._model._fns.network!r})"


class OnPolicyAlgorithm(BaseAlgorithm):
    """Base of on-policy algorithms: rollout collection, the rollout buffer, training phases, logging.

    Arguments are those of :class:`sbx_fast.PPO` (see there), with SB3's meaning and PPO's defaults.
    """

    default_log_interval: ClassVar[int] = 1  # of learn(), as in SB3
    driver_family: ClassVar[str] = "on_policy"
    # Arguments the algorithms set themselves and do not offer (hidden from their signatures, see common/signature.py).
    internal_arguments: ClassVar[tuple[str, ...]] = ("monitor_wrapper", "supported_action_spaces")
    # The action spaces of SB3's actor-critic policies.
    actor_critic_spaces: ClassVar[tuple[type[spaces.Space], ...]] = (
        spaces.Box,
        spaces.Discrete,
        spaces.MultiDiscrete,
        spaces.MultiBinary,
    )

    @extends(BaseAlgorithm.__init__, hide=("support_multi_env",))
    def __init__(
        self,
        *,
        n_steps: int = 2048,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        ent_coef: float = 0.0,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        use_sde: bool = False,
        rollout_buffer_class: type[RolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        arguments = dict(locals())
        super().__init__(support_multi_env=True, **kwargs)
        keep_arguments(self, arguments, "rollout_buffer_kwargs")  # use_sde too: gSDE is wired in the on-policy functions
        self.rollout_buffer_kwargs = dict(rollout_buffer_kwargs or {})
        self.rollout_buffer: RolloutBuffer | None = None

    def _check_hyperparameters(self) -> None:
        """Refuse bad arguments of the on-policy loop (an algorithm adds its own checks)."""
        check(is_int(self.n_steps) and self.n_steps >= 1, f"n_steps must be an int >= 1, got {self.n_steps!r}")
        check(0.0 <= float(self.gamma) <= 1.0, f"gamma must be in [0, 1], got {self.gamma!r}")
        check(0.0 <= float(self.gae_lambda) <= 1.0, f"gae_lambda must be in [0, 1], got {self.gae_lambda!r}")
        check(float(self.max_grad_norm) > 0, f"max_grad_norm must be > 0, got {self.max_grad_norm!r}")

    # -- hooks -----------------------------------------------------------------------------------
    def _build_functions(self) -> Any:
        raise NotImplementedError

    def _hyperparams(self) -> Any:
        """The traced hyperparameters of the next update (learning rate and the algorithm's own)."""
        raise NotImplementedError

    def _record_update(self, hp: Any, metrics: dict[str, Any]) -> None:
        """Count and log one update (both drivers call it)."""
        raise NotImplementedError

    def _compile(self) -> None:
        """Choose the driver for this env and compile its calls (again when the algorithm's functions change)."""
        self._driver = select_driver(self)

    def _predict_scaled(self, obs: Any, deterministic: bool) -> np.ndarray:
        return self._driver.predict_scaled(self, obs, deterministic)

    def _collect_actions(self, obs: Any, step: int) -> np.ndarray:
        """Sampled actions for the vec-env observations ``obs`` (storage dtype) at rollout step ``step``."""
        return self._driver.collect_actions(self, obs, step)

    def _on_rollout_start(self) -> None:
        """Hook: called before each rollout (draws its PRNG key and gSDE noise)."""
        self._driver.on_rollout_start(self)

    # -- setup -----------------------------------------------------------------------------------
    def _make_rollout_buffer(self) -> RolloutBuffer:
        buffer_class = self.rollout_buffer_class
        if buffer_class is None:
            buffer_class = DictRolloutBuffer if isinstance(self.observation_space, spaces.Dict) else RolloutBuffer
        if not (isinstance(buffer_class, type) and issubclass(buffer_class, RolloutBuffer)):
            raise SbxFastInputError(
                f"rollout_buffer_class must be sbx_fast.common.buffers.RolloutBuffer or a subclass, got {buffer_class!r} "
                "(the buffers of stable_baselines3 hold torch tensors and cannot feed compiled updates)"
            )
        return buffer_class(
            self.n_steps,
            self.observation_space,
            self.action_space,
            device=self.device,
            gamma=self.gamma,
            gae_lambda=self.gae_lambda,
            n_envs=self.n_envs,
            **self.rollout_buffer_kwargs,
        )

    def _setup_model(self) -> None:
        check(  # SB3 fails with an AttributeError here
            self.observation_space is not None and self.action_space is not None,
            f"{type(self).__name__} needs an environment to build its networks: pass env= (a gymnasium.Env, an env "
            "id or a VecEnv); env=None is only for load()",
        )
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        self._fns = self._build_functions()
        self.state = compiled_init(self._fns.init, self._key_from_seed(), self._sample_observation())
        self.rollout_buffer = self._make_rollout_buffer()
        self.policy = OnPolicyPolicy(self)
        self._compile()

    def _check_n_envs(self, n_envs: int) -> None:
        # The rollout buffer is shaped by n_envs: a new env count gets a new buffer.
        if self.rollout_buffer is not None and self.rollout_buffer.n_envs != n_envs:
            self.n_envs = n_envs
            self.rollout_buffer = self._make_rollout_buffer()

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "rollout_buffer", "_rollout_key"]  # the host driver's rollout key

    # -- acting ----------------------------------------------------------------------------------
    def _to_env_actions(self, actions: np.ndarray) -> np.ndarray:
        """Unsquashed Gaussian actions are clipped to the Box bounds, as SB3's predict() does."""
        space = self.action_space
        if isinstance(space, spaces.Box):
            return np.clip(actions.reshape((-1, *space.shape)), space.low, space.high)
        return actions

    # -- collection ------------------------------------------------------------------------------
    def collect_rollouts(self, env: Any, callback: Any, rollout_buffer: RolloutBuffer, n_rollout_steps: int) -> bool:
        """Fill ``rollout_buffer`` with ``n_rollout_steps`` steps of every env, as SB3's ``collect_rollouts``.

        :param env: the VecEnv.
        :param callback: the callback (its ``on_step`` returning False stops training).
        :param rollout_buffer: where to store the rollout.
        :param n_rollout_steps: steps per env.
        :return: False if the callback stopped the rollout early.
        """
        if self._last_obs is None:
            raise SbxFastInputError("No previous observation: call learn(), which resets the env first")
        n_steps = 0
        rollout_buffer.reset()
        self._on_rollout_start()
        callback.on_rollout_start()
        space = self.action_space
        is_box = isinstance(space, spaces.Box)
        low, high = (space.low, space.high) if is_box else (None, None)
        obs_space = self.observation_space
        dones = self._last_episode_starts
        continuity = self._continuity
        while n_steps < n_rollout_steps:
            obs, _ = batch_observation(self._last_obs, obs_space)
            check_host_values(self, "observation", obs, "returned by the env")
            actions = self._collect_actions(obs, n_steps)
            check_host_values(self, "action", actions, "about to be sent to env.step")
            # Box actions are sampled from an unbounded Gaussian: the env gets them clipped, the buffer unclipped.
            clipped_actions = np.clip(actions, low, high) if is_box else actions
            new_obs, rewards, dones, infos = env.step(clipped_actions)
            if continuity is not None:
                continuity.add(clipped_actions, dones)
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            n_steps += 1
            check_host_values(self, "reward", rewards, "returned by env.step")
            rollout_buffer.add(obs, actions, rewards, self._last_episode_starts)
            for idx, done in enumerate(dones):
                # Time-outs are bootstrapped with gamma * V(terminal obs) in the training call (SB3 issue #633).
                if done and infos[idx].get("TimeLimit.truncated", False):
                    terminal_obs = infos[idx].get("terminal_observation")
                    if terminal_obs is not None:
                        rollout_buffer.add_timeout(idx, terminal_obs)
            self._last_obs = new_obs
            self._last_episode_starts = dones
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    def train(self) -> None:
        """Update the policy on the collected rollout: advantages and every epoch and minibatch in one compiled call."""
        self._driver.train(self)

    # -- logging and the loop --------------------------------------------------------------------
    def dump_logs(self, iteration: int = 0) -> None:
        """Write the rollout/* and time/* statistics.

        :param iteration: the training iteration (logged when > 0).
        """
        if iteration > 0:
            self.logger.record("time/iterations", iteration, exclude="tensorboard")
        self._record_rollout_and_time()


SelfOnPolicyAlgorithm = TypeVar("SelfOnPolicyAlgorithm", bound="OnPolicyAlgorithm")
