"""The pieces every algorithm state is built from."""

from __future__ import annotations

from typing import Any

import jax
import optax
from flax import struct

from sbx_fast.nets.policies import set_learning_rate


class Trainable(struct.PyTreeNode):
    """Parameters with their optimizer state."""

    params: Any
    opt_state: Any


def create_trainable(params: Any, tx: optax.GradientTransformation) -> Trainable:
    """Pair ``params`` with a fresh optimizer state.

    :param params: the parameters.
    :param tx: the optimizer.
    :return: the trainable.
    """
    return Trainable(params=params, opt_state=tx.init(params))


def apply_gradients(trainable: Trainable, grads: Any, tx: optax.GradientTransformation, learning_rate: jax.Array) -> Trainable:
    """One optimizer step at ``learning_rate`` (a traced scalar: schedules never recompile).

    :param trainable: parameters and optimizer state.
    :param grads: gradients, same structure as the parameters.
    :param tx: the optimizer (built with :func:`sbx_fast.nets.policies.make_optimizer`).
    :param learning_rate: the learning rate for this step.
    :return: the updated trainable.
    """
    opt_state = set_learning_rate(trainable.opt_state, learning_rate)
    updates, opt_state = tx.update(grads, opt_state, trainable.params)
    return Trainable(params=optax.apply_updates(trainable.params, updates), opt_state=opt_state)


def soft_update(params: Any, target_params: Any, tau: float) -> Any:
    """Polyak averaging: target <- tau * params + (1 - tau) * target.

    :param params: online parameters.
    :param target_params: target parameters.
    :param tau: interpolation factor in [0, 1] (1 copies).
    :return: the new target parameters.
    """
    return jax.tree_util.tree_map(lambda p, t: tau * p + (1.0 - tau) * t, params, target_params)
