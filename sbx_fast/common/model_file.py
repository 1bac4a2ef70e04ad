"""Loading a model file safely: ``BaseAlgorithm.load`` and ``set_parameters(path)`` in the order that keeps
a bad file from touching anything.

1. the zip's members are read and its versions checked (a newer major format: an error), nothing decoded;
2. the algorithm is checked (``algo_name`` missing or another algorithm: an error naming both);
3. only the data entries the model uses are decoded, as data (pickled entries of old files only with
   ``allow_pickle=True``); entries the model does not use are ignored, not decoded;
4. the model the file's own settings describe is built, and the stored parameter tree must have its
   structure, shapes and dtypes (else an error naming the first mismatching parameter) before it is assigned.
"""

from __future__ import annotations

import io
import pathlib
from typing import Any

import jax
import jax.numpy as jnp
from flax import serialization

from sbx_fast.common.env_inspect import find_vec_normalize
from sbx_fast.common.errors import SaveFileError
from sbx_fast.common.parameter_tree import check_same_structure
from sbx_fast.common.save_util import ModelFile, read_model_file, restore_state_dict
from sbx_fast.common.utils import check_for_correct_spaces
from sbx_fast.envs.batched import is_jax_env

REQUIRED_ENTRIES = ("observation_space", "action_space")


def check_algo_name(model_file: ModelFile, algo_name: str) -> None:
    """Refuse a file without ``algo_name`` or of another algorithm.

    :param model_file: the file.
    :param algo_name: the loading class's algorithm.
    """
    saved = model_file.plain_string("algo_name")
    if saved is None:
        raise SaveFileError(
            f"{model_file.source} does not say which algorithm it holds (no 'algo_name' entry): it is damaged or was not "
            f"written by sbx_fast, so it is not loaded as {algo_name}"
        )
    if saved != algo_name:
        raise SaveFileError(f"{model_file.source} holds a {saved} model, not {algo_name}: use {saved}.load()")


def check_parameters(model: Any, params: Any, source: str) -> None:
    """Raise a :class:`SaveFileError` unless ``params`` has the structure, shapes and dtypes of ``model.state``."""
    try:
        check_same_structure(serialization.to_state_dict(model.state), params, check_dtypes=True, error=SaveFileError)
    except SaveFileError as e:
        raise SaveFileError(f"The parameters in {source} do not fit the model its settings build: {e}") from None


def read_parameters(path: str | pathlib.Path | io.BufferedIOBase, algo_name: str) -> Any:
    """The parameter tree of a model file (for ``set_parameters``): the data entries are not decoded at all.

    :param path: the file.
    :param algo_name: the algorithm the file must hold.
    :return: nested dicts of numpy arrays.
    """
    model_file = read_model_file(path)
    check_algo_name(model_file, algo_name)
    return restore_state_dict(model_file.state_bytes, model_file.source)


def load_model(
    cls: type,
    path: str | pathlib.Path | io.BufferedIOBase,
    env: Any,
    device: str,
    custom_objects: dict[str, Any] | None,
    allow_pickle: bool,
    print_system_info: bool,
    force_reset: bool,
    kwargs: dict[str, Any],
) -> Any:
    """``BaseAlgorithm.load`` (see the module docstring for the order of the checks)."""
    model_file = read_model_file(path)
    source = model_file.source
    check_algo_name(model_file, cls.algo_name)
    policy_alias = model_file.plain_string("policy_alias")
    if policy_alias is None:
        raise SaveFileError(f"{source} is not a complete sbx_fast model file (no 'policy_alias')")
    if print_system_info:
        print(f"== SAVED MODEL (sbx_fast {model_file.version}, format {model_file.format_version or '0 (pickles)'}) ==")
    model = cls(policy=policy_alias, env=None, device=device, _init_setup_model=False)
    used = set(model.__dict__) - set(model._excluded_save_params())
    data = model_file.decode(custom_objects, allow_pickle, keys=used, required=REQUIRED_ENTRIES)
    for required in REQUIRED_ENTRIES:
        if required not in data:
            raise SaveFileError(f"{source} is not a complete sbx_fast model file (no {required!r})")
    if "policy_kwargs" in kwargs and kwargs["policy_kwargs"] != data.get("policy_kwargs"):
        raise ValueError(
            "The specified policy kwargs do not equal the stored policy kwargs. "
            f"Stored kwargs: {data.get('policy_kwargs')}, "
            f"specified kwargs: {kwargs['policy_kwargs']}"
        )
    params = restore_state_dict(model_file.state_bytes, source)
    model.__dict__.update(data)
    model.__dict__.update(kwargs)
    if env is not None:
        verbose = data.get("verbose", 0)
        n_envs = model.n_envs if is_jax_env(env) else None
        env = model._wrap_env(model._maybe_make_env(env, verbose), verbose, n_envs=n_envs)
        check_for_correct_spaces(env, data["observation_space"], data["action_space"])
        model._check_n_envs(env.num_envs)
        model.n_envs = env.num_envs
        model.env = env
        model._vec_normalize_env = find_vec_normalize(env)
    model._setup_model()
    check_parameters(model, params, source)
    model.state = jax.tree_util.tree_map(jnp.asarray, serialization.from_state_dict(model.state, params))
    if force_reset:
        model._last_obs = None
    return model
