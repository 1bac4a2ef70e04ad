"""Parameter trees (``get_parameters()``'s nested dicts of arrays): merging a partial one into the model's, and
checking that one has the structure, shapes and dtypes of another before it is assigned."""

from __future__ import annotations

from typing import Any

import numpy as np

from sbx_fast.common.errors import SbxFastInputError

__all__ = ["check_same_structure", "merge_parameters"]


def merge_parameters(current: Any, new: Any) -> Any:
    """``current`` with the entries that ``new`` has replaced (``set_parameters(exact_match=False)``)."""
    if isinstance(current, dict) and isinstance(new, dict):
        unknown = sorted(set(new) - set(current))
        if unknown:  # SB3 raises ValueError for names the model does not have, even with exact_match=False
            raise ValueError(f"Key(s) {unknown} are invalid parameter names (known: {sorted(current)})")
        return {key: merge_parameters(value, new[key]) if key in new else value for key, value in current.items()}
    return new


def check_same_structure(
    current: Any, new: Any, path: str = "", check_dtypes: bool = False, error: type[Exception] = SbxFastInputError
) -> None:
    """Raise a clear error unless ``new`` has the nested keys and the shapes (and dtypes) of ``current``.

    :param current: the model's parameter tree.
    :param new: the tree to check.
    :param path: where in the tree (for the message).
    :param check_dtypes: also require equal dtypes.
    :param error: the exception class raised.
    """
    if isinstance(current, dict):
        if not isinstance(new, dict):
            raise error(f"Parameter entry {path or '/'} should be a dict, got {type(new).__name__}")
        missing, extra = set(current) - set(new), set(new) - set(current)
        if missing or extra:
            raise error(f"Parameter entries differ at {path or '/'}: missing {sorted(missing)}, unexpected {sorted(extra)}")
        for key in current:
            check_same_structure(current[key], new[key], f"{path}/{key}", check_dtypes, error)
        return
    if isinstance(new, dict):
        raise error(f"Parameter {path} should be an array, got a dict")
    if np.shape(current) != np.shape(new):
        raise error(f"Parameter {path} has shape {np.shape(new)}, expected {np.shape(current)}")
    if check_dtypes and _dtype(current) != _dtype(new):
        raise error(f"Parameter {path} has dtype {_dtype(new)}, expected {_dtype(current)}")


def _dtype(value: Any) -> np.dtype:
    # An array's own dtype: np.result_type(jax_array) is a deprecated implicit conversion in JAX.
    return np.dtype(value.dtype) if hasattr(value, "dtype") else np.result_type(value)
