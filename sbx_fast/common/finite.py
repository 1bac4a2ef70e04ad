"""Finiteness checks: a NaN or an infinity stops training with a message naming the quantity and the step.

What is checked:

- on the host, where data enters the library: every observation and reward the envs return and every action
  sent to ``env.step`` (vectorized numpy, a few microseconds a step), with the env index and ``num_timesteps``;
- on the device, the training losses and every parameter of the new state: the training call returns one more
  scalar (:func:`nonfinite_code`, one fused reduction in the same compiled call), which the drivers read only
  once it is computed (:class:`NonFiniteMonitor`: no extra device sync per step), with ``num_timesteps`` and
  ``n_updates``.

What happens is the *policy*: ``"raise"`` (the default) raises :class:`~sbx_fast.common.errors.SbxFastNonFiniteError`
(a ``ValueError``, as SB3's ``VecCheckNan(raise_exception=True)``), ``"warn"`` warns once per quantity and goes
on, ``"off"`` checks nothing on the host and ignores the device flag. Set it for every model with
:func:`set_nonfinite_policy` (also importable from ``sbx_fast.common.utils``), or for one model with the
attribute ``model.nonfinite_policy = "warn"``.
"""

from __future__ import annotations

import warnings
import weakref
from collections import deque
from typing import Any

import numpy as np

from sbx_fast.common.errors import SbxFastInputError, SbxFastNonFiniteError

__all__ = [
    "NonFiniteMonitor",
    "check_host_values",
    "get_nonfinite_policy",
    "nonfinite_code",
    "report_nonfinite",
    "set_nonfinite_policy",
]

POLICIES = ("raise", "warn", "off")
_policy = "raise"
_warned: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # model -> quantities already warned about

# Bits of the device flag (nonfinite_code).
LOSSES, PARAMETERS = 1, 2


def set_nonfinite_policy(policy: str) -> str:
    """Choose what a NaN or an infinity does, for every model without its own ``nonfinite_policy`` attribute.

    :param policy: "raise" (default: :class:`SbxFastNonFiniteError`), "warn" (a ``UserWarning`` once per
        quantity, training goes on) or "off" (no check).
    :return: the previous policy.
    """
    global _policy
    if policy not in POLICIES:
        raise SbxFastInputError(f"nonfinite policy must be one of {POLICIES}, got {policy!r}")
    previous, _policy = _policy, policy
    return previous


def get_nonfinite_policy(model: Any = None) -> str:
    """The policy that applies to ``model``: its ``nonfinite_policy`` attribute if set, else the global one."""
    own = getattr(model, "nonfinite_policy", None)
    if own is None:
        return _policy
    if own not in POLICIES:
        raise SbxFastInputError(f"model.nonfinite_policy must be None or one of {POLICIES}, got {own!r}")
    return own


def report_nonfinite(model: Any, quantity: str, message: str) -> None:
    """Raise or warn (per the policy) that ``quantity`` is not finite.

    :param model: the model (its policy; warnings are given once per model and quantity).
    :param quantity: what was checked ("observation", "reward", "action", "loss", "parameters").
    :param message: the full message.
    """
    policy = get_nonfinite_policy(model)
    if policy == "off":
        return
    if policy == "raise":
        raise SbxFastNonFiniteError(message)
    try:
        seen = _warned.setdefault(model, set())
    except TypeError:  # not weak-referenceable: warn every time
        seen = set()
    if quantity not in seen:
        seen.add(quantity)
        warnings.warn(
            message + " (warning once for this quantity; set_nonfinite_policy('raise') stops instead)",
            UserWarning,
            stacklevel=3,
        )


def _bad(value: np.ndarray) -> np.ndarray | None:
    """Indices of the envs (axis 0) whose values are not all finite, or None when all are (floats only)."""
    if value.dtype.kind not in "fc":
        return None
    finite = np.isfinite(value)
    if finite.all():
        return None
    rows = finite.reshape(len(finite), -1).all(axis=1) if finite.ndim > 1 else finite
    return np.flatnonzero(~rows)


def check_host_values(model: Any, quantity: str, value: Any, where: str = "", env_index: int | None = None) -> None:
    """Check a batch of host values (one row per env; a dict of them for Dict observations).

    :param model: the model (its policy and ``num_timesteps``).
    :param quantity: "observation", "reward", "action", ...
    :param value: an array with a leading env axis, or a dict of them.
    :param where: where it came from, e.g. "returned by env.step" (for the message).
    :param env_index: the env of a batch of one row (default: the row index is the env index).
    """
    if type(value) is np.ndarray and (value.dtype.kind not in "fc" or np.isfinite(value).all()):
        return  # the common case, first: one vectorized test (a few microseconds a step)
    if get_nonfinite_policy(model) == "off":
        return
    items = value.items() if isinstance(value, dict) else ((None, value),)
    for key, array in items:
        array = np.asarray(array)
        if array.ndim == 0:
            array = array.reshape(1)
        envs = _bad(array)
        if envs is None:
            continue
        name = quantity if key is None else f"{quantity}[{key!r}]"
        first = array[envs[0]]
        kind = "NaN" if np.isnan(first).any() else "inf"
        report_nonfinite(
            model,
            quantity,
            f"Non-finite {name} ({kind}) {where} for env {int(envs[0]) if env_index is None else env_index}"
            + (f" (and {len(envs) - 1} other envs)" if len(envs) > 1 else "")
            + f" at num_timesteps={model.num_timesteps}: {first!r}. Fix the environment (or wrap it in "
            "VecCheckNan to find where it starts); NaN and inf values would poison every parameter",
        )


