"""SB3's ``common.torch_layers``: torch feature extractors and MLP builders, which sbx_fast replaces by flax modules.

Importing this module works (so that SB3 scripts get past their imports); each of SB3's names raises an error that
says what to use instead.
"""

from sbx_fast.common._compat import TORCH_NETWORK, missing_names

__getattr__ = missing_names(
    __name__,
    {
        "BaseFeaturesExtractor": TORCH_NETWORK,
        "FlattenExtractor": TORCH_NETWORK,
        "CombinedExtractor": TORCH_NETWORK,
        "NatureCNN": TORCH_NETWORK,
        "MlpExtractor": TORCH_NETWORK,
        "create_mlp": "it builds torch layers; sbx_fast.nets.mlp.MLP is the flax module of sbx_fast's networks",
        "get_actor_critic_arch": (
            "it splits net_arch for torch policies; sbx_fast reads net_arch itself from policy_kwargs=dict(net_arch=...)"
        ),
    },
)
