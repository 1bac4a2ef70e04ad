"""Training callbacks with Stable-Baselines3's interface.

The algorithm calls, in this order: ``init_callback(model)`` once per ``learn()``, then
``on_training_start(locals, globals)``, and for each rollout ``on_rollout_start()``,
``update_locals(locals)`` + ``on_step()`` after every ``env.step()`` (``False`` stops training),
``on_rollout_end()``; finally ``on_training_end()``. ``n_calls`` counts ``on_step`` calls (one per
vector-env step, i.e. ``n_envs`` timesteps), so every ``*_freq`` below is in calls, as in SB3.
"""

import os
import warnings
from typing import Any

import gymnasium as gym
import numpy as np

from sbx_fast.common._compat import missing_names
from sbx_fast.common.callback_base import BaseCallback, CallbackList, ConvertCallback, EventCallback
from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.evaluation import evaluate_policy
from sbx_fast.common.vec_env import DummyVecEnv, VecEnv, is_vec_env_like, sync_envs_normalization

__all__ = [
    "BaseCallback",
    "CallbackList",
    "CheckpointCallback",
    "ConvertCallback",
    "EvalCallback",
    "EventCallback",
    "EveryNTimesteps",
    "LogEveryNTimesteps",
    "ProgressBarCallback",
    "StopTrainingOnMaxEpisodes",
    "StopTrainingOnNoModelImprovement",
    "StopTrainingOnRewardThreshold",
]

__getattr__ = missing_names(__name__, {})


class CheckpointCallback(BaseCallback):
    """
    Save the model every ``save_freq`` calls to ``env.step()``, as
    ``{save_path}/{name_prefix}_{num_timesteps}_steps.zip``; optionally the replay buffer
    (``{name_prefix}_replay_buffer_{num_timesteps}_steps.pkl``) and the ``VecNormalize``
    statistics (``{name_prefix}_vecnormalize_{num_timesteps}_steps.pkl``) too.

    .. warning::

      With several environments, each call to ``env.step()`` is ``n_envs`` timesteps.
      To save every ``N`` timesteps, use ``save_freq = max(N // n_envs, 1)``.

    :param save_freq: save checkpoints every ``save_freq`` calls of the callback
    :param save_path: path to the folder where the checkpoints are saved (created if needed)
    :param name_prefix: common prefix of the checkpoint file names
    :param save_replay_buffer: also save the model's replay buffer (if it has one)
    :param save_vecnormalize: also save the ``VecNormalize`` statistics (if the env has them)
    :param verbose: verbosity level: 0 for no output, 2 for a message at each checkpoint
    """

    def __init__(
        self,
        save_freq: int,
        save_path: str,
        name_prefix: str = "rl_model",
        save_replay_buffer: bool = False,
        save_vecnormalize: bool = False,
        verbose: int = 0,
    ):
        super().__init__(verbose)
        if not isinstance(save_freq, (int, np.integer)) or isinstance(save_freq, bool) or save_freq < 1:
            raise SbxFastInputError(  # SB3 fails with a ZeroDivisionError inside learn() for save_freq=0
                f"CheckpointCallback's save_freq must be an int >= 1 (calls of the callback), got {save_freq!r}"
            )
        self.save_freq = save_freq
        self.save_path = save_path
        self.name_prefix = name_prefix
        self.save_replay_buffer = save_replay_buffer
        self.save_vecnormalize = save_vecnormalize

    def _init_callback(self) -> None:
        if self.save_path is not None:
            os.makedirs(self.save_path, exist_ok=True)

    def _checkpoint_path(self, checkpoint_type: str = "", extension: str = "") -> str:
        """
        Path of one checkpoint file.

        :param checkpoint_type: empty for the model, ``"replay_buffer_"`` or ``"vecnormalize_"`` for the others
        :param extension: file extension (``"zip"`` for the model, ``"pkl"`` for the others)
        :return: the path to the checkpoint
        """
        return os.path.join(self.save_path, f"{self.name_prefix}_{checkpoint_type}{self.num_timesteps}_steps.{extension}")

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            model_path = self._checkpoint_path(extension="zip")
            self.model.save(model_path)
            if self.verbose >= 2:
                print(f"Saving model checkpoint to {model_path}")

            if self.save_replay_buffer and getattr(self.model, "replay_buffer", None) is not None:
                replay_buffer_path = self._checkpoint_path("replay_buffer_", extension="pkl")
                self.model.save_replay_buffer(replay_buffer_path)
                if self.verbose > 1:
                    print(f"Saving model replay buffer checkpoint to {replay_buffer_path}")

            vec_normalize = self.model.get_vec_normalize_env() if self.save_vecnormalize else None
            if vec_normalize is not None:
                vec_normalize_path = self._checkpoint_path("vecnormalize_", extension="pkl")
                vec_normalize.save(vec_normalize_path)
                if self.verbose >= 2:
                    print(f"Saving model VecNormalize to {vec_normalize_path}")

        return True