def checked_parameters(state: Any) -> Any:
    """What the parameter check reads: the state with each ``Trainable`` replaced by its parameters (the optimizer's
    moments are left out: they come from the gradients, whose NaN shows in the losses, and reading them would
    double the check's memory traffic); targets, running statistics and the rest stay."""
    import jax

    def is_trainable(node: Any) -> bool:  # sbx_fast.agents.state.Trainable, recognized by its fields: common sits below
        return hasattr(node, "params") and hasattr(node, "opt_state")

    return jax.tree_util.tree_map(lambda node: node.params if is_trainable(node) else node, state, is_leaf=is_trainable)


# Metrics that are diagnostics, not losses: NaN by definition in healthy training (the explained variance of
# constant returns, as SB3 logs it), so never a sign of divergence.
DIAGNOSTIC_METRICS = frozenset({"explained_variance"})


def nonfinite_code(metrics: Any, state: Any, check_parameters: Any = True) -> Any:
    """One int32 scalar (traced): bit 1 if a metric (a loss) is not finite, bit 2 if a parameter of ``state`` is
    not (every floating leaf of :func:`checked_parameters`). In the training call itself.
    The :data:`DIAGNOSTIC_METRICS` of a dict of metrics are not checked.

    :param metrics: the metrics of the phase (a pytree of arrays).
    :param state: the new state.
    :param check_parameters: True, or a traced bool: whether to read the parameters in this call (through one
        ``lax.cond``). Reading every parameter costs a pass over them, a few percent of a small network's UTD 1
        step on a CPU, while the losses are a few scalars; a NaN parameter also makes the next losses NaN.
    """
    import jax
    import jax.numpy as jnp

    def any_bad(tree: Any) -> jax.Array:
        leaves = [x for x in jax.tree_util.tree_leaves(tree) if jnp.issubdtype(jnp.asarray(x).dtype, jnp.inexact)]
        if not leaves:
            return jnp.bool_(False)
        return jnp.logical_not(jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in leaves])))

    if isinstance(metrics, dict):
        metrics = {name: value for name, value in metrics.items() if name not in DIAGNOSTIC_METRICS}
    if check_parameters is True:
        parameters_bad = any_bad(checked_parameters(state))
    else:
        parameters_bad = jax.lax.cond(
            check_parameters, lambda s: any_bad(checked_parameters(s)), lambda s: jnp.bool_(False), state
        )
    return any_bad(metrics).astype(jnp.int32) * LOSSES + parameters_bad.astype(jnp.int32) * PARAMETERS


def describe_code(code: int, metrics: dict[str, Any] | None = None, keys: Any = None) -> tuple[str, str]:
    """(quantity, words) of a non-zero :func:`nonfinite_code`, naming the non-finite metrics when given."""
    parts = []
    quantity = "loss" if code & LOSSES else "parameters"
    if code & LOSSES:
        names = []
        for name, value in (metrics or {}).items():
            checked = name != "nonfinite" and name not in DIAGNOSTIC_METRICS
            if checked and not np.all(np.isfinite(np.asarray(value, np.float64))):
                names.append((keys or {}).get(name, name))
        parts.append("the training loss" + (f" ({', '.join(names)})" if names else "es"))
    if code & PARAMETERS:
        parts.append("the parameters after the update")
    return quantity, " and ".join(parts)


class NonFiniteMonitor:
    """The device flags of the training calls, read once they are computed (no extra device sync).

    Each training call's flag is queued with the counters it belongs to; :meth:`poll` reads the ones already
    computed (``block=True``: all, e.g. at the end of ``learn()`` or when the logger dumps, which waits for the
    metrics anyway). At most ``max_pending`` wait: past that the oldest is read (long finished by then).
    """

    def __init__(self, max_pending: int = 8) -> None:
        self.pending: deque = deque()
        self.max_pending = max_pending

    def push(self, model: Any, flag: Any, metrics: Any, n_updates: int) -> None:
        """Queue the flag of a call that brought the model to ``n_updates`` updates at ``model.num_timesteps``."""
        if get_nonfinite_policy(model) == "off":
            return
        self.pending.append((flag, metrics, int(n_updates), int(model.num_timesteps)))
        self.poll(model, block=False)

    def poll(self, model: Any, block: bool = False) -> None:
        """Read the flags computed so far (all with ``block``) and report the first non-zero one."""
        while self.pending:
            flag = self.pending[0][0]
            ready = getattr(flag, "is_ready", None)
            if not (block or len(self.pending) > self.max_pending or ready is None or ready()):
                return
            flag, metrics, n_updates, num_timesteps = self.pending.popleft()
            code = int(np.asarray(flag))
            if code:
                self.pending.clear()
                check_device_code(model, code, metrics, n_updates, num_timesteps)


def check_device_code(model: Any, code: int, metrics: Any, n_updates: int, num_timesteps: int) -> None:
    """Report a non-zero :func:`nonfinite_code` of a training call."""
    spec = getattr(getattr(model, "_fns", None), "metrics", None)
    quantity, words = describe_code(code, dict(metrics) if isinstance(metrics, dict) else None, getattr(spec, "keys", None))
    report_nonfinite(
        model,
        quantity,
        f"Non-finite values in {words} at n_updates={n_updates} (num_timesteps={num_timesteps}): training diverged. "
        "Check the rewards' scale (normalize them, e.g. VecNormalize), lower the learning rate, or look for NaN "
        "and inf in the env's outputs (VecCheckNan)",
    )
