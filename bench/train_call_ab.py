"""The host driver's training call as shipped against how it was, in one process, alternating ``learn()`` chunks.

Three models of the same algorithm (Pendulum-v1, net_arch [256, 256], batch 256, learning_starts 1000, train_freq 1,
same seed):

  before        the state handed to the compiled call as a pytree (over a hundred arguments and results), every
                action drawn at the end of its training phase
  flat          the state as a few buffers: the small leaves of each dtype concatenated, each large leaf (kernels,
                their Adam moments) a buffer of its own (sbx_fast/common/flat_state.py)
  flat+ahead    the shipped driver: also the next action drawn ahead of critic-only phases (act_after_updates in
                sbx_fast/agents/off_policy.py), so the host's work overlaps the updates

The baseline is a subclass whose training call takes and returns the pytree; everything else, the driver's Python
included, is the shipped code. Reported: median env steps/s over the alternating chunks and the ratios to "before".

    python bench/train_call_ab.py                                  # CrossQ, UTD 1, 25 chunks of 100 env steps
    python bench/train_call_ab.py --algo sac
    python bench/train_call_ab.py --algo droq --gradient-steps 20 --chunk 20
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
from typing import Any

import jax

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ab_timing import alternating_rates, print_rates  # noqa: E402  (bench/ is not a package)

import sbx_fast  # noqa: E402
from sbx_fast.agents.off_policy import train_phase_packed  # noqa: E402
from sbx_fast.common.flat_state import StateHolder  # noqa: E402
from sbx_fast.common.host_transfer import host_result_sharding, to_host_result  # noqa: E402


class _TreeHolder(StateHolder):
    """A holder that hands the pytree itself to the training call and takes a pytree back."""

    def flat(self) -> tuple[Any, None]:
        return self.tree, None

    def set_flat(self, buffers: Any, spec: Any) -> None:
        self.set_tree(buffers)


def tree_state_variant(cls: type) -> type:
    """``cls`` with the training call of before: the state pytree as arguments and results."""

    class TreeState(cls):  # type: ignore[misc, valid-type]
        @property
        def state(self) -> Any:
            return self._state.tree

        @state.setter
        def state(self, value: Any) -> None:
            self._state = _TreeHolder(value)
            self._state_updates = None

        def _compile(self) -> None:
            super()._compile()
            fns, host = self._fns, host_result_sharding()
            batch_size, gamma = int(self.batch_size), float(self.gamma)
            n_steps = int(getattr(self.replay_buffer, "n_steps", 1))

            def train(layout: Any, static_steps: Any, spec: None, state: Any, data: Any, host_inputs: Any, sde: Any):
                del spec
                state, data, metrics, actions, sde = train_phase_packed(
                    fns, batch_size, gamma, n_steps, layout, state, data, host_inputs, sde, static_steps
                )
                return state, data, to_host_result(metrics, host), to_host_result(actions, host), sde

            self._jit_train = jax.jit(train, static_argnums=(0, 1, 2), donate_argnums=(3, 4))

    TreeState.__name__ = f"TreeState{cls.__name__}"
    return TreeState


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", default="crossq", choices=["sac", "tqc", "crossq", "droq"])
    p.add_argument("--gradient-steps", type=int, default=1)
    p.add_argument("--chunk", type=int, default=100, help="env steps per timed learn()")
    p.add_argument("--chunks", type=int, default=25)
    args = p.parse_args()
    cls = {"sac": sbx_fast.SAC, "tqc": sbx_fast.TQC, "crossq": sbx_fast.CrossQ, "droq": sbx_fast.DroQ}[args.algo]
    kwargs = dict(learning_starts=1000, gradient_steps=args.gradient_steps, policy_kwargs=dict(net_arch=[256, 256]), seed=0)
    variants = {"before": (tree_state_variant(cls), False), "flat": (cls, False), "flat+ahead": (cls, True)}
    built = {}
    for name, (model_cls, ahead) in variants.items():
        model = model_cls("MlpPolicy", "Pendulum-v1", **kwargs)
        model._act_ahead = model._act_ahead and ahead  # (set by _compile: the CPU, no gSDE)
        model.learn(1000 + 2 * args.chunk + 50)  # fills the buffer, compiles
        built[name] = model
    runs = {name: functools.partial(model.learn, args.chunk, reset_num_timesteps=False) for name, model in built.items()}
    rates = alternating_rates(runs, args.chunks, work=args.chunk)
    print(f"{cls.__name__}, UTD {args.gradient_steps}, {args.chunks} chunks of {args.chunk} env steps, {jax.devices()[0]}")
    print_rates(rates, "env steps/s", baseline="before")


if __name__ == "__main__":
    main()
