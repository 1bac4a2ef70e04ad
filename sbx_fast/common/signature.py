"""One declaration of each constructor argument, however many algorithms take it.

SB3's algorithms repeat their base class's twenty-odd arguments in every constructor. Here an algorithm's
``__init__`` declares only the arguments it adds and those whose default it changes, takes the rest as
``**kwargs`` and passes them on; :func:`extends` then gives it the complete signature (for ``help()``,
``inspect.signature``, IDEs that read it, and the CLI's hyperparameter check), so users see exactly the
arguments and defaults SB3 documents, and holds every call to it. ``tests/test_signatures.py`` compares them
with SB3's, sb3-contrib's and SBX's. :func:`keep_arguments` keeps the arguments an ``__init__`` declares as the
attributes of the same names that SB3's models have.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["extends", "keep_arguments"]

F = TypeVar("F", bound=Callable)
_VARIADIC = (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)
_POSITIONAL = inspect.Parameter.POSITIONAL_OR_KEYWORD


def extends(parent: Callable, hide: tuple[str, ...] = ()) -> Callable[[F], F]:
    """Give an ``__init__`` that forwards ``**kwargs`` to ``parent`` the signature it really accepts.

    The result lists the function's positional arguments first (if it declares none besides ``self``, the
    parent's, in their place, with the function's default where it declares one of them keyword-only), then
    every other argument of ``parent`` in its order, keyword-only since they travel in ``**kwargs`` (with the
    function's default where it declares one), then the function's own keyword-only arguments; private arguments
    (``_init_setup_model``) come last. A call is bound to that signature: positional arguments reach the function
    by name, and an argument the signature does not show (a hidden one among them) is a ``TypeError``.

    :param parent: the ``__init__`` the arguments are passed on to (with a signature of its own, or from
        :func:`extends`).
    :param hide: arguments of ``parent`` the algorithm sets itself and does not offer (the base classes' internal ones).
    :return: the decorator.
    """

    def decorate(init: F) -> F:
        own = {p.name: p for p in inspect.signature(init).parameters.values() if p.kind not in _VARIADIC}
        positional = [p for p in own.values() if p.kind is _POSITIONAL]
        keyword = {name: p for name, p in own.items() if p.kind is inspect.Parameter.KEYWORD_ONLY}
        inherited = [p for p in inspect.signature(parent).parameters.values() if p.kind not in _VARIADIC]
        if len(positional) == 1:  # self only: the parent's positional arguments, with the defaults declared here
            positional += [
                keyword.pop(p.name).replace(kind=_POSITIONAL) if p.name in keyword else p
                for p in inherited[1:]
                if p.kind is _POSITIONAL
            ]
        rest = [
            keyword.pop(p.name, p.replace(kind=inspect.Parameter.KEYWORD_ONLY))  # a new default keeps its place
            for p in inherited
            if p.name not in hide and not any(q.name == p.name for q in positional)
        ]
        rest += keyword.values()  # arguments the parent does not have
        public = [p for p in rest if not p.name.startswith("_")]
        private = [p for p in rest if p.name.startswith("_")]
        signature = inspect.Signature([*positional, *public, *private])

        @functools.wraps(init)
        def bound_init(self: Any, *args: Any, **kwargs: Any) -> None:
            try:
                arguments = signature.bind(self, *args, **kwargs).arguments
            except TypeError as e:
                raise TypeError(f"{init.__qualname__}() {e}") from None
            del arguments[positional[0].name]
            init(self, **arguments)

        bound_init.__signature__ = signature  # type: ignore[attr-defined]
        return bound_init  # type: ignore[return-value]

    return decorate


def keep_arguments(obj: Any, arguments: dict[str, Any], *skip: str) -> None:
    """Set each argument of an ``__init__`` as the attribute of the same name (``model.gamma``, as in SB3).

    :param obj: the object being constructed.
    :param arguments: a copy of the ``__init__``'s ``locals()`` (``dict(locals())``: Python before 3.13 refreshes the
        dict ``locals()`` returns), taken before it assigns any local variable; ``self``,
        ``kwargs`` (passed on to the parent), ``__class__`` (the cell ``super()`` reads) and private arguments
        (``_init_setup_model``) are never kept.
    :param skip: arguments the ``__init__`` keeps otherwise (converted or checked first) or not at all.
    """
    for name, value in arguments.items():
        if not name.startswith("_") and name not in ("self", "kwargs", *skip):
            setattr(obj, name, value)
