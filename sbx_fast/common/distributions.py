"""SB3's ``common.distributions``: torch probability distributions, which sbx_fast replaces by JAX functions.

Importing this module works (so that SB3 scripts get past their imports); each of SB3's names raises an error that
says what to use instead.
"""

from sbx_fast.common._compat import TORCH_DISTRIBUTION, missing_names

_NAMES = (
    "Distribution",
    "DiagGaussianDistribution",
    "SquashedDiagGaussianDistribution",
    "CategoricalDistribution",
    "MultiCategoricalDistribution",
    "BernoulliDistribution",
    "StateDependentNoiseDistribution",
    "TanhBijector",
    "make_proba_distribution",
    "kl_divergence",
    "sum_independent_dims",
    "SelfDistribution",
    "SelfDiagGaussianDistribution",
    "SelfSquashedDiagGaussianDistribution",
    "SelfCategoricalDistribution",
    "SelfMultiCategoricalDistribution",
    "SelfBernoulliDistribution",
    "SelfStateDependentNoiseDistribution",
)

__getattr__ = missing_names(__name__, dict.fromkeys(_NAMES, TORCH_DISTRIBUTION))
