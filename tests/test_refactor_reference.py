"""The same seeds give the same parameters as the code before the architecture move (issue 21).

``tests/data/refactor_reference.npz`` holds the parameters of short SAC, CrossQ and PPO runs on the host drivers
and of SAC on the device driver (the JAX Pendulum), recorded on the code before the drivers and algorithm folders
were split out. On CPU the runs must reproduce them bit for bit. Regenerate (only after a deliberate change of
behaviour) with ``python tests/test_refactor_reference.py --record``.
"""

from __future__ import annotations

import pathlib
import sys

import gymnasium as gym
import jax
import numpy as np
import pytest

REFERENCE = pathlib.Path(__file__).parent / "data" / "refactor_reference.npz"
NET = dict(net_arch=[32, 32])


def _leaves(model) -> list[np.ndarray]:
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(model.state)]


def _run(name: str) -> list[np.ndarray]:
    from sbx_fast import PPO, SAC, CrossQ

    if name == "sac":
        model = SAC("MlpPolicy", gym.make("Pendulum-v1"), learning_starts=64, batch_size=32, policy_kwargs=NET, seed=3)
        model.learn(300)
    elif name == "sac_utd4":
        model = SAC(
            "MlpPolicy",
            gym.make("Pendulum-v1"),
            learning_starts=64,
            batch_size=32,
            gradient_steps=4,
            train_freq=2,
            policy_kwargs=NET,
            seed=4,
        )
        model.learn(300)
    elif name == "crossq":
        model = CrossQ(
            "MlpPolicy",
            gym.make("Pendulum-v1"),
            learning_starts=64,
            batch_size=32,
            seed=5,
            policy_kwargs=dict(net_arch=dict(pi=[32, 32], qf=[64, 64])),
        )
        model.learn(300)
    elif name == "ppo":
        model = PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=64, batch_size=32, n_epochs=2, policy_kwargs=NET, seed=6)
        model.learn(256)
    elif name == "sac_device":
        from sbx_fast.envs.pendulum import Pendulum

        model = SAC("MlpPolicy", Pendulum(), n_envs=4, learning_starts=64, batch_size=32, policy_kwargs=NET, seed=7)
        model.learn(400)
    else:
        raise KeyError(name)
    return _leaves(model)


RUNS = ["sac", "sac_utd4", "crossq", "ppo", "sac_device"]


@pytest.mark.skipif(jax.default_backend() != "cpu", reason="the reference was recorded with XLA's CPU backend")
@pytest.mark.parametrize("name", RUNS)
def test_same_parameters_as_before_the_move(name: str) -> None:
    reference = np.load(REFERENCE)
    leaves = _run(name)
    expected = [reference[f"{name}/{i}"] for i in range(int(reference[f"{name}/n"]))]
    assert len(leaves) == len(expected)
    same_jax = str(reference["jax_version"]) == jax.__version__
    for got, want in zip(leaves, expected, strict=True):
        assert got.shape == want.shape and got.dtype == want.dtype
        if same_jax:
            np.testing.assert_array_equal(got, want)
        else:  # another XLA may fuse differently: equal up to float rounding after a few hundred updates
            np.testing.assert_allclose(got, want, rtol=1e-3, atol=1e-4)


if __name__ == "__main__" and "--record" in sys.argv:
    arrays: dict[str, np.ndarray] = {"jax_version": np.asarray(jax.__version__)}
    for run in RUNS:
        leaves = _run(run)
        arrays[f"{run}/n"] = np.asarray(len(leaves))
        arrays.update({f"{run}/{i}": leaf for i, leaf in enumerate(leaves)})
    np.savez_compressed(REFERENCE, **arrays)
    print(f"wrote {REFERENCE} ({len(arrays)} arrays)")
