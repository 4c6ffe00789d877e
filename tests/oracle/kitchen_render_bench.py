"""The Python side of `idx bench render --env kitchen`: the kitchen stepped and rendered through
the `mujoco` bindings' own `mujoco.Renderer`, with idx's settings (120x120 from the reference's
free camera, shadows, reflections and multisampling off, the pedestal's collisions off), on the
same MuJoCo as idx (3.17.0).

Each timed frame is one control step as idx's env takes it: position targets from the noisy
observation plus a random velocity x 0.08 s, 40 physics steps, a new noisy observation, and a
render of that observed state (written into qpos, kinematics, render, restored), as D4RL's
reference does. Prints one JSON line: {"mujoco": ..., "fps": [per repeat]}.
"""

import argparse
import json
import time

import mujoco
import numpy as np

INIT = [0.148388023, -1.76848573, 1.84390296, -2.4768576, 0.260252026, 0.712533105, 1.59515394,
        0.0479267505, 0.0371350919, -0.00026627985, -5.18043486e-05, 3.1287722e-05, -4.51199853e-05,
        -3.90842156e-06, -4.22629655e-05, 6.28065475e-05, 4.04984708e-05, 0.000462730939,
        -0.000226906415, -0.000465501369, -0.00644129196, -0.00177048263, 0.00108009684,
        -0.26939744, 0.350383255, 1.61944683, 1.00618764, 0.0040639512, -0.00662095997,
        -0.000268278933]
AMPLITUDE = [0.1] * 9 + [0.005] * 2 + [0.0005] * 6 + [0.005] * 3 + [0.1] * 3 + [0.005] * 3 + [0.1] * 3 + [0.005]


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--model", required=True)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--size", type=int, default=120)
    args = parser.parse_args()

    model = mujoco.MjModel.from_xml_path(args.model)
    model.vis.global_.offwidth = model.vis.global_.offheight = args.size
    model.vis.global_.fovy = 45
    model.vis.quality.offsamples = 0
    model.light_castshadow[:] = 0
    model.mat_reflectance[:] = 0
    model.geom_contype[1] = model.geom_conaffinity[1] = 0  # the pedestal
    data = mujoco.MjData(model)
    data.qpos[:] = INIT
    mujoco.mj_forward(model, data)
    renderer = mujoco.Renderer(model, height=args.size, width=args.size)
    camera = mujoco.MjvCamera()
    camera.lookat[:] = [-0.2, 0.5, 2.0]
    camera.distance, camera.azimuth, camera.elevation = 2.2, 70, -35
    rng = np.random.default_rng(0)
    low, high = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    observed = data.qpos.copy()
    fps = []
    for _ in range(args.repeats + 1):
        start = time.perf_counter()
        for _ in range(args.frames):
            a = rng.uniform(-1, 1, 9)
            data.ctrl[:] = np.clip(observed[:9] + a * 2 * 0.08, low, high)
            mujoco.mj_step(model, data, nstep=40)
            observed = data.qpos + 0.1 * np.array(AMPLITUDE) * rng.uniform(-1, 1, 30)
            true = data.qpos.copy()
            data.qpos[:] = observed
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            renderer.update_scene(data, camera)
            renderer.render()
            data.qpos[:] = true
        fps.append(args.frames / (time.perf_counter() - start))
    print(json.dumps({"mujoco": mujoco.__version__, "fps": fps[1:]}))


if __name__ == "__main__":
    main()
