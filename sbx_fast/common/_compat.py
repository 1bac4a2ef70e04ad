"""Stable-Baselines3's names that sbx_fast does not offer, at SB3's module paths.

An SB3 script whose imports say ``sbx_fast`` instead of ``stable_baselines3`` finds every SB3 module at the same
path. A module that lacks some of SB3's names declares them, with the reason and what to use instead::

    __getattr__ = missing_names(__name__, {"NatureCNN": "a torch module; ..."})

Then ``from sbx_fast.common.torch_layers import NatureCNN`` and ``torch_layers.NatureCNN`` both fail with
"sbx_fast does not offer stable_baselines3.common.torch_layers.NatureCNN: a torch module; ...".

Two classes carry that message, both :class:`NotOfferedError`: one exception class cannot derive from both
``ImportError`` and ``AttributeError`` (their instance layouts conflict), and ``from m import Y`` replaces any
``AttributeError`` raised by ``m.__getattr__`` with a bare "cannot import name 'Y'", dropping the message. So the
error is a :class:`NotOfferedImportError` when ``__getattr__`` runs for a ``from ... import`` statement, and a
:class:`NotOfferedAttributeError` for attribute access, so that ``hasattr(m, "Y")`` and ``getattr(m, "Y", None)``
keep working.
"""

from __future__ import annotations

import dis
import importlib
import sys
from collections.abc import Callable, Mapping
from types import FrameType
from typing import Any

__all__ = [
    "NotOfferedAttributeError",
    "NotOfferedError",
    "NotOfferedImportError",
    "missing_names",
    "sb3_module_name",
]

_IMPORT_FROM = dis.opmap["IMPORT_FROM"]


class NotOfferedError(Exception):
    """A Stable-Baselines3 name that sbx_fast does not offer; the message says why and what to use instead."""


class NotOfferedImportError(NotOfferedError, ImportError):
    """Raised by ``from <sbx_fast module> import <name SB3 has there but sbx_fast does not offer>``."""


class NotOfferedAttributeError(NotOfferedError, AttributeError):
    """Raised by ``<sbx_fast module>.<name SB3 has there but sbx_fast does not offer>``."""


def sb3_module_name(module_name: str) -> str:
    """SB3's name for an sbx_fast module: ``sbx_fast.common.utils`` -> ``stable_baselines3.common.utils``.

    :param module_name: the sbx_fast module's ``__name__``.
    :return: the SB3 module's name.
    """
    return "stable_baselines3" + module_name[len("sbx_fast") :]


def _runs_from_import(frame: FrameType | None) -> bool:
    """Whether ``frame`` is executing a ``from ... import`` (its current instruction is IMPORT_FROM)."""
    if frame is None:
        return False
    code = frame.f_code.co_code
    return 0 <= frame.f_lasti < len(code) and code[frame.f_lasti] == _IMPORT_FROM


def missing_names(module_name: str, reasons: Mapping[str, str], lazy: Mapping[str, str] | None = None) -> Callable[[str], Any]:
    """A module ``__getattr__`` that explains the SB3 names the module does not offer.

    :param module_name: the module's ``__name__`` (``sbx_fast.<SB3's path>``).
    :param reasons: SB3 name -> why sbx_fast does not offer it and what to use instead (a phrase, no final period).
    :param lazy: name -> module that defines it, for names imported on first access (kept by reference, so that
        entries added to the mapping later are found).
    :return: the ``__getattr__``; its ``not_offered`` attribute is ``reasons``.
    """
    sb3_name = sb3_module_name(module_name)
    lazy_names = lazy if lazy is not None else {}

    def __getattr__(name: str) -> Any:
        if name in lazy_names:
            return getattr(importlib.import_module(lazy_names[name]), name)
        if name in reasons:
            message = f"sbx_fast does not offer {sb3_name}.{name}: {reasons[name]}"
            if _runs_from_import(sys._getframe(1)):
                raise NotOfferedImportError(message, name=module_name)
            raise NotOfferedAttributeError(message, name=name, obj=sys.modules.get(module_name))
        raise AttributeError(f"module {module_name!r} has no attribute {name!r}", name=name, obj=sys.modules.get(module_name))

    __getattr__.not_offered = reasons  # type: ignore[attr-defined]
    return __getattr__


# Reasons shared by several modules.

TORCH_NETWORK = (
    "it is a torch module; sbx_fast's networks are flax modules (sbx_fast.nets), chosen with "
    "policy_kwargs=dict(net_arch=..., activation_fn=...); observations are flattened (the entries of Dict ones "
    "concatenated), and there are no CNN feature extractors yet"
)
TORCH_POLICY = (
    "it is a torch policy class; sbx_fast's algorithms take the policy by name ('MlpPolicy', or 'MultiInputPolicy' "
    "for Dict observations; no CNN policies yet), set its flax networks (sbx_fast.nets) with policy_kwargs, and "
    "expose the trained policy as model.policy (predict, scale_action, unscale_action)"
)
TORCH_DISTRIBUTION = (
    "it is built on torch.distributions; sbx_fast's action distributions are JAX functions: "
    "sbx_fast.nets.distributions (the squashed Gaussian of SAC, TQC, DroQ, CrossQ) and "
    "sbx_fast.nets.actor_critic.make_action_distribution (PPO's, for every action space)"
)
TORCH_TENSORS = "it is a torch tensor type; sbx_fast passes numpy arrays on the host and JAX arrays in compiled code"
NO_ATARI = (
    "sbx_fast has no Atari wrappers (and no CNN policies yet); gymnasium.wrappers.AtariPreprocessing "
    "does the usual Atari preprocessing"
)
VEC_WRAPPERS = {
    "VecVideoRecorder": "not implemented yet; gymnasium.wrappers.RecordVideo records the episodes of one env",
}
SB3_TEST_ENVS = (
    "not implemented yet; SB3's test environments are plain gymnasium envs, so where SB3 is installed "
    "stable_baselines3.common.envs works with sbx_fast's algorithms as it is"
)
