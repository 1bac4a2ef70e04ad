#!/usr/bin/env python
"""The benchmark suite: sbx_fast against SB3 / sb3-contrib (PyTorch) and SBX (sbx-rl), per algorithm and env.

Every library trains with the same hyperparameters (``ALGORITHMS`` maps each library's class and argument names;
the values are written once, with canonical names, and translated), and every ratio is sbx_fast's value over
another library's measured in the same run. Five ways to measure (``--mode``, set by the preset):

``run`` (presets ``smoke``, ``cpu``, ``gpu``, ``sac_pendulum``, ``ppo``): one fresh process per library and
    run, the libraries alternated run by run (the first one rotates every seed), over several seeds: steady env
    steps/s and gradient steps/s (from a callback that timestamps every env step: after ``learning_starts + skip``;
    on-policy from the step after the first update, with collection and update time per rollout), the time to the
    first update (the compile: cold, and warm when ``--jax-cache`` is on), peak memory (host RSS; GPU: JAX's
    ``peak_bytes_in_use`` with preallocation off, ``torch.cuda.max_memory_allocated``), ``predict()`` latency
    (p50/p99, warm-up excluded), the final deterministic return (mean, std and 95% interval over seeds), the
    continuity cost of the training actions, and evaluation curves (return against training wall-clock).
``interleaved`` (preset ``family``): one process per (algorithm, UTD) holds every library's model, warms them up
    (buffer filled, everything compiled), then times ``--chunks`` alternating ``learn()`` chunks of the same length
    per model, the order flipping every round, so a load change on a shared machine hits all libraries alike:
    median env steps/s and gradient steps/s over chunks, and the median of the per-round ratios sbx_fast / SBX
    (steadier than the ratio of the medians when the machine's speed drifts).
``device`` (preset ``device``): sbx_fast's device driver (SAC on the JAX Pendulum, the whole loop compiled) for
    each ``--n-envs`` and ``--device-seeds`` (several seeds: ``sbx_fast.train_seeds``, one program vmapped over
    them; the first chunk, which compiles, left out; one seed: an untimed ``learn()`` of the timed length first,
    since the device driver compiles a program per number of chunks), against the host drivers of ``--libs`` on
    gymnasium's Pendulum-v1 (untimed ``learn()`` calls first): env steps/s, gradient steps/s, UTD, ratios to SBX's
    and SB3's host drivers.
``her`` (preset ``her_cost``, bench/her_cost.py before): what Hindsight Experience Replay costs per gradient step,
    sbx_fast's HerReplayBuffer against SB3's: DQN on BitFlippingEnv(n_bits=10) with ``--n-envs`` 2, with HER and
    with the plain Dict buffer, every model in one process, warmed up, then ``--chunks`` alternating timed
    ``learn(--chunk-steps)`` chunks as in ``interleaved``: the median time per gradient step and HER's extra cost.
``oscillators`` (preset ``oscillators``, bench/oscillators.py before): trials/s of the oscillators' CMA-ES on the
    trotting quadruped, the host form (Optuna, one CPU MuJoCo episode a trial, ``--host-trials``) against the
    batched form (a population per compiled MJX call, ``--populations``, median of ``--calls``), with the compile
    and ``cmaes``'s own ask/tell time per generation; ``--parts host,batched`` picks the forms.

    python bench/suite.py --preset smoke                 # a few minutes: Pendulum, every algorithm, tiny budgets
    python bench/suite.py --preset cpu                   # ~40 min on 2 cores: Pendulum, every algorithm, 3 seeds
    python bench/suite.py --preset sac_pendulum          # SAC at UTD 1 and 20, 3 fresh-process runs per library
    python bench/suite.py --preset family --chunks 7     # SAC, TQC, CrossQ, DroQ at UTD 1, 5, 20, interleaved
    python bench/suite.py --preset ppo                   # PPO on CartPole-v1, 8 envs, SB3's defaults
    python bench/suite.py --preset device                # the device driver against the host drivers
    python bench/suite.py --preset her_cost              # ~2 minutes on 2 cores (--libs sbx_fast: without torch / SB3)
    python bench/suite.py --preset oscillators           # --host-trials 10 --populations 8,32 (the CPU record)
    python bench/suite.py --preset oscillators --parts batched --populations 64,512,4096 --jax-platform cuda  # a GPU
    python bench/suite.py --preset gpu                   # one 10-minute call on a GPU machine (bench/README.md)
    python bench/suite.py --report bench/results/suite_cpu.jsonl    # tables and plots of runs already made
    sbx-fast bench --preset smoke                         # the same through the command line

Any option after ``--preset`` overrides the preset's value. Runners (``--libs`` x devices): ``sbx_fast`` and
``sbx`` run on JAX's platform (``--jax-platform``; a second platform adds columns such as ``sbx_fast (cpu)``),
``sb3`` once per ``--torch-device``; ``--torch-compile`` adds SB3's SAC with ``torch.compile``.

Threads: every worker gets the same T (``--threads``): OMP/MKL/OPENBLAS_NUM_THREADS, ``torch.set_num_threads``,
XLA's CPU knobs in XLA_FLAGS, and (what really bounds the pools) its own T cores by ``sched_setaffinity``.

Output under ``--out-dir`` (default bench/results/): ``suite_<name>.md`` (machine, versions, command, hygiene,
the argument table, the tables), ``suite_<name>.jsonl`` (one record per run: the raw record bench/results.py
reads; modes ``her`` and ``oscillators``: one per model / form and population, what the old scripts printed in
``metrics``), and for ``run`` the PNGs ``suite_<name>_speed.png`` and ``suite_<name>_curves_<env>.png``. The report
is rewritten after every run, so a suite cut short still leaves what it measured.

Adding an algorithm is one line in ``ALGORITHMS`` (bench/README.md says how).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import queue
import resource
import shlex
import statistics
import subprocess
import sys
import threading
import time
import traceback
from concurrent.futures import ThreadPoolExecutor
from typing import Any, NamedTuple

_T_PROCESS_START = time.perf_counter()
_HERE = os.path.dirname(os.path.abspath(__file__))

TAG = "@@SUITE "
LIBS = ("sbx_fast", "sbx", "sb3")
LIB_LABEL = {"sbx_fast": "sbx_fast", "sbx": "SBX", "sb3": "SB3"}
ENVS = ("Pendulum-v1", "HalfCheetah-v5", "sbx_fast/ElasticQuadruped-v0")
# Envs whose actions are discrete (everything else is taken as continuous): an algorithm runs only on its kind.
DISCRETE_ENVS = ("CartPole-v1", "Acrobot-v1", "MountainCar-v0", "LunarLander-v3")
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
MODES = ("run", "interleaved", "device", "her", "oscillators")

# ----------------------------------------------------------------------------- the algorithm table


class Algo(NamedTuple):
    """One algorithm of the suite: its class in each library and what kind of algorithm it is.

    :param cls: the class name, in sbx_fast and (unless ``sb3`` / ``sbx`` name another) in the other libraries.
    :param sb3: SB3's module (``sb3_contrib`` for TQC / CrossQ), or ``module.Class``; None: SB3 has none.
    :param sbx: SBX's module, or ``module.Class``; None: SBX has none.
    :param kind: ``"off"`` (replay buffer: batch, UTD, learning_starts) or ``"on"`` (rollouts of n_steps).
    :param action: ``"box"``, ``"discrete"`` or ``"any"``: the action spaces it runs on.
    :param hp: its own canonical hyperparameters (over the shared ones of its kind).
    :param names: per library, where a canonical name goes: ``"policy_kwargs.x"``, another argument name, or
        ``("fixed", value)`` (the library has no such argument and always behaves as ``value``: a different
        canonical value is refused rather than silently run differently).
    :param why_not: per library without it, the reason (shown in the report).
    """

    cls: str
    sb3: str | None = "stable_baselines3"
    sbx: str | None = "sbx"
    kind: str = "off"
    action: str = "box"
    hp: dict[str, Any] = {}  # never mutated: read and copied
    names: dict[str, dict[str, Any]] = {}
    why_not: dict[str, str] = {}


_DROQ_NAMES = {"dropout_rate": "policy_kwargs.dropout_rate", "layer_norm": "policy_kwargs.layer_norm"}

# One line per algorithm: a new one is one more line.
ALGORITHMS: dict[str, Algo] = {
    "sac": Algo("SAC"),
    "tqc": Algo("TQC", sb3="sb3_contrib", hp=dict(top_quantiles_to_drop_per_net=2)),
    "crossq": Algo("CrossQ", sb3="sb3_contrib", hp=dict(policy_delay=3)),  # net_arch [256, 256] for both nets here
    # SBX >= 0.16: DroQ is a configuration of its SAC (sbx.DroQ only raises), whose actor loss takes the min.
    "droq": Algo(
        "DroQ",
        sb3=None,
        sbx="sbx.SAC",
        hp=dict(gradient_steps=20, policy_delay=20, dropout_rate=0.01, layer_norm=True, actor_q_reduction="min"),
        names={"sbx_fast": _DROQ_NAMES, "sbx": dict(_DROQ_NAMES, actor_q_reduction=("fixed", "min"))},
        why_not={"sb3": "SB3 / sb3-contrib have no DroQ (no dropout or layer norm in their critics)"},
    ),
    # The high-UTD toolkit (SBX's, issue 29): the residual SimbaPolicy (each net_arch entry one block, AdamW), and
    # network resets ("mid": one reset halfway between learning_starts and the end of the run, see canonical_hp).
    "sac_simba": Algo("SAC", sb3=None, hp=dict(policy="SimbaPolicy"), why_not={"sb3": "SB3 has no SimbaPolicy"}),
    "sac_resets": Algo("SAC", sb3=None, hp=dict(param_resets="mid"), why_not={"sb3": "SB3 has no param_resets"}),
    "td3": Algo("TD3"),
    "ddpg": Algo("DDPG"),
    "dqn": Algo("DQN", action="discrete"),
    "ppo": Algo("PPO", kind="on", action="any", hp=dict(batch_size=64, n_epochs=10, net_arch=[64, 64])),
    "a2c": Algo("A2C", sbx=None, kind="on", action="any", hp=dict(n_steps=5), why_not={"sbx": "SBX has no A2C"}),
}
ALGOS = tuple(ALGORITHMS)
Target = Any


def _entry(algo: Algo, lib: str) -> tuple[str, str, dict[str, Target]] | None:
    where = {"sbx_fast": "sbx_fast", "sb3": algo.sb3, "sbx": algo.sbx}[lib]
    if where is None:
        return None
    module, _, last = where.rpartition(".")
    if module and last[:1].isupper():  # "module.Class"
        return module, last, dict(algo.names.get(lib, {}))
    return where, algo.cls, dict(algo.names.get(lib, {}))


# algo -> library -> (module, class, {canonical name: where this library takes it}); None: the library has none.
ARG_TABLE: dict[str, dict[str, tuple[str, str, dict[str, Target]] | None]] = {
    name: {lib: _entry(algo, lib) for lib in LIBS} for name, algo in ALGORITHMS.items()
}
NO_ALGO_REASON = {(name, lib): why for name, algo in ALGORITHMS.items() for lib, why in algo.why_not.items()}


class Unsupported(Exception):
    """The library cannot run this configuration."""


def translate(algo: str, lib: str, hp: dict[str, Any]) -> tuple[str, str, dict[str, Any]]:
    """(module, class name, constructor kwargs) of ``algo`` in ``lib`` for the canonical hyperparameters ``hp``."""
    if algo not in ARG_TABLE or lib not in ARG_TABLE[algo]:
        raise Unsupported(f"unknown algorithm/library {algo}/{lib}")
    entry = ARG_TABLE[algo][lib]
    if entry is None:
        raise Unsupported(NO_ALGO_REASON.get((algo, lib), f"{LIB_LABEL[lib]} has no {algo}"))
    module, cls, names = entry
    kwargs: dict[str, Any] = {}
    policy_kwargs: dict[str, Any] = {}
    for name, value in hp.items():
        target = names.get(name, "policy_kwargs.net_arch" if name == "net_arch" else name)
        if isinstance(target, tuple):
            if value != target[1]:
                raise Unsupported(f"{LIB_LABEL[lib]} {cls} has no {name!r}: it always uses {target[1]!r}, not {value!r}")
            continue
        if target.startswith("policy_kwargs."):
            policy_kwargs[target.split(".", 1)[1]] = value
        else:
            kwargs[target] = value
    if policy_kwargs:
        kwargs["policy_kwargs"] = policy_kwargs
    return module, cls, kwargs


def mapping_table_md(hps: dict[str, dict[str, Any]]) -> str:
    """The hyperparameters as each library receives them (markdown); keys "algo" or "algo (env)"."""
    head = "| algo | canonical | " + " | ".join(LIB_LABEL[lib] for lib in LIBS) + " |"
    lines = [head, "|---|---|" + "---|" * len(LIBS)]
    for name, hp in hps.items():
        algo = name.split(" ", 1)[0].rstrip(",")
        cells = []
        for lib in LIBS:
            try:
                module, cls, kwargs = translate(algo, lib, hp)
                cells.append(f"`{module}.{cls}({', '.join(f'{k}={v!r}' for k, v in kwargs.items())})`")
            except Unsupported as e:
                cells.append(f"- ({e})")
        lines.append(f"| {name} | `{hp}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- hyperparameters and presets

SHARED_HP: dict[str, dict[str, Any]] = {
    "off": dict(batch_size=256, net_arch=[256, 256], train_freq=1, gradient_steps=1),
    "on": dict(),
}
# The RL Zoo's learning rate for the SAC family on Pendulum (everything else at the libraries' shared defaults).
ENV_HP: dict[str, dict[str, dict[str, Any]]] = {
    "Pendulum-v1": {a: dict(learning_rate=1e-3) for a in ("sac", "tqc", "droq", "sac_simba", "sac_resets")},
}

# Mode ``her`` (her_cost.py before): SB3's HER performance test, DQN on BitFlippingEnv(n_bits=10) with 2 envs.
HER_ENV = "BitFlippingEnv(n_bits=10)"
HER_HP = dict(
    learning_rate=2e-3, train_freq=1, gradient_steps=2, learning_starts=200, exploration_final_eps=0.02,
    target_update_interval=100, batch_size=256, buffer_size=100_000, seed=0,
)  # fmt: skip
HER_BUFFERS = {"her": "HerReplayBuffer", "plain": "DictReplayBuffer"}
HER_WARMUP_STEPS = 1000  # past learning_starts, everything compiled


# fmt: off
_BASE = dict(
    mode="run", envs="Pendulum-v1", algos=",".join(ALGOS), libs=",".join(LIBS), seeds="0", utds="", n_envs="1",
    steps=4000, droq_steps=2000, ppo_n_steps=1024, ppo_steps=0, learning_starts=1000, eval_freq=0, curve_episodes=1,
    eval_episodes=2, predict_calls=1000, predict_warmup=100, skip=100, threads=1, cpu_jobs=1, gpu_jobs=1, budget_s=0,
    jax_platform="cpu", torch_device="cpu", chunks=7, chunk_steps=0, device_seeds="1,8", vec_steps=2000,
    device_chunk=500, host_steps=2000, parts="host,batched", host_trials=10, populations="8,32", calls=3,
)
PRESETS: dict[str, dict[str, Any]] = {
    "smoke": dict(
        _BASE, steps=600, droq_steps=300, ppo_n_steps=128, learning_starts=200, small_nets=True, eval_freq=300,
        predict_calls=200, predict_warmup=50, skip=20, name="smoke",
    ),
    "cpu": dict(
        _BASE, seeds="0,1,2", ppo_steps=8192, eval_freq=1000, curve_episodes=3, eval_episodes=10, budget_s=2400,
        name="cpu",
    ),
    # GPU runs one at a time; CPU-only runs 6 at a time, each on its own 2 cores; sbx_fast and SBX on the GPU and
    # on the CPU (columns "sbx_fast (cpu)", "SBX (cpu)"), SB3 on both devices.
    "gpu": dict(
        _BASE, envs=",".join(ENVS), steps=3000, droq_steps=1500, ppo_steps=4096, eval_freq=1000, curve_episodes=2,
        eval_episodes=5, threads=2, cpu_jobs=6, budget_s=520, jax_platform="cuda,cpu", torch_device="cpu,cuda",
        torch_compile=True, name="gpu",
    ),
    # SAC on Pendulum-v1 at UTD 1 and 20, each library in a fresh process, 3 runs each (sac_pendulum.py before).
    "sac_pendulum": dict(
        _BASE, algos="sac", seeds="0,1,2", utds="1,20", steps=6000, droq_steps=2200, predict_calls=2000,
        predict_warmup=200, name="sac_pendulum",
    ),
    # The SAC family at UTD 1, 5, 20, every library's model in one process, alternating chunks (family_speed.py
    # before); steps only size the buffers here, the chunks decide what is timed.
    "family": dict(
        _BASE, mode="interleaved", algos="sac,tqc,crossq,droq", utds="1,5,20", steps=100_000, droq_steps=100_000,
        name="family",
    ),
    # PPO on CartPole-v1 with 8 envs and SB3's defaults (n_steps 2048, batch 64, 10 epochs): one rollout of 16,384
    # env steps untimed, two timed (ppo_speed.py before).
    "ppo": dict(
        _BASE, envs="CartPole-v1", algos="ppo", seeds="0,1", n_envs="8", ppo_n_steps=2048, ppo_steps=3 * 8 * 2048,
        name="ppo",
    ),
    # The device driver (JAX Pendulum, n_envs 1/16/256, 1 and 8 seeds) against the host drivers (device_driver.py
    # before).
    "device": dict(
        _BASE, mode="device", algos="sac", libs="sbx_fast,sbx", n_envs="1,16,256", learning_starts=100, name="device",
    ),
    # What HER costs per gradient step (her_cost.py before): DQN on BitFlippingEnv(10), 2 envs, UTD 1 per env step,
    # with HerReplayBuffer and the plain Dict buffer, sbx_fast's and SB3's models in one process, alternating chunks.
    "her_cost": dict(
        _BASE, mode="her", envs=HER_ENV, algos="dqn", libs="sbx_fast,sb3", n_envs="2", chunks=5, chunk_steps=1000,
        name="her_cost",
    ),
    # Trials/s of the oscillators' CMA-ES (oscillators.py before): the host form (Optuna, one CPU MuJoCo episode a
    # trial) against the batched form (a population per compiled MJX call), and cmaes's own ask/tell time.
    "oscillators": dict(
        _BASE, mode="oscillators", envs="sbx_fast/ElasticQuadruped-v0", algos="", libs="sbx_fast", name="oscillators",
    ),
}
# fmt: on


def canonical_hp(algo: str, env_id: str, args: argparse.Namespace, utd: int | None = None, n_envs: int = 1) -> dict[str, Any]:
    """The hyperparameters every library gets for ``algo`` on ``env_id`` under these options (``utd``: gradient steps
    per env step, None: the algorithm's own)."""
    a = ALGORITHMS[algo]
    hp = dict(SHARED_HP[a.kind])
    if a.kind == "off":
        hp["learning_starts"] = args.learning_starts
    else:
        hp["n_steps"] = args.ppo_n_steps
    hp.update(a.hp)
    hp.update(ENV_HP.get(env_id, {}).get(algo, {}))
    if a.kind == "off":
        if utd is not None:
            hp["gradient_steps"] = utd
        hp["buffer_size"] = max(total_steps(algo, args, hp["gradient_steps"], n_envs), 1)
        if hp.get("param_resets") == "mid":
            hp["param_resets"] = [(hp["learning_starts"] + hp["buffer_size"]) // 2]
    if args.small_nets:  # smoke: cheap networks and batches (the same for every library)
        hp["net_arch"] = [64, 64]
        if a.kind == "off" or "batch_size" in hp:
            hp["batch_size"] = 64 if a.kind == "off" else 32
    return hp


def total_steps(algo: str, args: argparse.Namespace, gradient_steps: int = 1, n_envs: int = 1) -> int:
    """Env steps of one run: ``--droq-steps`` at UTD >= 5 (DroQ's 20 too), ``--ppo-steps`` on-policy."""
    if ALGORITHMS[algo].kind == "on":
        return args.ppo_steps or 4 * args.ppo_n_steps * n_envs
    if gradient_steps >= 5 and args.droq_steps:
        return args.droq_steps
    return args.steps


def config_label(algo: str, hp: dict[str, Any], n_envs: int) -> str:
    """ "sac", "sac, UTD 20", "ppo, 8 envs": the algorithm, and what differs from its own defaults."""
    a = ALGORITHMS.get(algo)
    label = algo
    if a is not None and a.kind == "off" and hp.get("gradient_steps", 1) != a.hp.get("gradient_steps", 1):
        label += f", UTD {hp['gradient_steps']}"
    if n_envs > 1:
        label += f", {n_envs} envs"
    return label


# ----------------------------------------------------------------------------- harness: threads, machine, rates


def usable_cores() -> list[int]:
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return list(range(os.cpu_count() or 1))


def xla_flags(threads: int, existing: str = "", thread_flags: bool = True) -> str:
    """XLA_FLAGS with the CPU thread knobs for ``threads`` replacing any given ones (none if not ``thread_flags``)."""
    keep = [f for f in existing.split() if "xla_cpu_multi_thread_eigen" not in f and "intra_op_parallelism_threads" not in f]
    if not thread_flags:
        return " ".join(keep)
    eigen = "true" if threads > 1 else "false"
    # intra_op_parallelism_threads has no leading "--": the form XLA's flag parser accepts (with "--" it aborts).
    return " ".join(keep + [f"--xla_cpu_multi_thread_eigen={eigen}", f"intra_op_parallelism_threads={threads}"])


def machine_info() -> dict[str, Any]:
    info: dict[str, Any] = {"platform": platform.platform(), "python": platform.python_version()}
    try:
        with open("/proc/cpuinfo") as f:
            info["cpu"] = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), "?")
    except OSError:
        info["cpu"] = platform.processor() or "?"
    info["logical_cores"] = os.cpu_count()
    info["usable_cores"] = len(usable_cores())
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        out = subprocess.run(
            ["nvidia-smi", "--query-gpu=name,driver_version,memory.total", "--format=csv,noheader"],
            capture_output=True,
            text=True,
            timeout=30,
        )
        if out.returncode == 0 and out.stdout.strip():
            info["gpus"] = [line.strip() for line in out.stdout.strip().splitlines()]
    return info


