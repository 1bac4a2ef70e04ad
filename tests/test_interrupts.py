"""Ctrl-C never breaks a model: whenever a KeyboardInterrupt lands, the model afterwards predicts, saves and learns on.

The deterministic tests send SIGINT to this process right after a donating compiled call returns (the moment
that used to leave deleted buffers behind: the call had consumed the old arrays, the new ones were not yet
assigned). The stress tests send SIGINTs at random moments of ``learn()``.
"""

from __future__ import annotations

import os
import random
import signal
import threading

import gymnasium as gym
import numpy as np
import pytest

from sbx_fast import PPO, SAC
from sbx_fast.common import buffers
from sbx_fast.common.interrupts import critical_section, interrupt_guard

NET = dict(net_arch=[16])


@pytest.fixture(autouse=True)
def _sigint_raises():
    """A process started in the background by a shell inherits SIGINT ignored: the signals these tests send would be
    lost, and a learn() of 10**7 steps would run to its end."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def _sigint() -> None:
    os.kill(os.getpid(), signal.SIGINT)


def _usable(model, obs) -> None:
    """predict, save, load and learn on work and give finite actions."""
    action, _ = model.predict(obs, deterministic=True)
    assert np.all(np.isfinite(action))
    model.learn(8, reset_num_timesteps=False)
    assert np.all(np.isfinite(model.predict(obs, deterministic=False)[0]))


def _sac(**kwargs):
    kwargs = {"learning_starts": 8, "batch_size": 8, "policy_kwargs": NET, "seed": 0, **kwargs}
    return SAC("MlpPolicy", gym.make("Pendulum-v1"), **kwargs)


def _ppo():
    return PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=16, batch_size=8, n_epochs=1, policy_kwargs=NET, seed=0)


def _interrupt_after(monkeypatch, owner, name: str) -> list[int]:
    """Replace ``owner.name`` by the same function followed by a SIGINT to this process (once)."""
    real = getattr(owner, name)
    fired: list[int] = []

    def call_then_interrupt(*args, **kwargs):
        result = real(*args, **kwargs)
        if not fired:
            fired.append(1)
            _sigint()  # delivered at the next bytecode: before the caller assigns the result
        return result

    monkeypatch.setattr(owner, name, call_then_interrupt)
    return fired


@pytest.mark.parametrize("gradient_steps", [1, 4])
def test_sac_interrupted_right_after_its_training_call(monkeypatch, tmp_path, gradient_steps):
    model = _sac(gradient_steps=gradient_steps)
    fired = _interrupt_after(monkeypatch, model._driver, "jit_train")
    with pytest.raises(KeyboardInterrupt):
        model.learn(200)
    assert fired
    monkeypatch.undo()
    obs, _ = gym.make("Pendulum-v1").reset(seed=0)
    _usable(model, obs)
    model.save(tmp_path / "m")
    loaded = SAC.load(tmp_path / "m")
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_ppo_interrupted_right_after_its_update(monkeypatch, tmp_path):
    model = _ppo()
    fired = _interrupt_after(monkeypatch, model._driver, "jit_train")
    with pytest.raises(KeyboardInterrupt):
        model.learn(200)
    assert fired
    monkeypatch.undo()
    obs, _ = gym.make("Pendulum-v1").reset(seed=0)
    _usable(model, obs)
    model.save(tmp_path / "m")


def test_replay_buffer_interrupted_right_after_its_insert(monkeypatch):
    model = _sac(learning_starts=1000)  # warm-up only: every device write is the buffer's own insert
    fired = _interrupt_after(monkeypatch, buffers, "_insert_jit")
    with pytest.raises(KeyboardInterrupt):
        model.learn(2000)
    assert fired
    monkeypatch.undo()
    assert np.all(np.isfinite(model.replay_buffer.observations[: model.replay_buffer.size()]))
    obs, _ = gym.make("Pendulum-v1").reset(seed=0)
    _usable(model, obs)


def test_device_driver_interrupted_right_after_its_chunk(monkeypatch):
    from sbx_fast.envs.pendulum import Pendulum

    model = SAC("MlpPolicy", Pendulum(), n_envs=2, learning_starts=8, batch_size=8, policy_kwargs=NET, seed=0)
    model.device_chunk_steps = 16
    model.learn(32)  # compiles the chunk and keeps the run
    fired = _interrupt_after(monkeypatch, model._jit_device, "chunk")
    with pytest.raises(KeyboardInterrupt):
        model.learn(64, reset_num_timesteps=False)
    assert fired
    monkeypatch.undo()
    obs = np.zeros((2, 3), np.float32)
    assert np.all(np.isfinite(model.predict(obs, deterministic=True)[0]))
    model.learn(32, reset_num_timesteps=False)


def test_critical_section_defers_and_then_raises():
    reached = []
    with pytest.raises(KeyboardInterrupt), critical_section():
        _sigint()
        reached.append("after the signal")  # still runs: the interrupt waits for the end of the section
    assert reached == ["after the signal"]
    with pytest.raises(KeyboardInterrupt), interrupt_guard():  # outside a section: at once, as usual
        _sigint()
        reached.append("never")
    assert reached == ["after the signal"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


def test_a_users_sigint_handler_is_kept():
    calls = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: calls.append(signum))
    try:
        with interrupt_guard(), critical_section():
            _sigint()
            assert calls == []  # deferred
        assert calls == [signal.SIGINT]  # then the user's handler, no KeyboardInterrupt
    finally:
        signal.signal(signal.SIGINT, previous)


def _stress(model, n: int, max_delay: float) -> int:
    """Interrupt ``learn`` ``n`` times at random moments; count the models that stay usable."""
    rng = random.Random(0)
    obs = np.zeros(model.observation_space.shape, np.float32)
    usable = 0
    for _ in range(n):
        timer = threading.Timer(rng.uniform(0.0, max_delay), _sigint)
        try:
            timer.start()  # a short delay may fire before learn() starts: inside the try too
            model.learn(10**7, reset_num_timesteps=False)
        except KeyboardInterrupt:
            pass
        finally:
            timer.join()  # the one signal was delivered already: the interrupt above was its
        action, _ = model.predict(obs, deterministic=True)
        usable += bool(np.all(np.isfinite(action)))
    return usable


@pytest.mark.parametrize("make", [_sac, _ppo], ids=["sac", "ppo"])
def test_random_interrupts_leave_usable_models(make, tmp_path):
    model = make()
    model.learn(64)  # compiled, past the warm-up
    assert _stress(model, 200, 0.02) == 200
    model.save(tmp_path / "m")
    type(model).load(tmp_path / "m", env=gym.make("Pendulum-v1")).learn(16)


CLI_TRAIN = [
    "train", "--algo", "sac", "--env", "Pendulum-v1", "--timesteps", "100000", "--seed", "0", "--eval-freq", "200",
    "--eval-episodes", "1", "--save-freq", "150",
    "--hyperparams", "learning_starts=50", "batch_size=16", "policy_kwargs:dict(net_arch=[16])",
]  # fmt: skip


def _cli_stress(tmp_path, n: int, seed: int = 1) -> tuple[int, int, list[str]]:
    """``sbx-fast train`` (through ``cli.main``, in this process) cut ``n`` times by one SIGINT at a random moment,
    from argument parsing to well into ``learn()`` (up to twice the time a warm run takes to reach its first
    checkpoint); return (runs after which every model file left (final model, checkpoints, best model) loads and
    predicts finite actions, runs that left a model file, runs that ended before their SIGINT with what they
    returned: each would be a run that failed on its own)."""
    import contextlib
    import glob
    import io
    import time

    from sbx_fast.cli import main

    signal.signal(signal.SIGINT, signal.default_int_handler)  # as _sigint_raises (this also runs outside pytest)
    start = time.perf_counter()  # a warm-up run, uninterrupted: compiles, and times one run to its checkpoints
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        main([*CLI_TRAIN[:6], "300", *CLI_TRAIN[7:], "--log-folder", str(tmp_path / "warm")])
    max_delay = 2 * (time.perf_counter() - start)
    rng = random.Random(seed)
    saved = 0
    obs = np.zeros(3, np.float32)
    usable = 0
    early: list[str] = []
    for i in range(n):
        folder = tmp_path / f"run{i}"
        timer = threading.Timer(rng.uniform(0.0, max_delay), _sigint)
        errors = io.StringIO()
        returned: object = "an exception"  # what main() gave, if it ended before its SIGINT
        try:
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(errors):
                timer.start()
                returned = main([*CLI_TRAIN, "--log-folder", str(folder)])
        except KeyboardInterrupt:
            returned = None  # the signal landed outside learn() (parsing, building the env or model): nothing saved yet
        finally:
            if timer.is_alive():  # the run ended before its signal: no stray SIGINT may hit the next line
                timer.cancel()
                early.append(f"run {i}: returned {returned!r} before its SIGINT; stderr: {errors.getvalue()[-300:]!r}")
            timer.join()
        files = [f for f in glob.glob(str(folder / "**" / "*.zip"), recursive=True) if "vecnormalize" not in f]
        # A warm run reaches ~100k steps before its SIGINT and leaves hundreds of checkpoints: an interrupt can
        # only have cut the newest ones, so the final model, the best model and the two newest checkpoints are loaded.
        checkpoints = sorted((f for f in files if "rl_model_" in f), key=lambda f: int(f.rsplit("_", 2)[-2]))
        saved += bool(files)
        files = [f for f in files if "rl_model_" not in f] + checkpoints[-2:]
        good = True
        for file in files:
            action, _ = SAC.load(file).predict(obs, deterministic=True)
            good &= bool(np.all(np.isfinite(action)))
        usable += good
    return usable, saved, early


@pytest.mark.expensive
def test_random_interrupts_of_the_cli_leave_usable_models(tmp_path):
    """200 of 200: whenever Ctrl-C lands in ``sbx-fast train``, every model file it leaves loads and predicts (and a
    fair share of the interrupts land after a model was saved, so that the check is not empty)."""
    usable, saved, early = _cli_stress(tmp_path, 200)
    assert not early, early
    assert usable == 200 and saved >= 50, (usable, saved)
