"""The Python side of `make reference-frames`: idx's frames against the Python bindings' own
`mujoco.Renderer` at MuJoCo's defaults (shadows, reflections, the model's multisampling), the
renderer dm_control, Meta-World and gymnasium-robotics draw with, on the same MuJoCo (3.17.0).

examples/reference_frames.rs wrote, per scene, idx's frames drawn both ways and what each frame was
drawn from: the model as the env set it up (MJB), qpos and the mocap poses, and the view. Each
frame is drawn again here from those inputs, after mj_forward, through `mujoco.Renderer`:
- untouched (the reference's rendering), against idx's default rendering and `render.fast`;
- with `render.fast`'s settings written into the model (no shadows, no reflectance, no
  multisampling), against idx's `render.fast`, which checks that the two sides draw the same scene.

Prints a Markdown table and writes it as JSON (--json): per scene and pair, the mean absolute
difference per value (of 255), the share of values that differ, and the largest difference.
"""

import argparse
import json
import pathlib

import mujoco
import numpy as np

from render_bench import make_fast  # the same directory: `render.fast`'s model changes


def load(path, fast):
    model = mujoco.MjModel.from_binary_path(str(path))
    if fast:
        make_fast(model)
    return model


def draw(frame, view, bottom_up, model):
    data = mujoco.MjData(model)
    data.qpos[:] = frame["qpos"]
    if model.nmocap:
        data.mocap_pos[:] = np.reshape(frame["mocap_pos"], (-1, 3))
        data.mocap_quat[:] = np.reshape(frame["mocap_quat"], (-1, 4))
    mujoco.mj_forward(model, data)
    window = view["window"]
    with mujoco.Renderer(model, height=window["full_height"], width=window["full_width"]) as renderer:
        if view["fixed_camera"] is not None:
            camera = view["fixed_camera"]
        else:
            camera = mujoco.MjvCamera()
            free = view["free"]
            camera.type = mujoco.mjtCamera.mjCAMERA_FREE
            camera.lookat[:] = free["lookat"]
            camera.distance = free["distance"]
            camera.azimuth = free["azimuth"]
            camera.elevation = free["elevation"]
        renderer.update_scene(data, camera)
        image = renderer.render()  # top row first
    # The window's corner is in OpenGL's coordinates (origin bottom-left).
    rows = image[::-1]
    rows = rows[window["bottom"]:window["bottom"] + window["height"],
                window["left"]:window["left"] + window["width"]]
    return rows if bottom_up else rows[::-1]


def compare(a, b):
    diff = np.abs(a.astype(np.int16) - b.astype(np.int16))
    return {"mean": float(diff.mean()), "differ": float((diff > 0).mean()), "max": int(diff.max())}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("frames", type=pathlib.Path, help="examples/reference_frames.rs's output")
    parser.add_argument("--json", type=pathlib.Path)
    args = parser.parse_args()
    rows = []
    for scene_dir in sorted(p for p in args.frames.iterdir() if (p / "inputs.json").exists()):
        inputs = json.loads((scene_dir / "inputs.json").read_text())
        idx_fast = np.load(scene_dir / "fast.npy")
        idx_defaults = np.load(scene_dir / "mujoco_defaults.npy")
        size = idx_fast.shape[1]
        draws = {}
        for fast in (False, True):
            models = {name: load(scene_dir / name, fast) for name in {f["mjb"] for f in inputs["frames"]}}
            draws[fast] = np.stack([draw(f, inputs["view"], inputs["bottom_up"], models[f["mjb"]])
                                    for f in inputs["frames"]])
        scene = inputs["scene"]
        for pair, (a, b) in {
            "idx (default) vs reference": (idx_defaults, draws[False]),
            "idx render.fast vs reference": (idx_fast, draws[False]),
            "idx render.fast vs Python at render.fast's settings": (idx_fast, draws[True]),
        }.items():
            rows.append({"scene": scene, "frames": len(a), "size": size, "pair": pair, **compare(a, b)})
    print("| scene | frames | pair | mean abs. difference (of 255) | values that differ | max |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['scene']} ({r['size']} px) | {r['frames']} | {r['pair']} | {r['mean']:.3f} "
              f"| {100 * r['differ']:.2f} % | {r['max']} |")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
