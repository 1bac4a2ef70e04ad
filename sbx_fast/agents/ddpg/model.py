"""The SB3-shaped DDPG class: TD3 without its three tricks, over :mod:`sbx_fast.agents.td3.core`.

Deep Deterministic Policy Gradient (Lillicrap et al. 2016, https://arxiv.org/abs/1509.02971), as SB3 treats
it: a special case of its successor TD3 with ``policy_delay=1`` (the actor and the targets every update),
``target_noise_clip=0.0`` (so no target smoothing noise, whatever its standard deviation; SB3 passes 0.1) and
one critic (``policy_kwargs["n_critics"] = 1`` unless given). The update is TD3's, unchanged.
"""

from __future__ import annotations

from typing import Any

from sbx_fast.agents.td3.model import TD3
from sbx_fast.common.signature import extends
from sbx_fast.common.type_aliases import GymEnv, Schedule

# TD3's arguments that SB3's DDPG does not take: it fixes the first three, and keeps the default window (100).
_NOT_DDPG_ARGUMENTS = ("policy_delay", "target_policy_noise", "target_noise_clip", "stats_window_size")


class DDPG(TD3):
    """Deep Deterministic Policy Gradient (DDPG), as TD3's special case (SB3's ``stable_baselines3.DDPG``).

    Paper: https://arxiv.org/abs/1509.02971. Same constructor, defaults and behaviour as
    ``stable_baselines3.DDPG`` (plus ``n_envs`` for JAX envs).

    :param policy: "MlpPolicy" (Box, Discrete, MultiDiscrete, MultiBinary observations; images are flattened) or
        "MultiInputPolicy" (Dict observations).
    :param env: the environment: a gymnasium.Env, an env id (str), or a VecEnv (ours or SB3's); a JAX env is trained
        by the device driver (see ``n_envs``).
    :param learning_rate: learning rate of the actor's and the critic's Adam optimizers, a float or a schedule of
        progress_remaining (from 1 to 0).
    :param buffer_size: size of the replay buffer.
    :param learning_starts: how many env steps to collect (with uniform random actions) before learning starts.
    :param batch_size: minibatch size of each gradient step.
    :param tau: soft update coefficient of the target networks ("Polyak update", between 0 and 1).
    :param gamma: discount factor.
    :param train_freq: update the model every ``train_freq`` steps; an int or a tuple
        ``(frequency, "step" | "episode")``.
    :param gradient_steps: gradient steps after each rollout; -1 means as many as env steps collected.
    :param action_noise: the exploration noise (``NormalActionNoise``, ``OrnsteinUhlenbeckActionNoise``, in the
        policy's [-1, 1] space, then clipped), added to the deterministic action; None: no exploration beyond the
        warm-up's random actions.
    :param replay_buffer_class: replay buffer class (a subclass of sbx_fast's ReplayBuffer); chosen from the
        observation space and ``n_steps`` if None.
    :param replay_buffer_kwargs: keyword arguments for the replay buffer.
    :param optimize_memory_usage: store each observation once in the buffer (needs
        ``replay_buffer_kwargs=dict(handle_timeout_termination=False)``).
    :param n_steps: length of the n-step return (1: standard one-step targets); with ``replay_buffer_class=None``
        only.
    :param tensorboard_log: folder for tensorboard logs (needs tensorboardX), or None.
    :param policy_kwargs: network options, as SB3's TD3Policy: net_arch (default [400, 300]; a list, or
        dict(pi=..., qf=...)), activation_fn (ReLU), n_critics (1 for DDPG unless given), optimizer_class (Adam),
        optimizer_kwargs, normalize_images; and sbx_fast's dtype ("bfloat16" for bf16 matmuls).
    :param verbose: 0 no output, 1 info (training logs), 2 debug.
    :param seed: seed of the PRNG keys, the warm-up actions and the environment.
    :param device: accepted for compatibility; JAX runs on its default device (set JAX_PLATFORMS to choose).
    :param n_envs: number of worlds stepped together when ``env`` is a JAX env (trained by the device driver, which
        takes no ``action_noise``); None means 1. Only valid with a JAX env.
    :param _init_setup_model: build the networks at construction (False when loading).
    """

    algo_name = "DDPG"

    @extends(TD3.__init__, hide=_NOT_DDPG_ARGUMENTS)
    def __init__(
        self,
        policy: str | type,
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 1e-3,
        *,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        offered = sorted(set(kwargs) & set(_NOT_DDPG_ARGUMENTS))
        if offered:  # SB3's DDPG has no such argument
            raise TypeError(f"DDPG.__init__() got an unexpected keyword argument {offered[0]!r}")
        # TD3 without its tricks, as SB3 does: no delay, and a noise clip of 0 leaves no target smoothing noise.
        super().__init__(
            policy,
            env,
            learning_rate,
            policy_delay=1,
            target_noise_clip=0.0,
            target_policy_noise=0.1,
            _init_setup_model=False,
            **kwargs,
        )
        if "n_critics" not in self.policy_kwargs:
            self.policy_kwargs["n_critics"] = 1  # one critic: the target's min over critics is that critic
        if _init_setup_model:
            self._setup_model()
