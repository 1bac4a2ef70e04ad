"""What the four drivers share: the compiled acting calls of ``predict()``, the NaN/inf monitor of the training
calls, and the start of ``learn()``. The device drivers subclass the host ones, so every driver is a
:class:`BaseDriver`.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from sbx_fast.common.finite import NonFiniteMonitor, get_nonfinite_policy
from sbx_fast.common.host_transfer import host_result_sharding
from sbx_fast.drivers.contract import LearnCall
from sbx_fast.drivers.train_call import compile_acting

__all__ = ["BaseDriver", "LearnStart", "begin_learn"]


class BaseDriver:
    """The compiled calls of one model and the loop that uses them.

    :param model: the model (its algorithm core ``model._fns`` must follow
        :class:`~sbx_fast.drivers.contract.OffPolicyCore` or :class:`~sbx_fast.drivers.contract.OnPolicyCore`).
    """

    on_device = False  # whether learn() runs on a JAX env (sbx_fast.drivers.driver_matches)

    def __init__(self, model: Any) -> None:
        # Actions (and the training metrics) leave each call in host memory on a GPU (see host_transfer).
        self.host = host_result_sharding()
        self.jit_act_deterministic, self.jit_act_stochastic = compile_acting(model._fns, self.host)
        self.nonfinite = NonFiniteMonitor()  # each training call's NaN/inf flag, read once computed


class LearnStart(NamedTuple):
    """What :func:`begin_learn` returns."""

    total_timesteps: int  # the step count to reach (the model's count added when it is not reset)
    callback: Any  # the callback, set up for this run
    fresh_env: bool  # the envs start afresh (a reset count, or no previous observation): read before the setup


def begin_learn(model: Any, call: LearnCall) -> LearnStart:
    """The start of every driver's ``learn()``: a bad ``model.nonfinite_policy`` fails now, not at the first NaN,
    then the model's ``_setup_learn`` (the logger, the callbacks, the envs' reset).

    :param model: the model.
    :param call: the arguments of ``model.learn()``.
    :return: the step count to reach, the callback, and whether the envs start afresh.
    """
    fresh_env = call.reset_num_timesteps or model._last_obs is None
    get_nonfinite_policy(model)
    total_timesteps, callback = model._setup_learn(
        call.total_timesteps, call.callback, call.reset_num_timesteps, call.tb_log_name, call.progress_bar
    )
    return LearnStart(total_timesteps, callback, fresh_env)
