"""The SB3-shaped TQC class over :mod:`sbx_fast.agents.tqc.core`."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from sbx_fast.agents.sac.model import SAC
from sbx_fast.agents.tqc.core import (
    TQCFunctions,
)
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.signature import extends
from sbx_fast.common.type_aliases import GymEnv, Schedule
from sbx_fast.nets.mlp import QEnsemble
from sbx_fast.nets.policies import OffPolicyNetSpec, parse_off_policy_kwargs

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
        trained by the device driver, :mod:`sbx_fast.drivers.device_off_policy`); None means 1. Only valid with a JAX env.
    :param _init_setup_model: build the networks at construction (False when loading).
    """

    algo_name: ClassVar[str] = "TQC"

    @extends(SAC.__init__)
    def __init__(
        self,
        policy: str | type,
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 3e-4,
        *,
        top_quantiles_to_drop_per_net: int = 2,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        super().__init__(policy, env, learning_rate, _init_setup_model=False, **kwargs)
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