class EvalCallback(EventCallback):
    """
    Evaluate the agent every ``eval_freq`` calls, log the results, keep the best model.

    Each evaluation runs ``n_eval_episodes`` episodes with ``evaluate_policy``, records
    ``eval/mean_reward``, ``eval/mean_ep_length``, ``eval/success_rate`` (when the env's infos
    carry ``is_success``) and ``time/total_timesteps``, and dumps the logger at ``num_timesteps``.
    If ``log_path`` is set, all evaluations so far are saved in ``{log_path}/evaluations.npz``
    (``timesteps``, ``results``, ``ep_lengths`` and, if any, ``successes``).

    .. warning::

      With several environments, each call to ``env.step()`` is ``n_envs`` timesteps.
      To evaluate every ``N`` timesteps, use ``eval_freq = max(N // n_envs, 1)``.

    :param eval_env: the environment used for evaluation (a plain env is wrapped in a ``DummyVecEnv``)
    :param callback_on_new_best: callback triggered when there is a new best model according to the mean reward
    :param callback_after_eval: callback triggered after every evaluation
    :param n_eval_episodes: the number of episodes to test the agent
    :param eval_freq: evaluate the agent every ``eval_freq`` calls of the callback (0 or less: never)
    :param log_path: path to a folder where the evaluations (``evaluations.npz``) are saved,
        updated at each evaluation
    :param best_model_save_path: path to a folder where the best model (``best_model.zip``),
        according to the mean reward on the eval env, is saved
    :param deterministic: whether the evaluation uses deterministic or stochastic actions
    :param render: whether to render the environment during evaluation
    :param verbose: verbosity level: 0 for no output, 1 for the results of each evaluation
    :param warn: passed to ``evaluate_policy`` (warns if ``eval_env`` has not been wrapped with a ``Monitor``)
    """

    def __init__(
        self,
        eval_env: gym.Env | VecEnv,
        callback_on_new_best: BaseCallback | None = None,
        callback_after_eval: BaseCallback | None = None,
        n_eval_episodes: int = 5,
        eval_freq: int = 10000,
        log_path: str | None = None,
        best_model_save_path: str | None = None,
        deterministic: bool = True,
        render: bool = False,
        verbose: int = 1,
        warn: bool = True,
    ):
        super().__init__(callback_after_eval, verbose=verbose)

        self.callback_on_new_best = callback_on_new_best
        if self.callback_on_new_best is not None:
            # the StopTrainingOn* callbacks read best_mean_reward from their parent
            self.callback_on_new_best.parent = self

        self.n_eval_episodes = n_eval_episodes
        self.eval_freq = eval_freq
        self.best_mean_reward = -np.inf
        self.last_mean_reward = -np.inf
        self.deterministic = deterministic
        self.render = render
        self.warn = warn

        if not is_vec_env_like(eval_env):
            eval_env = DummyVecEnv([lambda: eval_env])  # type: ignore[list-item, return-value]

        self.eval_env = eval_env
        self.best_model_save_path = best_model_save_path
        if log_path is not None:
            log_path = os.path.join(log_path, "evaluations")
        self.log_path = log_path
        self.evaluations_results: list[list[float]] = []
        self.evaluations_timesteps: list[int] = []
        self.evaluations_length: list[list[int]] = []
        # for the success rate
        self._is_success_buffer: list[bool] = []
        self.evaluations_successes: list[list[bool]] = []

    def _init_callback(self) -> None:
        # a heuristic only: the outermost wrappers should match for sync_envs_normalization
        if not isinstance(self.training_env, type(self.eval_env)):
            warnings.warn(
                f"Training and eval env are not of the same type {self.training_env} != {self.eval_env}", stacklevel=2
            )

        if self.best_model_save_path is not None:
            os.makedirs(self.best_model_save_path, exist_ok=True)
        if self.log_path is not None:
            os.makedirs(os.path.dirname(self.log_path), exist_ok=True)

        if self.callback_on_new_best is not None:
            self.callback_on_new_best.init_callback(self.model)

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        """
        Passed to ``evaluate_policy`` to collect ``info["is_success"]`` at episode ends (e.g. for HER).

        :param locals_: the local variables of ``evaluate_policy``
        :param globals_: the global variables of ``evaluate_policy``
        """
        info = locals_["info"]
        if locals_["done"]:
            maybe_is_success = info.get("is_success")
            if maybe_is_success is not None:
                self._is_success_buffer.append(maybe_is_success)

    def _on_step(self) -> bool:
        continue_training = True

        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            # evaluate with the training env's current normalization statistics
            if self.model.get_vec_normalize_env() is not None:
                try:
                    sync_envs_normalization(self.training_env, self.eval_env)
                except AttributeError as e:
                    raise AssertionError(
                        "Training and eval env are not wrapped the same way, "
                        "see https://stable-baselines3.readthedocs.io/en/master/guide/callbacks.html#evalcallback "
                        "and warning above."
                    ) from e

            self._is_success_buffer = []

            episode_rewards, episode_lengths = evaluate_policy(
                self.model,
                self.eval_env,
                n_eval_episodes=self.n_eval_episodes,
                render=self.render,
                deterministic=self.deterministic,
                return_episode_rewards=True,
                warn=self.warn,
                callback=self._log_success_callback,
            )

            if self.log_path is not None:
                assert isinstance(episode_rewards, list)
                assert isinstance(episode_lengths, list)
                self.evaluations_timesteps.append(self.num_timesteps)
                self.evaluations_results.append(episode_rewards)
                self.evaluations_length.append(episode_lengths)

                kwargs = {}
                if len(self._is_success_buffer) > 0:
                    self.evaluations_successes.append(self._is_success_buffer)
                    kwargs = dict(successes=self.evaluations_successes)

                np.savez(
                    self.log_path,
                    timesteps=self.evaluations_timesteps,
                    results=self.evaluations_results,
                    ep_lengths=self.evaluations_length,
                    **kwargs,
                )

            mean_reward, std_reward = np.mean(episode_rewards), np.std(episode_rewards)
            mean_ep_length, std_ep_length = np.mean(episode_lengths), np.std(episode_lengths)
            self.last_mean_reward = float(mean_reward)

            if self.verbose >= 1:
                print(f"Eval num_timesteps={self.num_timesteps}, episode_reward={mean_reward:.2f} +/- {std_reward:.2f}")
                print(f"Episode length: {mean_ep_length:.2f} +/- {std_ep_length:.2f}")
            self.logger.record("eval/mean_reward", float(mean_reward))
            self.logger.record("eval/mean_ep_length", mean_ep_length)

            if len(self._is_success_buffer) > 0:
                success_rate = np.mean(self._is_success_buffer)
                if self.verbose >= 1:
                    print(f"Success rate: {100 * success_rate:.2f}%")
                self.logger.record("eval/success_rate", success_rate)

            # dump now, so the evaluation is written at the timestep it was made
            self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
            self.logger.dump(self.num_timesteps)

            if mean_reward > self.best_mean_reward:
                if self.verbose >= 1:
                    print("New best mean reward!")
                if self.best_model_save_path is not None:
                    self.model.save(os.path.join(self.best_model_save_path, "best_model"))
                self.best_mean_reward = float(mean_reward)
                if self.callback_on_new_best is not None:
                    continue_training = self.callback_on_new_best.on_step()

            if self.callback is not None:
                continue_training = continue_training and self._on_event()

        return continue_training

    def update_child_locals(self, locals_: dict[str, Any]) -> None:
        if self.callback:
            self.callback.update_locals(locals_)


