"""SB3's ``common.policies``: torch policy classes, which sbx_fast replaces by flax networks chosen by name.

Importing this module works (so that SB3 scripts get past their imports); each of SB3's names raises an error that
says what to use instead.
"""

from sbx_fast.common._compat import TORCH_POLICY, missing_names

__getattr__ = missing_names(
    __name__,
    {
        "BaseModel": TORCH_POLICY,
        "BasePolicy": TORCH_POLICY,
        "ActorCriticPolicy": TORCH_POLICY,
        "ActorCriticCnnPolicy": TORCH_POLICY,
        "MultiInputActorCriticPolicy": TORCH_POLICY,
        "ContinuousCritic": (
            "it is a torch critic; sbx_fast's critics are flax modules (sbx_fast.nets.mlp.QEnsemble), sized with "
            "policy_kwargs=dict(net_arch=dict(pi=[...], qf=[...]), n_critics=...)"
        ),
        "SelfBaseModel": "it is BaseModel's type variable, and BaseModel is a torch module; see BaseModel",
    },
)
