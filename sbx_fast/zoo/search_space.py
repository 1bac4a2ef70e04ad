"""rl-zoo3's search spaces as data (search_spaces.yml): sampling a trial's values and turning them into
hyperparameters, as rl-zoo3's ``sample_*_params`` and ``convert_*_params`` do."""

from __future__ import annotations

import os
from typing import Any

from sbx_fast.common.errors import CliError
from sbx_fast.zoo.config_file import load_yaml

__all__ = ["ON_POLICY", "convert_params", "load_search_space", "sample_params"]

ON_POLICY = ("ppo", "a2c")
_OFF_POLICY_NETS = {"small": [64, 64], "medium": [256, 256], "big": [400, 300], "large": [256, 256, 256],
                    "verybig": [512, 512, 512]}  # fmt: skip
_ON_POLICY_NETS = {"tiny": {"pi": [64], "vf": [64]}, "small": {"pi": [64, 64], "vf": [64, 64]},
                   "medium": {"pi": [256, 256], "vf": [256, 256]}}  # fmt: skip


def load_search_space(algo: str, path: str | None = None) -> dict[str, dict[str, Any]]:
    """The search space of ``algo``: the shipped one, or the entry of ``path`` (a file with the same layout).

    :param algo: the algorithm's CLI name.
    :param path: a YAML file overriding the shipped search spaces, or None.
    :return: parameter name -> its distribution.
    """
    shipped = load_yaml(os.path.join(os.path.dirname(os.path.abspath(__file__)), "search_spaces.yml"))
    spaces = dict(shipped)
    if path is not None:
        spaces.update(load_yaml(path) or {})
    if algo not in spaces:
        raise CliError(f"no search space for {algo}: add an entry '{algo}:' to a file given with --search-space")
    space = spaces[algo]
    for name, spec in space.items():
        if not isinstance(spec, dict) or spec.get("type") not in ("float", "int", "categorical"):
            raise CliError(f"search space {algo}.{name}: expected {{type: float|int|categorical, ...}}, got {spec!r}")
    return dict(space)


def _bound(value: Any, sampled: dict[str, Any], name: str) -> Any:
    if isinstance(value, dict):  # {param: NAME, offset: K, at_most: M}
        if value.get("param") not in sampled:
            raise CliError(f"search space {name}: its bound names {value.get('param')!r}, which is not sampled before it")
        bound = sampled[value["param"]] + value.get("offset", 0)
        return min(bound, value["at_most"]) if "at_most" in value else bound
    return value


def sample_params(trial: Any, space: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Draw a trial's values (the parameters in the order of the space, as rl-zoo3 suggests them).

    :param trial: an ``optuna.Trial``.
    :param space: the search space.
    :return: name -> sampled value.
    """
    sampled: dict[str, Any] = {}
    for name, spec in space.items():
        if spec["type"] == "categorical":
            sampled[name] = trial.suggest_categorical(name, list(spec["choices"]))
            continue
        low, high = _bound(spec["low"], sampled, name), _bound(spec["high"], sampled, name)
        suggest = trial.suggest_float if spec["type"] == "float" else trial.suggest_int
        sampled[name] = suggest(name, low, high, log=bool(spec.get("log", False)))
    return sampled


def convert_params(algo: str, sampled: dict[str, Any]) -> dict[str, Any]:
    """rl-zoo3's ``convert_onpolicy_params`` / ``convert_offpolicy_params``: sampled values -> hyperparameters.

    :param algo: the algorithm's CLI name.
    :param sampled: the trial's values (``trial.params``).
    :return: hyperparameters in the RL Zoo's format (policy_kwargs as a dict).
    """
    hp = dict(sampled)
    for name in ("gamma", "gae_lambda"):
        if f"one_minus_{name}" in hp:
            hp[name] = 1 - hp.pop(f"one_minus_{name}")
    for name in ("batch_size", "n_steps"):
        if f"{name}_pow" in hp:
            hp[name] = 2 ** hp.pop(f"{name}_pow")
    policy_kwargs: dict[str, Any] = {}
    if "net_arch" in hp:
        nets = _ON_POLICY_NETS if algo in ON_POLICY else _OFF_POLICY_NETS
        if hp["net_arch"] not in nets:
            raise CliError(f"net_arch {hp['net_arch']!r} is not one of {sorted(nets)}")
        policy_kwargs["net_arch"] = nets[hp.pop("net_arch")]
    if "activation_fn" in hp:
        policy_kwargs["activation_fn"] = hp.pop("activation_fn")  # a name: sbx_fast's policies take names
    if "train_freq" in hp and algo not in ON_POLICY:
        # an update-to-data ratio of 1 (for n_envs=1), as rl-zoo3
        hp["gradient_steps"] = max(hp["train_freq"] // hp.pop("subsample_steps", 1), 1)
    if "n_quantiles" in hp:
        policy_kwargs["n_quantiles"] = hp.pop("n_quantiles")
    if hp.get("noise_type", "") is None:
        hp.pop("noise_type")
        hp.pop("noise_std", None)
    if policy_kwargs:
        hp["policy_kwargs"] = policy_kwargs
    return hp
