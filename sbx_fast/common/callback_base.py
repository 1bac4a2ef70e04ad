"""The callback classes every callback builds on: ``BaseCallback`` (SB3's hooks and the order the drivers call
them in, see :mod:`sbx_fast.common.callbacks`), ``EventCallback`` (a callback that triggers another), ``CallbackList``
and ``ConvertCallback`` (a function as a callback)."""

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

from sbx_fast.common.logger import Logger
from sbx_fast.common.vec_env import VecEnv

# The algorithm a callback is bound to (a BaseAlgorithm), typed loosely: base_class imports this module, so this
# module imports nothing from base_class, not even for type checking (that would be an import cycle).
_Model = Any


class BaseCallback(ABC):
    """
    Base class for callbacks.

    Subclasses implement ``_on_step`` and optionally ``_init_callback``, ``_on_training_start``,
    ``_on_rollout_start``, ``_on_rollout_end`` and ``_on_training_end``.

    :param verbose: verbosity level: 0 for no output, 1 for info messages, 2 for debug messages
    """

    # set by init_callback; not before, so that using a callback before learn() fails loudly
    model: _Model

    def __init__(self, verbose: int = 0):
        super().__init__()
        # number of times on_step was called
        self.n_calls = 0
        # model.num_timesteps as of the last call: n_envs timesteps per env.step()
        self.num_timesteps = 0
        self.verbose = verbose
        self.locals: dict[str, Any] = {}
        self.globals: dict[str, Any] = {}
        # the EventCallback that triggers this one, if any
        self.parent: BaseCallback | None = None

    @property
    def training_env(self) -> VecEnv:
        """The environment the model trains on (``model.get_env()``)."""
        training_env = self.model.get_env()
        assert training_env is not None, (
            "`model.get_env()` returned None, you must initialize the model with an environment to use callbacks"
        )
        return training_env

    @property
    def logger(self) -> Logger:
        """The model's logger."""
        return self.model.logger

    def init_callback(self, model: _Model) -> None:
        """
        Bind the callback to the model (called at the start of ``learn()``).

        :param model: the RL model being trained
        """
        self.model = model
        self._init_callback()

    def _init_callback(self) -> None:  # noqa: B027 (an optional hook, not abstract)
        pass

    def on_training_start(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        """
        Called once before the first rollout.

        :param locals_: the local variables of ``learn()``; kept by reference, so later updates show
        :param globals_: the global variables of the module running ``learn()``
        """
        self.locals = locals_
        self.globals = globals_
        # training may have run before (learn with reset_num_timesteps=False)
        self.num_timesteps = self.model.num_timesteps
        self._on_training_start()

    def _on_training_start(self) -> None:  # noqa: B027 (an optional hook, not abstract)
        pass

    def on_rollout_start(self) -> None:
        """
        Called before collecting each rollout.
        """
        self._on_rollout_start()

    def _on_rollout_start(self) -> None:  # noqa: B027 (an optional hook, not abstract)
        pass

    @abstractmethod
    def _on_step(self) -> bool:
        """
        :return: if False, training is aborted early.
        """
        return True

    def on_step(self) -> bool:
        """
        Called by the model after each call to ``env.step()``.
        For the child callback of an ``EventCallback``, called when the event triggers.

        :return: if False, training is aborted early.
        """
        self.n_calls += 1
        self.num_timesteps = self.model.num_timesteps
        return self._on_step()

    def on_training_end(self) -> None:
        """
        Called once when ``learn()`` ends (also after an early stop).
        """
        self._on_training_end()

    def _on_training_end(self) -> None:  # noqa: B027 (an optional hook, not abstract)
        pass

    def on_rollout_end(self) -> None:
        """
        Called after collecting each rollout, before the policy update.
        """
        self._on_rollout_end()

    def _on_rollout_end(self) -> None:  # noqa: B027 (an optional hook, not abstract)
        pass

    def update_locals(self, locals_: dict[str, Any]) -> None:
        """
        Update the references to the local variables.

        :param locals_: the local variables during rollout collection
        """
        self.locals.update(locals_)
        self.update_child_locals(locals_)

    def update_child_locals(self, locals_: dict[str, Any]) -> None:  # noqa: B027 (an optional hook)
        """
        Update the references to the local variables on sub-callbacks.

        :param locals_: the local variables during rollout collection
        """


class EventCallback(BaseCallback):
    """
    Base class for callbacks that trigger a child callback on an event.

    :param callback: callback called when the event triggers (its ``parent`` becomes this callback)
    :param verbose: verbosity level: 0 for no output, 1 for info messages, 2 for debug messages
    """

    def __init__(self, callback: BaseCallback | None = None, verbose: int = 0):
        super().__init__(verbose=verbose)
        self.callback = callback
        if callback is not None:
            callback.parent = self

    def init_callback(self, model: _Model) -> None:
        super().init_callback(model)
        if self.callback is not None:
            self.callback.init_callback(self.model)

    def _on_training_start(self) -> None:
        if self.callback is not None:
            self.callback.on_training_start(self.locals, self.globals)

    def _on_event(self) -> bool:
        if self.callback is not None:
            return self.callback.on_step()
        return True

    def _on_step(self) -> bool:
        return True

    def update_child_locals(self, locals_: dict[str, Any]) -> None:
        if self.callback is not None:
            self.callback.update_locals(locals_)


class CallbackList(BaseCallback):
    """
    Chain callbacks: each event is passed to every callback, in list order.
    ``on_step`` calls all of them even if one asks to stop, and returns False if any did.

    :param callbacks: the callbacks to call, in order
    """

    def __init__(self, callbacks: list[BaseCallback]):
        super().__init__()
        assert isinstance(callbacks, list), f"CallbackList expects a list of callbacks, got {type(callbacks).__name__}"
        self.callbacks = callbacks

    def _init_callback(self) -> None:
        for callback in self.callbacks:
            callback.init_callback(self.model)
            # The list's parent is its children's too (a list as EvalCallback's callback_on_new_best), as in SB3.
            callback.parent = self.parent

    def _on_training_start(self) -> None:
        for callback in self.callbacks:
            callback.on_training_start(self.locals, self.globals)

    def _on_rollout_start(self) -> None:
        for callback in self.callbacks:
            callback.on_rollout_start()

    def _on_step(self) -> bool:
        continue_training = True
        for callback in self.callbacks:
            # every callback runs, even after one has asked to stop
            continue_training = callback.on_step() and continue_training
        return continue_training

    def _on_rollout_end(self) -> None:
        for callback in self.callbacks:
            callback.on_rollout_end()

    def _on_training_end(self) -> None:
        for callback in self.callbacks:
            callback.on_training_end()

    def update_child_locals(self, locals_: dict[str, Any]) -> None:
        for callback in self.callbacks:
            callback.update_locals(locals_)


class ConvertCallback(BaseCallback):
    """
    Wrap a plain function (the old-style callback) as a callback object.

    :param callback: function called at each step with the ``locals()`` and ``globals()`` of the
        training loop; if it returns False, training stops (returning None continues)
    :param verbose: verbosity level: 0 for no output, 1 for info messages, 2 for debug messages
    """

    def __init__(self, callback: Callable[[dict[str, Any], dict[str, Any]], bool] | None, verbose: int = 0):
        super().__init__(verbose)
        self.callback = callback

    def _on_step(self) -> bool:
        if self.callback is not None:
            return self.callback(self.locals, self.globals)
        return True
