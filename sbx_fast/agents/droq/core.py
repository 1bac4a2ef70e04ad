"""DroQ (Hiraoka et al., ICLR 2022, "Dropout Q-Functions for Doubly Efficient Reinforcement Learning",
https://arxiv.org/abs/2110.02034).

SAC at a high update-to-data ratio (20 gradient steps per env step) whose critics carry dropout (rate 0.01)
and layer normalization after every hidden dense layer: Dense -> Dropout -> LayerNorm -> ReLU. As in the
paper, dropout is on wherever the algorithm evaluates a critic during training: the target critics at the
next state, the online critics in their loss, and the critics in the actor's loss; it is off in evaluation
(``model.critic(obs, actions)``; the actor has no dropout, so ``predict`` is unaffected).

Actor loss: the paper (following REDQ) maximizes the **mean** of the ensemble, alpha * log pi - mean_i Q_i;
SBX's DroQ configuration (its SAC with dropout) takes the min, as SAC does. The default here is the paper's
mean: with dropout and layer norm the critics' overestimation is already held down by the min in the
target, and the mean gives the actor a less pessimistic, lower-variance gradient. ``actor_q_reduction="min"``
gives SBX's choice.

Dropout masks are drawn from explicit keys: each gradient step splits its key into one key for the target
critics, one for the online critics' loss and one for the actor's critic pass; flax derives a distinct key
per layer and per ensemble member from those. Same seed, same masks. By default the masks come from a
counter-based hash of the key (``policy_kwargs dropout_rng="hash"``, see :func:`sbx_fast.nets.mlp.hashed_keep_mask`)
because threefry bits cost as much as the critics' matmuls on a CPU; ``dropout_rng="threefry"`` uses
``jax.random.bernoulli`` as flax's ``nn.Dropout`` does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax

from sbx_fast.agents.sac.core import SACFunctions, actor_loss_fn

ACTOR_Q_REDUCTIONS = ("mean", "min")


@dataclass(frozen=True)
class DroQFunctions(SACFunctions):
    """SAC's functions with dropout critics in training mode and a choice of ensemble reduction in the actor loss.

    :param actor_q_reduction: "mean" (the paper) or "min" (SBX's configuration) over the critics in the actor loss.
    """

    actor_q_reduction: str = "mean"

    def critic_values(self, critic_params: Any, obs: jax.Array, actions: jax.Array, key: jax.Array) -> jax.Array:
        """Q-values with dropout on, masks drawn from ``key`` (target, online and actor passes alike).

        :param critic_params: critic (or target) parameters.
        :param obs: features.
        :param actions: actions in [-1, 1].
        :param key: PRNG key of this pass's dropout masks.
        """
        return self.critic.apply(critic_params, obs, actions, deterministic=False, rngs={"dropout": key})

    def actor_loss(self, log_prob: jax.Array, q_values: jax.Array, ent_coef: jax.Array) -> jax.Array:
        """alpha * log pi minus the mean (or min) of the critics."""
        return actor_loss_fn(log_prob, q_values, ent_coef, self.actor_q_reduction)
