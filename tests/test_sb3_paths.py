"""SB3's module paths in sbx_fast: every module of ``stable_baselines3``, ``stable_baselines3.common`` and
``stable_baselines3.her`` exists at the same path under ``sbx_fast``, and every public name SB3 has there (recorded in
tests/data/sb3_public_names.json by tests/sb3_names.py) is either importable or raises an error that says sbx_fast
does not offer it, and why. An SB3 script whose imports say ``sbx_fast`` instead of ``stable_baselines3`` runs.

Only the ``bench`` test needs SB3 installed: it checks that the recorded names are still SB3's.
"""

from __future__ import annotations

import importlib
import importlib.util
import pathlib
import re
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sbx_fast.common._compat import NotOfferedAttributeError, NotOfferedError, NotOfferedImportError


def _load_sb3_names():
    path = pathlib.Path(__file__).resolve().with_name("sb3_names.py")
    spec = importlib.util.spec_from_file_location("sb3_names", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


sb3_names = _load_sb3_names()
RECORDED = sb3_names.load_recorded()

# SB3 modules sbx_fast does not mirror, and why.
NOT_MIRRORED = {
    "stable_baselines3.common.vec_env.patch_gym": "no public names: it adapts OpenAI Gym envs; sbx_fast takes gymnasium envs",
}
MIRRORED = sorted(set(RECORDED["modules"]) - set(NOT_MIRRORED))

# SB3's algorithms (being added one by one: the test fails for each one not registered yet) and sbx_fast's own.
SB3_ALGORITHMS = ["A2C", "DDPG", "DQN", "PPO", "SAC", "TD3"]
ALGORITHMS = [*SB3_ALGORITHMS, "TQC", "DroQ", "CrossQ"]


def sbx_module_name(sb3_module: str) -> str:
    return "sbx_fast" + sb3_module[len("stable_baselines3") :]


def _from_import(module_name: str, name: str) -> None:
    exec(f"from {module_name} import {name}", {})


def _declared_missing(module) -> dict[str, str]:
    getattr_ = module.__dict__.get("__getattr__")
    return dict(getattr(getattr_, "not_offered", {}))


# ---------------------------------------------------------------- every SB3 module and name


@pytest.mark.parametrize("sb3_module", MIRRORED)
def test_sb3_names_are_offered_or_explained(sb3_module):
    module = importlib.import_module(sbx_module_name(sb3_module))
    names = RECORDED["modules"][sb3_module]
    if sb3_module == "stable_baselines3":
        names = [name for name in names if name not in SB3_ALGORITHMS]  # test_top_level_algorithms checks them
    problems = []
    for name in names:
        try:
            _from_import(module.__name__, name)
        except NotOfferedImportError as e:
            message = str(e)
            if not message.startswith(f"sbx_fast does not offer {sb3_module}.{name}: ") or len(message) < 60:
                problems.append(f"{name}: unclear message {message!r}")
            with pytest.raises(NotOfferedAttributeError) as attribute_error:
                getattr(module, name)
            if str(attribute_error.value) != message:
                problems.append(f"{name}: attribute access says {attribute_error.value!r}, the import {message!r}")
            if hasattr(module, name):
                problems.append(f"{name}: hasattr is True")
        except ImportError as e:
            problems.append(f"{name}: neither importable nor explained ({e})")
        else:
            assert hasattr(module, name)
    assert not problems, f"{module.__name__}:\n" + "\n".join(problems)


@pytest.mark.parametrize("sb3_module", MIRRORED)
def test_declared_missing_names_are_sb3_names_sbx_fast_lacks(sb3_module):
    """A declaration is neither a typo (a name SB3 does not have there) nor stale (a name the module now defines)."""
    module = importlib.import_module(sbx_module_name(sb3_module))
    declared = _declared_missing(module)
    assert set(declared) <= set(RECORDED["modules"][sb3_module]), set(declared) - set(RECORDED["modules"][sb3_module])
    stale = sorted(set(declared) & set(vars(module)))
    assert not stale, f"{module.__name__} defines {stale}: remove them from its missing_names(...)"
    assert all(reason and not reason.endswith(".") for reason in declared.values())


def test_modules_not_mirrored_have_no_public_names():
    for sb3_module in NOT_MIRRORED:
        assert RECORDED["modules"][sb3_module] == []


@pytest.mark.parametrize("name", ALGORITHMS)
def test_top_level_algorithms(name):
    import sbx_fast
    from sbx_fast.common.base_class import BaseAlgorithm

    namespace: dict = {}
    exec(f"from sbx_fast import {name}", namespace)
    assert issubclass(namespace[name], BaseAlgorithm)
    assert name in sbx_fast.__all__


def test_top_level_names():
    import sbx_fast
    from sbx_fast import __version__, get_system_info
    from sbx_fast.common.utils import get_system_info as utils_get_system_info

    assert isinstance(__version__, str) and __version__ == sbx_fast.__version__
    assert get_system_info is utils_get_system_info
    assert "get_system_info" in sbx_fast.__all__ and "get_system_info" in dir(sbx_fast)
    from sbx_fast import HerReplayBuffer
    from sbx_fast.her import HerReplayBuffer as her_buffer

    assert HerReplayBuffer is her_buffer and "HerReplayBuffer" in sbx_fast.__all__
    with pytest.raises(AttributeError, match=r"^sbx_fast does not offer stable_baselines3\.HER: .*HerReplayBuffer"):
        sbx_fast.HER  # noqa: B018


# ---------------------------------------------------------------- the errors


def test_from_import_of_a_missing_name_shows_the_message():
    with pytest.raises(ImportError) as info:
        from sbx_fast.common.utils import polyak_update  # noqa: F401
    assert isinstance(info.value, NotOfferedError) and isinstance(info.value, NotOfferedImportError)
    assert "cannot import name" not in str(info.value)
    assert str(info.value).startswith("sbx_fast does not offer stable_baselines3.common.utils.polyak_update: ")
    assert "soft_update" in str(info.value)


def test_attribute_access_of_a_missing_name_is_an_attribute_error_with_the_message():
    import sbx_fast.common.torch_layers as torch_layers

    with pytest.raises(AttributeError, match=r"NatureCNN.*flax modules \(sbx_fast\.nets\).*policy_kwargs"):
        torch_layers.NatureCNN  # noqa: B018
    assert not hasattr(torch_layers, "NatureCNN")
    assert getattr(torch_layers, "NatureCNN", None) is None


def test_from_import_in_a_function_and_from_a_package():
    def import_inside():
        from sbx_fast.common.vec_env import VecVideoRecorder  # noqa: F401

    with pytest.raises(NotOfferedImportError, match=r"stable_baselines3\.common\.vec_env\.VecVideoRecorder"):
        import_inside()
    with pytest.raises(NotOfferedImportError, match=r"stable_baselines3\.common\.env_util\.make_atari_env: "):
        _from_import("sbx_fast.common.env_util", "make_atari_env")


def test_unknown_names_keep_python_errors():
    import sbx_fast.common.utils as utils

    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'") as info:
        utils.no_such_name  # noqa: B018
    assert not isinstance(info.value, NotOfferedError)
    with pytest.raises(ImportError, match="cannot import name 'no_such_name'") as info:
        _from_import("sbx_fast.common.utils", "no_such_name")
    assert not isinstance(info.value, NotOfferedError)


def test_torch_free():
    """Every mirrored module imports without torch, and ``import sbx_fast`` + get_system_info() loads no JAX."""
    modules = [sbx_module_name(m) for m in MIRRORED]
    code = (
        "import sys, importlib, sbx_fast\n"
        "sbx_fast.get_system_info(print_info=False)\n"
        "assert 'jax' not in sys.modules, 'get_system_info imported JAX'\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module(name)\n"
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]


# ---------------------------------------------------------------- what sbx_fast offers at SB3's paths


def test_get_system_info(capsys):
    from sbx_fast import get_system_info
    from sbx_fast.version import __version__

    info, text = get_system_info()
    assert list(info) == ["OS", "Python", "sbx_fast", "JAX", "jaxlib", "Numpy", "Gymnasium"]
    assert info["sbx_fast"] == __version__ and info["Numpy"] == np.__version__ and info["Gymnasium"] == gym.__version__
    assert text == "".join(f"- {key}: {value}\n" for key, value in info.items())
    assert text in capsys.readouterr().out
    assert get_system_info(print_info=False)[1] == text and capsys.readouterr().out == ""


def test_goal_selection_strategy():
    from sbx_fast.her import GoalSelectionStrategy
    from sbx_fast.her.goal_selection_strategy import KEY_TO_GOAL_STRATEGY

    assert [(s.name, s.value) for s in GoalSelectionStrategy] == [("FUTURE", 0), ("FINAL", 1), ("EPISODE", 2)]
    assert KEY_TO_GOAL_STRATEGY == {
        "future": GoalSelectionStrategy.FUTURE,
        "final": GoalSelectionStrategy.FINAL,
        "episode": GoalSelectionStrategy.EPISODE,
    }


def test_reexports_are_the_same_objects():
    from sbx_fast.common import base_class, buffers, env_util, preprocessing, rollout_buffer
    from sbx_fast.common.vec_env import make_vec_env, util

    assert buffers.RolloutBuffer is rollout_buffer.RolloutBuffer
    assert buffers.DictRolloutBuffer is rollout_buffer.DictRolloutBuffer
    assert env_util.is_wrapped is util.is_wrapped and env_util.unwrap_wrapper is util.unwrap_wrapper
    assert make_vec_env is env_util.make_vec_env
    assert preprocessing.check_for_nested_spaces is util.check_for_nested_spaces
    assert base_class.maybe_make_env("CartPole-v1", 0).spec.id == "CartPole-v1"


def test_utils_helpers():
    from sbx_fast.common.utils import check_shape_equal, explained_variance, is_vectorized_observation, zip_strict

    y = np.array([1.0, 2.0, 4.0])
    assert explained_variance(y, y) == 1.0
    assert explained_variance(np.zeros(3), y) == pytest.approx(0.0)  # no better than predicting a constant
    assert np.isnan(explained_variance(y, np.ones(3)))
    check_shape_equal(spaces.Box(0, 1, (2,)), spaces.Box(-1, 1, (2,)))
    with pytest.raises(AssertionError, match="same shape"):
        check_shape_equal(spaces.Box(0, 1, (2,)), spaces.Box(0, 1, (3,)))
    with pytest.raises(AssertionError, match="same keys"):
        check_shape_equal(spaces.Dict(a=spaces.Box(0, 1)), spaces.Dict(b=spaces.Box(0, 1)))
    box = spaces.Box(-1, 1, (3,))
    assert not is_vectorized_observation(np.zeros(3), box) and is_vectorized_observation(np.zeros((4, 3)), box)
    assert not is_vectorized_observation(np.int64(1), spaces.Discrete(3))
    assert is_vectorized_observation(np.array([1, 2]), spaces.Discrete(3))
    with pytest.raises(ValueError):
        is_vectorized_observation(np.zeros(5), box)
    assert list(zip_strict([1, 2], "ab")) == [(1, "a"), (2, "b")]
    with pytest.raises(ValueError):
        list(zip_strict([1, 2], "abc"))


def test_save_util_helpers(tmp_path):
    from types import SimpleNamespace

    from sbx_fast.common.save_util import (
        is_json_serializable,
        load_from_pkl,
        recursive_getattr,
        recursive_setattr,
        save_to_pkl,
    )

    assert is_json_serializable({"a": [1, 2.5, "x"]}) and not is_json_serializable(np.zeros(2))
    save_to_pkl(tmp_path / "obj", {"x": 1})
    assert (tmp_path / "obj.pkl").exists() and load_from_pkl(tmp_path / "obj") == {"x": 1}
    obj = SimpleNamespace(policy=SimpleNamespace(squash_output=True))
    assert recursive_getattr(obj, "policy.squash_output") is True
    assert recursive_getattr(obj, "policy.missing.deeper", 7) == 7
    recursive_setattr(obj, "policy.squash_output", False)
    recursive_setattr(obj, "top", 3)
    assert obj.policy.squash_output is False and obj.top == 3


SPACES = [
    spaces.Box(-1, 1, (3,)),
    spaces.Box(0, 255, (4, 5, 3), np.uint8),
    spaces.Box(0, 255, (3, 4, 5), np.uint8),
    spaces.Discrete(4),
    spaces.MultiDiscrete([2, 3]),
    spaces.MultiBinary(3),
    spaces.Dict(a=spaces.Box(-1, 1, (2,)), b=spaces.Discrete(3)),
]


def test_preprocessing_helpers():
    from sbx_fast.common.preprocessing import (
        get_action_dim,
        get_flattened_obs_dim,
        get_obs_shape,
        is_image_space_channels_first,
    )

    assert [get_obs_shape(s) for s in SPACES] == [(3,), (4, 5, 3), (3, 4, 5), (1,), (2,), (3,), {"a": (2,), "b": (1,)}]
    assert [get_flattened_obs_dim(s) for s in SPACES] == [3, 60, 60, 4, 5, 3, 5]
    assert [get_action_dim(s) for s in SPACES[:1] + SPACES[3:6]] == [3, 1, 2, 3]
    assert not is_image_space_channels_first(SPACES[1]) and is_image_space_channels_first(SPACES[2])


# ---------------------------------------------------------------- an SB3 script, imports rewritten

SB3_SCRIPT = """
import gymnasium as gym
import numpy as np

from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import NormalActionNoise

env = gym.make("Pendulum-v1")
n_actions = env.action_space.shape[-1]
action_noise = NormalActionNoise(mean=np.zeros(n_actions), sigma=0.1 * np.ones(n_actions))
model = SAC(
    "MlpPolicy", env, action_noise=action_noise, learning_starts=10, batch_size=32, buffer_size=1000,
    policy_kwargs=dict(net_arch=[32, 32]), seed=0,
)
eval_env = Monitor(gym.make("Pendulum-v1"))
eval_callback = EvalCallback(eval_env, eval_freq=100, n_eval_episodes=1, deterministic=True)
model.learn(total_timesteps=200, callback=eval_callback)
mean_reward, std_reward = evaluate_policy(model, eval_env, n_eval_episodes=1)

vec_env = make_vec_env("CartPole-v1", n_envs=2, seed=0)
model = PPO("MlpPolicy", vec_env, n_steps=32, batch_size=32, n_epochs=1, policy_kwargs=dict(net_arch=[16]), seed=0)
model.learn(total_timesteps=128)
obs = vec_env.reset()
for _ in range(20):
    action, _states = model.predict(obs, deterministic=True)
    obs, rewards, dones, info = vec_env.step(action)
"""


def test_sb3_script_runs_with_its_imports_rewritten():
    script = re.sub(r"^(from|import) stable_baselines3\b", r"\1 sbx_fast", SB3_SCRIPT, flags=re.MULTILINE)
    assert "stable_baselines3" not in script and script.count("sbx_fast") == 6
    namespace: dict = {}
    exec(compile(script, "<sb3 script>", "exec"), namespace)
    eval_callback = namespace["eval_callback"]
    assert eval_callback.n_calls == 200 and np.isfinite(eval_callback.last_mean_reward)
    assert np.isfinite(namespace["mean_reward"])
    assert namespace["model"].num_timesteps == 128 and namespace["obs"].shape == (2, 4)


# ---------------------------------------------------------------- the recorded data is SB3's


@pytest.mark.bench
def test_recorded_names_are_the_installed_sb3s():
    installed = sb3_names.installed_names()
    assert installed["modules"] == RECORDED["modules"], (
        f"SB3 {installed['stable_baselines3_version']} is installed, the data was recorded from "
        f"SB3 {RECORDED['stable_baselines3_version']}: run python tests/sb3_names.py --record"
    )


@pytest.mark.bench
def test_helpers_agree_with_sb3():
    from stable_baselines3.common import preprocessing as sb3_preprocessing
    from stable_baselines3.common import utils as sb3_utils

    from sbx_fast.common import preprocessing, utils

    for space in SPACES:
        assert preprocessing.get_obs_shape(space) == sb3_preprocessing.get_obs_shape(space)
        assert preprocessing.get_flattened_obs_dim(space) == sb3_preprocessing.get_flattened_obs_dim(space)
        if not isinstance(space, spaces.Dict):
            assert preprocessing.get_action_dim(space) == sb3_preprocessing.get_action_dim(space)
        if preprocessing.is_image_space(space):
            assert preprocessing.is_image_space_channels_first(space) == sb3_preprocessing.is_image_space_channels_first(space)
        sample = space.sample()
        batch = {k: np.stack([v, v]) for k, v in sample.items()} if isinstance(space, spaces.Dict) else np.stack([sample] * 2)
        for obs in (sample, batch):
            assert utils.is_vectorized_observation(obs, space) == sb3_utils.is_vectorized_observation(obs, space)
    rng = np.random.default_rng(0)
    y_true, y_pred = rng.normal(size=20), rng.normal(size=20)
    assert utils.explained_variance(y_pred, y_true) == pytest.approx(sb3_utils.explained_variance(y_pred, y_true))
    info = utils.get_system_info(print_info=False)[0]
    assert set(info) & set(sb3_utils.get_system_info(print_info=False)[0]) == {"OS", "Python", "Numpy", "Gymnasium"}