class StopTrainingOnRewardThreshold(BaseCallback):
    """
    Stop training once the best mean evaluation reward reaches a threshold (the model is good enough).

    It must be used as ``callback_on_new_best`` (or ``callback_after_eval``) of an ``EvalCallback``.

    :param reward_threshold: minimum expected reward per episode to stop training
    :param verbose: verbosity level: 0 for no output, 1 for a message when training stops
    """

    parent: EvalCallback | None

    def __init__(self, reward_threshold: float, verbose: int = 0):
        super().__init__(verbose=verbose)
        self.reward_threshold = reward_threshold

    def _on_step(self) -> bool:
        assert self.parent is not None, "``StopTrainingOnRewardThreshold`` callback must be used with an ``EvalCallback``"
        # bool() so that `callback.on_step() is False` holds for a numpy bool too
        continue_training = bool(self.parent.best_mean_reward < self.reward_threshold)
        if self.verbose >= 1 and not continue_training:
            print(
                f"Stopping training because the mean reward {self.parent.best_mean_reward:.2f} "
                f" is above the threshold {self.reward_threshold}"
            )
        return continue_training


class EveryNTimesteps(EventCallback):
    """
    Trigger a callback every ``n_steps`` timesteps (counted in ``model.num_timesteps``, not calls).

    :param n_steps: number of timesteps between two triggers
    :param callback: callback called when the event triggers
    """

    def __init__(self, n_steps: int, callback: BaseCallback):
        super().__init__(callback)
        self.n_steps = n_steps
        self.last_time_trigger = 0

    def _on_step(self) -> bool:
        if (self.num_timesteps - self.last_time_trigger) >= self.n_steps:
            self.last_time_trigger = self.num_timesteps
            return self._on_event()
        return True


