"""Hyperparameter values as the RL Zoo writes them, read without running code.

rl-zoo3 ``eval``s ``policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.ReLU)"``, ``normalize`` strings and
``--hyperparams key:value`` items. Here they are parsed with :mod:`ast` and interpreted by a small evaluator
that knows only literals, ``dict(...)`` / ``list(...)`` / ``tuple(...)``, unary minus, and a fixed table of
names: PyTorch activation and optimizer classes (``nn.ReLU``, ``th.optim.Adam``, as the name-only stand-ins
sbx_fast translates), flax activations and optax optimizers (``optax.adam``), and SB3's ``RMSpropTFLike``
(turned into optax's RMSprop with TensorFlow's settings). Anything else is an error that says what is accepted.
"""

from __future__ import annotations

import ast
import inspect
import re
from collections.abc import Sequence
from typing import Any

from sbx_fast.common.errors import CliError

__all__ = [
    "RMSPROP_TF_LIKE",
    "check_hyperparams",
    "literal_source",
    "parse_hyperparams",
    "parse_value",
    "translate_policy_kwargs",
]

_CONSTRUCTORS = {"dict": dict, "list": list, "tuple": tuple}
_BARE_WORD = re.compile(r"[A-Za-z_][\w.\-]*")
_TORCH_MODULES = {
    "nn": "torch.nn",
    "th.nn": "torch.nn",
    "torch.nn": "torch.nn",
    "optim": "torch.optim",
    "th.optim": "torch.optim",
    "torch.optim": "torch.optim",
}
_RMSPROP_NAMES = (
    "RMSpropTFLike",
    "stable_baselines3.common.sb2_compat.rmsprop_tf_like.RMSpropTFLike",
    "sbx_fast.common.sb2_compat.rmsprop_tf_like.RMSpropTFLike",
)


class _RMSpropTFLike:
    """Marks SB3's ``RMSpropTFLike`` in parsed policy_kwargs (see :func:`translate_policy_kwargs`)."""

    def __repr__(self) -> str:
        return "RMSpropTFLike"


RMSPROP_TF_LIKE = _RMSpropTFLike()


class _Refused(Exception):
    """A node the evaluator does not interpret."""


