"""SB3's CNN feature extractors as flax modules, reading the flat features of :func:`preprocess_obs`.

Observations reach the networks flattened (images already scaled by 1/255 with ``normalize_images``), so every
policy keeps one feature layout; an extractor cuts the flat vector back into its parts: channel-first images
(C, H, W, as the algorithms' VecTransposeImage gives them) go through :class:`NatureCNN`, the rest passes
unchanged, and the outputs are concatenated (SB3's ``NatureCNN`` for an image Box, ``CombinedExtractor`` for a
Dict with image entries).
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

from sbx_fast.common.errors import SbxFastInputError
from sbx_fast.common.preprocessing import flat_obs_dim, is_image_space, is_image_space_channels_first

__all__ = ["FeatureExtractor", "NatureCNN", "feature_layout"]

# One part of the flat features: (its width, the channel-first image shape it is, or None for a flat part).
Part = tuple[int, tuple[int, int, int] | None]


def feature_layout(observation_space: gym.Space, normalize_images: bool = True) -> tuple[Part, ...]:
    """The parts of the flat features of ``observation_space``, in :func:`preprocess_obs`'s order.

    :param observation_space: the (transposed) observation space.
    :param normalize_images: whether images are scaled to [0, 1]; False also accepts any 3-D Box as an image
        (SB3's ``normalized_image``).
    :return: one (width, image shape or None) per part; a Box image space must be an image.
    """
    if isinstance(observation_space, spaces.Dict):
        parts = []
        for key, sub in observation_space.spaces.items():
            image = is_image_space(sub) or (not normalize_images and isinstance(sub, spaces.Box) and len(sub.shape) == 3)
            parts.append(_image_part(sub, key) if image else (flat_obs_dim(sub), None))
        return tuple(parts)
    if not is_image_space(observation_space, normalized_image=not normalize_images):
        raise SbxFastInputError(
            "You should use NatureCNN only with images not with "
            f"{observation_space} (you are probably using `CnnPolicy` instead of `MlpPolicy` or `MultiInputPolicy`). "
            "If you are using a custom environment, please check it using our env checker: "
            "https://stable-baselines3.readthedocs.io/en/master/common/env_checker.html. "
            "If you are using `VecNormalize` or already normalized channel-first images you should pass "
            "`normalize_images=False`: policy_kwargs=dict(normalize_images=False)"
        )
    return (_image_part(observation_space, ""),)


def _image_part(space: spaces.Box, key: str) -> Part:
    if not is_image_space_channels_first(space):
        raise SbxFastInputError(
            f"The image observations{f' {key!r}' if key else ''} of shape {space.shape} must be channel-first (C, H, W): "
            "the algorithms transpose channel-last images with VecTransposeImage themselves, or wrap the env in it"
        )
    c, h, w = (int(n) for n in space.shape)
    if min(h, w) < 36:
        raise SbxFastInputError(f"NatureCNN needs images of at least 36x36 pixels, got {h}x{w}")
    return c * h * w, (c, h, w)


class NatureCNN(nn.Module):
    """The CNN of the DQN Nature paper (Mnih et al. 2015), as SB3's: 32 8x8 filters stride 4, 64 4x4 stride 2,
    64 3x3 stride 1 (no padding, ReLU), flattened, then a linear layer of ``features_dim`` and ReLU.

    :param features_dim: number of output features.
    :param dtype: computation dtype of the convolutions and the matmul.
    """

    features_dim: int = 512
    dtype: jnp.dtype | None = None

    @nn.compact
    def __call__(self, images: jax.Array) -> jax.Array:
        """:param images: channel-first images (batch, C, H, W). :return: features (batch, features_dim)."""
        x = jnp.transpose(images, (0, 2, 3, 1))  # flax convolutions are channel-last
        for features, kernel, stride in ((32, 8, 4), (64, 4, 2), (64, 3, 1)):
            x = nn.relu(nn.Conv(features, (kernel, kernel), (stride, stride), padding="VALID", dtype=self.dtype)(x))
        x = x.reshape(x.shape[0], -1)
        return nn.relu(nn.Dense(self.features_dim, dtype=self.dtype)(x)).astype(jnp.float32)


class FeatureExtractor(nn.Module):
    """The flat features cut into their parts: images through a :class:`NatureCNN` each, the rest unchanged,
    concatenated (SB3's ``NatureCNN`` for one image, ``CombinedExtractor`` for a Dict).

    :param layout: the parts (:func:`feature_layout`).
    :param features_dim: output size of the CNN of an image space (SB3's ``features_dim``, 512).
    :param cnn_output_dim: output size of each image entry's CNN in a Dict (SB3's ``cnn_output_dim``, 256).
    :param dtype: computation dtype.
    """

    layout: Sequence[Part]
    features_dim: int = 512
    cnn_output_dim: int = 256
    dtype: jnp.dtype | None = None

    @nn.compact
    def __call__(self, features: jax.Array) -> jax.Array:
        """:param features: flat features (batch, sum of the widths). :return: extracted features (batch, n)."""
        bounds = np.cumsum([0, *(width for width, _ in self.layout)])
        out_dim = self.features_dim if len(self.layout) == 1 else self.cnn_output_dim
        outputs = []
        for (width, shape), start in zip(self.layout, bounds[:-1], strict=True):
            part = features[:, int(start) : int(start) + width]
            if shape is None:
                outputs.append(part)
            else:
                outputs.append(NatureCNN(out_dim, self.dtype)(part.reshape(part.shape[0], *shape)))
        return outputs[0] if len(outputs) == 1 else jnp.concatenate(outputs, axis=-1)

    def output_dim(self) -> int:
        """Number of features out (without running the module)."""
        out_dim = self.features_dim if len(self.layout) == 1 else self.cnn_output_dim
        return sum(out_dim if shape is not None else width for width, shape in self.layout)


def cnn_extractor(
    policy_alias: str, observation_space: gym.Space, normalize_images: bool, policy_kwargs: dict | None, dtype=None
) -> FeatureExtractor | None:
    """The feature extractor of ``policy="CnnPolicy"`` (None for the other policies, which flatten).

    :param policy_alias: the model's policy name.
    :param observation_space: the (transposed) observation space.
    :param normalize_images: whether images are scaled to [0, 1].
    :param policy_kwargs: the user's policy_kwargs (``features_extractor_kwargs=dict(features_dim=...)`` is read).
    :param dtype: computation dtype.
    :return: the extractor, or None.
    """
    if policy_alias != "CnnPolicy":
        return None
    extractor_kwargs = dict((policy_kwargs or {}).get("features_extractor_kwargs") or {})
    features_dim = int(extractor_kwargs.pop("features_dim", 512))
    cnn_output_dim = int(extractor_kwargs.pop("cnn_output_dim", 256))
    extractor_kwargs.pop("normalized_image", None)
    if extractor_kwargs:
        raise SbxFastInputError(f"Unsupported features_extractor_kwargs for NatureCNN: {sorted(extractor_kwargs)}")
    layout = feature_layout(observation_space, normalize_images)
    return FeatureExtractor(layout, features_dim, cnn_output_dim, dtype)
