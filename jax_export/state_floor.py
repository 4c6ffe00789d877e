"""The inverse-dynamics floor on true states: how low can ID's action loss go on this data?

ID predicts a_t from (phi(o_t), phi(o_{t+1})). With perfect features a frame gives the position x,
never the velocity, so the best an encoder can reach is an MLP on (x_t, x_{t+1}). This script
trains ID's own head (networks.PolicyHead: MLP 256-256, dropout 0.1, tanh output) on the true
states of an `idx generate` pretraining set, and validates on its `pretrain-eval` set with the
metric ID's val.csv logs (mean squared error over batch and action dimensions, dropout off).

Inputs, one floor each:
  x_t, x_t+1        what two frames can show (the ID floor)
  x_t, v_t, x_t+1   with the velocity too; the point mass's Euler step makes a_t nearly exact
  x_t               one frame (the BC floor without the goal, which the frames never show)

The velocity is not stored: the point mass integrates with semi-implicit Euler at a 0.05 s step
from rest, so v_t = (x_t - x_{t-1}) / 0.05 with v_0 = 0, exactly (src/envs/point_mass.rs).

`--noise` adds floors on (x_t, x_t+1) seen through independent Gaussian noise of each standard
deviation (metres, drawn afresh per sample): how precisely an encoder must locate the mass in each
frame for ID's loss to fall (a 48 px frame is 1.3 cm per pixel; one step moves the mass < 0.5 cm).

    python jax_export/state_floor.py PRETRAIN_DIR EVAL_DIR --out floor.json
"""

import argparse
import json
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np
import optax

from networks import PolicyHead

TIMESTEP = 0.05


def load(store):
    """Per transition: x_t, v_t, x_{t+1} and a_t over every episode of one store."""
    store = pathlib.Path(store)
    index = json.loads((store / "index.json").read_text())
    xs, vs, nexts, actions = [], [], [], []
    for entry in index["episodes"]:
        episode = store / entry["dir"]
        states = np.load(episode / "states.npy").astype(np.float64)
        action = np.load(episode / "actions.npy")
        velocity = np.zeros_like(states)
        velocity[1:] = (states[1:] - states[:-1]) / TIMESTEP
        steps = len(action)
        xs.append(states[:steps])
        vs.append(velocity[:steps])
        nexts.append(states[1 : steps + 1])
        actions.append(action)
    cat = lambda parts: np.concatenate(parts).astype(np.float32)  # noqa: E731
    return {"x": cat(xs), "v": cat(vs), "next": cat(nexts), "action": cat(actions)}


INPUTS = {
    "x_t, x_t+1": ("x", "next"),
    "x_t, v_t, x_t+1": ("x", "v", "next"),
    "x_t": ("x",),
}


def features(data, names):
    return np.concatenate([data[n] for n in names], axis=1)


def floor(train, val, names, steps, batch, lr, seed, noise=0.0):
    x_train, y_train = features(train, names), train["action"]
    x_val, y_val = features(val, names), val["action"]
    noisy = np.random.default_rng(seed + 1)
    x_val = x_val + noise * noisy.standard_normal(x_val.shape).astype(np.float32)
    head = PolicyHead(y_train.shape[1])
    key = jax.random.PRNGKey(seed)
    params = head.init(key, x_train[:1], train=False)
    optimizer = optax.adamw(optax.warmup_cosine_decay_schedule(0.0, lr, steps // 20, steps), weight_decay=1e-4)
    state = optimizer.init(params)

    def loss(params, x, y, key):
        prediction = head.apply(params, x, True, rngs={"dropout": key})
        return jnp.mean((prediction - y) ** 2)

    @jax.jit
    def step(params, state, x, y, key):
        value, grads = jax.value_and_grad(loss)(params, x, y, key)
        updates, state = optimizer.update(grads, state, params)
        return optax.apply_updates(params, updates), state, value

    @jax.jit
    def val_loss(params):
        return jnp.mean((head.apply(params, x_val, False) - y_val) ** 2)

    rng = np.random.default_rng(seed)
    curve = []
    for i in range(1, steps + 1):
        rows = rng.integers(0, len(x_train), batch)
        key, dropout = jax.random.split(key)
        inputs = x_train[rows] + noise * noisy.standard_normal((batch, x_train.shape[1])).astype(np.float32)
        params, state, value = step(params, state, inputs, y_train[rows], dropout)
        if i % max(steps // 20, 1) == 0 or i == steps:
            curve.append({"step": i, "train": float(value), "val": float(val_loss(params))})
    return {"val_loss": curve[-1]["val"], "train_loss": curve[-1]["train"], "curve": curve}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("pretrain", help="an idx pretraining store (dataset.json, index.json, episodes/)")
    parser.add_argument("eval", help="its pretrain-eval store, where the floors are measured")
    parser.add_argument("--out", required=True, help="the JSON file to write")
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--noise", type=float, nargs="*", default=[], help="position noise levels (m)")
    args = parser.parse_args(argv)
    train, val = load(args.pretrain), load(args.eval)
    result = {
        "pretrain": str(args.pretrain),
        "eval": str(args.eval),
        "transitions": {"train": len(train["action"]), "val": len(val["action"])},
        # The loss of always predicting the mean action: the scale the floors sit on.
        "action_variance": float(np.mean(np.var(val["action"], axis=0))),
        "steps": args.steps,
        "batch": args.batch,
        "lr": args.lr,
        "floors": {},
    }
    for name, names in INPUTS.items():
        result["floors"][name] = floor(train, val, names, args.steps, args.batch, args.lr, args.seed)
        print(f"{name:>16}: val {result['floors'][name]['val_loss']:.5f}", file=sys.stderr)
    for sigma in args.noise:
        name = f"x_t, x_t+1 with {sigma * 1000:g} mm noise"
        result["floors"][name] = floor(train, val, INPUTS["x_t, x_t+1"], args.steps, args.batch, args.lr, args.seed, sigma)
        print(f"{name:>16}: val {result['floors'][name]['val_loss']:.5f}", file=sys.stderr)
    out = pathlib.Path(args.out)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    tmp.replace(out)


if __name__ == "__main__":
    main()
