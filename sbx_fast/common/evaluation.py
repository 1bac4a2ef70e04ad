"""Policy evaluation with Stable-Baselines3's ``evaluate_policy`` semantics."""

import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from sbx_fast.common.vec_env import DummyVecEnv, VecEnv, VecMonitor, is_vec_env_like, is_vecenv_wrapped


def evaluate_policy(
    model: Any,
    env: gym.Env | VecEnv,
    n_eval_episodes: int = 10,
    deterministic: bool = True,
    render: bool = False,
    callback: Callable[[dict[str, Any], dict[str, Any]], None] | None = None,
    reward_threshold: float | None = None,
    return_episode_rewards: bool = False,
    warn: bool = True,
    return_continuity_cost: bool = False,
) -> tuple[float, float] | tuple[list[float], list[int]] | tuple[Any, Any, float]:
    """
    Run the policy for ``n_eval_episodes`` episodes and return the mean and std of the episode returns.

    With a vector env, the episodes are divided among the sub-environments in advance
    (env ``i`` runs ``(n_eval_episodes + i) // n_envs`` of them): counting whichever episodes
    finish first would favour short episodes (SB3 issue #402).

    .. note::
        If the environment is wrapped with ``Monitor`` (or the vector env with ``VecMonitor``),
        the returns and lengths come from its ``info["episode"]``, which counts real episode
        ends only (a ``done`` without ``"episode"``, as an Atari life loss, does not end one).
        Otherwise they are summed from ``env.step``, after any wrapper that modifies rewards or
        ends episodes early. Wrap the environment with ``Monitor`` before anything else to
        report the true returns.

    :param model: the agent to evaluate: anything with a
        ``predict(obs, state=None, episode_start=None, deterministic=False) -> (actions, states)`` method
    :param env: the gymnasium environment or ``VecEnv`` (a plain env is wrapped in a ``DummyVecEnv``)
    :param n_eval_episodes: number of episodes to evaluate the agent on
    :param deterministic: whether to use deterministic or stochastic actions
    :param render: whether to render the environment after each step
    :param callback: function called after each step of each sub-environment still evaluating,
        with ``locals()`` and ``globals()``; among the locals are ``i`` (the sub-env index),
        ``reward``, ``done``, ``info`` (of that sub-env) and ``episode_counts``
    :param reward_threshold: minimum expected mean return; an ``AssertionError`` is raised if it is not exceeded
    :param return_episode_rewards: if True, return the lists of per-episode returns and lengths instead of the mean
    :param warn: if True, warn when the environment is not wrapped with a ``Monitor``
    :param return_continuity_cost: if True, append to the returned tuple the continuity cost
        ``C = 100 * mean(((a_{t+1} - a_t) / (high - low))^2)`` of the evaluated actions (pairs within the
        counted episodes of each sub-env; see :func:`sbx_fast.common.continuity.continuity_cost`), nan for
        action spaces that are not bounded Boxes. Not an SB3 argument; off by default, so SB3's return holds.
    :return: (mean return, std of return); or, when ``return_episode_rewards`` is True,
        (list of per-episode returns, list of per-episode lengths in steps); with ``return_continuity_cost``,
        the same tuple with the cost as a third element
    """
    from sbx_fast.common.continuity import make_tracker
    from sbx_fast.common.monitor import Monitor  # monitor imports the env layer; keep module import light

    if not is_vec_env_like(env):
        env = DummyVecEnv([lambda: env])  # type: ignore[list-item, return-value]

    is_monitor_wrapped = is_vecenv_wrapped(env, VecMonitor) or env.env_is_wrapped(Monitor)[0]

    if not is_monitor_wrapped and warn:
        warnings.warn(
            "Evaluation environment is not wrapped with a ``Monitor`` wrapper. "
            "This may result in reporting modified episode lengths and rewards, if other wrappers happen to modify these. "
            "Consider wrapping environment first with ``Monitor`` wrapper.",
            UserWarning,
            stacklevel=2,
        )

    n_envs = env.num_envs
    episode_rewards: list[float] = []
    episode_lengths: list[int] = []

    episode_counts = np.zeros(n_envs, dtype="int")
    # a fixed share per sub-env, as even as possible, so fast-ending envs cannot bias the result
    episode_count_targets = np.array([(n_eval_episodes + i) // n_envs for i in range(n_envs)], dtype="int")

    current_rewards = np.zeros(n_envs)
    current_lengths = np.zeros(n_envs, dtype="int")
    observations = env.reset()
    states = None
    episode_starts = np.ones((n_envs,), dtype=bool)
    continuity = make_tracker(env.action_space) if return_continuity_cost else None
    while (episode_counts < episode_count_targets).any():
        actions, states = model.predict(
            observations,  # type: ignore[arg-type]
            state=states,
            episode_start=episode_starts,
            deterministic=deterministic,
        )
        new_observations, rewards, dones, infos = env.step(actions)
        if continuity is not None:
            continuity.add(actions, dones, active=episode_counts < episode_count_targets)
        current_rewards += rewards
        current_lengths += 1
        for i in range(n_envs):
            if episode_counts[i] >= episode_count_targets[i]:
                continue
            # named locals, so that ``callback`` sees this sub-env's step
            reward = rewards[i]  # noqa: F841 (read by callback through locals())
            done = dones[i]
            info = infos[i]
            episode_starts[i] = done

            if callback is not None:
                callback(locals(), globals())

            if done:
                if is_monitor_wrapped:
                    # only Monitor's "episode" marks a true episode end (not, e.g., an Atari life loss)
                    if "episode" in info:
                        episode_rewards.append(info["episode"]["r"])
                        episode_lengths.append(info["episode"]["l"])
                        episode_counts[i] += 1
                else:
                    episode_rewards.append(float(current_rewards[i]))
                    episode_lengths.append(int(current_lengths[i]))
                    episode_counts[i] += 1
                current_rewards[i] = 0
                current_lengths[i] = 0

        observations = new_observations

        if render:
            env.render()

    mean_reward = float(np.mean(episode_rewards))
    std_reward = float(np.std(episode_rewards))
    if reward_threshold is not None:
        assert mean_reward > reward_threshold, f"Mean reward below threshold: {mean_reward:.2f} < {reward_threshold:.2f}"
    result: tuple[Any, ...] = (episode_rewards, episode_lengths) if return_episode_rewards else (mean_reward, std_reward)
    if return_continuity_cost:
        result = (*result, continuity.mean() if continuity is not None else float("nan"))
    return result  # type: ignore[return-value]