def _dotted(node: ast.AST) -> str | None:
    """``th.nn.ReLU`` -> "th.nn.ReLU"; None if the node is not a chain of names."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    parts.append(node.id)
    return ".".join(reversed(parts))


def _resolve_name(name: str) -> Any:
    """A name of the fixed table, or _Refused."""
    from sbx_fast.common.save_codec import UndecodableEntry, resolve_ref

    if name in _RMSPROP_NAMES:
        return RMSPROP_TF_LIKE
    module, _, attr = name.rpartition(".")
    try:
        if module == "optax":
            return resolve_ref(f"optax.{attr}")
        if module in ("flax.linen", "linen") or (module == "nn" and attr.islower()):
            return resolve_ref(f"flax.linen.{attr}")
        if module in _TORCH_MODULES:
            return resolve_ref(f"{_TORCH_MODULES[module]}.{attr}")
    except UndecodableEntry:
        pass
    raise _Refused(name)


def _interpret(node: ast.AST) -> Any:
    if isinstance(node, ast.Expression):
        return _interpret(node.body)
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.List):
        return [_interpret(e) for e in node.elts]
    if isinstance(node, ast.Tuple):
        return tuple(_interpret(e) for e in node.elts)
    if isinstance(node, ast.Set):
        return {_interpret(e) for e in node.elts}
    if isinstance(node, ast.Dict):
        if any(k is None for k in node.keys):  # {**x}
            raise _Refused("**")
        return {_interpret(k): _interpret(v) for k, v in zip(node.keys, node.values, strict=True)}
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd) and isinstance(node.operand, ast.Constant):
        value = node.operand.value
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _Refused("unary")
        return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, ast.Call):
        callee = node.func.id if isinstance(node.func, ast.Name) else None
        if callee not in _CONSTRUCTORS or any(kw.arg is None for kw in node.keywords):
            raise _Refused("call")
        if any(isinstance(a, ast.Starred) for a in node.args):
            raise _Refused("*")
        args = [_interpret(a) for a in node.args]
        kwargs = {kw.arg: _interpret(kw.value) for kw in node.keywords}
        return _CONSTRUCTORS[callee](*args, **kwargs)
    name = _dotted(node)
    if name is not None:
        return _resolve_name(name)
    raise _Refused(type(node).__name__)


def parse_value(text: str) -> Any:
    """A hyperparameter value: a literal, dict(...)/list(...)/tuple(...) of literals, a known name, or a bare word.

    ``1e-3`` -> 0.001, ``(1, "episode")`` -> a tuple, ``dict(net_arch=[64, 64], activation_fn=nn.ReLU)`` -> a dict
    (``nn.ReLU`` as the name-only stand-in of PyTorch's class), ``auto_0.1`` or ``relu`` -> the string itself.

    :param text: the value's text (after ``key=`` or ``key:``, or a YAML string such as policy_kwargs).
    :return: the value.
    :raises CliError: for anything else (a function call, an unknown name, a syntax error).
    """
    text = text.strip()
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        pass
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError:
        tree = None
    if tree is not None:
        try:
            return _interpret(tree)
        except _Refused:
            pass
        except (TypeError, ValueError, RecursionError) as e:
            raise CliError(f"bad hyperparameter value {text!r}: {e}") from None
    if _BARE_WORD.fullmatch(text):
        return text
    raise CliError(
        f"bad hyperparameter value {text!r}: expected a Python literal (1e-3, True, [64, 64], (1, 'step'), 'name') or "
        "dict(...)/list(...)/tuple(...) of literals; the names accepted are PyTorch activations and optimizers "
        "(nn.ReLU, th.optim.Adam), optax optimizers (optax.adam), flax activations (nn.relu) and RMSpropTFLike"
    )


def literal_source(value: Any) -> str:
    """The text :func:`parse_value` reads back as ``value``: ``{"activation_fn": <nn.ReLU>, "net_arch": [64]}`` ->
    ``"dict(activation_fn=nn.ReLU, net_arch=[64])"``.

    :param value: literals, dicts, lists, tuples, and the names of the table (PyTorch, flax and optax names).
    :return: the text.
    :raises CliError: for a value with no such text (a custom object).
    """
    if value is RMSPROP_TF_LIKE:
        return "RMSpropTFLike"
    if isinstance(value, dict):
        if all(isinstance(k, str) and k.isidentifier() for k in value):
            return "dict(" + ", ".join(f"{k}={literal_source(v)}" for k, v in value.items()) + ")"
        return "{" + ", ".join(f"{literal_source(k)}: {literal_source(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(literal_source(v) for v in value) + "]"
    if isinstance(value, tuple):
        return "(" + ", ".join(literal_source(v) for v in value) + ("," if len(value) == 1 else "") + ")"
    if isinstance(value, bool | int | float | str | type(None)):
        return repr(value)
    if isinstance(value, type) and value.__module__.startswith("torch."):
        # torch's own classes live in submodules (torch.nn.modules.activation): write the public th.nn / th.optim name
        public = "th.optim" if value.__module__.startswith("torch.optim") else "th.nn"
        return f"{public}.{value.__name__}"
    from sbx_fast.common.save_codec import ref_name

    name = ref_name(value)
    if name is not None and name.startswith(("optax.", "flax.linen.")):
        return name
    raise CliError(f"{value!r} cannot be written to a hyperparameter file: use a literal or a name such as nn.ReLU")


def translate_policy_kwargs(policy_kwargs: dict[str, Any]) -> dict[str, Any]:
    """``optimizer_class=RMSpropTFLike`` as optax's RMSprop with TensorFlow's settings (squared average from 1,
    epsilon inside the root, SB3's defaults alpha 0.99 and eps 1e-8); other entries unchanged.

    :param policy_kwargs: parsed policy_kwargs.
    :return: a new dict.
    """
    out = dict(policy_kwargs)
    if out.get("optimizer_class") is RMSPROP_TF_LIKE:
        import optax

        kwargs = dict(out.get("optimizer_kwargs") or {})
        translated = {
            "decay": kwargs.pop("alpha", 0.99),
            "eps": kwargs.pop("eps", 1e-8),
            "initial_scale": 1.0,
            "eps_in_sqrt": True,
            "centered": kwargs.pop("centered", False),
        }
        if kwargs.pop("momentum", 0.0):
            translated["momentum"] = policy_kwargs["optimizer_kwargs"]["momentum"]
        kwargs.pop("lr", None)
        if kwargs.pop("weight_decay", 0.0) or kwargs:
            raise CliError(f"RMSpropTFLike's optimizer_kwargs {sorted(kwargs) or ['weight_decay']} are not supported")
        out["optimizer_class"], out["optimizer_kwargs"] = optax.rmsprop, translated
    return out


def parse_hyperparams(items: Sequence[str]) -> dict[str, Any]:
    """``["learning_rate:1e-3", "policy_kwargs=dict(net_arch=[64])"]`` -> a dict (rl-zoo3's ``key:value``, or ``=``).

    :param items: the ``--hyperparams`` (or ``--env-kwargs``) arguments.
    :return: name -> value.
    """
    hyperparams: dict[str, Any] = {}
    for item in items:
        match = re.match(r"\s*([A-Za-z_]\w*)\s*[=:](.*)\Z", item, re.DOTALL)
        if match is None:
            raise CliError(f"bad hyperparameter {item!r}: expected key:value (or key=value), e.g. learning_rate:1e-3")
        hyperparams[match.group(1)] = parse_value(match.group(2))
    return hyperparams


# what the RL Zoo's files hold beside the constructor's arguments (preprocess.py consumes them)
ZOO_KEYS = frozenset(
    {
        "n_timesteps",
        "n_envs",
        "policy",
        "normalize",
        "frame_stack",
        "env_wrapper",
        "vec_env_wrapper",
        "callback",
        "noise_type",
        "noise_std",
        "env_kwargs",
        "monitor_kwargs",
    }
)


def check_hyperparams(algo_cls: type, hyperparams: dict[str, Any]) -> None:
    """Raise :class:`CliError` for a hyperparameter the algorithm's constructor does not take (naming the valid ones).

    :param algo_cls: the algorithm class.
    :param hyperparams: name -> value (the RL Zoo's own keys, such as n_timesteps, are allowed).
    """
    params = inspect.signature(algo_cls.__init__).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    reserved = {"self", "env", "policy", "seed", "verbose", "_init_setup_model"}
    valid = sorted(name for name in params if name not in reserved)
    for key in hyperparams:
        if key in ZOO_KEYS:
            continue
        if key not in valid:
            hint = " (it is a command-line option)" if key in {"seed", "verbose", "env"} else ""
            raise CliError(f"unknown hyperparameter {key!r} for {algo_cls.__name__}{hint}; valid: {', '.join(valid)}")