class StopTrainingOnMaxEpisodes(BaseCallback):
    """
    Stop training once a maximum number of episodes has been played.

    With several environments, the agent trains for ``max_episodes`` per env, i.e.
    ``max_episodes * n_envs`` episodes in total.

    :param max_episodes: maximum number of episodes (per env) before training stops
    :param verbose: verbosity level: 0 for no output, 1 for a message when training stops
    """

    def __init__(self, max_episodes: int, verbose: int = 0):
        super().__init__(verbose=verbose)
        self.max_episodes = max_episodes
        self._total_max_episodes = max_episodes
        self.n_episodes = 0

    def _init_callback(self) -> None:
        self._total_max_episodes = self.max_episodes * self.training_env.num_envs

    def _on_step(self) -> bool:
        assert "dones" in self.locals, "`dones` variable is not defined, please check your code next to `callback.on_step()`"
        self.n_episodes += int(np.sum(self.locals["dones"]).item())

        continue_training = self.n_episodes < self._total_max_episodes

        if self.verbose >= 1 and not continue_training:
            n_envs = self.training_env.num_envs
            mean_ep_str = f"with an average of {self.n_episodes / n_envs:.2f} episodes per env" if n_envs > 1 else ""
            print(
                f"Stopping training with a total of {self.num_timesteps} steps because the "
                f"{self.locals.get('tb_log_name')} model reached max_episodes={self.max_episodes}, "
                f"by playing for {self.n_episodes} episodes "
                f"{mean_ep_str}"
            )
        return continue_training


class StopTrainingOnNoModelImprovement(BaseCallback):
    """
    Stop training early if there is no new best model (new best mean reward) for more than
    ``max_no_improvement_evals`` consecutive evaluations, counting only after ``min_evals`` evaluations.

    It must be used as ``callback_after_eval`` of an ``EvalCallback``.

    :param max_no_improvement_evals: maximum number of consecutive evaluations without a new best model
    :param min_evals: number of evaluations before starting to count evaluations without improvement
    :param verbose: verbosity level: 0 for no output, 1 for a message when training stops
    """

    parent: EvalCallback | None

    def __init__(self, max_no_improvement_evals: int, min_evals: int = 0, verbose: int = 0):
        super().__init__(verbose=verbose)
        self.max_no_improvement_evals = max_no_improvement_evals
        self.min_evals = min_evals
        self.last_best_mean_reward = -np.inf
        self.no_improvement_evals = 0

    def _on_step(self) -> bool:
        assert self.parent is not None, "``StopTrainingOnNoModelImprovement`` callback must be used with an ``EvalCallback``"

        continue_training = True

        if self.n_calls > self.min_evals:
            if self.parent.best_mean_reward > self.last_best_mean_reward:
                self.no_improvement_evals = 0
            else:
                self.no_improvement_evals += 1
                if self.no_improvement_evals > self.max_no_improvement_evals:
                    continue_training = False

        self.last_best_mean_reward = self.parent.best_mean_reward

        if self.verbose >= 1 and not continue_training:
            print(
                f"Stopping training because there was no new best model in the last {self.no_improvement_evals:d} evaluations"
            )

        return continue_training


class ProgressBarCallback(BaseCallback):
    """
    Display a progress bar during training, using tqdm and rich.
    The bar counts the timesteps of this ``learn()`` call (``n_envs`` per ``env.step()``).
    """

    def __init__(self) -> None:
        super().__init__()
        try:
            from tqdm import TqdmExperimentalWarning
            from tqdm.rich import tqdm
        except ImportError as e:
            raise ImportError(
                "You must install tqdm and rich in order to use the progress bar callback: `pip install tqdm rich`"
            ) from e
        # tqdm.rich is flagged experimental; the warning would show on every learn()
        warnings.filterwarnings("ignore", category=TqdmExperimentalWarning)
        self._tqdm = tqdm
        self.pbar: Any = None

    def _on_training_start(self) -> None:
        # leave out the timesteps done in earlier learn() calls
        self.pbar = self._tqdm(total=self.model._total_timesteps - self.model.num_timesteps)

    def _on_step(self) -> bool:
        self.pbar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self.pbar.refresh()
        self.pbar.close()


class LogEveryNTimesteps(EveryNTimesteps):
    """
    Write the logs (rollout/*, time/* and what was recorded) every ``n_steps`` timesteps, as SB3's.

    :param n_steps: number of timesteps between two dumps
    """

    def __init__(self, n_steps: int):
        super().__init__(n_steps, callback=ConvertCallback(self._log_data))

    def _log_data(self, _locals: dict[str, Any], _globals: dict[str, Any]) -> bool:
        # On-policy models have SB3's public dump_logs(); off-policy ones the same under its older name.
        dump = getattr(self.model, "dump_logs", None) or self.model._dump_logs
        dump()
        return True
