"""The SB3-shaped SAC class over :mod:`sbx_fast.agents.sac.core`."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import optax

from sbx_fast.agents.sac.core import (
    SACConfig,
    SACFunctions,
    SACState,
)
from sbx_fast.common.errors import SbxFastInputError, is_int
from sbx_fast.common.off_policy_algorithm import OffPolicyAlgorithm
from sbx_fast.common.preprocessing import action_dim
from sbx_fast.common.signature import extends, keep_arguments
from sbx_fast.common.type_aliases import Schedule
from sbx_fast.nets.gsde import GSDEConfig
from sbx_fast.nets.mlp import QEnsemble
from sbx_fast.nets.policies import (
    OffPolicyNetSpec,
    SquashedGaussianActor,
    make_optimizer,
    parse_off_policy_kwargs,
)
from sbx_fast.nets.simba import SIMBA_POLICY, SimbaActor, SimbaQEnsemble, check_simba_arch, simba_policy_kwargs

# ---------------------------------------------------------------------------------------------
# The SB3-shaped shell
# ---------------------------------------------------------------------------------------------


def parse_ent_coef(ent_coef: str | float) -> tuple[bool, float]:
    """SB3's ``ent_coef``: "auto", "auto_<init>" or a fixed positive number.

    :param ent_coef: the user's value.
    :return: (learn it, initial value).
    """
    if isinstance(ent_coef, str):
        if not ent_coef.startswith("auto"):
            raise SbxFastInputError(f"ent_coef must be 'auto', 'auto_<init value>' or a float, got {ent_coef!r}")
        init = 1.0
        if "_" in ent_coef:
            try:
                init = float(ent_coef.split("_", 1)[1])
            except ValueError as e:
                raise SbxFastInputError(
                    f"Cannot read the initial value in ent_coef={ent_coef!r} (expected e.g. 'auto_0.1')"
                ) from e
        if not init > 0:
            raise SbxFastInputError(f"The initial value of ent_coef must be > 0, got {init}")
        return True, init
    value = float(ent_coef)
    if not value > 0 or not np.isfinite(value):
        raise SbxFastInputError(f"ent_coef must be > 0, got {ent_coef!r}")
    return False, value


def check_qf_learning_rate(qf_learning_rate: Any) -> float | None:
    """SBX's ``qf_learning_rate``: None, or a constant float >= 0 (SBX has no schedule for it).

    :param qf_learning_rate: the user's value.
    :return: None or the float.
    """
    if qf_learning_rate is None:
        return None
    if callable(qf_learning_rate) or isinstance(qf_learning_rate, bool):
        raise SbxFastInputError(
            f"qf_learning_rate must be a float (a constant: SBX has no schedule for it) or None, got {qf_learning_rate!r}"
        )
    try:
        value = float(qf_learning_rate)
    except (TypeError, ValueError) as e:
        raise SbxFastInputError(f"qf_learning_rate must be a float or None, got {qf_learning_rate!r}") from e
    if not (np.isfinite(value) and value >= 0.0):
        raise SbxFastInputError(f"qf_learning_rate must be a finite float >= 0, got {qf_learning_rate!r}")
    return value


def check_param_resets(param_resets: Any) -> list[int] | None:
    """SBX's ``param_resets``: None, or env step counts in increasing order.

    :param param_resets: the user's value.
    :return: None or a list of ints.
    """
    if param_resets is None:
        return None
    if isinstance(param_resets, (str, bytes)) or not hasattr(param_resets, "__iter__"):
        raise SbxFastInputError(
            f"param_resets must be a list of env step counts (e.g. [50_000, 100_000]) or None, got {param_resets!r}"
        )
    steps = list(param_resets)
    if not all(is_int(t) and 0 <= t < 2**31 for t in steps):
        raise SbxFastInputError(f"param_resets must hold ints in [0, 2**31), got {steps!r}")
    if any(b <= a for a, b in zip(steps[:-1], steps[1:], strict=True)):
        raise SbxFastInputError(f"param_resets must be in increasing order (each step once), got {steps!r}")
    return [int(t) for t in steps]


def sde_config(spec: OffPolicyNetSpec) -> GSDEConfig | None:
    """gSDE's options for the SAC family (None without ``use_sde``): squashed, and ``learn_features=True`` as SB3's
    SAC actor sets it (the features the noise is linear in are trained through the noise and sigma_hat).

    :param spec: the parsed policy_kwargs.
    :return: the config.
    """
    if not spec.use_sde:
        return None
    return GSDEConfig(full_std=spec.full_std, use_expln=spec.use_expln, learn_features=True, squash_output=True)


class SAC(OffPolicyAlgorithm):
    """Soft Actor-Critic (SAC): off-policy maximum-entropy actor-critic.

    Paper: https://arxiv.org/abs/1801.01290 and https://arxiv.org/abs/1812.05905.
    Same constructor, defaults and behaviour as ``stable_baselines3.SAC``; the update is a
    compiled JAX function and all gradient steps of a training phase run in one call.

    :param policy: "MlpPolicy" (Box, Discrete, MultiDiscrete, MultiBinary observations), "MultiInputPolicy" (Dict
        observations) or "SimbaPolicy" (SBX's residual networks with layer normalisation, :mod:`sbx_fast.nets.simba`:
        each ``net_arch`` entry is one residual block; AdamW by default).
    :param env: the environment: a gymnasium.Env, an env id (str), or a VecEnv (ours or SB3's).
    :param learning_rate: learning rate of all optimizers, a float or a schedule of progress_remaining.
    :param buffer_size: size of the replay buffer.
    :param learning_starts: how many env steps to collect (with random actions) before learning starts.
    :param batch_size: minibatch size of each gradient step.
    :param tau: soft update coefficient of the target networks ("Polyak update", between 0 and 1).
    :param gamma: discount factor.
    :param train_freq: update the model every ``train_freq`` steps; an int or a tuple
        ``(frequency, "step" | "episode")``.
    :param gradient_steps: gradient steps after each rollout; -1 means as many as env steps collected.
    :param action_noise: action noise (in the policy's [-1, 1] space) for exploration; usually None for SAC.
    :param replay_buffer_class: replay buffer class (a subclass of sbx_fast's ReplayBuffer); chosen
        from the observation space and ``n_steps`` if None.
    :param replay_buffer_kwargs: keyword arguments for the replay buffer.
    :param optimize_memory_usage: store each observation once in the buffer (needs
        ``replay_buffer_kwargs=dict(handle_timeout_termination=False)``).
    :param n_steps: length of the n-step return (1: standard one-step targets).
    :param ent_coef: entropy coefficient alpha: "auto" (learned, initial value 1), "auto_0.1" (learned,
        initial value 0.1) or a fixed float.
    :param target_update_interval: update the target networks every this many gradient steps.
    :param target_entropy: target entropy when learning alpha; "auto" means -prod(action_space.shape).
    :param policy_delay: update the actor and the entropy coefficient every this many critic updates
        (not in SB3's SAC; SBX's, default 1: every step).
    :param use_sde: generalized State-Dependent Exploration (gSDE, https://arxiv.org/abs/2005.05719) instead of
        unstructured Gaussian noise: the noise is linear in the actor's last hidden layer, through an exploration
        matrix held between resamples (smooth actions); in training, one matrix per gradient step.
    :param sde_sample_freq: resample the gSDE exploration matrix every n steps; -1: only at the start of each rollout
        (every ``train_freq``; never because an episode ended).
    :param use_sde_at_warmup: use gSDE instead of uniform random actions during warm-up (``learning_starts``).
    :param stats_window_size: number of episodes averaged for the rollout/* statistics.
    :param tensorboard_log: folder for tensorboard logs (needs tensorboardX), or None.
    :param policy_kwargs: network options: net_arch (list, or dict(pi=..., qf=...)), activation_fn,
        n_critics, optimizer_class, optimizer_kwargs, normalize_images, dtype ("bfloat16" for bf16 matmuls);
        for gSDE: log_std_init (-3), full_std (True), use_expln (False), clip_mean (2.0: the mean is clipped to
        [-2, 2] before tanh, as SB3's hard tanh).
    :param verbose: 0 no output, 1 info (training logs), 2 debug.
    :param seed: seed of the PRNG keys, the warm-up actions and the environment.
    :param device: accepted for compatibility; JAX runs on its default device (set JAX_PLATFORMS to choose).
    :param n_envs: number of worlds stepped together when ``env`` is a JAX env (a ``sbx_fast.envs.jax_env.JaxEnv``,
        trained by the device driver, :mod:`sbx_fast.drivers.device_off_policy`); None means 1. Only valid with a JAX env.
    :param qf_learning_rate: the critics' own learning rate, a constant float (SBX's; None: ``learning_rate`` and its
        schedule, as for the actor and the entropy coefficient).
    :param param_resets: env steps at which the networks are reset (SBX's, for high update-to-data ratios): at the
        first training call with ``num_timesteps >= param_resets[i]`` (one reset per call, in order), the actor, the
        critics, the target critics and their optimizer states are re-initialised inside that compiled call (no
        recompilation); the entropy coefficient is kept, as in SBX. None: never.
    :param _init_setup_model: build the networks at construction (False when loading).
    """

    algo_name: ClassVar[str] = "SAC"
    policy_aliases: ClassVar[dict[str, str]] = {**OffPolicyAlgorithm.policy_aliases, SIMBA_POLICY: SIMBA_POLICY}
    state: SACState

    @extends(OffPolicyAlgorithm.__init__, hide=OffPolicyAlgorithm.internal_arguments)
    def __init__(
        self,
        *,
        learning_rate: float | Schedule = 3e-4,
        train_freq: int | tuple[int, str] = 1,
        ent_coef: str | float = "auto",
        target_update_interval: int = 1,
        target_entropy: str | float = "auto",
        policy_delay: int = 1,
        qf_learning_rate: float | None = None,
        param_resets: list[int] | None = None,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        arguments = dict(locals())
        super().__init__(learning_rate=learning_rate, train_freq=train_freq, **kwargs)
        keep_arguments(self, arguments, "learning_rate", "train_freq", "qf_learning_rate", "param_resets")
        self.qf_learning_rate = check_qf_learning_rate(qf_learning_rate)
        self.param_resets = check_param_resets(param_resets)
        self.reset_idx = 0  # resets done (SBX's name): the next one is param_resets[reset_idx]
        if not isinstance(target_update_interval, (int, np.integer)) or target_update_interval < 1:
            raise SbxFastInputError(f"target_update_interval must be an int >= 1, got {target_update_interval!r}")
        if not is_int(policy_delay) or policy_delay < 1:
            raise SbxFastInputError(f"policy_delay must be an int >= 1, got {policy_delay!r}")
        parse_ent_coef(ent_coef)
        if _init_setup_model:
            self._setup_model()

    # -- hooks of OffPolicyAlgorithm --------------------------------------------------------------
    def _parse_policy_kwargs(self) -> OffPolicyNetSpec:
        return parse_off_policy_kwargs(self._policy_kwargs_with_defaults(), use_sde=self.use_sde)

    def _policy_kwargs_with_defaults(self) -> dict[str, Any]:
        """``policy_kwargs`` with the policy's own defaults under them (SimbaPolicy: AdamW, as SBX)."""
        return simba_policy_kwargs(self.policy_kwargs) if self._simba() else dict(self.policy_kwargs)

    def _simba(self) -> bool:
        return getattr(self, "policy_alias", None) == SIMBA_POLICY

    def _critic_network(self, spec: OffPolicyNetSpec, **options: Any) -> Any:
        """The critic ensemble of the policy: :class:`QEnsemble`, or :class:`SimbaQEnsemble` for SimbaPolicy (whose
        blocks always carry layer normalisation, so ``use_layer_norm`` does not apply to it, as in SBX).

        :param spec: the parsed policy_kwargs.
        :param options: QEnsemble's n_outputs, use_layer_norm, dropout_rate, dropout_rng.
        :return: the flax module.
        """
        if self._simba():
            if options.pop("use_layer_norm", True) is False:
                raise SbxFastInputError("SimbaPolicy's residual blocks always use layer normalisation: drop layer_norm=False")
            arch = check_simba_arch(spec.qf_arch, "qf")
            return SimbaQEnsemble(arch, spec.activation_fn, dtype=spec.dtype, n_critics=spec.n_critics, **options)
        return QEnsemble(spec.qf_arch, spec.activation_fn, dtype=spec.dtype, n_critics=spec.n_critics, **options)

    def _actor_network(self, spec: OffPolicyNetSpec) -> Any:
        n_actions = action_dim(self.action_space)
        if self._simba():
            arch = check_simba_arch(spec.pi_arch, "pi")
            return SimbaActor(arch, n_actions, spec.activation_fn, dtype=spec.dtype, **spec.actor_sde_kwargs())
        return SquashedGaussianActor(spec.pi_arch, n_actions, spec.activation_fn, spec.dtype, **spec.actor_sde_kwargs())

    def _resolved_target_entropy(self) -> float:
        if self.target_entropy == "auto":
            return -float(np.prod(self.action_space.shape).astype(np.float32))
        try:
            return float(self.target_entropy)
        except (TypeError, ValueError) as e:
            raise SbxFastInputError(f"target_entropy must be 'auto' or a float, got {self.target_entropy!r}") from e

    def _function_kwargs(self, spec: OffPolicyNetSpec) -> dict[str, Any]:
        """The fields of :class:`SACFunctions` (the subclasses replace the critic and add their own)."""
        learn_ent, init_ent = parse_ent_coef(self.ent_coef)
        lr0 = self.lr_schedule(1.0)
        qf_lr = getattr(self, "qf_learning_rate", None)  # models saved before qf_learning_rate existed
        return dict(
            observation_space=self.observation_space,
            normalize_images=spec.normalize_images,
            actor=self._actor_network(spec),
            critic=self._critic_network(spec),
            actor_tx=make_optimizer(spec.optimizer_class, spec.optimizer_kwargs, lr0),
            critic_tx=make_optimizer(spec.optimizer_class, spec.optimizer_kwargs, lr0 if qf_lr is None else qf_lr),
            ent_tx=make_optimizer(optax.adam, {}, lr0),
            config=SACConfig(
                tau=float(self.tau),
                target_update_interval=int(self.target_update_interval),
                target_entropy=self._resolved_target_entropy(),
                learn_ent_coef=learn_ent,
                policy_delay=int(getattr(self, "policy_delay", 1)),  # models saved before policy_delay existed
                qf_learning_rate=qf_lr,
            ),
            init_log_ent_coef=float(np.log(init_ent)),
            sde=sde_config(spec),
        )

    def _build_functions(self, spec: OffPolicyNetSpec) -> SACFunctions:
        return SACFunctions(**self._function_kwargs(spec))

    def _actor_params(self) -> Any:
        return self._fns.actor_variables(self.state)

    def _excluded_save_params(self) -> list[str]:
        return super()._excluded_save_params()
