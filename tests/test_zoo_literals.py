"""The RL Zoo's hyperparameter values read as rl-zoo3 reads them, without eval: literals and names
(zoo/literals.py), the files (zoo/config_file.py) and their preprocessing (zoo/preprocess.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from sbx_fast.common.errors import CliError
from sbx_fast.common.utils import ConstantSchedule, LinearSchedule
from sbx_fast.zoo.config_file import is_run_config, load_yaml, read_hyperparameters
from sbx_fast.zoo.literals import RMSPROP_TF_LIKE, literal_source, parse_value, translate_policy_kwargs
from sbx_fast.zoo.preprocess import make_action_noise, preprocess_hyperparams


def test_policy_kwargs_strings_of_the_zoo_parse_without_eval():
    text = """dict(log_std_init=-2,
                   ortho_init=False,
                   activation_fn=nn.ReLU,
                   net_arch=dict(pi=[256, 256], vf=[256, 256])
                   )"""
    value = parse_value(text)
    assert value["log_std_init"] == -2 and value["net_arch"] == {"pi": [256, 256], "vf": [256, 256]}
    relu = value["activation_fn"]
    # sbx_fast's stand-in for torch's class, or torch's own where torch is installed and imported already
    assert isinstance(relu, type) and relu.__module__.startswith("torch.nn") and relu.__name__ == "ReLU"
    adam = parse_value("th.optim.Adam")
    assert parse_value("th.nn.GELU").__name__ == "GELU" and adam.__module__.startswith("torch.optim")
    assert parse_value(literal_source(value)) == value  # what config.yml writes reads back
    assert parse_value("auto_0.1") == "auto_0.1" and parse_value("(1, 'episode')") == (1, "episode")
    for bad in ("__import__('os').system('true')", "dict(a=os.environ)", "open('x')", "nn.ReLU()", "[1, 2",
                "dict(**{'a': 1})", "lambda: 1"):  # fmt: skip
        with pytest.raises(CliError, match="bad hyperparameter value"):
            parse_value(bad)


def test_rmsprop_tf_like_becomes_optax_rmsprop_with_tensorflow_settings():
    import optax

    kwargs = translate_policy_kwargs(parse_value("dict(optimizer_class=RMSpropTFLike, optimizer_kwargs=dict(eps=1e-5))"))
    assert kwargs["optimizer_class"] is optax.rmsprop
    assert kwargs["optimizer_kwargs"] == {"decay": 0.99, "eps": 1e-5, "initial_scale": 1.0, "eps_in_sqrt": True,
                                          "centered": False}  # fmt: skip
    assert parse_value("RMSpropTFLike") is RMSPROP_TF_LIKE


def test_preprocess_as_rl_zoo3():
    hp = {"n_timesteps": 1e5, "n_envs": 4, "policy": "MlpPolicy", "learning_rate": "lin_7.3e-4", "clip_range": 0.2,
          "clip_range_vf": -1, "train_freq": [1, "episode"], "normalize": "dict(norm_obs=True, norm_reward=False)",
          "gamma": 0.98, "frame_stack": 4, "env_kwargs": {"g": 9.81}, "noise_type": "ornstein-uhlenbeck",
          "noise_std": 0.3, "policy_kwargs": "dict(net_arch=[64, 64])",
          "env_wrapper": [{"gymnasium.wrappers.TimeLimit": {"max_episode_steps": 50}}],
          "callback": [{"stable_baselines3.common.callbacks.StopTrainingOnMaxEpisodes": {"max_episodes": 3}}]}  # fmt: skip
    s = preprocess_hyperparams(hp)
    assert (s.n_envs, s.n_timesteps, s.frame_stack, s.env_kwargs) == (4, 100_000, 4, {"g": 9.81})
    assert s.normalize and s.normalize_kwargs == {"norm_obs": True, "norm_reward": False, "gamma": 0.98}
    lr = s.model_kwargs["learning_rate"]
    assert isinstance(lr, LinearSchedule) and lr(1.0) == pytest.approx(7.3e-4) and lr(0.25) == pytest.approx(7.3e-4 / 4)
    assert isinstance(s.model_kwargs["clip_range"], ConstantSchedule) and s.model_kwargs["clip_range_vf"] == -1
    assert s.model_kwargs["train_freq"] == (1, "episode")
    assert s.model_kwargs["policy_kwargs"] == {"net_arch": [64, 64]} and s.model_kwargs["gamma"] == 0.98
    for key in ("n_timesteps", "n_envs", "normalize", "frame_stack", "env_wrapper", "callback", "noise_type"):
        assert key not in s.model_kwargs
    env = s.env_wrapper(gym.make("Pendulum-v1"))
    env.reset(seed=0)
    steps = next(i for i in range(1, 100) if env.step(env.action_space.sample())[3])
    assert steps == 50  # the wrapper with its kwargs
    (callback,) = s.make_callbacks()
    assert type(callback).__module__ == "sbx_fast.common.callbacks" and callback.max_episodes == 3  # SB3's path
    noise = make_action_noise(s.noise_type, s.noise_std, gym.spaces.Box(-1, 1, (2,)))
    assert type(noise).__name__ == "OrnsteinUhlenbeckActionNoise" and np.allclose(noise._sigma, 0.3)
    assert preprocess_hyperparams({"n_timesteps": 10, "normalize": True}).normalize_kwargs == {}
    assert preprocess_hyperparams({"n_timesteps": 10}, n_timesteps=7).n_timesteps == 7


@pytest.mark.parametrize(
    ("hyperparams", "message"),
    [
        ({"policy": "MlpPolicy"}, "no n_timesteps"),
        ({"n_timesteps": 1, "learning_rate": "cos_1e-3"}, "not a schedule"),
        ({"n_timesteps": 1, "noise_type": "pink", "noise_std": 0.1}, 'unknown noise_type "pink"'),
        ({"n_timesteps": 1, "env_wrapper": "no_such_module.Wrapper"}, "cannot import no_such_module"),
        ({"n_timesteps": 1, "env_wrapper": "gymnasium.wrappers.NoSuchWrapper"}, "has no 'NoSuchWrapper'"),
        ({"n_timesteps": 1, "callback": [{"a.B": 1, "c.D": 2}]}, "must map one name"),
        ({"n_timesteps": 1, "normalize": "[1, 2]"}, "must be a bool or VecNormalize's kwargs"),
    ],
)
def test_bad_entries_say_what_is_wrong(hyperparams: dict, message: str):
    with pytest.raises(CliError, match=message):
        preprocess_hyperparams(hyperparams)


def test_files_keyed_by_env_with_default_and_rl_zoo3_config_files(tmp_path):
    path = tmp_path / "mine.yml"
    path.write_text("default: &d\n  n_timesteps: !!float 1e4\n  policy: MlpPolicy\nPendulum-v1:\n  <<: *d\n  gamma: 0.9\n")
    hp, saved = read_hyperparameters(str(path), "Pendulum-v1", {"gamma": 0.95})
    assert hp == {"n_timesteps": 1e4, "policy": "MlpPolicy", "gamma": 0.95} and list(saved) == sorted(saved)
    assert read_hyperparameters(str(path), "CartPole-v1")[0] == {"n_timesteps": 1e4, "policy": "MlpPolicy"}
    # rl-zoo3's own config.yml: an OrderedDict written by yaml.dump, read here without the unsafe loader
    zoo_config = tmp_path / "config.yml"
    zoo_config.write_text("!!python/object/apply:collections.OrderedDict\n- - - batch_size\n    - 256\n  - - n_timesteps\n"
                          "    - 20000\n  - - policy\n    - MlpPolicy\n")  # fmt: skip
    content = load_yaml(str(zoo_config))
    assert content == {"batch_size": 256, "n_timesteps": 20000, "policy": "MlpPolicy"} and is_run_config(content)
    evil = tmp_path / "evil.yml"
    evil.write_text("Pendulum-v1: !!python/object/apply:os.system ['true']\n")
    with pytest.raises(CliError, match="not a valid hyperparameter file"):
        load_yaml(str(evil))
    path.write_text("CartPole-v1:\n  n_timesteps: 10\n")
    with pytest.raises(CliError, match="no hyperparameters for Pendulum-v1"):
        read_hyperparameters(str(path), "Pendulum-v1")
