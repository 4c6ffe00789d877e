"""The Python side of `idx bench render`: a Meta-World scene stepped and rendered through the
`mujoco` bindings' own `mujoco.Renderer`, with idx's settings (corner2 at 320x240, shadows,
reflections and multisampling off, the goal sites hidden), on the same MuJoCo as idx (3.17.0).

Each timed frame is one control step: the mocap moved, five physics steps, a forward pass, a
scene update and a render. Prints one JSON line: {"mujoco": ..., "fps": [per repeat]}.
"""

import argparse
import json
import time

import mujoco
import numpy as np

WELD = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 5.0])


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--model", required=True)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--hide-goal", action="store_true")
    args = parser.parse_args()

    model = mujoco.MjModel.from_xml_path(args.model)
    model.vis.global_.offwidth, model.vis.global_.offheight = 320, 240
    model.vis.quality.offsamples = 0
    model.light_castshadow[:] = 0
    model.mat_reflectance[:] = 0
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
    rng = np.random.default_rng(0)
    fps = []
    for _ in range(args.repeats + 1):
        start = time.perf_counter()
        for _ in range(args.frames):
            a = rng.uniform(-1, 1, 4)
            data.mocap_pos[0] = np.clip(data.mocap_pos[0] + a[:3] * 0.01, [-0.5, 0.4, 0.05], [0.5, 1, 0.5])
            data.mocap_quat[0] = [1, 0, 1, 0]
            data.ctrl[:] = [a[3], -a[3]]
            mujoco.mj_step(model, data, nstep=5)
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera="corner2")
            renderer.render()
        fps.append(args.frames / (time.perf_counter() - start))
    print(json.dumps({"mujoco": mujoco.__version__, "fps": fps[1:]}))


if __name__ == "__main__":
    main()
