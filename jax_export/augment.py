"""Image preprocessing inside the graph (docs/reference.md §5)."""

import jax
import jax.numpy as jnp

CROP_PAD = 8


def to_float(pixels):
    """uint8 HWC pixels -> float32 in [0, 1]; the reference applies no mean/std normalization."""
    return pixels.astype(jnp.float32) / 255.0


def random_crop(key, images):
    """Edge-pad 8 px, then crop back to H x W: an integer shift in [-8, 8]^2 drawn per sample."""
    batch, height, width, channels = images.shape
    padded = jnp.pad(images, ((0, 0), (CROP_PAD, CROP_PAD), (CROP_PAD, CROP_PAD), (0, 0)), mode="edge")
    offsets = jax.random.randint(key, (batch, 2), 0, 2 * CROP_PAD + 1)

    def crop_one(image, offset):
        return jax.lax.dynamic_slice(image, (offset[0], offset[1], 0), (height, width, channels))

    return jax.vmap(crop_one)(padded, offsets)
