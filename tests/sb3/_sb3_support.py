"""Stand-ins for what the vendored SB3 tests import but this environment or sbx_fast lacks.

The rewrite (``vendor.py``) turns an import of a name sbx_fast does not offer into ``name = absent(...)``, and
an import of an optional third-party module (torch, ale_py) into ``name = optional_module(...)``. Both give a
stand-in that the module-level code of a test file may name, subclass or read attributes of (decorators,
parametrize lists, class definitions), so that the file still collects; using it (calling it, instantiating a
subclass) raises :class:`NotAvailableError` (a call of a missing module's function, ``th.ones(3)``, gives a value
that raises when used). Every test that meets a stand-in is listed in ``exclusions.py`` with its reason: tests that
need torch are marked ``bench`` (they run where torch is installed, with ``-m bench``), the others are skipped.
"""

from __future__ import annotations

import importlib
import os
from typing import Any

# Set to 1 to use the stand-ins even where torch is installed (to check locally what CI, which has no torch, sees).
NO_TORCH_ENV = "SBX_FAST_SB3_TESTS_NO_TORCH"


class NotAvailableError(ImportError):
    """A vendored SB3 test used a name that sbx_fast does not offer, or a module that is not installed."""


class _AbsentMeta(type):
    def __getattr__(cls, attr: str) -> Any:
        if attr.startswith("__"):
            raise AttributeError(attr)
        return _absent_class(f"{cls._sb3_name}.{attr}", cls._why, cls._lazy)

    def __call__(cls, *args: Any, **kwargs: Any) -> Any:
        if cls._lazy:  # a module-level torch value (``th.ones(3)`` in a table): fails only where a test uses it
            return _AbsentValue(cls._sb3_name, cls._why)
        raise NotAvailableError(f"{cls._sb3_name} is not available here: {cls._why}")

    def __repr__(cls) -> str:
        return f"<absent {cls._sb3_name}>"


class _AbsentValue:
    def __init__(self, name: str, why: str) -> None:
        self._name, self._why = f"{name}(...)", why
        self._message = f"{name}(...) is not available here: {why}"

    def __getattr__(self, attr: str) -> Any:
        if attr.startswith("__"):
            raise AttributeError(attr)
        return _absent_class(f"{self._name}.{attr}", self._why, lazy=True)

    def __repr__(self) -> str:
        return f"<absent value: {self._message}>"


def _absent_class(full_name: str, why: str, lazy: bool = False) -> type:
    attrs = {"_sb3_name": full_name, "_why": why, "_lazy": lazy}
    return _AbsentMeta(full_name.rsplit(".", 1)[-1], (), attrs)


def absent(module: str, name: str) -> type:
    """The stand-in for ``from <module> import <name>`` where sbx_fast does not offer ``name``."""
    return _absent_class(f"{module}.{name}", "sbx_fast does not offer it")


def optional_module(name: str) -> Any:
    """``import <name>`` where installed (torch only unless ``SBX_FAST_SB3_TESTS_NO_TORCH=1``); a stand-in otherwise."""
    if not (name.split(".")[0] == "torch" and os.environ.get(NO_TORCH_ENV) == "1"):
        try:
            return importlib.import_module(name)
        except ImportError:
            pass
    return _absent_class(name, "the module is not installed", lazy=True)
