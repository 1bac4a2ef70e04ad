"""Every entry of rl-zoo3's own hyperparameter files (tests/data/rlzoo, rl-zoo3 2.9.2, MIT) and of the shipped
files (sbx_fast/zoo/hyperparams) read as ``sbx-fast train --conf-file`` reads it, and its model built.

An entry whose env gymnasium does not have here (pybullet, MiniGrid, robotics, Atari, Box2D without box2d,
MuJoCo v2/v3) is skipped with the reason; one whose env we have but that sbx_fast refuses is listed in REFUSED
with the reason, and the test fails if that list changes. The default run checks every constructor's arguments
(``_init_setup_model=False``, no networks built); ``-m expensive`` builds every model
(``python -m pytest -m expensive tests/test_zoo_files.py -s`` prints the count).
"""

from __future__ import annotations

import functools
import os
import warnings

import gymnasium as gym
import pytest

import sbx_fast.envs  # noqa: F401 (the robots' ids)
from sbx_fast.cli import exported_algos
from sbx_fast.common.errors import CliError
from sbx_fast.zoo.config_file import load_yaml, read_hyperparameters, shipped_file
from sbx_fast.zoo.experiment import build_env, build_model
from sbx_fast.zoo.literals import check_hyperparams
from sbx_fast.zoo.preprocess import ZooSettings, preprocess_hyperparams

DATA = os.path.join(os.path.dirname(__file__), "data", "rlzoo")
ZOO_ALGOS = ("a2c", "crossq", "ddpg", "dqn", "ppo", "sac", "td3", "tqc")
SHIPPED_ALGOS = ("a2c", "crossq", "ddpg", "dqn", "droq", "ppo", "sac", "td3", "tqc")
OFF_POLICY = ("crossq", "ddpg", "dqn", "droq", "sac", "td3", "tqc")

# Entries of envs we have that sbx_fast refuses, and why (the test fails when this changes). None now: PPO's
# clip_range may reach 0 at the very end of training, as rl-zoo3's lin_0.2 does (SB3 accepts it).
REFUSED: dict[tuple[str, str], str] = {}


def _entries(folder: str, algos: tuple[str, ...]) -> list[tuple[str, str, str]]:
    out = []
    for algo in algos:
        path = os.path.join(folder, f"{algo}.yml") if folder else shipped_file(algo)
        out += [(path, algo, env_id) for env_id in load_yaml(path)]
    return out


def _skip_reason(algo: str, env_id: str, hyperparams: dict) -> str | None:
    """Why an entry's env is not one we have (None: we have it)."""
    return _env_missing(env_id)  # (the files' CnnPolicy entries are all of Atari or Box2D envs, missing here)


@functools.cache
def _env_missing(env_id: str) -> str | None:
    if env_id == "atari":
        return "Atari (ale-py and CnnPolicy)"
    if env_id not in gym.registry:
        for key, why in (("Bullet", "pybullet"), ("MiniGrid", "minigrid"), ("Fetch", "gymnasium-robotics"),
                         ("Panda", "panda-gym"), ("parking", "highway-env"), ("donkey", "gym-donkeycar")):  # fmt: skip
            if key in env_id:
                return f"{env_id}: needs {why}"
        return f"{env_id}: not a gymnasium id here (a third-party package's env)"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gym.make(env_id).close()
    except (gym.error.Error, ImportError) as e:
        return f"{env_id}: {type(e).__name__}: {str(e).splitlines()[0][:100]}"
    return None


@functools.cache
def _plain_env(env_id: str) -> object:
    return build_env(env_id, ZooSettings(), 1, seed=0)


def _build(path: str, algo: str, env_id: str, setup: bool) -> tuple[str, str | None]:
    """("built" | "skipped" | "refused", reason)."""
    target = env_id
    if env_id == "default":  # rl-zoo3's entry for unlisted envs: tried on a classic-control env of the right kind
        target = "CartPole-v1" if algo == "dqn" else "Pendulum-v1"
    hyperparams, _ = read_hyperparameters(path, target if env_id == "default" else env_id)
    if env_id == "default":
        hyperparams = dict(load_yaml(path)["default"])
    reason = _skip_reason(algo, target, hyperparams)
    if reason is not None:
        return "skipped", reason
    algo_cls = exported_algos()[algo]
    try:
        check_hyperparams(algo_cls, hyperparams)
        settings = preprocess_hyperparams(hyperparams)
        if algo in OFF_POLICY:  # the files' 1e6 transitions: the buffer's size does not change what is checked
            settings.model_kwargs["buffer_size"] = min(int(settings.model_kwargs.get("buffer_size", 1_000_000)), 2_000)
        if not setup:
            settings.model_kwargs["_init_setup_model"] = False
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if not setup:  # the arguments alone: one env per id serves every entry
                build_model(algo_cls, settings, _plain_env(target), seed=0)
                return "built", None
            env = build_env(target, settings, min(settings.n_envs, 4), seed=0)
            try:
                build_model(algo_cls, settings, env, seed=0)
            finally:
                env.close()
    except CliError as e:
        return "refused", str(e)
    return "built", None


def _check_all(entries: list[tuple[str, str, str]], setup: bool) -> dict[str, list]:
    results: dict[str, list] = {"built": [], "skipped": [], "refused": []}
    for path, algo, env_id in entries:
        status, reason = _build(path, algo, env_id, setup)
        results[status].append((algo, env_id, reason))
    print(f"\nbuilt {len(results['built'])} models; refused {len(results['refused'])}; skipped {len(results['skipped'])}")
    for status in ("refused", "skipped"):
        for algo, env_id, reason in results[status]:
            print(f"  {status:8s} {algo:7s} {env_id:36s} {reason}")
    return results


def _assert_refusals(results: dict[str, list], setup: bool) -> None:
    refused = {(algo, env_id) for algo, env_id, _ in results["refused"]}
    expected = set(REFUSED) if setup else set()  # PPO checks its clip_range when it builds its networks
    assert refused == expected, results["refused"]
    for algo, env_id, reason in results["refused"]:
        assert "clip_range" in reason, (algo, env_id, reason)


def test_every_rl_zoo_entry_of_our_envs_takes_our_constructors():
    results = _check_all(_entries(DATA, ZOO_ALGOS), setup=False)
    _assert_refusals(results, setup=False)
    assert len(results["built"]) >= 74
    assert {algo for algo, _, _ in results["built"]} == set(ZOO_ALGOS)
    assert not any(env == "HalfCheetah-v4" for _, env, _ in results["skipped"])  # MuJoCo's v4 tasks are here


def test_every_shipped_entry_builds_its_model_arguments():
    results = _check_all(_entries("", SHIPPED_ALGOS), setup=False)
    assert not results["refused"], results["refused"]
    built = {(algo, env) for algo, env, _ in results["built"]}
    for algo in SHIPPED_ALGOS:
        if algo != "dqn":
            assert (algo, "Pendulum-v1") in built
            assert (algo, "HalfCheetah-v5") in built
            assert (algo, "sbx_fast/ElasticQuadruped-v0") in built and (algo, "sbx_fast/TendonNeck-v0") in built
    for algo in ("dqn", "ppo", "a2c"):
        assert (algo, "CartPole-v1") in built


@pytest.mark.expensive
def test_every_rl_zoo_entry_of_our_envs_builds_its_model():
    results = _check_all(_entries(DATA, ZOO_ALGOS) + _entries("", SHIPPED_ALGOS), setup=True)
    _assert_refusals(results, setup=True)
    assert len(results["built"]) >= 183  # measured: 73 of rl-zoo3's entries and 110 shipped ones
