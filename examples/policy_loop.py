"""An idx-trained policy in your own evaluation loop: no JAX, idx's own runtime.

    target/release/idx run configs/smoke.yaml --out runs/smoke
    .venv/bin/python examples/policy_loop.py runs/smoke --representation id --seed-index 0

`idx.Policy` loads the finetuned head and the run's frozen encoder from their directories;
`policy.act(pixels)` maps a batch of frames to actions in [-1, 1] (any batch size). Here the loop is
idx's own vector env on the run's finetuning context, from the seeds of idx's own evaluation
(its `eval.csv`), so the outcomes can be checked against it episode for episode; in your code the
loop, the env and the seeds are yours. Prints one JSON line per episode: its seed, whether it
succeeded, and the first step at which it did (-1 if never); `main` returns them.
"""

import argparse
import csv
import json
import pathlib

import idx


def rollout(policy, env, seed, max_steps):
    """One episode from `seed`: success at any of its max_steps + 1 observations."""
    obs, info = env.reset(seed=seed)
    first = 0 if info["success"][0] else -1
    for step in range(1, max_steps + 1):
        obs, _, _, _, info = env.step(policy.act(obs["pixels"]))
        if first < 0 and info["success"][0]:
            first = step
    return first


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=pathlib.Path, help="a finished `idx run` directory")
    parser.add_argument("--representation", default="id")
    parser.add_argument("--seed-index", type=int, default=0)
    parser.add_argument("--task", default="point-mass", help="the env (idx.tasks())")
    parser.add_argument("--max-steps", type=int, default=100)
    parser.add_argument("--fast", action="store_true", help="the run's render.fast")
    args = parser.parse_args(argv)

    head = args.run / "finetune" / args.representation / f"seed-{args.seed_index}"
    policy = idx.Policy(head)
    index = json.loads((args.run / "data" / f"finetune-{args.seed_index}" / "index.json").read_text())
    context = index["episodes"][0]["context"]
    image_size = index["info"]["image_size"]
    env = idx.make_vec(args.task, 1, image_size=image_size, threads=1, context=context, fast=args.fast)
    results = []
    with open(head / "eval.csv") as f:
        for row in csv.DictReader(f):
            seed = int(row["seed"])
            first = rollout(policy, env, seed, args.max_steps)
            results.append({"seed": seed, "success": first >= 0, "first_success_step": first})
            print(json.dumps(results[-1]), flush=True)
    return results


if __name__ == "__main__":
    main()
