"""Runs exported graphs through jax, for the Rust/JAX parity test and `idx bench train-step`.

The graphs are the serialized `jax.export.Exported` objects that `make export` wrote next to the
StableHLO modules Rust compiles, so both sides execute the same function. Batches come from .npy
files written by Rust (`<dir>/batch_<k>_<input>.npy`, cycled over k), so the inputs are identical.

  train: run init, then --steps train steps; print every step's metrics as JSON.
  serve: run init and one warm-up step, then answer `time N` lines on stdin with the seconds each
         of N more steps took (metrics read back to the host every step, as Rust does).
"""

import argparse
import json
import pathlib
import sys
import time

import jax
import numpy as np


def load(artifacts: pathlib.Path, key: str):
    manifest = json.loads((artifacts / "manifest.json").read_text())
    shape_set = manifest["shape_sets"][key]

    def exported(graph):
        path = artifacts / shape_set["graphs"][graph]["files"]["jax"]["file"]
        return jax.export.deserialize(bytearray(path.read_bytes()))

    return shape_set, exported


def load_batches(directory: pathlib.Path, shape_set):
    names = [spec["name"] for spec in shape_set["batch"]]
    batches = []
    while (directory / f"batch_{len(batches)}_{names[0]}.npy").exists():
        k = len(batches)
        batches.append([jax.device_put(np.load(directory / f"batch_{k}_{name}.npy")) for name in names])
    if not batches:
        sys.exit(f"run_exported: no batch_0_*.npy files in {directory}")
    return batches


class Trainer:
    def __init__(self, args):
        self.shape_set, exported = load(args.artifacts, args.key)
        self.batches = load_batches(args.inputs, self.shape_set)
        rng = np.array([args.seed >> 32, args.seed & 0xFFFFFFFF], np.uint32)
        self.rng = jax.device_put(rng)
        self.hparams = jax.device_put(np.array([args.lr, args.total_steps], np.float32))
        num_state = self.shape_set["num_state"]
        self.state = list(jax.jit(exported("init").call)(self.rng))
        self.step_fn = jax.jit(exported("train_step").call, donate_argnums=tuple(range(num_state)))
        self.steps = 0

    def step(self):
        batch = self.batches[self.steps % len(self.batches)]
        outputs = self.step_fn(*self.state, *batch, self.rng, self.hparams)
        self.state, metrics = list(outputs[:-1]), np.asarray(outputs[-1])
        self.steps += 1
        return metrics


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=["train", "serve"])
    parser.add_argument("--artifacts", type=pathlib.Path, default=pathlib.Path("artifacts"))
    parser.add_argument("--key", required=True, help="the shape set's key in the manifest")
    parser.add_argument("--inputs", type=pathlib.Path, required=True)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--total-steps", type=float, default=10000)
    args = parser.parse_args()

    trainer = Trainer(args)
    if args.mode == "train":
        metrics = [trainer.step().tolist() for _ in range(args.steps)]
        names = trainer.shape_set["graphs"]["train_step"]["metrics"]
        print(json.dumps({"names": names, "metrics": metrics}))
        return
    trainer.step()
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        count = int(line.split()[1])
        seconds = []
        for _ in range(count):
            start = time.perf_counter()
            trainer.step()
            seconds.append(time.perf_counter() - start)
        print(json.dumps({"seconds": seconds}), flush=True)


if __name__ == "__main__":
    main()
