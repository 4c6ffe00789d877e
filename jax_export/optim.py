"""AdamW with a cosine schedule, as `optax.adamw(cosine_decay_schedule(lr * batch / 256, steps))`.

Written out so that the peak learning rate and the schedule length are runtime inputs: a change of
`steps` or `lr` in a config then needs no new export. Every sub-network of the reference has its own
AdamW with the same settings, which is the same as one AdamW over all parameters.
"""

import jax
import jax.numpy as jnp

BETA1 = 0.9
BETA2 = 0.999
EPS = 1e-8
WEIGHT_DECAY = 1e-4  # applied to every parameter, biases and LayerNorm included (no mask)


def init_state(params):
    zeros = jax.tree_util.tree_map(jnp.zeros_like, params)
    return {"params": params, "mu": zeros, "nu": zeros, "step": jnp.zeros((), jnp.int32)}


def cosine_learning_rate(peak, total_steps, step):
    """optax.cosine_decay_schedule with alpha 0, evaluated at the number of updates already done."""
    progress = jnp.minimum(step.astype(jnp.float32), total_steps) / total_steps
    return peak * 0.5 * (1.0 + jnp.cos(jnp.pi * progress))


def grad_norm(grads):
    """The reference logs the sum of per-tensor L2 norms, not the global norm."""
    return sum(jnp.linalg.norm(g.reshape(-1)) for g in jax.tree_util.tree_leaves(grads))


def apply_adamw(state, grads, learning_rate):
    step = state["step"] + 1
    mu = jax.tree_util.tree_map(lambda m, g: BETA1 * m + (1 - BETA1) * g, state["mu"], grads)
    nu = jax.tree_util.tree_map(lambda v, g: BETA2 * v + (1 - BETA2) * g * g, state["nu"], grads)
    mu_correction = 1 - BETA1 ** step.astype(jnp.float32)
    nu_correction = 1 - BETA2 ** step.astype(jnp.float32)

    def update(p, m, v):
        adam = (m / mu_correction) / (jnp.sqrt(v / nu_correction) + EPS)
        return p - learning_rate * (adam + WEIGHT_DECAY * p)

    params = jax.tree_util.tree_map(update, state["params"], mu, nu)
    return {"params": params, "mu": mu, "nu": nu, "step": step}