def backend_info(lib: str, device: str) -> dict[str, Any]:
    """Which device really ran it, and the float32 matmul precision in force."""
    info: dict[str, Any] = {}
    if lib in ("sbx", "sbx_fast"):
        import jax

        info["jax_devices"] = [str(d) for d in jax.devices()]
        info["jax_device_kind"] = jax.devices()[0].device_kind
        info["jax_backend"] = jax.default_backend()
        info["jax_default_matmul_precision"] = str(jax.config.jax_default_matmul_precision)
    if lib == "sb3":
        import torch

        info["torch_device"] = device
        info["torch_num_threads"] = torch.get_num_threads()
        info["torch_float32_matmul_precision"] = torch.get_float32_matmul_precision()
        info["torch_cuda_matmul_allow_tf32"] = bool(torch.backends.cuda.matmul.allow_tf32)
        if device.startswith("cuda") and torch.cuda.is_available():
            info["torch_cuda_device"] = torch.cuda.get_device_name()
    return info


def step_metrics(
    times: list[float], steps: list[int], t_start: float, learning_starts: int, gradient_steps: int, skip: int
) -> dict[str, float]:
    """Rates from the callback's (time, num_timesteps) trace.

    SB3's loop (which SBX inherits and sbx_fast copies) calls train() right after the callback of step n once
    n > learning_starts, so the interval between the callbacks of steps learning_starts+1 and learning_starts+2
    holds the first update (and its compile). The steady state starts ``skip`` steps later, so a second compile or
    a slow first few updates stay out of it.
    """
    out: dict[str, float] = {}
    if len(times) < 2:
        return out

    def index_at_least(n: int) -> int | None:
        return next((i for i, s in enumerate(steps) if s >= n), None)

    first_learn = index_at_least(learning_starts + 1)
    if first_learn is not None and first_learn > 0:
        out["random_env_steps_per_s"] = (steps[first_learn - 1] - steps[0]) / max(times[first_learn - 1] - times[0], 1e-9)
    if first_learn is None or first_learn + 1 >= len(times):
        return out
    out["time_to_first_update_s"] = times[first_learn + 1] - t_start
    out["first_update_step_s"] = times[first_learn + 1] - times[first_learn]
    steady = index_at_least(learning_starts + 1 + skip)
    if steady is None or steps[-1] - steps[steady] < 1:
        return out
    rate = (steps[-1] - steps[steady]) / max(times[-1] - times[steady], 1e-9)
    out["steady_env_steps_per_s"] = rate
    out["steady_grad_steps_per_s"] = rate * gradient_steps
    out["steady_window_env_steps"] = steps[-1] - steps[steady]
    intervals = sorted(b - a for a, b in zip(times[steady:-1], times[steady + 1 :], strict=True))
    if intervals:  # robust to load spikes from other processes: the median step time
        out["median_step_env_steps_per_s"] = 1.0 / max(intervals[len(intervals) // 2], 1e-9)
    return out


def fmt(x: float | None) -> str:
    if x is None:
        return "-"
    if abs(x) >= 100:
        return f"{x:,.0f}"
    if abs(x) >= 10:
        return f"{x:.1f}"
    if abs(x) >= 1:
        return f"{x:.2f}"
    return f"{x:.3f}"


# ----------------------------------------------------------------------------- runners


def runners(args: argparse.Namespace) -> list[dict[str, Any]]:
    """The (library, device, compile) combinations to run, in their alternation order."""
    out = []
    for lib in args.libs:
        if lib == "sb3":
            for dev in args.torch_device:
                out.append(dict(name=f"sb3-{dev}", lib="sb3", device=dev, compile=False))
            if args.torch_compile:
                for dev in args.torch_device:
                    out.append(dict(name=f"sb3c-{dev}", lib="sb3", device=dev, compile=True, only_algos=["sac"]))
        else:
            for k, platform_ in enumerate(args.jax_platform):  # the first platform is the one ratios are taken of
                name = lib if k == 0 else f"{lib}-{platform_}"
                out.append(dict(name=name, lib=lib, device=platform_, compile=False))
    return out


def runner_label(name: str) -> str:
    if name.startswith("sb3c-"):
        return f"SB3+compile ({name[5:]})"
    if name.startswith("sb3-"):
        return f"SB3 ({name[4:]})"
    for lib in ("sbx_fast", "sbx"):
        if name.startswith(lib + "-"):
            return f"{LIB_LABEL[lib]} ({name[len(lib) + 1 :]})"
    return LIB_LABEL.get(name, name)


RUNNER_COLOR = {"sbx_fast": "C0", "sbx": "C1", "sb3-cpu": "C2", "sb3-cuda": "C3", "sb3c-cpu": "C4", "sb3c-cuda": "C5"}
RUNNER_COLOR.update({"sbx_fast-cpu": "C9", "sbx-cpu": "C8", "sbx_fast-cuda": "C9", "sbx-cuda": "C8"})


def uses_gpu(runner: dict[str, Any]) -> bool:
    return runner["device"].startswith("cuda") or runner["device"] == "gpu"


# ----------------------------------------------------------------------------- workers


def _versions(lib: str) -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    names = {
        "sb3": ("stable_baselines3", "sb3_contrib", "torch", "gymnasium", "numpy", "mujoco"),
        "sbx": ("sbx-rl", "stable_baselines3", "jax", "jaxlib", "flax", "optax", "gymnasium", "numpy", "mujoco"),
        "sbx_fast": ("sbx_fast", "jax", "jaxlib", "flax", "optax", "gymnasium", "numpy", "mujoco"),
    }[lib]
    out = {}
    for name in names:
        with contextlib.suppress(PackageNotFoundError):
            out[name] = version(name)
    return out


def _base_callback(lib: str) -> type:
    if lib == "sbx_fast":
        from sbx_fast.common.callbacks import BaseCallback
    else:
        from stable_baselines3.common.callbacks import BaseCallback
    return BaseCallback


def _sync(model: Any, lib: str) -> None:
    """Wait for JAX's asynchronous dispatch: a training call returns before it has run."""
    if lib == "sbx_fast":
        import jax

        jax.block_until_ready(model.state)
    elif lib == "sbx":
        import jax

        names = ("actor_state", "qf_state", "vf_state")
        jax.block_until_ready([getattr(model.policy, n).params for n in names if hasattr(model.policy, n)])


def _build(spec: dict[str, Any], lib: str, device: str, algo: str, hp: dict[str, Any]) -> tuple[Any, str, dict[str, Any]]:
    """(class, "module.Class", kwargs) of ``algo`` in ``lib``; raises ImportError / Unsupported."""
    import importlib

    module_name, cls_name, kwargs = translate(algo, lib, hp)
    cls = getattr(importlib.import_module(module_name), cls_name, None)
    if cls is None:
        raise Unsupported(f"{module_name} has no {cls_name} (not written yet?)")
    if lib == "sb3":
        import torch

        torch.set_num_threads(spec["threads"])
        kwargs["device"] = device
    return cls, f"{module_name}.{cls_name}", kwargs


def _make_env(lib: str, env_id: str, n_envs: int, seed: int) -> Any:
    """The env argument of the model: the id, or ``n_envs`` copies in the library's own vec env."""
    if env_id.startswith("sbx_fast/"):
        import sbx_fast.envs  # noqa: F401  (registers the ids; SB3 / SBX workers import sbx_fast for this only)
    if n_envs <= 1:
        return env_id
    if lib == "sbx_fast":
        from sbx_fast.common.env_util import make_vec_env
    else:
        from stable_baselines3.common.env_util import make_vec_env
    return make_vec_env(env_id, n_envs=n_envs, seed=seed)


def evaluate(model: Any, env: Any, episodes: int, seed0: int, keep_obs: int = 0) -> tuple[list[float], list[Any]]:
    """Deterministic returns of ``episodes`` episodes (seeds seed0, seed0 + 1, ...): the same loop for every library."""
    returns, observations = [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed0 + i)
        done, total = False, 0.0
        while not done:
            if len(observations) < keep_obs:
                observations.append(obs)
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return returns, observations


def predict_latency(model: Any, observations: list[Any], calls: int, warmup: int) -> dict[str, float]:
    import numpy as np

    for i in range(warmup):
        model.predict(observations[i % len(observations)], deterministic=True)
    lat = []
    for i in range(calls):
        obs = observations[i % len(observations)]
        t = time.perf_counter_ns()
        model.predict(obs, deterministic=True)
        lat.append(time.perf_counter_ns() - t)
    us = np.asarray(lat, dtype=np.float64) / 1e3
    return {"predict_p50_us": float(np.percentile(us, 50)), "predict_p99_us": float(np.percentile(us, 99))}


def continuity_cost(actions: list[tuple[Any, bool]], space: Any) -> float | None:
    """C = 100 * mean(((a_{t+1} - a_t) / (a_max - a_min))^2) over consecutive training actions of one episode."""
    import numpy as np

    low, high = getattr(space, "low", None), getattr(space, "high", None)
    if low is None or len(actions) < 2:
        return None
    span = (np.asarray(high, dtype=np.float64) - np.asarray(low, dtype=np.float64)).reshape(-1)
    terms = [
        np.mean(((b.reshape(-1) - a.reshape(-1)) / np.resize(span, a.size)) ** 2)
        for (a, ended), (b, _) in zip(actions[:-1], actions[1:], strict=True)
        if not ended
    ]
    return 100.0 * float(np.mean(terms)) if terms else None


def compile_sb3(model: Any) -> list[str]:
    """torch.compile on SB3 SAC's actor and critic modules (the methods training and predict() call)."""
    import torch

    done = []
    policy = model.policy
    for name, module, methods in (
        ("actor", policy.actor, ("forward", "get_action_dist_params")),
        ("critic", policy.critic, ("forward",)),
        ("critic_target", policy.critic_target, ("forward",)),
    ):
        for method in methods:
            setattr(module, method, torch.compile(getattr(module, method)))
            done.append(f"{name}.{method}")
    return done


def _record_base(spec: dict[str, Any]) -> dict[str, Any]:
    record: dict[str, Any] = {k: spec.get(k) for k in ("mode", "runner", "lib", "device", "compile", "algo", "env", "seed")}
    record.update({k: spec[k] for k in ("label", "utd", "n_envs") if k in spec})
    record.update(cores=spec.get("cores"), loadavg_start=os.getloadavg()[0], cache_state=spec.get("cache_state", "off"))
    record["env_flags"] = {k: os.environ.get(k) for k in ("XLA_FLAGS", "JAX_PLATFORMS", "XLA_PYTHON_CLIENT_PREALLOCATE")}
    return record


def run_worker(spec: dict[str, Any]) -> dict[str, Any]:
    """One training run (mode ``run``) in this process; returns its record."""
    lib, algo, env_id = spec["lib"], spec["algo"], spec["env"]
    record = _record_base(spec)
    n_envs = spec.get("n_envs", 1)
    try:
        cls, record["class"], kwargs = _build(spec, lib, spec["device"], algo, spec["hp"])
        env_arg = _make_env(lib, env_id, n_envs, spec["seed"])
        base_callback = _base_callback(lib)
    except (ImportError, Unsupported) as e:
        return {**record, "status": "skipped", "reason": f"{type(e).__name__}: {e}"}
    record["versions"] = _versions(lib)
    record["kwargs"] = json.loads(json.dumps({k: v for k, v in kwargs.items() if k != "device"}, default=repr))
    record["import_s"] = time.perf_counter() - _T_PROCESS_START
    record["backend"] = backend_info(lib, spec["device"])

    import gymnasium as gym
    import numpy as np

    eval_env = gym.make(env_id)
    seed = spec["seed"]
    curve: list[dict[str, float]] = []
    eval_freq, curve_episodes = spec["eval_freq"], spec["curve_episodes"]
    hp = spec["hp"]
    on_policy = ALGORITHMS[algo].kind == "on"
    acting_from = hp.get("learning_starts", 0)  # off-policy: uniform random actions until then

    class Timer(base_callback):
        """Timestamps num_timesteps at every env step (and rollout starts / ends); evaluates every eval_freq steps,
        that time left out."""

        def __init__(self) -> None:
            super().__init__(verbose=0)
            self.times: list[float] = []
            self.steps: list[int] = []
            self.rollouts: list[list[float]] = []
            self.paused = 0.0
            self.t_start = time.perf_counter()
            self.actions: list[tuple[Any, bool]] = []  # (action sent to the env, episode ended) once the policy acts

        def now(self) -> float:
            return time.perf_counter() - self.paused

        def _on_rollout_start(self) -> None:
            if on_policy:
                _sync(self.model, lib)  # the previous update's time stays out of this collection
                self.rollouts.append([self.now()])

        def _on_rollout_end(self) -> None:
            if on_policy and self.rollouts:
                self.rollouts[-1].append(self.now())

        def _on_step(self) -> bool:
            n = int(self.num_timesteps)
            self.times.append(self.now())
            self.steps.append(n)
            if n > acting_from:
                action = self.locals.get("clipped_actions", self.locals.get("actions"))
                if action is not None:
                    self.actions.append((np.array(action, dtype=np.float64), bool(np.any(self.locals.get("dones", False)))))
            if eval_freq > 0 and curve_episodes > 0 and n % eval_freq < n_envs:
                t = time.perf_counter()
                rets, _ = evaluate(self.model, eval_env, curve_episodes, 20_000 + 1000 * seed)
                curve.append(dict(steps=n, ret=statistics.mean(rets), train_s=self.times[-1] - self.t_start))
                self.paused += time.perf_counter() - t
            return True

    try:
        t0 = time.perf_counter()
        model = cls(kwargs.pop("policy", "MlpPolicy"), env_arg, seed=seed, verbose=0, **kwargs)
        record["construct_s"] = time.perf_counter() - t0
        if spec["compile"]:
            record["torch_compiled"] = compile_sb3(model)
        timer = Timer()
        timer.t_start = time.perf_counter()
        model.learn(total_timesteps=spec["steps"], callback=timer)
        _sync(model, lib)
        t_end = timer.now()
    except Exception as e:  # noqa: BLE001  (a failing library or torch.compile: record why, don't crash the parent)
        tail = "".join(traceback.format_exception(type(e), e, e.__traceback__)[-6:])
        return {**record, "status": "failed", "reason": f"{type(e).__name__}: {str(e)[:500]}", "traceback_tail": tail[-3000:]}

    steps = spec["steps"]
    metrics: dict[str, float] = {"learn_wall_s": t_end - timer.t_start, "total_steps": steps}
    metrics["overall_env_steps_per_s"] = steps / max(metrics["learn_wall_s"], 1e-9)
    if on_policy:
        rollout = hp["n_steps"] * n_envs
        minibatches = math.ceil(rollout / hp.get("batch_size", rollout))
        grad_per_env = hp.get("n_epochs", 1) * minibatches / rollout
        trace = step_metrics(timer.times, timer.steps, timer.t_start, rollout - 1, 1, 0)
        metrics.update({k: v for k, v in trace.items() if not k.startswith(("steady_", "median_step"))})
        # Steady state from the step after the first update to the end of learn(): rollouts 2..k and their
        # updates 2..k (the callback trace alone would miss the last update).
        i0 = next((i for i, s in enumerate(timer.steps) if s > rollout), None)
        if i0 is not None and steps > 2 * rollout:
            metrics["steady_env_steps_per_s"] = (steps - timer.steps[i0]) / max(t_end - timer.times[i0], 1e-9)
        done = [r for r in timer.rollouts[1:] if len(r) == 2]
        if done:
            collect = sum(b - a for a, b in done)
            metrics["collect_s_per_rollout"] = collect / len(done)
            metrics["update_s_per_rollout"] = ((t_end - done[0][0]) - collect) / len(done)
            metrics["collect_us_per_vec_step"] = 1e6 * collect / (len(done) * hp["n_steps"])
    else:
        grad_per_env = hp["gradient_steps"] / hp["train_freq"]
        metrics.update(
            step_metrics(timer.times, timer.steps, timer.t_start, hp["learning_starts"], hp["gradient_steps"], spec["skip"])
        )
    if "steady_env_steps_per_s" in metrics:
        metrics["steady_grad_steps_per_s"] = metrics["steady_env_steps_per_s"] * grad_per_env
    metrics["grad_steps_per_env_step"] = grad_per_env

    c = continuity_cost(timer.actions, model.action_space)
    if c is not None:
        metrics["continuity_cost"] = c
    returns, observations = evaluate(model, eval_env, spec["eval_episodes"], 10_000 + 1000 * seed, keep_obs=64)
    if returns:
        metrics["final_return"] = statistics.mean(returns)
    record["final_returns"] = returns
    if curve and returns:  # the final evaluation (more episodes) ends the curve
        if curve[-1]["steps"] == steps:
            curve.pop()
        curve.append(dict(steps=steps, ret=metrics["final_return"], train_s=metrics["learn_wall_s"]))
    record["curve"] = curve
    if spec["predict_calls"] > 0:
        if not observations:
            observations = [eval_env.reset(seed=seed)[0]]
        metrics.update(predict_latency(model, observations, spec["predict_calls"], spec["predict_warmup"]))
    metrics.update(_memory(lib, spec["device"]))
    record["metrics"] = metrics
    record["loadavg_end"] = os.getloadavg()[0]
    return {**record, "status": "ok"}


def _memory(lib: str, device: str) -> dict[str, float]:
    out = {"peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}  # KiB on Linux
    if lib in ("sbx", "sbx_fast"):
        import jax

        stats = jax.devices()[0].memory_stats() or {}
        if "peak_bytes_in_use" in stats:
            out["gpu_peak_mb"] = stats["peak_bytes_in_use"] / 2**20
    elif device.startswith("cuda"):
        import torch

        out["gpu_peak_mb"] = torch.cuda.max_memory_allocated() / 2**20
    return out


def alternate_chunks(models: list[tuple[Any, str]], chunks: int, chunk_steps: int) -> list[list[float]]:
    """``chunks`` rounds of one timed ``learn(chunk_steps)`` per model, the order flipping every round, so that a load
    change on a shared machine hits all alike; ``models`` are (model, library); returns each model's chunk seconds."""
    seconds: list[list[float]] = [[] for _ in models]
    for round_ in range(chunks):
        order = list(range(len(models))) if round_ % 2 == 0 else list(range(len(models)))[::-1]
        for i in order:
            model, lib = models[i]
            t = time.perf_counter()
            model.learn(total_timesteps=chunk_steps, reset_num_timesteps=False)
            _sync(model, lib)
            seconds[i].append(time.perf_counter() - t)
    return seconds


def interleaved_worker(spec: dict[str, Any]) -> list[dict[str, Any]]:
    """Mode ``interleaved``: every member's model in this process, warmed up, then alternating timed chunks."""
    algo, env_id, hp, seed = spec["algo"], spec["env"], spec["hp"], spec["seed"]
    on_policy = ALGORITHMS[algo].kind == "on"
    n_envs = spec.get("n_envs", 1)
    models, out = [], []
    for member in spec["members"]:
        record = _record_base({**spec, **member})
        try:
            cls, record["class"], kwargs = _build(spec, member["lib"], member["device"], algo, hp)
            policy = kwargs.pop("policy", "MlpPolicy")
            model = cls(policy, _make_env(member["lib"], env_id, n_envs, seed), seed=seed, verbose=0, **kwargs)
            record["versions"] = _versions(member["lib"])
            record["backend"] = backend_info(member["lib"], member["device"])
            t0 = time.perf_counter()
            warm = hp["n_steps"] * n_envs if on_policy else hp["learning_starts"] + 50
            model.learn(total_timesteps=warm)  # buffer filled, everything compiled
            model.learn(total_timesteps=spec["chunk_steps"], reset_num_timesteps=False)  # a first chunk, untimed
            _sync(model, member["lib"])
            warmup_s = time.perf_counter() - t0
        except (ImportError, Unsupported) as e:
            out.append({**record, "status": "skipped", "reason": f"{type(e).__name__}: {e}"})
            continue
        except Exception as e:  # noqa: BLE001
            tail = "".join(traceback.format_exception(type(e), e, e.__traceback__)[-6:])
            out.append({**record, "status": "failed", "reason": f"{type(e).__name__}: {str(e)[:500]}", "traceback_tail": tail})
            continue
        models.append((member, model, record, warmup_s))
    seconds = alternate_chunks([(model, member["lib"]) for member, model, _, _ in models], spec["chunks"], spec["chunk_steps"])
    rates = [[spec["chunk_steps"] / t for t in times] for times in seconds]
    if on_policy:
        rollout = hp["n_steps"] * n_envs
        grad_per_env = hp.get("n_epochs", 1) * math.ceil(rollout / hp.get("batch_size", rollout)) / rollout
    else:
        grad_per_env = hp["gradient_steps"] / hp["train_freq"]
    for (_, _, record, warmup_s), r in zip(models, rates, strict=True):
        env_rate = statistics.median(r)
        metrics = dict(steady_env_steps_per_s=env_rate, steady_grad_steps_per_s=env_rate * grad_per_env, warmup_s=warmup_s)
        metrics.update(chunk_env_steps_per_s=r, chunk_steps=spec["chunk_steps"], grad_steps_per_env_step=grad_per_env)
        out.append({**record, "status": "ok", "metrics": metrics, "loadavg_end": os.getloadavg()[0]})
    return out


def device_worker(spec: dict[str, Any]) -> dict[str, Any]:
    """Mode ``device``: one row: the device driver on the JAX Pendulum (one seed, or train_seeds), or a host driver."""
    import jax

    record = _record_base(spec)
    record.update(driver=spec["driver"], n_seeds=spec["n_seeds"])
    hp, n, lib = spec["hp"], spec["n_envs"], spec["lib"]
    try:
        cls, record["class"], kwargs = _build(spec, lib, spec["device"], "sac", hp)
    except (ImportError, Unsupported) as e:
        return {**record, "status": "skipped", "reason": f"{type(e).__name__}: {e}"}
    record["versions"] = _versions(lib)
    record["backend"] = backend_info(lib, spec["device"])
    gradient_steps, chunk, vec_steps = hp["gradient_steps"], spec["device_chunk"], spec["vec_steps"]
    try:
        if spec["driver"] == "host":
            model = cls(kwargs.pop("policy", "MlpPolicy"), "Pendulum-v1", seed=0, verbose=0, **kwargs)
            model.learn(max(hp["learning_starts"] + 50, 200))
            model.learn(spec["host_steps"], reset_num_timesteps=False)  # untimed: anything compiled late compiles here
            _sync(model, lib)
            start = time.perf_counter()
            model.learn(spec["host_steps"], reset_num_timesteps=False)
            _sync(model, lib)
            elapsed = time.perf_counter() - start
            env_rate, grad_rate = spec["host_steps"] / elapsed, spec["host_steps"] * gradient_steps / elapsed
        else:
            from sbx_fast.envs.pendulum import Pendulum

            if spec["n_seeds"] == 1:
                model = cls(kwargs.pop("policy", "MlpPolicy"), Pendulum(), n_envs=n, seed=0, verbose=0, **kwargs)
                model.device_chunk_steps = chunk
                # untimed, the same length as the timed call: learn() compiles one program per number of chunks
                model.learn(vec_steps * n)
                jax.block_until_ready(model.state)
                start = time.perf_counter()
                model.learn(vec_steps * n, reset_num_timesteps=False)
                jax.block_until_ready(model.state)
                elapsed = time.perf_counter() - start
                env_rate, grad_rate = vec_steps * n / elapsed, vec_steps * gradient_steps / elapsed
            else:
                from sbx_fast import train_seeds

                n_chunks = 1 + -(-vec_steps // chunk)  # the first one compiles and is not timed
                result = train_seeds(
                    cls, Pendulum(), seeds=range(spec["n_seeds"]), total_timesteps=n_chunks * chunk * n, n_envs=n,
                    chunk_steps=chunk, **kwargs,
                )  # fmt: skip
                elapsed, timed = sum(result.chunk_seconds[1:]), sum(result.chunk_steps[1:])
                # over all seeds: each seed's env steps and updates count (train_freq 1: one phase per vec step)
                env_rate = spec["n_seeds"] * timed * n / elapsed
                grad_rate = spec["n_seeds"] * timed * gradient_steps / elapsed
    except Exception as e:  # noqa: BLE001
        tail = "".join(traceback.format_exception(type(e), e, e.__traceback__)[-6:])
        return {**record, "status": "failed", "reason": f"{type(e).__name__}: {str(e)[:500]}", "traceback_tail": tail}
    metrics = dict(steady_env_steps_per_s=env_rate, steady_grad_steps_per_s=grad_rate, utd=gradient_steps / n)
    record["metrics"] = {**metrics, **_memory(lib, spec["device"])}
    record["loadavg_end"] = os.getloadavg()[0]
    return {**record, "status": "ok"}


def _failed(record: dict[str, Any], e: BaseException) -> dict[str, Any]:
    tail = "".join(traceback.format_exception(type(e), e, e.__traceback__)[-6:])
    return {**record, "status": "failed", "reason": f"{type(e).__name__}: {str(e)[:500]}", "traceback_tail": tail}


def _her_model(lib: str, buffer: str, device: str, n_envs: int, threads: int) -> Any:
    """DQN of ``lib`` on ``n_envs`` BitFlippingEnv(10), with HerReplayBuffer (4 sampled goals, "future") or without."""
    if lib == "sbx_fast":
        from sbx_fast import DQN, HerReplayBuffer
        from sbx_fast.common.env_util import make_vec_env
        from sbx_fast.envs import BitFlippingEnv
    else:
        import torch
        from stable_baselines3 import DQN, HerReplayBuffer
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.envs import BitFlippingEnv

        torch.set_num_threads(threads)
    env = make_vec_env(lambda: BitFlippingEnv(n_bits=10), n_envs)
    extra: dict[str, Any] = {"device": device if lib == "sb3" else "auto"}
    if buffer == "her":
        extra.update(replay_buffer_class=HerReplayBuffer, replay_buffer_kwargs=dict(n_sampled_goal=4))
    return DQN("MultiInputPolicy", env, **HER_HP, **extra)


def her_worker(spec: dict[str, Any]) -> list[dict[str, Any]]:
    """Mode ``her``: every (library, buffer) model in this process, warmed up, then alternating timed chunks; the time
    per gradient step (each comes with one vec-env step of the ``n_envs`` envs: collection included)."""
    models, out = [], []
    for member in spec["members"]:
        record = _record_base({**spec, **member})
        record["buffer"] = HER_BUFFERS[member["buffer"]]
        try:
            model = _her_model(member["lib"], member["buffer"], member["device"], spec["n_envs"], spec["threads"])
            record["versions"] = _versions(member["lib"])
            record["backend"] = backend_info(member["lib"], member["device"])
            t0 = time.perf_counter()
            model.learn(HER_WARMUP_STEPS)
            _sync(model, member["lib"])
            warmup_s = time.perf_counter() - t0
        except ImportError as e:
            out.append({**record, "status": "skipped", "reason": f"{type(e).__name__}: {e}"})
            continue
        except Exception as e:  # noqa: BLE001
            out.append(_failed(record, e))
            continue
        models.append((member, model, record, warmup_s))
    seconds = alternate_chunks([(model, member["lib"]) for member, model, _, _ in models], spec["chunks"], spec["chunk_steps"])
    n_grad = spec["chunk_steps"] // spec["n_envs"] * HER_HP["gradient_steps"]  # gradient steps per chunk
    for (_, _, record, warmup_s), times in zip(models, seconds, strict=True):
        per_step = [t / n_grad for t in times]
        metrics = dict(s_per_grad_step=statistics.median(per_step), chunk_s_per_grad_step=per_step, warmup_s=warmup_s)
        metrics.update(steady_grad_steps_per_s=1.0 / metrics["s_per_grad_step"], chunk_steps=spec["chunk_steps"])
        out.append({**record, "status": "ok", "metrics": metrics, "loadavg_end": os.getloadavg()[0]})
    return out


def _oscillators_host(trials: int) -> list[dict[str, Any]]:
    """The host form: Optuna's CmaEsSampler, one CPU MuJoCo episode of the trotting quadruped per trial."""
    import gymnasium as gym

    import sbx_fast.envs  # noqa: F401
    from sbx_fast.oscillators import TaskSpaceOscillator

    env = gym.make("sbx_fast/ElasticQuadruped-v0")
    oscillator = TaskSpaceOscillator()
    device = f"cpu ({platform.processor() or platform.machine()}, 1 process)"
    try:
        from sbx_fast.optimize.host import optimize_host

        result = optimize_host(env, oscillator, n_trials=trials, top_k=1, n_final_episodes=1)
        seconds, form = result.seconds, "host"
    except ImportError:  # no Optuna (a bare GPU image): the episodes alone, which are nearly all of a trial's time
        import numpy as np

        from sbx_fast.optimize.objective import run_episode
        from sbx_fast.optimize.result import denormalize
        from sbx_fast.oscillators import OscillatorPolicy

        rng = np.random.default_rng(0)
        start = time.perf_counter()
        for i in range(trials):
            params = denormalize(oscillator, rng.uniform(0.2, 0.8, oscillator.n_params))
            run_episode(env, OscillatorPolicy(oscillator, params), seed=i)
        seconds, form = time.perf_counter() - start, "host (episodes only, no Optuna)"
    return [dict(form=form, population=1, trials=trials, trials_per_second=trials / seconds, seconds=seconds, device=device)]


def _oscillators_batched(populations: list[int], calls: int) -> list[dict[str, Any]]:
    """The batched form: a whole population in one compiled, vmapped MJX rollout; per population the compile, the
    median of ``calls`` timed calls and ``cmaes``'s own ask and tell for a generation of that size."""
    import jax
    import numpy as np

    from sbx_fast.envs.quadruped.mjx_env import ElasticQuadrupedMJX
    from sbx_fast.optimize.batched import make_batch_evaluator
    from sbx_fast.optimize.result import denormalize
    from sbx_fast.oscillators import TaskSpaceOscillator

    device = jax.devices()[0]
    oscillator = TaskSpaceOscillator()
    env = ElasticQuadrupedMJX()
    rows = []
    for size in populations:
        evaluate = make_batch_evaluator(env, oscillator)
        rng = np.random.default_rng(size)
        population = denormalize(oscillator, rng.uniform(0.2, 0.8, (size, oscillator.n_params)))
        start = time.perf_counter()
        jax.block_until_ready(evaluate(population, jax.random.key(0)))
        compile_s = time.perf_counter() - start
        times = []
        for i in range(calls):
            start = time.perf_counter()
            jax.block_until_ready(evaluate(population, jax.random.key(i + 1)))
            times.append(time.perf_counter() - start)
        call_s = statistics.median(times)
        rows.append(
            dict(form="batched", population=size, trials_per_second=size / call_s, call_seconds=call_s,
                 compile_seconds=compile_s, cmaes_ask_tell_seconds=_cma_overhead(oscillator.n_params, size),
                 device=f"{device.platform} ({device.device_kind})")
        )  # fmt: skip
    return rows


def _cma_overhead(n_params: int, size: int) -> float | None:
    """Median seconds of one generation of ``cmaes``'s ask and tell (no evaluation); None without ``cmaes``."""
    try:
        import numpy as np
        from cmaes import CMA
    except ImportError:
        return None
    cma = CMA(mean=np.full(n_params, 0.5), sigma=1 / 6, bounds=np.tile([0.0, 1.0], (n_params, 1)), population_size=size)
    rng = np.random.default_rng(0)
    times = []
    for _ in range(20):
        start = time.perf_counter()
        cma.tell([(cma.ask(), float(v)) for v in rng.standard_normal(size)])
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def oscillators_worker(spec: dict[str, Any]) -> list[dict[str, Any]]:
    """Mode ``oscillators``: one form of the oscillators' CMA-ES (``label`` host or batched); a record per row."""
    record = _record_base(spec)
    record["versions"] = _versions("sbx_fast")
    try:
        if spec["label"] == "host":
            rows = _oscillators_host(spec["host_trials"])
        else:
            rows = _oscillators_batched(spec["populations"], spec["calls"])
    except Exception as e:  # noqa: BLE001
        return [_failed(record, e)]
    return [{**record, "status": "ok", "metrics": row, "loadavg_end": os.getloadavg()[0]} for row in rows]


WORKERS = {
    "run": run_worker,
    "interleaved": interleaved_worker,
    "device": device_worker,
    "her": her_worker,
    "oscillators": oscillators_worker,
}


# ----------------------------------------------------------------------------- parent: planning and running


def sbx_fast_has(cls: str) -> bool:
    """Whether ``from sbx_fast import <cls>`` works, without importing JAX in the parent."""
    try:
        import sbx_fast
    except ImportError:
        return False
    return cls in getattr(sbx_fast, "__all__", ()) or hasattr(sbx_fast, cls)


def configs(args: argparse.Namespace) -> list[tuple[str, str, dict[str, Any], int, str]]:
    """(env, algo, hp, n_envs, label) of every configuration, in order; notes why any is left out."""
    out = []
    for env_id in args.envs:
        discrete = env_id in DISCRETE_ENVS
        for algo in args.algos:
            a = ALGORITHMS[algo]
            if a.action != "any" and (a.action == "discrete") != discrete:
                note = (
                    f"{algo} left out on {env_id}: it needs {'discrete' if a.action == 'discrete' else 'continuous'} actions"
                )
                if note not in args.notes:
                    args.notes.append(note)
                continue
            utds = [None] if a.kind == "on" or not args.utds else args.utds
            for utd in utds:
                for n_envs in args.n_envs:
                    hp = canonical_hp(algo, env_id, args, utd, n_envs)
                    out.append((env_id, algo, hp, n_envs, config_label(algo, hp, n_envs)))
    return out


def plan(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Every run's spec, in order: seed, env, algo (so a budget cut leaves whole seeds); the runners rotate by seed."""
    if args.mode in ("device", "her", "oscillators"):
        return {"device": plan_device, "her": plan_her, "oscillators": plan_oscillators}[args.mode](args)
    common = dict(
        threads=args.threads,
        eval_freq=args.eval_freq,
        curve_episodes=args.curve_episodes,
        eval_episodes=args.eval_episodes,
        predict_calls=args.predict_calls,
        predict_warmup=args.predict_warmup,
        mode=args.mode,
    )
    specs = []
    rs = runners(args)
    for i, seed in enumerate(args.seeds):
        for env_id, algo, hp, n_envs, label in configs(args):
            group = [r for r in rs if algo in r.get("only_algos", [algo]) and ARG_TABLE[algo][r["lib"]] is not None]
            shift = i % max(len(group), 1)
            group = group[shift:] + group[:shift]
            base = dict(common, algo=algo, env=env_id, seed=seed, hp=hp, label=label, n_envs=n_envs)
            base["utd"] = hp.get("gradient_steps")
            if args.mode == "interleaved":
                members = [r for r in group if not r["compile"] and (r["device"] == args.jax_platform[0] or r["lib"] == "sb3")]
                members = [dict(runner=r["name"], lib=r["lib"], device=r["device"], compile=r["compile"]) for r in members]
                if not members:
                    continue
                chunk = args.chunk_steps or (
                    hp["n_steps"] * n_envs if ALGORITHMS[algo].kind == "on" else max(300 // hp["gradient_steps"], 15)
                )
                spec = dict(base, runner="+".join(m["runner"] for m in members), lib="+".join(m["lib"] for m in members))
                spec.update(device=args.jax_platform[0], compile=False, members=members, chunks=args.chunks, chunk_steps=chunk)
                spec["pool"] = "gpu" if any(uses_gpu(m) for m in members) else "cpu"
                specs.append(spec)
                continue
            for r in group:
                spec = dict(base, runner=r["name"], lib=r["lib"], device=r["device"], compile=r["compile"])
                spec.update(
                    steps=total_steps(algo, args, hp.get("gradient_steps", 1), n_envs), pool="gpu" if uses_gpu(r) else "cpu"
                )
                spec["skip"] = max(args.skip // hp.get("gradient_steps", 1), 5)
                specs.append(spec)
    return specs


def plan_her(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Mode ``her``: one process holding, for sbx_fast and SB3 (SBX has no HER), DQN with and without HER."""
    members = []
    for r in runners(args):
        if r["lib"] == "sbx" or r["compile"] or (r["lib"] != "sb3" and r["device"] != args.jax_platform[0]):
            continue
        for buffer, name in HER_BUFFERS.items():
            members.append(dict(runner=r["name"], lib=r["lib"], device=r["device"], buffer=buffer, label=f"dqn, {name}"))
    if "sbx" in args.libs:
        args.notes.append("SBX left out of the HER cost: it has no HerReplayBuffer of its own")
    if not members:
        return []
    spec = dict(mode="her", algo="dqn", env=HER_ENV, seed=0, label="dqn, HER", n_envs=args.n_envs[0], hp=HER_HP)
    spec.update(threads=args.threads, chunks=args.chunks, chunk_steps=args.chunk_steps or 1000, members=members)
    spec["compile"] = False
    spec.update(runner="+".join(dict.fromkeys(m["runner"] for m in members)), device=args.jax_platform[0])
    spec.update(lib="+".join(dict.fromkeys(m["lib"] for m in members)))
    spec["pool"] = "gpu" if any(uses_gpu(m) for m in members) else "cpu"
    return [spec]


def plan_oscillators(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Mode ``oscillators``: the host form (CPU MuJoCo), then the batched form (MJX on JAX's first platform)."""
    specs = []
    for part in args.parts:
        device = "cpu" if part == "host" else args.jax_platform[0]
        spec = dict(mode="oscillators", algo="oscillators", env="sbx_fast/ElasticQuadruped-v0", seed=0, label=part)
        spec.update(runner="sbx_fast", lib="sbx_fast", device=device, compile=False, threads=args.threads)
        spec.update(host_trials=args.host_trials, populations=args.populations, calls=args.calls)
        spec["pool"] = "gpu" if uses_gpu(spec) else "cpu"
        specs.append(spec)
    return specs


def plan_device(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Mode ``device``: the host driver of every library, then the device driver per (n_envs, seeds)."""
    hp = canonical_hp("sac", "Pendulum-v1", args)
    hp["buffer_size"] = 1_000_000
    common = dict(mode="device", algo="sac", seed=0, threads=args.threads, device_chunk=args.device_chunk)
    common.update(vec_steps=args.vec_steps, host_steps=args.host_steps, n_seeds=1)
    specs = []
    for r in runners(args):
        if r["compile"] or (r["lib"] != "sb3" and r["device"] != args.jax_platform[0]):
            continue
        spec = dict(common, runner=r["name"], lib=r["lib"], device=r["device"], compile=False, driver="host")
        spec.update(env="Pendulum-v1", n_envs=1, hp=hp, label="host", pool="gpu" if uses_gpu(r) else "cpu")
        specs.append(spec)
    if "sbx_fast" in args.libs:
        for n in args.n_envs:
            for n_seeds in args.device_seeds:
                gradient_steps = n if args.utd_matched else 1
                spec = dict(common, runner="sbx_fast", lib="sbx_fast", device=args.jax_platform[0], compile=False)
                spec.update(driver="device", env="JAX Pendulum", n_envs=n, n_seeds=n_seeds, label="device")
                spec.update(hp=dict(hp, gradient_steps=gradient_steps), pool="gpu" if uses_gpu(spec) else "cpu")
                specs.append(spec)
    return specs


def core_slots(args: argparse.Namespace, pools: set[str]) -> dict[str, list[list[int] | None]]:
    """Disjoint core sets: ``gpu_jobs`` slots for runs that use the GPU, ``cpu_jobs`` for the others."""
    cores = usable_cores()
    t = args.threads
    want = {"gpu": args.gpu_jobs if "gpu" in pools else 0, "cpu": args.cpu_jobs if "cpu" in pools else 0}
    if sum(want.values()) * t > len(cores):  # not enough cores: fewer CPU slots, at least one per pool
        want["cpu"] = max(min(want["cpu"], len(cores) // t - want["gpu"]), 1 if "cpu" in pools else 0)
    # Unpinned when asked, when one run may use every core, or when even one slot per pool does not fit.
    unpinned = args.no_pin or sum(want.values()) * t > len(cores) or (sum(want.values()) == 1 and t >= len(cores))
    slots: dict[str, list[list[int] | None]] = {}
    nxt = 0
    for pool in ("gpu", "cpu"):
        slots[pool] = []
        for _ in range(want[pool]):
            slots[pool].append(None if unpinned else cores[nxt : nxt + t])
            nxt += t
    return slots


def worker_env(args: argparse.Namespace, spec: dict[str, Any]) -> dict[str, str]:
    env = dict(os.environ)
    for var in THREAD_VARS:
        env[var] = str(args.threads)
    env["XLA_FLAGS"] = xla_flags(args.threads, env.get("XLA_FLAGS", ""), not args.no_xla_thread_flags)
    if spec["lib"] == "sb3":
        env["JAX_PLATFORMS"] = "cpu"  # SB3 workers never use JAX (the quadruped's registration imports it)
    else:
        env["JAX_PLATFORMS"] = spec["device"]
    env["XLA_PYTHON_CLIENT_PREALLOCATE"] = "false"  # peak memory measured, several processes may share the GPU
    if args.jax_matmul_precision != "default":
        env["JAX_DEFAULT_MATMUL_PRECISION"] = args.jax_matmul_precision
    if args.jax_cache:
        env["JAX_COMPILATION_CACHE_DIR"] = os.path.abspath(args.jax_cache)
        env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
        env["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "0"
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    env.setdefault("MUJOCO_GL", "disable")  # no rendering here; EGL fails to load on GPU hosts without it
    return env


def spawn(args: argparse.Namespace, spec: dict[str, Any], timeout: float) -> list[dict[str, Any]]:
    """Run one spec in a fresh process; its records (one, or one per member of an interleaved group)."""
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", json.dumps(spec)]
    t0 = time.perf_counter()
    members = spec.get("members") or [spec]
    base = [
        {
            **{k: spec.get(k) for k in ("mode", "algo", "env", "seed", "label")},
            **{k: m[k] for k in ("runner", "lib", "device", "label") if k in m},
        }
        for m in members
    ]
    try:
        proc = subprocess.run(cmd, env=worker_env(args, spec), capture_output=True, text=True, timeout=max(timeout, 1))
    except subprocess.TimeoutExpired:
        return [
            {**b, "status": "failed", "reason": f"killed after {timeout:.0f} s (budget or --worker-timeout)"} for b in base
        ]
    records = [json.loads(line[len(TAG) :]) for line in proc.stdout.splitlines() if line.startswith(TAG)]
    if not records:
        tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-15:])
        return [{**b, "status": "failed", "reason": f"exit code {proc.returncode}", "traceback_tail": tail} for b in base]
    for record in records:
        record["process_wall_s"] = time.perf_counter() - t0
    return records


NOT_SAVED = ("previous", "report", "worker", "append", "dry_run", "notes")


def probe_xla_flags(args: argparse.Namespace) -> None:
    """Drop the XLA CPU thread flags if this XLA aborts on them (pinning still bounds the threads)."""
    if args.no_xla_thread_flags:
        return
    env = worker_env(args, dict(lib="sbx_fast", device="cpu"))
    code = "import jax.numpy as jnp; jnp.zeros(1).block_until_ready()"
    try:
        proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.SubprocessError):
        return
    if "Unknown flag" in proc.stderr or "unknown flag" in proc.stderr:
        print("this XLA rejects the CPU thread flags: dropping them (pinning still bounds the threads)", flush=True)
        args.no_xla_thread_flags = True


def _key(r: dict[str, Any]) -> tuple[Any, ...]:
    """What identifies a run (records of before the modes, labels and n_envs included)."""
    mode, label = r.get("mode") or "run", r.get("label") or r["algo"]
    return (mode, r["runner"], r["algo"], r["env"], r["seed"], label, r.get("n_envs") or 1, r.get("n_seeds") or 1)


def progress_line(rec: dict[str, Any]) -> str:
    """One record as the line the parent prints when it comes in."""
    m = rec.get("metrics", {})
    mode = rec.get("mode")
    if rec.get("status") != "ok":
        msg = f"{rec.get('status')}: {rec.get('reason')}"
    elif mode == "her":
        msg = f"{m['s_per_grad_step'] * 1e3:.3f} ms per gradient step"
    elif mode == "oscillators":
        msg = f"population {m['population']}: {m['trials_per_second']:.2f} trials/s on {m['device']}"
    else:
        msg = f"{fmt(m.get('steady_env_steps_per_s'))} env steps/s, "
        msg += f"{fmt(m.get('steady_grad_steps_per_s'))} grad steps/s"
        if "final_return" in m:
            msg += f", first update {fmt(m.get('time_to_first_update_s'))} s, return {fmt(m.get('final_return'))}"
    what = rec.get("label") or rec["algo"]
    if mode == "device":
        what = f"{rec.get('driver')} n_envs {rec.get('n_envs')} seeds {rec.get('n_seeds')}"
    return f"{rec['env']} {what} {rec['runner']} seed {rec['seed']}: {msg}"


def run_suite(args: argparse.Namespace, command: str) -> list[dict[str, Any]]:
    specs = plan(args)
    if any(s["lib"] != "sb3" for s in specs):
        probe_xla_flags(args)
    machine = machine_info()
    slots = core_slots(args, {s["pool"] for s in specs})
    args.slots_used = slots
    t_begin = time.perf_counter()
    results: list[dict[str, Any]] = list(args.previous)
    done_keys = {_key(r) for r in results if r.get("status") == "ok"}
    lock = threading.Lock()
    # what --report needs to redraw this report elsewhere (say, plots here of runs made on the GPU machine)
    suite_info = dict(command=command, machine=machine, args={k: v for k, v in vars(args).items() if k not in NOT_SAVED})
    seen_configs: set[tuple[str, ...]] = set()
    if args.jax_cache and os.path.isdir(args.jax_cache) and os.listdir(args.jax_cache):
        print(f"warning: --jax-cache {args.jax_cache} is not empty: the 'cold' compiles may be warm", flush=True)
    print(
        f"suite ({args.mode}): {len(specs)} processes; slots { ({k: v for k, v in slots.items() if v}) }; "
        f"budget {args.budget_s or 'none'} s",
        flush=True,
    )

    def one(spec: dict[str, Any], cores_q: queue.Queue) -> None:
        members = spec.get("members") or [spec]
        keys = [_key({**spec, **m}) for m in members]
        if all(k in done_keys for k in keys):
            return
        elapsed = time.perf_counter() - t_begin
        if args.budget_s and elapsed > args.budget_s - args.min_run_s:
            with lock:
                for m in members:
                    rec = {**{k: spec.get(k) for k in ("mode", "algo", "env", "seed", "label")}, "status": "not run"}
                    rec.update({k: m[k] for k in ("runner", "lib", "device", "label") if k in m})
                    rec["reason"] = f"budget: {elapsed:.0f} s of {args.budget_s:.0f} s used"
                    results.append(rec)
            return
        cores = cores_q.get()
        try:
            spec = dict(spec, cores=cores)
            cfg = (spec["runner"], spec["algo"], spec["env"], str(spec.get("label")))
            with lock:
                jax_cache = args.jax_cache and spec["lib"] != "sb3"
                spec["cache_state"] = ("warm" if cfg in seen_configs else "cold") if jax_cache else "off"
                seen_configs.add(cfg)
            left = args.budget_s - (time.perf_counter() - t_begin) if args.budget_s else args.worker_timeout
            recs = spawn(args, spec, min(args.worker_timeout, left))
        finally:
            cores_q.put(cores)
        with lock:
            for rec in recs:
                rec["suite"] = suite_info
                results.append(rec)
                at = f"[{time.perf_counter() - t_begin:6.0f} s]"
                print(f"{at} {progress_line(rec)}", flush=True)
            write_outputs(args, machine, command, results, plots=False)

    pools = {}
    for pool, pool_slots in slots.items():
        if not pool_slots:
            continue
        q: queue.Queue = queue.Queue()
        for s in pool_slots:
            q.put(s)
        pools[pool] = (ThreadPoolExecutor(max_workers=len(pool_slots)), q)
    futures = [pools[s["pool"]][0].submit(one, s, pools[s["pool"]][1]) for s in specs]
    for f in futures:
        f.result()
    for ex, _ in pools.values():
        ex.shutdown()
    write_outputs(args, machine, command, results, plots=True)
    return results


# ----------------------------------------------------------------------------- report

# (metric key, label, better)
METRICS = [
    ("steady_env_steps_per_s", "env steps/s (steady, after learning starts)", "higher"),
    ("steady_grad_steps_per_s", "gradient steps/s (steady)", "higher"),
    ("overall_env_steps_per_s", "env steps/s over all of learn() (compile included)", "higher"),
    ("collect_s_per_rollout", "collection per rollout [s] (steady)", "lower"),
    ("collect_us_per_vec_step", "collection per vec-env step [us]", "lower"),
    ("update_s_per_rollout", "update per rollout [s] (steady)", "lower"),
    ("time_to_first_update_s", "learn() start to first update done [s]", "lower"),
    ("first_update_step_s", "first update step: compile + 1 update [s]", "lower"),
    ("learn_wall_s", "learn() wall time, compile included [s]", "lower"),
    ("warmup_s", "warm-up: buffer filled, everything compiled [s]", "lower"),
    ("peak_rss_mb", "peak host RSS [MiB]", "lower"),
    ("gpu_peak_mb", "peak GPU memory [MiB]", "lower"),
    ("predict_p50_us", "predict() p50 [us]", "lower"),
    ("predict_p99_us", "predict() p99 [us]", "lower"),
    ("continuity_cost", "continuity cost C = 100 mean((da / range)^2) while training (policy actions)", "lower"),
]
COMPILE_KEYS = ("time_to_first_update_s", "first_update_step_s", "learn_wall_s")
T975 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131]


def mean_ci(values: list[float]) -> tuple[float, float, float, float]:
    """(mean, std, CI low, CI high): Student's t 95% interval of the mean (std 0 and a point for one value)."""
    n = len(values)
    mean = statistics.fmean(values)
    if n < 2:
        return mean, 0.0, mean, mean
    std = statistics.stdev(values)
    t = T975[n - 2] if n - 2 < len(T975) else 1.96
    half = t * std / math.sqrt(n)
    return mean, std, mean - half, mean + half


def _label(r: dict[str, Any]) -> str:
    return r.get("label") or r["algo"]


def _label_order(labels: set[str]) -> list[str]:
    return sorted(labels, key=lambda s: (ALGOS.index(s.split(",")[0]) if s.split(",")[0] in ALGOS else 99, s))


def group_records(results: list[dict[str, Any]]) -> dict[tuple[str, str, str], list[dict[str, Any]]]:
    out: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in results:
        if r.get("status") == "ok" and "metrics" in r and (r.get("mode") or "run") in ("run", "interleaved"):
            out.setdefault((r["env"], _label(r), r["runner"]), []).append(r)
    return out


def runner_order(names: set[str]) -> list[str]:
    def key(n: str) -> tuple[int, str]:
        rank = {"sbx_fast": 0, "sbx": 2}.get(n)
        if rank is None:
            rank = 1 if n.startswith("sbx_fast-") else 3 if n.startswith("sbx-") else 4 if n.startswith("sb3-") else 5
        return (rank, n)

    return sorted(names, key=key)


def per_round_ratio(ours: list[dict[str, Any]], other: list[dict[str, Any]]) -> float | None:
    """Median over the rounds of interleaved chunks (of every seed) of sbx_fast's rate over the other's."""
    by_seed = {r["seed"]: r["metrics"].get("chunk_env_steps_per_s") for r in other}
    ratios = [
        a / b
        for r in ours
        if r["metrics"].get("chunk_env_steps_per_s") and by_seed.get(r["seed"])
        for a, b in zip(r["metrics"]["chunk_env_steps_per_s"], by_seed[r["seed"]], strict=False)
    ]
    return statistics.median(ratios) if ratios else None


def results_tables(results: list[dict[str, Any]]) -> str:
    """Per env and configuration: every metric for every runner (median and min-max over seeds) and the ratios."""
    groups = group_records(results)
    out = []
    for env_id in dict.fromkeys(r["env"] for r in results):
        labels = _label_order({k[1] for k in groups if k[0] == env_id})
        if not labels:
            continue
        out.append(f"## {env_id}\n")
        for label in labels:
            names = runner_order({k[2] for k in groups if k[0] == env_id and k[1] == label})
            sb3s = [n for n in names if n.startswith("sb3")]
            ratio_to = sb3s + (["sb3-best"] if len(sb3s) > 1 else []) + (["sbx"] if "sbx" in names else [])
            if "sbx_fast" not in names:
                ratio_to = []
            head = ["metric"] + [runner_label(n) for n in names]
            head += [f"sbx_fast / {'SB3 best' if n == 'sb3-best' else runner_label(n)}" for n in ratio_to] + ["better"]
            lines = [
                f"### {label} on {env_id}\n",
                "| " + " | ".join(head) + " |",
                "|---" + "|---:" * (len(head) - 2) + "|---|",
            ]
            recs = {n: groups[(env_id, label, n)] for n in names}
            any_warm = any(r.get("cache_state") == "warm" for n in names for r in recs[n])
            rows = []
            for key, text, better in METRICS:
                if key in COMPILE_KEYS and any_warm:  # cold and warm persistent-cache compiles apart
                    rows.append((key, text + " (cold)", better, lambda r: r.get("cache_state") != "warm"))
                    rows.append((key, text + " (warm JAX cache)", better, lambda r: r.get("cache_state") == "warm"))
                else:
                    rows.append((key, text, better, lambda r: True))
            for key, text, better, selected in rows:
                med: dict[str, float] = {}
                cells = [text]
                for n in names:
                    vals = [r["metrics"][key] for r in recs[n] if r["metrics"].get(key) is not None and selected(r)]
                    if not vals:
                        cells.append("-")
                        continue
                    med[n] = statistics.median(vals)
                    cells.append(fmt(med[n]) + (f" ({fmt(min(vals))}-{fmt(max(vals))})" if len(vals) > 1 else ""))
                if not med:
                    continue
                for n in ratio_to:
                    if n == "sb3-best":
                        cand = [med[s] for s in sb3s if s in med]
                        other = (max(cand) if better == "higher" else min(cand)) if cand else None
                    else:
                        other = med.get(n)
                    ok = other is not None and other > 0 and med.get("sbx_fast", 0) > 0
                    cells.append(f"{med['sbx_fast'] / other:.2f}x" if ok else "-")
                lines.append("| " + " | ".join(cells + [better]) + " |")
            if any("final_return" in r["metrics"] for n in names for r in recs[n]):
                lines.append(_return_row(recs, names, ratio_to, sb3s))
            pr = per_round_ratio(recs.get("sbx_fast", []), recs.get("sbx", []))
            if pr is not None:
                lines.append(f"\nMedian of the per-round ratios sbx_fast / SBX (chunks timed back to back): {pr:.2f}x")
            out.append("\n".join(lines) + "\n")
    return "\n".join(out)


def _return_row(recs: dict[str, list[dict[str, Any]]], names: list[str], ratio_to: list[str], sb3s: list[str]) -> str:
    """Final return: mean ± std [95% CI] (n seeds); do the intervals overlap sbx_fast's?"""
    cells = ["final return (deterministic): mean ± std [95% CI] (n)"]
    ci: dict[str, tuple[float, float, float, float]] = {}
    for n in names:
        vals = [r["metrics"]["final_return"] for r in recs[n] if "final_return" in r["metrics"]]
        if vals:
            ci[n] = mean_ci(vals)
            m, s, lo, hi = ci[n]
            cells.append(f"{m:.1f} ± {s:.1f} [{lo:.1f}, {hi:.1f}] ({len(vals)})")
        else:
            cells.append("-")
    for n in ratio_to:
        targets = sb3s if n == "sb3-best" else [n]
        ov = [c for c in targets if c in ci and "sbx_fast" in ci]
        if not ov or len(recs.get("sbx_fast", [])) < 2:
            cells.append("-")
        else:
            a = ci["sbx_fast"]
            cells.append("CIs overlap" if all(a[2] <= ci[c][3] and ci[c][2] <= a[3] for c in ov) else "CIs differ")
    return "| " + " | ".join(cells + ["higher"]) + " |"


def headline_table(results: list[dict[str, Any]]) -> str:
    """One line per (env, configuration): steady env steps/s of each runner and sbx_fast's ratios, and the returns."""
    groups = group_records(results)
    names = runner_order({k[2] for k in groups})
    if not names:
        return ""
    sb3s = [n for n in names if n.startswith("sb3")]
    head = ["env", "algo"] + [f"{runner_label(n)} env steps/s" for n in names]
    ours = [n for n in names if n == "sbx_fast" or n.startswith("sbx_fast-")]
    best_vs_best = len(ours) > 1
    interleaved = any(r.get("mode") == "interleaved" for v in groups.values() for r in v)
    head += ["sbx_fast / SB3 best", "sbx_fast / SBX"] + (["sbx_fast best / SB3 best"] if best_vs_best else [])
    head += ["sbx_fast / SBX, per round"] if interleaved else []
    with_returns = any("final_return" in r["metrics"] for v in groups.values() for r in v)
    head += [f"{runner_label(n)} return" for n in names] if with_returns else []
    lines = ["| " + " | ".join(head) + " |", "|---|---" + "|---:" * (len(head) - 2) + "|"]
    keys = list(dict.fromkeys((k[0], k[1]) for k in groups))
    envs = list(dict.fromkeys(k[0] for k in keys))
    for env_id in envs:
        for label in _label_order({k[1] for k in keys if k[0] == env_id}):
            med, ret = {}, {}
            for n in names:
                recs = groups.get((env_id, label, n), [])
                vals = [r["metrics"]["steady_env_steps_per_s"] for r in recs if "steady_env_steps_per_s" in r["metrics"]]
                if vals:
                    med[n] = statistics.median(vals)
                rets = [r["metrics"]["final_return"] for r in recs if "final_return" in r["metrics"]]
                if rets:
                    m, s, _, _ = mean_ci(rets)
                    ret[n] = f"{m:.0f} ± {s:.0f} ({len(rets)})"
            best = max((med[n] for n in sb3s if n in med), default=None)
            r_sb3 = f"{med['sbx_fast'] / best:.2f}x" if best and "sbx_fast" in med else "-"
            r_sbx = f"{med['sbx_fast'] / med['sbx']:.2f}x" if "sbx" in med and "sbx_fast" in med else "-"
            extra = []
            if best_vs_best:
                our_best = max((med[n] for n in ours if n in med), default=None)
                extra = [f"{our_best / best:.2f}x" if best and our_best else "-"]
            if interleaved:
                pr = per_round_ratio(groups.get((env_id, label, "sbx_fast"), []), groups.get((env_id, label, "sbx"), []))
                extra.append(f"{pr:.2f}x" if pr else "-")
            cells = [env_id, label] + [fmt(med.get(n)) for n in names] + [r_sb3, r_sbx] + extra
            cells += [ret.get(n, "-") for n in names] if with_returns else []
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def device_table(results: list[dict[str, Any]]) -> str:
    """Mode ``device``: one row per driver configuration, with ratios to SBX's and SB3's host driver."""
    rows = [r for r in results if r.get("mode") == "device" and r.get("status") == "ok"]
    if not rows:
        return ""

    def host_rate(lib: str) -> float | None:
        vals = [r["metrics"]["steady_env_steps_per_s"] for r in rows if r["driver"] == "host" and r["lib"] == lib]
        return statistics.median(vals) if vals else None

    sbx, sb3 = host_rate("sbx"), host_rate("sb3")
    lines = ["| driver | library | env | n_envs | seeds | UTD | env steps/s | gradient steps/s | / SBX host | / SB3 host |"]
    lines.append("|---|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in sorted(rows, key=lambda r: (r["driver"] != "host", r["n_envs"], r["n_seeds"])):
        m = r["metrics"]
        ratios = [f"{m['steady_env_steps_per_s'] / x:.2f}x" if x else "-" for x in (sbx, sb3)]
        lines.append(
            f"| {r['driver']} | {runner_label(r['runner'])} | {r['env']} | {r['n_envs']} | {r['n_seeds']} | {m['utd']:.3g} "
            f"| {fmt(m['steady_env_steps_per_s'])} | {fmt(m['steady_grad_steps_per_s'])} | " + " | ".join(ratios) + " |"
        )
    return "\n".join(lines)


def _preamble(title: str, machine: dict[str, Any], command: str) -> list[str]:
    """The first lines of every report: title, date, command, machine."""
    lines = [f"# {title}", ""]
    lines.append(f"- date: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}")
    lines.append(f"- command: `{command}`")
    lines.append(
        f"- machine: {machine['cpu']}, {machine['logical_cores']} logical cores ({machine['usable_cores']} usable), "
        f"Python {machine['python']}, {machine['platform']}; GPU: {'; '.join(machine.get('gpus', [])) or 'none (nvidia-smi)'}"
    )
    return lines


def _versions_lines(ok: list[dict[str, Any]]) -> list[str]:
    lines = ["- versions (as imported by the workers):"]
    seen = set()
    for r in ok:
        if r["runner"] in seen:
            continue
        seen.add(r["runner"])
        lines.append(f"  - {runner_label(r['runner'])}: " + ", ".join(f"{k} {v}" for k, v in r.get("versions", {}).items()))
    return lines


def header(args: argparse.Namespace, machine: dict[str, Any], command: str, results: list[dict[str, Any]]) -> str:
    ok = [r for r in results if r.get("status") == "ok"]
    title = f"Benchmark suite ({args.name}): sbx_fast vs SB3 / sb3-contrib (PyTorch) vs SBX (sbx-rl)"
    lines = _preamble(title, machine, command)
    kinds = sorted({r["backend"].get("jax_device_kind", "") for r in ok if r.get("backend", {}).get("jax_device_kind")})
    lines.append(
        f"- mode `{getattr(args, 'mode', 'run')}`; JAX platforms for sbx_fast and SBX: `{','.join(args.jax_platform)}` (the "
        "first one's runs are the columns `sbx_fast` / `SBX` that ratios are taken of; others are labelled with their "
        f"platform; device kinds seen: {', '.join(kinds) or '-'}); torch devices for SB3: {', '.join(args.torch_device)}"
    )
    lines += _versions_lines(ok)
    lines.append("- hygiene:")
    if getattr(args, "mode", "run") == "interleaved":
        lines.append(
            "  - one process per configuration holds every library's model; after a warm-up (learning_starts + 50 env "
            f"steps and one chunk, untimed) {args.chunks} timed chunks per model, alternating, the order flipping every "
            "round; cells are the median over chunks"
        )
    else:
        lines.append(
            "  - one fresh process per library and run; libraries alternated run by run (the first one rotates every "
            f"seed); seeds {args.seeds}"
        )
    slots = getattr(args, "slots_used", None) or core_slots(args, {"gpu" if uses_gpu(r) else "cpu" for r in runners(args)})
    par = (
        f"runs that use the GPU one at a time ({len(slots.get('gpu', []))} slot), CPU-only runs "
        f"{len(slots.get('cpu', []))} at a time on disjoint cores"
        if slots.get("gpu") and slots.get("cpu")
        else f"{max(len(v) for v in slots.values())} run(s) at a time on disjoint cores"
    )
    lines.append(
        f"  - {args.threads} thread(s) for every library: {'/'.join(THREAD_VARS)}={args.threads}, torch.set_num_threads, "
        f"XLA_FLAGS=`{xla_flags(args.threads, '', not args.no_xla_thread_flags)}`; "
        + (
            f"each run pinned to its own cores (sched_setaffinity; slots {slots})"
            if all(c is not None for v in slots.values() for c in v)
            else "no pinning (--no-pin, or too few cores for disjoint slots)"
        )
        + f"; {par}"
    )
    loads = [r[k] for r in ok for k in ("loadavg_start", "loadavg_end") if k in r]
    if loads:
        lines.append(
            f"  - 1-minute load average during the runs: {min(loads):.1f} to {max(loads):.1f} "
            f"on {machine['usable_cores']} cores"
        )
    lines.append(
        "  - compile time apart: `learn() start to first update` and `first update step` hold the compile; the steady "
        f"rates start {args.skip} env steps (divided by the UTD) after learning starts (on-policy: after the first "
        "update, to the end of learn()); evaluation time is left out of every timing"
        + (
            f"; persistent JAX compilation cache `{args.jax_cache}` (start from an empty one): the first run of a "
            "config compiles cold, later seeds warm, in rows of their own"
            if args.jax_cache
            else "; no persistent compilation cache (every compile cold)"
        )
    )
    backends = [r.get("backend", {}) for r in ok]
    precisions = sorted({str(b["jax_default_matmul_precision"]) for b in backends if "jax_default_matmul_precision" in b})
    torch_prec = sorted(
        {
            f"{b.get('torch_float32_matmul_precision')} (allow_tf32={b.get('torch_cuda_matmul_allow_tf32')})"
            for b in backends
            if "torch_float32_matmul_precision" in b
        }
    )
    lines.append(
        f"  - matmul precision: JAX `jax_default_matmul_precision` = {', '.join(precisions) or '-'} (None: XLA's default, "
        "TF32-class on Ampere/Hopper GPUs, FP32 on CPU); torch float32_matmul_precision = "
        f'{", ".join(torch_prec) or "-"} ("highest": full FP32). `--jax-matmul-precision highest` makes JAX match torch'
    )
    lines.append(
        "  - GPU memory preallocation off (XLA_PYTHON_CLIENT_PREALLOCATE=false) so JAX's peak_bytes_in_use is the real peak; "
        "torch: torch.cuda.max_memory_allocated; host: ru_maxrss"
    )
    lines.append(
        f"  - predict(): {args.predict_warmup} untimed warm-up calls, then {args.predict_calls} timed single-observation "
        "deterministic calls on observations of the final evaluation"
    )
    lines.append(
        f"  - return: {args.eval_episodes} deterministic episodes of the final model on a separately seeded env, the same "
        f"loop for every library; curves: {args.curve_episodes} episode(s) every {args.eval_freq} env steps"
    )
    lines.append(
        "  - cells: median over seeds (min-max); ratios are sbx_fast's median over the other's (above 1 is better where "
        "`better` says higher); 'SB3 best' is SB3 on its best device for that row"
    )
    hps = {}
    for env_id in args.envs:
        for algo in args.algos:
            if algo in ALGORITHMS:
                utds = args.utds or [None]
                for utd in utds if ALGORITHMS[algo].kind == "off" else [None]:
                    hp = canonical_hp(algo, env_id, args, utd)
                    hps[f"{config_label(algo, hp, 1)} ({env_id})"] = hp
    lines.append("\nHyperparameters (canonical names, and what each library receives):\n")
    lines.append(mapping_table_md(hps))
    return "\n".join(lines)


def failures_text(results: list[dict[str, Any]]) -> str:
    lines = []
    for r in results:
        if r.get("status") in ("failed", "skipped", "not run"):
            what = r.get("label") or r.get("algo")
            lines.append(f"- {r['env']} {what} {runner_label(r['runner'])} seed {r['seed']}: {r['status']}: {r.get('reason')}")
            if r.get("traceback_tail") and r.get("status") == "failed":
                lines.append("  ```\n  " + r["traceback_tail"].strip().replace("\n", "\n  ") + "\n  ```")
    return "\n".join(dict.fromkeys(lines))


def her_table(results: list[dict[str, Any]]) -> str:
    """Mode ``her``: the time per gradient step of each library with and without HER, and HER's extra cost."""
    rows = [r for r in results if r.get("mode") == "her" and r.get("status") == "ok"]
    lines = ["| library | buffer | ms per gradient step (with its env step) | HER's extra cost per gradient step |"]
    lines.append("|---|---|---|---|")
    for runner in runner_order({r["runner"] for r in rows}):
        per_step = {r["buffer"]: r["metrics"]["s_per_grad_step"] for r in rows if r["runner"] == runner}
        her, plain = per_step.get(HER_BUFFERS["her"]), per_step.get(HER_BUFFERS["plain"])
        extra = f"{(her - plain) * 1e6:.0f} us" if her is not None and plain is not None else "-"
        for buffer, value, cost in ((HER_BUFFERS["her"], her, extra), (HER_BUFFERS["plain"], plain, "")):
            if value is not None:
                lines.append(f"| {runner_label(runner)} | {buffer} | {value * 1e3:.3f} | {cost} |")
    return "\n".join(lines)


def oscillators_table(results: list[dict[str, Any]]) -> str:
    """Mode ``oscillators``: trials/s of each form and population, the compile, and cmaes's ask/tell per generation."""
    rows = [r["metrics"] for r in results if r.get("mode") == "oscillators" and r.get("status") == "ok"]
    lines = ["| form | population | trials/s | seconds (host: all trials; batched: one call) | compile (s) | "
             "cmaes ask+tell per generation (s) | device |", "|---|---:|---:|---:|---:|---:|---|"]  # fmt: skip
    for m in rows:
        seconds = m.get("seconds", m.get("call_seconds"))
        cells = [m["form"], str(m["population"]), fmt(m["trials_per_second"]), fmt(seconds)]
        cells += [fmt(m.get("compile_seconds")), fmt(m.get("cmaes_ask_tell_seconds")), m["device"]]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def her_protocol(args: argparse.Namespace) -> str:
    return (
        f"DQN on {HER_ENV} with {args.n_envs[0]} envs (2: SB3's HER performance test), {HER_HP}; for each library "
        "the same model with HerReplayBuffer (n_sampled_goal=4, 'future') and with the plain Dict replay buffer. Every "
        f"model is built and warmed up first ({HER_WARMUP_STEPS} env steps: buffer filled, everything compiled), then "
        f"{args.chunks} rounds of timed learn({args.chunk_steps or 1000}) chunks alternate between them, the order "
        "flipping every round, so a load change on a shared machine hits all alike. Cells: the median time per "
        "gradient step (each comes with one vec-env step of the envs: collection included), and HER's extra cost per "
        "gradient step (HER's time minus the plain buffer's)."
    )


def oscillators_protocol(args: argparse.Namespace) -> str:
    return (
        "A trial is one 5 s episode (300 control steps of 8 physics steps) of sbx_fast/ElasticQuadruped-v0 trotting "
        "with the task-space oscillators. Host: Optuna's CmaEsSampler, one gymnasium episode of CPU MuJoCo per trial, "
        "as on the robot (without Optuna, the episodes alone). Batched: a whole population in one compiled, vmapped "
        f"MJX rollout: the first call's time (the compile), the median of {args.calls} timed calls, and the median "
        "time of one generation of cmaes's own ask and tell (why cmaes on the host is enough). The thesis's budgets: "
        "250 trials for trot, 160 for pronk (45 and 25 minutes on the robot, about 10 s a trial with resets)."
    )


# Modes whose report is one table of their own: (title, how it was measured, the table).
OWN_TABLE_MODES: dict[str, tuple[str, Any, Any]] = {
    "her": (
        "what Hindsight Experience Replay costs per gradient step, sbx_fast's HerReplayBuffer against SB3's",
        her_protocol,
        her_table,
    ),
    "oscillators": (
        "trials per second of the oscillators' CMA-ES, host form against batched form",
        oscillators_protocol,
        oscillators_table,
    ),
}


def own_table_report(args: argparse.Namespace, machine: dict[str, Any], command: str, results: list[dict[str, Any]]) -> str:
    """The report of a mode of ``OWN_TABLE_MODES``: preamble, versions, threads, what was measured, the table."""
    title, protocol, table = OWN_TABLE_MODES[args.mode]
    lines = _preamble(f"Benchmark suite ({args.name}): {title}", machine, command)
    lines += _versions_lines([r for r in results if r.get("status") == "ok"])
    lines.append(f"- {args.threads} thread(s) for every library (pinned to its own cores where there are enough)")
    return "\n".join(lines) + "\n\n" + protocol(args) + "\n\n" + table(results) + "\n"


def report_text(args: argparse.Namespace, machine: dict[str, Any], command: str, results: list[dict[str, Any]]) -> str:
    if getattr(args, "mode", "run") in OWN_TABLE_MODES:
        text = own_table_report(args, machine, command, results)
    else:
        text = rl_report(args, machine, command, results)
    notes = failures_text(results)
    if notes:
        text += "\n## Runs skipped, failed or not run\n\n" + notes + "\n"
    if getattr(args, "notes", None):
        text += "\n" + "\n".join(f"- {n}" for n in args.notes) + "\n"
    return text


def rl_report(args: argparse.Namespace, machine: dict[str, Any], command: str, results: list[dict[str, Any]]) -> str:
    """The report of modes run, interleaved and device: header, device table, headline, per-configuration tables."""
    text = header(args, machine, command, results)
    dev = device_table(results)
    if dev:
        text += "\n\n## Device driver against the host drivers: SAC on Pendulum\n\n" + dev
    head = headline_table(results)
    if head:
        text += "\n\n## Headline: steady env steps/s (median over seeds)\n\n" + head
    return text + "\n\n" + results_tables(results)


def plot_speed(results: list[dict[str, Any]], path: str) -> str | None:
    """Bars of steady env steps/s (median over seeds, min-max error bars), one panel per env, log scale."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    groups = group_records(results)
    envs = list(dict.fromkeys(k[0] for k in groups))
    if not envs:
        return None
    names = runner_order({k[2] for k in groups})
    fig, axes = plt.subplots(1, len(envs), figsize=(5.5 * len(envs), 4.2), squeeze=False)
    width = 0.8 / max(len(names), 1)
    for ax, env_id in zip(axes[0], envs, strict=True):
        labels = _label_order({k[1] for k in groups if k[0] == env_id})
        for j, n in enumerate(names):
            xs, ys, lo, hi = [], [], [], []
            for i, label in enumerate(labels):
                recs = groups.get((env_id, label, n), [])
                vals = [r["metrics"]["steady_env_steps_per_s"] for r in recs if "steady_env_steps_per_s" in r["metrics"]]
                if vals:
                    m = statistics.median(vals)
                    xs.append(i + (j - (len(names) - 1) / 2) * width)
                    ys.append(m)
                    lo.append(m - min(vals))
                    hi.append(max(vals) - m)
            if xs:
                ax.bar(xs, ys, width, yerr=[lo, hi], capsize=2, label=runner_label(n), color=RUNNER_COLOR.get(n))
                for x, y in zip(xs, ys, strict=True):
                    ax.annotate(
                        fmt(y), (x, y), ha="center", va="bottom", fontsize=6, xytext=(0, 2), textcoords="offset points"
                    )
        ax.set_xticks(range(len(labels)), labels)
        ax.set_yscale("log")
        ax.set_title(env_id)
        ax.set_ylabel("env steps/s (steady; median, min-max over seeds)")
        ax.grid(axis="y", alpha=0.3)
    axes[0][-1].legend(fontsize=8, bbox_to_anchor=(1.02, 1), loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_curves(results: list[dict[str, Any]], prefix: str) -> list[str]:
    """Per env: evaluation return against training wall-clock, one panel per configuration, mean and min-max over seeds."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import numpy as np
    except ImportError:
        return []
    groups = group_records(results)
    written = []
    for env_id in dict.fromkeys(k[0] for k in groups):
        labels = [
            lb
            for lb in _label_order({k[1] for k in groups if k[0] == env_id})
            if any(r.get("curve") for k, v in groups.items() if k[0] == env_id and k[1] == lb for r in v)
        ]
        if not labels:  # no curve evaluations (--eval-freq 0)
            continue
        fig, axes = plt.subplots(1, len(labels), figsize=(4.5 * len(labels), 3.8), squeeze=False)
        for ax, label in zip(axes[0], labels, strict=True):
            for n in runner_order({k[2] for k in groups if k[0] == env_id and k[1] == label}):
                rs = [r for r in groups[(env_id, label, n)] if r.get("curve")]
                if not rs:
                    continue
                k = min(len(r["curve"]) for r in rs)
                rets = np.array([[p["ret"] for p in r["curve"][:k]] for r in rs])
                walls = np.array([[p["train_s"] for p in r["curve"][:k]] for r in rs]).mean(axis=0)
                label_n = f"{runner_label(n)} ({len(rs)})"
                (line,) = ax.plot(walls, rets.mean(axis=0), marker=".", label=label_n, color=RUNNER_COLOR.get(n))
                if len(rs) > 1:
                    ax.fill_between(walls, rets.min(axis=0), rets.max(axis=0), alpha=0.2, color=line.get_color())
            ax.set_xscale("log")
            ax.set_title(f"{label} on {env_id}")
            ax.set_xlabel("training wall-clock [s] (eval excluded)")
            ax.set_ylabel("eval return (deterministic)")
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=7)
        fig.tight_layout()
        path = f"{prefix}_curves_{env_id.split('/')[-1].split('-')[0].lower()}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def write_outputs(
    args: argparse.Namespace, machine: dict[str, Any], command: str, results: list[dict[str, Any]], plots: bool
) -> list[str]:
    os.makedirs(args.out_dir, exist_ok=True)
    prefix = os.path.join(args.out_dir, f"suite_{args.name}")
    text = report_text(args, machine, command, results)
    written = []
    if plots and getattr(args, "mode", "run") == "run":
        speed = plot_speed(results, prefix + "_speed.png")
        pngs = ([speed] if speed else []) + plot_curves(results, prefix)
        if pngs:
            text += "\n## Plots\n\n" + "\n".join(f"![{os.path.basename(p)}]({os.path.basename(p)})" for p in pngs) + "\n"
        written += pngs
    with open(prefix + ".md", "w") as f:
        f.write(text + "\n")
    with open(prefix + ".jsonl", "w") as f:
        for r in results:
            f.write(json.dumps(r) + "\n")
    return [prefix + ".md", prefix + ".jsonl", *written]


# ----------------------------------------------------------------------------- options


def _ints(text: Any) -> list[int]:
    return [int(s) for s in str(text).split(",") if s.strip()]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", choices=sorted(PRESETS), default="smoke", help="base settings (default smoke)")
    p.add_argument(
        "--mode",
        choices=MODES,
        help="run (fresh process per run), interleaved (one process, chunks), device, her, oscillators (their presets)",
    )
    p.add_argument("--envs", help=f"comma-separated env ids (of {', '.join(ENVS)}, CartPole-v1, ...)")
    p.add_argument("--algos", help=f"comma-separated subset of {','.join(ALGOS)}")
    p.add_argument("--libs", help="comma-separated subset of sbx_fast,sbx,sb3")
    p.add_argument("--seeds", help="comma-separated seeds (in mode run: the repeats)")
    p.add_argument("--utds", help="comma-separated gradient steps per env step, off-policy (default: each one's own)")
    p.add_argument("--gradient-steps", type=int, help="the same as --utds N")
    p.add_argument("--n-envs", help="comma-separated numbers of envs (vec env; mode device: worlds of the device driver)")
    p.add_argument("--steps", type=int, help="env steps per run (off-policy at UTD < 5)")
    p.add_argument("--droq-steps", type=int, help="env steps per run at UTD >= 5 (DroQ's 20 too)")
    p.add_argument("--ppo-steps", type=int, help="env steps per on-policy run (default: 4 rollouts)")
    p.add_argument("--ppo-n-steps", type=int, help="on-policy rollout length per env")
    p.add_argument("--learning-starts", type=int, help="off-policy learning_starts")
    p.add_argument("--small-nets", action="store_true", default=None, help="net_arch [64, 64] and small batches")
    p.add_argument("--eval-freq", type=int, help="env steps between curve evaluations (0: none)")
    p.add_argument("--curve-episodes", type=int, help="episodes per curve evaluation")
    p.add_argument("--eval-episodes", type=int, help="episodes of the final evaluation")
    p.add_argument("--predict-calls", type=int, help="timed predict() calls (0: none)")
    p.add_argument("--predict-warmup", type=int, help="untimed predict() calls first")
    p.add_argument("--skip", type=int, help="learning env steps (times the UTD) left out of the steady state")
    p.add_argument("--chunks", type=int, help="interleaved, her: timed chunks per model (default 7; her_cost 5)")
    p.add_argument(
        "--chunk-steps",
        type=int,
        help="interleaved, her: env steps per chunk (default 300 / UTD, >= 15; her: of all envs, default 1000)",
    )
    p.add_argument("--device-seeds", help="device: seeds per program (1: one model; more: train_seeds)")
    p.add_argument("--vec-steps", type=int, help="device: timed vec-env steps per configuration")
    p.add_argument("--device-chunk", type=int, help="device: vec-env steps per compiled chunk")
    p.add_argument("--host-steps", type=int, help="device: timed env steps of each host driver")
    p.add_argument("--utd-matched", action="store_true", help="device: gradient_steps = n_envs (UTD 1 everywhere)")
    p.add_argument("--parts", help="oscillators: host, batched or both (default host,batched)")
    p.add_argument("--host-trials", type=int, help="oscillators: trials of the host form (default 10)")
    p.add_argument("--populations", help="oscillators: comma-separated population sizes of the batched form (default 8,32)")
    p.add_argument("--calls", type=int, help="oscillators: timed calls per population, the median kept (default 3)")
    p.add_argument("--threads", type=int, help="CPU threads of every library")
    p.add_argument("--cpu-jobs", type=int, help="CPU-only runs at a time, each on its own cores")
    p.add_argument("--gpu-jobs", type=int, help="runs using the GPU at a time")
    p.add_argument(
        "--budget-s", type=float, help="start no run after this many seconds; kill one that would pass it (0: none)"
    )
    p.add_argument("--min-run-s", type=float, default=20.0, help="don't start a run with less than this left (default 20)")
    p.add_argument("--jax-platform", help="JAX platform(s) of sbx_fast and SBX: cpu, cuda, or cuda,cpu")
    p.add_argument("--torch-device", help="comma-separated torch devices for SB3: cpu, cuda, or both")
    p.add_argument("--torch-compile", action="store_true", default=None, help="also SB3's SAC with torch.compile")
    p.add_argument("--no-torch-compile", dest="torch_compile", action="store_false")
    p.add_argument(
        "--jax-matmul-precision",
        default="default",
        choices=["default", "highest", "high", "float32", "tensorfloat32", "bfloat16"],
        help="JAX_DEFAULT_MATMUL_PRECISION of the JAX workers (default: JAX's own)",
    )
    p.add_argument("--jax-cache", default=None, help="persistent JAX compilation cache dir: later runs report a warm compile")
    p.add_argument("--no-pin", action="store_true")
    p.add_argument("--no-xla-thread-flags", action="store_true")
    p.add_argument("--name", help="output name: bench/results/suite_<name>.md (default: the preset's)")
    p.add_argument("--out-dir", default=os.path.join(_HERE, "results"))
    p.add_argument("--worker-timeout", type=float, default=1800)
    p.add_argument(
        "--append",
        nargs="?",
        const="",
        default=None,
        metavar="JSONL",
        help="keep the ok runs of JSONL (default: the existing suite_<name>.jsonl) and run only the missing ones",
    )
    p.add_argument("--report", metavar="JSONL", help="only write the report and plots of these runs")
    p.add_argument("--dry-run", action="store_true", help="print the runs and core slots, run nothing")
    p.add_argument("--worker", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    for key, value in PRESETS[args.preset].items():
        if getattr(args, key, None) is None:
            setattr(args, key, value)
    for key in ("ppo_steps", "torch_compile", "small_nets", "droq_steps"):
        if getattr(args, key, None) is None:
            setattr(args, key, 0 if key in ("ppo_steps", "droq_steps") else False)
    args.envs = [e.strip() for e in args.envs.split(",") if e.strip()]
    args.algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    args.libs = [lib.strip() for lib in args.libs.split(",") if lib.strip()]
    args.seeds = _ints(args.seeds)
    args.utds = [args.gradient_steps] if args.gradient_steps else _ints(args.utds)
    args.n_envs = _ints(args.n_envs) or [1]
    args.device_seeds = _ints(args.device_seeds) or [1]
    args.populations = _ints(args.populations)
    args.parts = [part.strip() for part in args.parts.split(",") if part.strip()]
    for part in args.parts:
        if part not in ("host", "batched"):
            p.error(f"unknown --parts entry {part!r}; choose host, batched or both")
    args.torch_device = [d.strip() for d in args.torch_device.split(",") if d.strip()]
    args.jax_platform = [d.strip() for d in args.jax_platform.split(",") if d.strip()]
    for a in args.algos:
        if a not in ALGOS:
            p.error(f"unknown algorithm {a!r}; choose from {', '.join(ALGOS)}")
    for lib in args.libs:
        if lib not in LIBS:
            p.error(f"unknown library {lib!r}; choose from {', '.join(LIBS)}")
    args.previous = []
    args.notes = []
    return args


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--worker"]:
        spec = json.loads(argv[1])
        if spec.get("cores"):
            os.sched_setaffinity(0, spec["cores"])
        records = WORKERS[spec.get("mode", "run")](spec)
        for record in records if isinstance(records, list) else [records]:
            print(TAG + json.dumps(record), flush=True)
        return 0
    args = parse_args(argv)
    command = " ".join(["python", "bench/suite.py"] + [shlex.quote(a) for a in argv])
    if args.report:
        with open(args.report) as f:
            results = [json.loads(line) for line in f if line.strip()]
        info = next((r["suite"] for r in results if "suite" in r), {})
        for key, value in info.get("args", {}).items():  # the settings the runs were made with
            setattr(args, key, value)
        args.envs = list(dict.fromkeys(r["env"] for r in results)) or args.envs
        args.algos = [a for a in ALGOS if any(r["algo"] == a for r in results)] or args.algos
        args.name = os.path.splitext(os.path.basename(args.report))[0].removeprefix("suite_")
        args.out_dir = os.path.dirname(os.path.abspath(args.report))
        args.utds = args.utds if isinstance(args.utds, list) else []
        machine = info.get("machine") or machine_info()
        made = info.get("command", "?")
        for path in write_outputs(args, machine, f"{made}` (report redrawn by `{command}`)", results, plots=True):
            print(path)
        return 0
    if "sbx_fast" in args.libs:
        missing = [a for a in args.algos if not sbx_fast_has(ALGORITHMS[a].cls)]
        if missing:
            args.algos = [a for a in args.algos if a not in missing]
            classes = ", ".join(ALGORITHMS[a].cls for a in missing)
            args.notes.append(f"Left out: {', '.join(missing)} (this sbx_fast has no {classes} yet).")
            print(args.notes[-1], flush=True)
    if args.dry_run:
        specs = plan(args)
        print(f"core slots: {core_slots(args, {s['pool'] for s in specs})}")
        for s in specs:
            what = s.get("label") if s["mode"] != "device" else f"{s['driver']} n_envs {s['n_envs']} seeds {s['n_seeds']}"
            who = runner_label(s["runner"])
            print(f"{s['pool']:3s} seed {s['seed']} {s['env']:30s} {what:22s} {who:20s} {s.get('steps', '')}")
        print(f"{len(specs)} processes")
        for note in args.notes:
            print(note)
        return 0
    if args.append is not None:
        path = args.append or os.path.join(args.out_dir, f"suite_{args.name}.jsonl")
        if os.path.exists(path):
            with open(path) as f:  # only the ok runs: failed and budget-cut ones run again
                args.previous = [r for r in map(json.loads, filter(str.strip, f)) if r.get("status") == "ok"]
    results = run_suite(args, command)
    with open(os.path.join(args.out_dir, f"suite_{args.name}.md")) as f:
        print("\n" + f.read())
    return 0 if any(r.get("status") == "ok" for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
