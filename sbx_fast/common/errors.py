"""Errors raised for user mistakes.

Stable-Baselines3 signals most bad input with ``assert`` (an ``AssertionError``) and some with
``ValueError``. Ours subclass both, so that code written against SB3's behaviour
(``pytest.raises(AssertionError)`` or ``except ValueError``) keeps working while the message
says what was wrong and how to fix it.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class SbxFastInputError(AssertionError, ValueError):
    """A user-supplied argument, space or environment is not supported or not valid."""


class UnsupportedSpaceError(SbxFastInputError):
    """An observation or action space the algorithm cannot handle."""


class SaveFileError(SbxFastInputError):
    """A save file that is corrupt, truncated, or was not written by sbx_fast."""


class SbxFastNonFiniteError(ValueError):
    """A NaN or an infinity in an observation, reward or action, or in a training loss or the parameters
    (see :mod:`sbx_fast.common.finite`; ``sbx_fast.common.utils.set_nonfinite_policy("warn")`` only warns)."""


def check(condition: bool, message: str, error: type[Exception] = SbxFastInputError) -> None:
    """Raise ``error(message)`` unless ``condition`` holds (an ``assert`` that survives ``python -O``)."""
    if not condition:
        raise error(message)


def is_int(value: Any) -> bool:
    """Whether a count-like hyperparameter is an int (Python's or NumPy's), not a bool.

    :param value: the value.
    """
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


class CliError(Exception):
    """A user mistake: reported as one line on stderr, exit status 2."""
