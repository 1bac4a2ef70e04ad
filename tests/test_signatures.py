"""Every algorithm shows SB3's constructor: the same argument names and defaults (sbx_fast adds ``n_envs``, and the
SAC family SBX's ``policy_delay``), although each ``__init__`` declares only what it adds or changes
(:func:`sbx_fast.common.signature.extends`); the SAC family also takes SBX's ``qf_learning_rate`` and
``param_resets``, with SBX's defaults."""

from __future__ import annotations

import inspect

import pytest

import sbx_fast
from sbx_fast.common.signature import extends

# sbx_fast's own additions to the reference signatures (and SBX's, for the SAC family: see the SBX test below).
EXTRAS = {"n_envs", "policy_delay", "actor_q_reduction", "qf_learning_rate", "param_resets"}
SBX_ADDITIONS = {"qf_learning_rate": None, "param_resets": None}
NAMES = ["SAC", "TQC", "DroQ", "CrossQ", "TD3", "DDPG", "DQN", "PPO", "A2C"]


def _defaults(cls) -> dict:
    return {name: p.default for name, p in inspect.signature(cls).parameters.items()}


def _available(name: str) -> type:
    cls = getattr(sbx_fast, name, None)
    if cls is None:
        pytest.fail(f"sbx_fast.{name} is missing")
    return cls


@pytest.mark.parametrize("name", NAMES)
def test_signature_is_complete_and_has_no_catch_all(name):
    params = inspect.signature(_available(name)).parameters
    assert not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    assert list(params)[:3] == ["policy", "env", "learning_rate"]
    assert list(params)[-1] == "_init_setup_model"
    for common in ("seed", "verbose", "policy_kwargs", "tensorboard_log", "device", "stats_window_size"):
        if name == "DDPG" and common == "stats_window_size":
            continue  # SB3's DDPG has none (it keeps TD3's default, 100)
        assert common in params


def test_changed_defaults_are_shown():
    assert _defaults(sbx_fast.DroQ)["gradient_steps"] == 20 and _defaults(sbx_fast.DroQ)["policy_delay"] == 20
    assert _defaults(sbx_fast.CrossQ)["learning_rate"] == 1e-3 and "tau" not in _defaults(sbx_fast.CrossQ)
    assert _defaults(sbx_fast.A2C)["n_steps"] == 5 and _defaults(sbx_fast.PPO)["n_steps"] == 2048


def test_unknown_arguments_are_refused_as_before():
    with pytest.raises(TypeError, match="not_an_argument"):
        sbx_fast.SAC("MlpPolicy", "Pendulum-v1", not_an_argument=1)


def test_extends_places_new_defaults_where_the_parent_has_them():
    def parent(self, a, b=1, c=2, _private=True):
        pass

    @extends(parent, hide=("c",))
    def child(self, a, *, b=5, d=3, **kwargs):
        pass

    sig = inspect.signature(child)
    assert list(sig.parameters) == ["self", "a", "b", "d", "_private"]
    assert sig.parameters["b"].default == 5 and sig.parameters["b"].kind is inspect.Parameter.KEYWORD_ONLY


@pytest.mark.bench
@pytest.mark.parametrize("name", NAMES)
def test_same_arguments_and_defaults_as_the_reference(name):
    import sb3_contrib
    import stable_baselines3

    reference = getattr(stable_baselines3, name, None) or getattr(sb3_contrib, name, None)
    if reference is None:  # DroQ: SAC's arguments (SB3's SAC) with the paper's UTD-20 defaults
        reference = stable_baselines3.SAC
    ours, theirs = _defaults(_available(name)), _defaults(reference)
    assert set(theirs) - set(ours) == set()
    assert set(ours) - set(theirs) <= EXTRAS
    changed = {k: (ours[k], theirs[k]) for k in set(ours) & set(theirs) if ours[k] != theirs[k]}
    if name == "DroQ":
        changed = {k: v for k, v in changed.items() if k not in ("gradient_steps", "policy_delay")}
    assert changed == {}


@pytest.mark.parametrize("name", ["SAC", "TQC", "DroQ", "CrossQ"])
def test_sac_family_takes_sbx_s_high_utd_arguments(name):
    defaults = _defaults(_available(name))
    assert {k: defaults[k] for k in SBX_ADDITIONS} == SBX_ADDITIONS


@pytest.mark.bench
@pytest.mark.parametrize("name", ["SAC", "TQC", "CrossQ"])
def test_sbx_s_names_and_defaults(name):
    sbx = pytest.importorskip("sbx")
    theirs = _defaults(getattr(sbx, name))
    assert {k: theirs[k] for k in SBX_ADDITIONS} == SBX_ADDITIONS
    assert "SimbaPolicy" in getattr(sbx, name).policy_aliases and "SimbaPolicy" in _available(name).policy_aliases
