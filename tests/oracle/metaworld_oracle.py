"""The metaworld 3.1.1 side of idx's Meta-World fidelity harness (tests/metaworld_oracle.rs).

It runs in its own venv (metaworld pins mujoco 3.3.0; idx links 3.17.0) and prints one JSON
object for the Rust test to compare against its port:

- `spec`: the task's constants (reset space, goal space, hand box, mocap box, hand init).
- `layouts`: reset layouts drawn the way metaworld draws them (task seeds 0..N-1).
- `replays`: episodes from a known layout and hand start, with the actions applied and, per
  step, the clipped 39-d observation, the success flag and the scripted policy's action.
- `expert`: seeded episodes of the scripted policy under the reference's protocol (hand jitter
  ±5 cm, one random action, success at any step within 250), with their initial conditions.
"""

import argparse
import json

import mujoco
import numpy as np
from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE
from metaworld.policies import ENV_POLICY_MAP
from metaworld.sawyer_xyz_env import SawyerMocapBase

WELD = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 5.0])


def reset_mocap_welds(self):
    """metaworld's own, for any MuJoCo: 3.17 appends a 12th eq_data value, left at its default.
    With this, metaworld also runs on the MuJoCo idx links, which isolates port errors from
    differences between MuJoCo versions."""
    for i in range(self.model.eq_data.shape[0]):
        if self.model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD:
            self.model.eq_data[i][: len(WELD)] = WELD


SawyerMocapBase.reset_mocap_welds = reset_mocap_welds

EPISODE_STEPS = 250


def make(task, seed):
    env = ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE[f"{task}-v3-goal-observable"](seed=seed)
    env.max_path_length = EPISODE_STEPS
    return env


def policy_for(task):
    return ENV_POLICY_MAP[f"{task}-v3"]()


def spec(env):
    as_list = lambda a: np.asarray(a, dtype=np.float64).tolist()
    return {
        "layout_low": as_list(env._random_reset_space.low),
        "layout_high": as_list(env._random_reset_space.high),
        "goal_low": as_list(env.goal_space.low),
        "goal_high": as_list(env.goal_space.high),
        "hand_low": as_list(env.hand_low),
        "hand_high": as_list(env.hand_high),
        "mocap_low": as_list(env.mocap_low),
        "mocap_high": as_list(env.mocap_high),
        "hand_init": as_list(env.hand_init_pos),
    }


def replay(task, seed, steps):
    """One episode from task seed `seed`: the scripted policy with a seeded random action mixed
    in every fourth step, so the comparison also covers states the expert avoids."""
    env = make(task, seed)
    rng = np.random.default_rng(seed)
    env.hand_init_pos = env.init_config["hand_init_pos"] + rng.uniform(-0.05, 0.05, 3)
    hand_init = np.asarray(env.hand_init_pos, dtype=np.float64).tolist()
    obs, _ = env.reset()
    policy = policy_for(task)
    record = {
        "layout": np.asarray(env._last_rand_vec, dtype=np.float64).tolist(),
        "hand_init": hand_init,
        "reset_obs": obs.tolist(),
        "reset_expert": policy.get_action(obs.copy()).astype(np.float64).tolist(),
        "actions": [],
        "obs": [],
        "success": [],
        "expert": [],
    }
    for t in range(steps):
        if t % 4 == 3:
            action = rng.uniform(-1, 1, 4).astype(np.float32)
        else:
            # Some policies edit the observation in place; give each call its own copy.
            action = np.clip(policy.get_action(obs.copy()), -1, 1).astype(np.float32)
        obs, _, _, _, info = env.step(action)
        record["actions"].append(action.astype(np.float64).tolist())
        record["obs"].append(obs.tolist())
        record["success"].append(bool(info["success"]))
        record["expert"].append(policy.get_action(obs.copy()).astype(np.float64).tolist())
    return record


def expert_episode(task, seed):
    """The reference's protocol (hand jitter ±5 cm, one random action, then the scripted policy,
    success at any step within 250), with the initial conditions recorded so that idx can run
    the very same episode."""
    env = make(task, seed)
    rng = np.random.default_rng(seed)
    env.hand_init_pos = env.init_config["hand_init_pos"] + rng.uniform(-0.05, 0.05, 3)
    hand_init = np.asarray(env.hand_init_pos, dtype=np.float64).tolist()
    env.reset()
    policy = policy_for(task)
    first = rng.uniform(-1, 1, 4).astype(np.float32)
    obs, _, _, _, info = env.step(first)
    steps = 1
    while not info["success"] and steps < EPISODE_STEPS:
        obs, _, _, _, info = env.step(np.clip(policy.get_action(obs.copy()), -1, 1))
        steps += 1
    return {
        "layout": np.asarray(env._last_rand_vec, dtype=np.float64).tolist(),
        "hand_init": hand_init,
        "first_action": first.astype(np.float64).tolist(),
        "success": bool(info["success"]),
        "steps": steps,
    }


def layouts(task, count):
    """Reset layouts as a seeded constructor draws them (np.random seeded, reset() unfrozen), on
    one env instance: constructing one per seed costs a model compile each."""
    env = make(task, 0)
    out = []
    for seed in range(count):
        np.random.seed(seed)
        env._freeze_rand_vec = False
        env.reset()
        out.append(np.asarray(env._last_rand_vec, dtype=np.float64).tolist())
    return out


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--task", required=True)
    parser.add_argument("--layouts", type=int, default=200)
    parser.add_argument("--replays", type=int, default=3)
    parser.add_argument("--replay-steps", type=int, default=60)
    parser.add_argument("--expert-episodes", type=int, default=100)
    args = parser.parse_args()
    out = {
        "task": args.task,
        "mujoco": mujoco.__version__,
        "spec": spec(make(args.task, 0)),
        "layouts": layouts(args.task, args.layouts),
        "replays": [replay(args.task, s, args.replay_steps) for s in range(args.replays)],
        "expert": [expert_episode(args.task, s) for s in range(args.expert_episodes)],
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
