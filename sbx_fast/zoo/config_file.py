"""Hyperparameter files in the RL Zoo's format: reading them (safely) and picking an env's entry.

A file maps env ids to hyperparameters (``Pendulum-v1: {n_timesteps: 20000, policy: MlpPolicy, ...}``), with
``atari`` for any Atari env and ``default`` for the others, as rl-zoo3's ``read_hyperparameters`` does. The
shipped files are ``sbx_fast/zoo/hyperparams/ALGO.yml``. A run's own ``config.yml`` (one env's hyperparameters,
no env key) is read too; rl-zoo3 writes it as ``!!python/object/apply:collections.OrderedDict``, which is read
here as the plain mapping it is, without PyYAML's unsafe loader (nothing in a file is ever constructed or run).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping
from typing import Any

from sbx_fast.common.errors import CliError

__all__ = ["dump_yaml", "is_run_config", "load_yaml", "read_hyperparameters", "shipped_file"]

_ORDERED_DICT_TAG = "tag:yaml.org,2002:python/object/apply:collections.OrderedDict"


@functools.cache
def _loader() -> type:
    import yaml

    base = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's when PyYAML has it: the same rules, faster

    class ZooLoader(base):
        """PyYAML's safe loader, plus rl-zoo3's OrderedDict tag read as a mapping."""

    def ordered_dict(loader: Any, node: Any) -> dict[str, Any]:
        pairs = loader.construct_sequence(node, deep=True)
        if len(pairs) == 1 and isinstance(pairs[0], list):  # apply:OrderedDict's single argument: the list of pairs
            pairs = pairs[0]
        return {key: value for key, value in pairs}

    ZooLoader.add_constructor(_ORDERED_DICT_TAG, ordered_dict)
    return ZooLoader


def load_yaml(path: str) -> Any:
    """Read a YAML file with the safe loader (rl-zoo3's OrderedDict tag understood).

    :param path: the file.
    :return: its content.
    :raises CliError: if it is missing or not valid YAML (the message names the line).
    """
    import yaml

    try:
        with open(path) as f:
            return yaml.load(f, Loader=_loader())  # noqa: S506 (a SafeLoader subclass)
    except OSError as e:
        raise CliError(f"cannot read {path!r}: {e.strerror}") from None
    except yaml.YAMLError as e:
        raise CliError(f"{path} is not a valid hyperparameter file: {e}") from None


def dump_yaml(path: str, data: Any) -> None:
    """Write ``data`` (plain data only) as YAML, keys in the order given.

    :param path: the file.
    :param data: dicts, lists, strings, numbers, booleans and None.
    """
    import yaml

    with open(path, "w") as f:
        yaml.safe_dump(data, f, sort_keys=False, default_flow_style=False)


def shipped_file(algo: str) -> str:
    """:return: the path of the hyperparameter file shipped for ``algo`` (``sbx_fast/zoo/hyperparams/ALGO.yml``)."""
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), "hyperparams", f"{algo.lower()}.yml")


def is_run_config(content: Any) -> bool:
    """Whether a file's content is one env's hyperparameters (a run's config.yml), not a file keyed by env id."""
    return isinstance(content, Mapping) and ("n_timesteps" in content or "policy" in content)


def _is_atari(env_id: str) -> bool:
    import gymnasium as gym

    spec = gym.registry.get(env_id)
    return spec is not None and "AtariEnv" in str(spec.entry_point)


def read_hyperparameters(
    path: str, env_id: str, custom: Mapping[str, Any] | None = None
) -> tuple[dict[str, Any], dict[str, Any]]:
    """rl-zoo3's ``read_hyperparameters``: the entry for ``env_id`` (else ``atari`` for Atari, else ``default``),
    updated with ``custom`` (the command line's ``--hyperparams``).

    :param path: a hyperparameter file, or a run's config.yml.
    :param env_id: the gymnasium id.
    :param custom: overrides.
    :return: (the hyperparameters, the same sorted by key: what config.yml saves).
    :raises CliError: if the file has no entry for the env.
    """
    content = load_yaml(path)
    if is_run_config(content):
        hyperparams = dict(content)
    elif isinstance(content, Mapping) and env_id in content:
        hyperparams = dict(content[env_id])
    elif isinstance(content, Mapping) and "atari" in content and _is_atari(env_id):
        hyperparams = dict(content["atari"])
    elif isinstance(content, Mapping) and "default" in content:
        hyperparams = dict(content["default"])
    else:
        known = ", ".join(sorted(str(k) for k in content)) if isinstance(content, Mapping) else "nothing"
        raise CliError(f"no hyperparameters for {env_id} in {path} (it has {known}): add an entry for {env_id} or 'default'")
    if not isinstance(hyperparams, dict):
        raise CliError(f"the entry for {env_id} in {path} is not a mapping of hyperparameters")
    hyperparams.update(custom or {})
    saved = {key: hyperparams[key] for key in sorted(hyperparams)}
    return hyperparams, saved
