"""`python -m idx.bench`: pick-place env-steps/s with pixels from a Python loop, idx against
metaworld.

idx: `idx.make_vec("pick-place", 2, image_size=120, threads=2)`, stepped with the expert's actions
(a 320x240 render per step, cropped to 120 px). metaworld 3.1.1: two of its pick-place envs stepped
in turn by its scripted policy, each step rendered with `mujoco.Renderer` at 320x240 from corner2
with idx's settings (shadows, reflections and multisampling off), in the oracle venv (`make
oracle-venv`; MuJoCo 3.17.0, the library idx links). Rounds alternate the two sides; the medians
and their ratio are printed, last `ratio <idx / metaworld>`. The Python boundary's cost is the time
per vector step over the same expert loop run in Rust (`VecEnv.time_expert_loop`, the same
stepping, rendering and autoreset without numpy arrays or Python calls).
"""

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import time

from . import make_vec

BASELINE = r"""
import json, sys, time
import mujoco
import numpy as np
from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE
from metaworld.policies import ENV_POLICY_MAP
steps = int(sys.argv[1])
sys.path.insert(0, sys.argv[2])
import metaworld_oracle  # noqa: F401  (its mocap-weld fix lets metaworld run on MuJoCo 3.17)
envs = [ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE["pick-place-v3-goal-observable"](seed=i) for i in range(2)]
policy = ENV_POLICY_MAP["pick-place-v3"]()
renderers = []
for env in envs:
    model = env.model
    model.vis.global_.offwidth, model.vis.global_.offheight = 320, 240
    model.vis.quality.offsamples = 0
    model.light_castshadow[:] = 0
    model.mat_reflectance[:] = 0
    renderers.append(mujoco.Renderer(model, height=240, width=320))
obs = [env.reset()[0] for env in envs]
start = time.perf_counter()
for _ in range(steps):
    for i, env in enumerate(envs):
        obs[i], _, terminated, truncated, _ = env.step(policy.get_action(obs[i]))
        renderers[i].update_scene(env.data, camera="corner2")
        renderers[i].render()
        if terminated or truncated:
            obs[i] = env.reset()[0]
print(json.dumps({"mujoco": mujoco.__version__, "fps": 2 * steps / (time.perf_counter() - start)}))
"""


def idx_seconds(steps):
    """Seconds for `steps` vector steps from Python, then for the same loop run in Rust."""
    envs = make_vec("pick-place", 2, image_size=120, threads=2, seed=0)
    _, info = envs.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, _, _, info = envs.step(info["expert_action"])
    python = time.perf_counter() - start
    envs.reset(seed=0)
    rust = envs.time_expert_loop(steps)
    envs.close()
    return python, rust


def baseline_fps(python, steps, oracle_dir):
    command = [python, "-c", BASELINE, str(steps), str(oracle_dir)]
    env = {**os.environ, "MUJOCO_GL": "egl"}
    done = subprocess.run(command, capture_output=True, text=True, env=env)
    if done.returncode != 0:
        raise SystemExit(f"the metaworld baseline failed ({python}):\n{done.stderr}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    root = pathlib.Path(__file__).resolve()
    default = ".deps/oracle-venv-mujoco317/bin/python"
    parser.add_argument("--oracle-python", default=default, help=f"the oracle venv's python (default {default})")
    parser.add_argument("--steps", type=int, default=200, help="vector steps per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--oracle-dir", default="tests/oracle", help="where metaworld_oracle.py is")
    args = parser.parse_args(argv)
    if not pathlib.Path(args.oracle_python).exists():
        raise SystemExit(f"{args.oracle_python} is missing; `make oracle-venv` installs it (from the checkout {root})")
    ours, rust, theirs, version = [], [], [], None
    for _ in range(args.rounds):
        python_seconds, rust_seconds = idx_seconds(args.steps)
        ours.append(2 * args.steps / python_seconds)
        rust.append(1e6 * (python_seconds - rust_seconds) / args.steps)
        result = baseline_fps(args.oracle_python, args.steps, args.oracle_dir)
        theirs.append(result["fps"])
        version = result["mujoco"]
    a, b = statistics.median(ours), statistics.median(theirs)
    print(f"idx make_vec, 2 threads:       {a:8.1f} env-steps/s (median of {args.rounds})")
    print(f"Python boundary:               {statistics.median(rust):8.1f} us per vector step over the same loop in Rust")
    print(f"metaworld + mujoco.Renderer:   {b:8.1f} env-steps/s (mujoco {version}, 1 thread)")
    print(f"ratio {a / b:.2f}")

if __name__ == "__main__":
    main()
