"""The Python side of `idx bench render`: a scene stepped and rendered through the `mujoco`
bindings' own `mujoco.Renderer`, on the same MuJoCo as idx (3.17.0), with idx's fast settings
(shadows, reflections and multisampling off) or, with --mujoco-defaults, MuJoCo's own (what
`render.mujoco_defaults` draws with). Each timed frame is one control step as idx's env takes it:
- point-mass: dm_control's point_mass.xml at a 0.05 s timestep, the target hidden, a random
  control, one physics step and a render of camera `fixed` at 84x84;
- metaworld (--model a Sawyer task's XML): the mocap moved, five physics steps, a forward pass, a
  render of corner2 at 320x240 (goal sites hidden with --hide-goal);
- kitchen: position targets from the noisy observation plus a random velocity x 0.08 s, 40
  physics steps, a new noisy observation, and a render of that observed state from the
  reference's free camera at 120x120 (written into qpos, kinematics, render, restored), as D4RL's
  reference does.

It serves idx's benchmark, which alternates timed passes of its own and of this script so that
both sides meet the same moments of a noisy machine: after building the scene and drawing
--warm-up untimed frames it prints {"mujoco": version}, then for each line "N" on stdin renders N
frames and prints {"fps": frames per second, "cpu": CPU seconds per frame, all threads}, until stdin closes.
"""

import argparse
import json
import sys
import time

import mujoco
import numpy as np

WELD = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 5.0])
KITCHEN_INIT = [
    0.148388023, -1.76848573, 1.84390296, -2.4768576, 0.260252026, 0.712533105, 1.59515394,
    0.0479267505, 0.0371350919, -0.00026627985, -5.18043486e-05, 3.1287722e-05, -4.51199853e-05,
    -3.90842156e-06, -4.22629655e-05, 6.28065475e-05, 4.04984708e-05, 0.000462730939,
    -0.000226906415, -0.000465501369, -0.00644129196, -0.00177048263, 0.00108009684,
    -0.26939744, 0.350383255, 1.61944683, 1.00618764, 0.0040639512, -0.00662095997,
    -0.000268278933]
KITCHEN_NOISE = [0.1] * 9 + [0.005] * 2 + [0.0005] * 6 + [0.005] * 3 + [0.1] * 3 + [0.005] * 3 \
    + [0.1] * 3 + [0.005]


def make_fast(model):
    """`render.fast`'s changes to a model: no multisampling, no shadows, no reflectance."""
    model.vis.quality.offsamples = 0
    model.light_castshadow[:] = 0
    model.mat_reflectance[:] = 0


def load(path, width, height, mujoco_defaults):
    model = mujoco.MjModel.from_xml_path(path)
    model.vis.global_.offwidth, model.vis.global_.offheight = width, height
    if not mujoco_defaults:
        make_fast(model)
    return model


def point_mass(args, rng):
    model = load(args.model, 84, 84, args.mujoco_defaults)
    model.opt.timestep = 0.05
    target = model.geom("target").id
    model.geom_matid[target] = -1
    model.geom_rgba[target, 3] = 0
    data = mujoco.MjData(model)
    data.qpos[:] = rng.uniform(-0.29, 0.29, 2)
    mujoco.mj_forward(model, data)
    renderer = mujoco.Renderer(model, height=84, width=84)

    def frame():
        data.ctrl[:] = rng.uniform(-1, 1, 2)
        mujoco.mj_step(model, data)
        renderer.update_scene(data, camera="fixed")
        renderer.render()

    return frame


def metaworld(args, rng):
    model = load(args.model, 320, 240, args.mujoco_defaults)
    for i in range(model.neq):
        if model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD:
            model.eq_data[i][: len(WELD)] = WELD
    if args.hide_goal:
        for i in range(model.nsite):
            if "goal" in model.site(i).name:
                model.site_rgba[i, 3] = 0
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    renderer = mujoco.Renderer(model, height=240, width=320)

    def frame():
        a = rng.uniform(-1, 1, 4)
        data.mocap_pos[0] = np.clip(data.mocap_pos[0] + a[:3] * 0.01, [-0.5, 0.4, 0.05], [0.5, 1, 0.5])
        data.mocap_quat[0] = [1, 0, 1, 0]
        data.ctrl[:] = [a[3], -a[3]]
        mujoco.mj_step(model, data, nstep=5)
        mujoco.mj_forward(model, data)
        renderer.update_scene(data, camera="corner2")
        renderer.render()

    return frame


def kitchen(args, rng):
    model = load(args.model, 120, 120, args.mujoco_defaults)
    model.vis.global_.fovy = 45
    model.geom_contype[1] = model.geom_conaffinity[1] = 0  # the pedestal
    data = mujoco.MjData(model)
    data.qpos[:] = KITCHEN_INIT
    mujoco.mj_forward(model, data)
    renderer = mujoco.Renderer(model, height=120, width=120)
    camera = mujoco.MjvCamera()
    camera.lookat[:] = [-0.2, 0.5, 2.0]
    camera.distance, camera.azimuth, camera.elevation = 2.2, 70, -35
    low, high = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    observed = data.qpos.copy()

    def frame():
        nonlocal observed
        a = rng.uniform(-1, 1, 9)
        data.ctrl[:] = np.clip(observed[:9] + a * 2 * 0.08, low, high)
        mujoco.mj_step(model, data, nstep=40)
        observed = data.qpos + 0.1 * np.array(KITCHEN_NOISE) * rng.uniform(-1, 1, 30)
        true = data.qpos.copy()
        data.qpos[:] = observed
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        renderer.update_scene(data, camera)
        renderer.render()
        data.qpos[:] = true

    return frame


SCENES = {"point-mass": point_mass, "metaworld": metaworld, "kitchen": kitchen}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--scene", choices=SCENES, required=True)
    parser.add_argument("--model", required=True)
    parser.add_argument("--warm-up", type=int, default=5)
    parser.add_argument("--hide-goal", action="store_true")
    parser.add_argument("--mujoco-defaults", action="store_true")
    args = parser.parse_args()
    frame = SCENES[args.scene](args, np.random.default_rng(0))
    for _ in range(args.warm_up):
        frame()
    print(json.dumps({"mujoco": mujoco.__version__}), flush=True)
    for line in sys.stdin:
        frames = int(line)
        start, cpu = time.perf_counter(), time.process_time()
        for _ in range(frames):
            frame()
        seconds = time.perf_counter() - start
        cpu = (time.process_time() - cpu) / frames
        print(json.dumps({"fps": frames / seconds, "cpu": cpu}), flush=True)


if __name__ == "__main__":
    main()
