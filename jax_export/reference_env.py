"""The point mass side by side: the reference's `envs/point_mass.py` on dm_control, with its own
wrappers, against idx's env through the `idx` Python package, from the same start and goal and
under the same actions (for `idx compare-reference`; docs/compare-reference.md).

idx draws its start from the episode seed, the reference from its RNG, so the reference's physics
is put at idx's start; the goal is the reference's, handed to idx as the context. Compared: the
position after every step (what both envs observe as state) and the 84 px frames.
"""

import subprocess
import sys
import types

import numpy as np

STEPS = 100
EPISODES = 3
FRAME_SIZE = 84
# Positions integrate the same dynamics in the same order: equal to float32 rounding.
POSITION_ATOL = 1e-5
# Frames: the mean absolute difference per value, out of 255 (docs/compare-reference.md).
FRAME_MEAN_ABS = 1.0


def load(reference_root):
    envs = types.ModuleType("imitation_pretraining.envs")
    envs.__path__ = [str(reference_root / "imitation_pretraining" / "envs")]
    sys.modules["imitation_pretraining.envs"] = envs
    from imitation_pretraining.envs import point_mass, wrappers

    return point_mass, wrappers


def physics_of(env):
    while not hasattr(env, "physics"):
        env = env._env
    return env.physics


def idx_side(inputs, output):
    """idx's episodes, in a process of their own: MuJoCo's Python bindings and idx's library each
    hold an EGL context, and two in one process draw garbage."""
    import idx

    data = np.load(inputs)
    starts, positions, frames = [], [], []
    for episode, (goal, actions) in enumerate(zip(data["goals"], data["actions"])):
        envs = idx.make_vec(
            "point-mass",
            1,
            image_size=FRAME_SIZE,
            threads=1,
            seed=0,
            context=list(goal),
            fast=not bool(data["mujoco_defaults"]),
        )
        obs, _ = envs.reset(seed=episode)
        starts.append(obs["state"][0, :2])
        episode_frames, episode_positions = [obs["pixels"][0]], []
        for action in actions:
            obs, *_ = envs.step(action[None])
            episode_positions.append(obs["state"][0, :2])
            episode_frames.append(obs["pixels"][0])
        envs.close()
        positions.append(episode_positions)
        frames.append(episode_frames)
    np.savez(output, starts=np.asarray(starts), positions=np.asarray(positions), frames=np.asarray(frames))


def compare(table, reference, workdir):
    point_mass, wrappers = load(reference.root)
    rng = np.random.default_rng(0)
    envs, goals = [], []
    for episode in range(EPISODES):
        task_id = 10 + episode
        env = point_mass.goal_based(random=episode, task_id=task_id, vis_goal=False)
        env = wrappers.add_wrappers(env, include_pixels=True, frame_size=FRAME_SIZE, task_id=task_id)
        goals.append(np.asarray(env.reset().observation["goal"], np.float64))
        envs.append(env)
    actions = rng.uniform(-1, 1, (EPISODES, STEPS, 2)).astype(np.float32)
    sides = {}
    for mujoco_defaults in (True, False):
        inputs, output = workdir / "env_inputs.npz", workdir / f"env_idx_{int(mujoco_defaults)}.npz"
        np.savez(inputs, goals=np.asarray(goals), actions=actions, mujoco_defaults=mujoco_defaults)
        command = [sys.executable, __file__, str(inputs), str(output)]
        result = subprocess.run(command, capture_output=True, text=True)
        if result.returncode != 0:
            table.add_row("env", "point mass: idx's episodes", False, summary="the idx package failed")
            print(result.stderr[-2000:], file=sys.stderr)
            return
        sides[mujoco_defaults] = np.load(output)
    theirs = reference_episodes(envs, actions, sides[True]["starts"])
    worst_position = max(
        float(np.max(np.abs(side["positions"] - theirs["positions"]))) for side in sides.values()
    )
    table.add_row(
        "env",
        f"point mass position, {EPISODES} x {STEPS} steps",
        worst_position <= POSITION_ATOL,
        summary=f"max abs diff {worst_position:.2e} m",
        max_position_error=worst_position,
    )
    for mujoco_defaults, side in sides.items():
        diff = np.abs(side["frames"].astype(np.int32) - theirs["frames"].astype(np.int32))
        per_frame = diff.reshape(-1, FRAME_SIZE * FRAME_SIZE * 3)
        mean_abs = float(diff.mean())
        label = "idx's default rendering" if mujoco_defaults else "render.fast"
        table.add_row(
            "env",
            f"point mass {FRAME_SIZE} px frames, {label}",
            mean_abs <= FRAME_MEAN_ABS if mujoco_defaults else None,
            summary=f"mean {mean_abs:.3f}/255, {100 * float((per_frame > 0).mean()):.2f}% differ, max {int(diff.max())}",
            frame_mean_abs=mean_abs,
            frame_fraction_differing=float((per_frame > 0).mean()),
            frame_max_abs=int(diff.max()),
        )


def reference_episodes(envs, actions, starts):
    """The reference's episodes from idx's starts: positions after each step and every frame."""
    positions, frames = [], []
    for episode, env in enumerate(envs):
        physics = physics_of(env)
        with physics.reset_context():
            physics.data.qpos[:] = starts[episode]
            physics.data.qvel[:] = 0.0
        episode_frames = [physics.render(FRAME_SIZE, FRAME_SIZE, camera_id=0)]
        episode_positions = []
        for action in actions[episode]:
            timestep = env.step(action)
            episode_positions.append(np.asarray(timestep.observation["position"], np.float64))
            episode_frames.append(np.asarray(timestep.observation["pixels"]))
        positions.append(episode_positions)
        frames.append(episode_frames)
    return {"positions": np.asarray(positions), "frames": np.asarray(frames)}


if __name__ == "__main__":
    idx_side(sys.argv[1], sys.argv[2])
