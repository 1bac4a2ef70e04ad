"""``--hyperparams key=value`` as the RL Zoo reads it: literals and dict(...)/list(...)/tuple(...) of literals only
(parsed with :mod:`ast`, never evaluated), checked against the algorithm's constructor."""

from __future__ import annotations

import ast
import inspect
import re
from collections.abc import Sequence
from typing import Any

from sbx_fast.common.errors import CliError

__all__ = ["check_hyperparams", "parse_hyperparams", "parse_value"]


_CONSTRUCTORS = {"dict": dict, "list": list, "tuple": tuple}
_BARE_WORD = re.compile(r"[A-Za-z_][\w.\-]*")


def _only_literals_and_constructors(tree: ast.Expression) -> bool:
    """Whether ``tree`` holds nothing but literals and calls of dict / list / tuple with literal arguments."""
    allowed = (
        ast.Expression,
        ast.Constant,
        ast.List,
        ast.Tuple,
        ast.Dict,
        ast.Set,
        ast.Load,
        ast.keyword,
        ast.UnaryOp,
        ast.USub,
        ast.UAdd,
        ast.Call,
        ast.Name,
    )
    callees = set()
    for node in ast.walk(tree):
        if not isinstance(node, allowed):
            return False
        if isinstance(node, ast.Call):
            if not (isinstance(node.func, ast.Name) and node.func.id in _CONSTRUCTORS):
                return False
            if any(kw.arg is None for kw in node.keywords):  # dict(**x)
                return False
            callees.add(id(node.func))
        elif isinstance(node, ast.UnaryOp) and not isinstance(node.operand, ast.Constant):
            return False
    # a name may only be the callee of dict(...), list(...), tuple(...)
    return all(id(node) in callees for node in ast.walk(tree) if isinstance(node, ast.Name))


def parse_value(text: str) -> Any:
    """A hyperparameter value: a Python literal, dict(...)/list(...)/tuple(...) of literals, or a bare word as a string.

    ``1e-3`` -> 0.001, ``(1, "episode")`` -> a tuple, ``dict(net_arch=[64, 64])`` -> a dict,
    ``auto_0.1`` or ``relu`` -> the string itself.

    :param text: the text after ``key=``.
    :return: the value.
    """
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        pass
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError:
        tree = None
    if tree is not None and _only_literals_and_constructors(tree):
        try:
            return eval(compile(tree, "<hyperparams>", "eval"), {"__builtins__": {}}, dict(_CONSTRUCTORS))  # noqa: S307
        except (TypeError, ValueError) as e:
            raise CliError(f"bad hyperparameter value {text!r}: {e}") from None
    if _BARE_WORD.fullmatch(text):
        return text
    raise CliError(
        f"bad hyperparameter value {text!r}: expected a Python literal (1e-3, True, [64, 64], (1, 'step'), 'name') "
        "or dict(...)/list(...)/tuple(...) of literals; quote names inside them, e.g. dict(activation_fn='relu')"
    )


def parse_hyperparams(items: Sequence[str]) -> dict[str, Any]:
    """``["learning_rate=1e-3", "policy_kwargs=dict(net_arch=[64])"]`` -> a dict (the RL Zoo's ``key:value`` works too).

    :param items: the ``--hyperparams`` arguments.
    :return: hyperparameter name -> value.
    """
    hyperparams: dict[str, Any] = {}
    for item in items:
        match = re.match(r"\s*([A-Za-z_]\w*)\s*[=:](.*)\Z", item, re.DOTALL)
        if match is None:
            raise CliError(f"bad hyperparameter {item!r}: expected key=value, e.g. learning_rate=1e-3")
        hyperparams[match.group(1)] = parse_value(match.group(2).strip())
    return hyperparams


def check_hyperparams(algo_cls: type, hyperparams: dict[str, Any]) -> None:
    """Raise :class:`CliError` for a hyperparameter the algorithm's constructor does not take (naming the valid ones).

    :param algo_cls: the algorithm class.
    :param hyperparams: name -> value.
    """

    params = inspect.signature(algo_cls.__init__).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    reserved = {"self", "env", "policy", "seed", "verbose", "_init_setup_model"}
    valid = sorted(name for name in params if name not in reserved)
    for key in hyperparams:
        if key == "policy":
            continue
        if key not in valid:
            hint = " (it is a command-line option)" if key in {"seed", "verbose", "env"} else ""
            raise CliError(f"unknown hyperparameter {key!r} for {algo_cls.__name__}{hint}; valid: {', '.join(valid)}")
