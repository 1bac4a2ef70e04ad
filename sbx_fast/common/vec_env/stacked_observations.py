"""SB3's ``common.vec_env.stacked_observations``: VecFrameStack's helper, which sbx_fast does not offer."""

from sbx_fast.common._compat import VEC_WRAPPERS, missing_names

__getattr__ = missing_names(
    __name__,
    {
        "StackedObservations": VEC_WRAPPERS["StackedObservations"],
        "TObs": "not implemented yet (the type variable of StackedObservations); see VecFrameStack",
    },
)
