"""SB3's ``common.sb2_compat.rmsprop_tf_like``: a torch optimizer, which sbx_fast replaces by optax.

Importing this module works; ``RMSpropTFLike`` raises an error that says what to use instead.
"""

from sbx_fast.common._compat import missing_names

__getattr__ = missing_names(
    __name__,
    {
        "RMSpropTFLike": (
            "it is a torch optimizer; sbx_fast takes optax optimizers: TensorFlow's RMSprop is "
            "policy_kwargs=dict(optimizer_class=optax.rmsprop, optimizer_kwargs=dict(decay=0.99, eps=1e-5, "
            "initial_scale=1.0)) (optax adds eps inside the square root, as TensorFlow does)"
        ),
    },
)
