"""Pieces every pretraining objective shares: batch layout, views, the stop-gradient heads."""

import jax
import jax.numpy as jnp

from augment import random_crop, to_float
from networks import EMBED_DIM, PixelEncoder, PolicyHead, TargetHead

ENCODER = PixelEncoder()


def pixel_batch(shape, with_next=True):
    """(o, a, o', target) as stored: uint8 pixels, n-step action stacks (B, A, n), float targets."""
    pixels = (shape.batch, shape.image_size, shape.image_size, 3)
    spec = [("obs", pixels, "uint8")]
    if with_next:
        spec.append(("next_obs", pixels, "uint8"))
    spec.append(("action", (shape.batch, shape.action_dim, shape.nstep), "float32"))
    spec.append(("target", (shape.batch, shape.target_dim), "float32"))
    return spec


def dummy_pixels(shape):
    return jnp.zeros((1, shape.image_size, shape.image_size, 3), jnp.float32)


def views(key, pixels, train, shape):
    """Float pixels, randomly cropped (by `shape.crop_pad`) with a key of their own when training."""
    pixels = to_float(pixels)
    return random_crop(key, pixels, shape.crop_pad) if train else pixels


def pair_keys(key, shape):
    """The crop keys of o and o' and a dropout key: one crop for both frames where
    `shape.shared_crop` (the reference's `single_aug`), else one each."""
    crop_obs, crop_next, dropout = jax.random.split(key, 3)
    return crop_obs, crop_obs if shape.shared_crop else crop_next, dropout


def init_encoder(key, shape):
    return ENCODER.init(key, dummy_pixels(shape))


def encode(params, pixels):
    return ENCODER.apply(params["encoder"], to_float(pixels))


def init_target_head(key, shape):
    return TargetHead(shape.target_dim).init(key, jnp.zeros((1, EMBED_DIM)))


def target_loss(params, embedding, target):
    """L_tgt: a probe of the low-dimensional target on sg(phi(o)); it never shapes phi."""
    prediction = TargetHead(target.shape[-1]).apply(params["target"], jax.lax.stop_gradient(embedding))
    return jnp.mean((prediction - target) ** 2)


def init_policy_head(key, shape, input_dim=EMBED_DIM):
    return PolicyHead(shape.action_dim).init(key, jnp.zeros((1, input_dim)), train=False)


def policy_loss(params, embedding, action, key, train):
    """The debug BC head on sg(phi(o)), with dropout 0.1 while training."""
    head = PolicyHead(action.shape[-1])
    prediction = head.apply(params["policy"], jax.lax.stop_gradient(embedding), train, rngs={"dropout": key})
    return jnp.mean((prediction - action) ** 2)


def info_nce(u, v):
    """One-directional InfoNCE with tau = 1: rows are anchors, the positive stays in the denominator."""
    logits = u @ v.T
    positive = jnp.diagonal(logits)
    numerator = -jnp.mean(positive)
    denominator = jnp.mean(jax.nn.logsumexp(logits, axis=1))
    accuracy = jnp.mean((positive >= jnp.max(logits, axis=1)).astype(jnp.float32))
    return numerator + denominator, {"num_loss": numerator, "den_loss": denominator, "accuracy": accuracy}
