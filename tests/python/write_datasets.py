"""Small demonstration datasets in the field's formats, written the way their own tools write them,
for idx's import tests: a LeRobotDataset (v3.0 or v2.1; pyarrow tables, ffmpeg video) and a
robomimic HDF5 file (h5py).

The demonstrations are a square that moves across a 64x48 frame: the action is its displacement
(scaled into [-1, 1]), the state its position, and each task drives it toward its own goal. So an
inverse-dynamics encoder can learn the action from two frames, and a policy the action from one.

    python write_datasets.py lerobot OUT [--version v3.0|v2.1] [--codec h264|av1|mjpeg]
    python write_datasets.py robomimic OUT.hdf5 [--task K]
"""

import argparse
import json
import pathlib
import subprocess

import numpy as np

WIDTH, HEIGHT, FPS = 64, 48, 10
TASKS = ["reach left", "reach right", "reach up"]
GOALS = np.array([[8.0, 24.0], [56.0, 24.0], [32.0, 6.0]])
EPISODES_PER_TASK = 5
LENGTH = 24
MAX_STEP = 3.0


def episodes(seed=0):
    """(task, positions (L, 2), actions (L, 2)) per episode: the last action is the one taken
    from the last frame, as a recorded dataset stores it."""
    rng = np.random.default_rng(seed)
    out = []
    for e in range(len(TASKS) * EPISODES_PER_TASK):
        task = e % len(TASKS)
        position = rng.uniform([20, 16], [44, 32])
        positions, actions = [], []
        for _ in range(LENGTH):
            step = np.clip(GOALS[task] - position, -MAX_STEP, MAX_STEP)
            step = step + rng.normal(0, 0.5, 2)
            step = np.clip(step, -MAX_STEP, MAX_STEP)
            positions.append(position.copy())
            actions.append(step / MAX_STEP)
            position = np.clip(position + step, 4, [WIDTH - 5, HEIGHT - 5])
        out.append((task, np.array(positions, np.float32), np.array(actions, np.float32)))
    return out


def frame(position, task):
    image = np.full((HEIGHT, WIDTH, 3), 40, np.uint8)
    image[:, :, task] = 70  # the task tints the background: its context is inferrable
    x, y = int(round(position[0])), int(round(position[1]))
    image[max(y - 3, 0) : y + 4, max(x - 3, 0) : x + 4] = [250, 220, 60]
    return image


def encode(path, frames, codec):
    path.parent.mkdir(parents=True, exist_ok=True)
    args = {
        "h264": ["-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "10", "-g", "2"],
        "av1": ["-c:v", "libaom-av1", "-pix_fmt", "yuv420p", "-crf", "20", "-cpu-used", "8", "-g", "2"],
        "mjpeg": ["-c:v", "mjpeg", "-pix_fmt", "yuvj420p"],
    }[codec]
    command = ["ffmpeg", "-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24"]
    command += ["-s", f"{WIDTH}x{HEIGHT}", "-r", str(FPS), "-i", "-", *args, str(path)]
    subprocess.run(command, input=np.stack(frames).tobytes(), check=True)


def features(video_codec):
    vector = lambda n, prefix: {"dtype": "float32", "shape": [n], "names": [f"{prefix}_{i}" for i in range(n)]}
    scalar = lambda dtype: {"dtype": dtype, "shape": [1], "names": None}
    return {
        "observation.images.top": {
            "dtype": "video",
            "shape": [HEIGHT, WIDTH, 3],
            "names": ["height", "width", "channels"],
            "info": {"video.height": HEIGHT, "video.width": WIDTH, "video.codec": video_codec,
                     "video.pix_fmt": "yuv420p", "video.is_depth_map": False, "video.fps": FPS,
                     "video.channels": 3, "has_audio": False},
        },
        "observation.state": vector(2, "xy"),
        "action": vector(2, "dxy"),
        "timestamp": scalar("float32"),
        "frame_index": scalar("int64"),
        "episode_index": scalar("int64"),
        "index": scalar("int64"),
        "task_index": scalar("int64"),
    }


def frame_table(pa, rows):
    vectors = lambda key: pa.array(rows[key], type=pa.list_(pa.float32(), 2))
    return pa.table({
        "observation.state": vectors("state"),
        "action": vectors("action"),
        "timestamp": pa.array(rows["timestamp"], pa.float32()),
        "frame_index": pa.array(rows["frame_index"], pa.int64()),
        "episode_index": pa.array(rows["episode_index"], pa.int64()),
        "index": pa.array(rows["index"], pa.int64()),
        "task_index": pa.array(rows["task_index"], pa.int64()),
    })


def write_lerobot(out, version, codec):
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = pathlib.Path(out)
    data = episodes()
    camera = "observation.images.top"
    info = {
        "codebase_version": version, "robot_type": "square", "total_episodes": len(data),
        "total_frames": len(data) * LENGTH, "total_tasks": len(TASKS), "chunks_size": 1000,
        "fps": FPS, "splits": {"train": f"0:{len(data)}"}, "features": features(codec),
    }
    all_rows = {k: [] for k in ["state", "action", "timestamp", "frame_index", "episode_index", "index", "task_index"]}
    episode_rows, frames = [], []
    for e, (task, positions, actions) in enumerate(data):
        rows = {k: [] for k in all_rows}
        for t in range(LENGTH):
            rows["state"].append(positions[t].tolist())
            rows["action"].append(actions[t].tolist())
            rows["timestamp"].append(t / FPS)
            rows["frame_index"].append(t)
            rows["episode_index"].append(e)
            rows["index"].append(e * LENGTH + t)
            rows["task_index"].append(task)
        episode_frames = [frame(p, task) for p in positions]
        if version == "v2.1":
            (out / "data/chunk-000").mkdir(parents=True, exist_ok=True)
            pq.write_table(frame_table(pa, rows), out / f"data/chunk-000/episode_{e:06d}.parquet")
            encode(out / f"videos/chunk-000/{camera}/episode_{e:06d}.mp4", episode_frames, codec)
        for k in all_rows:
            all_rows[k] += rows[k]
        episode_rows.append({
            "episode_index": e, "tasks": [TASKS[task]], "length": LENGTH,
            "data/chunk_index": 0, "data/file_index": 0,
            "dataset_from_index": e * LENGTH, "dataset_to_index": (e + 1) * LENGTH,
            f"videos/{camera}/chunk_index": 0, f"videos/{camera}/file_index": 0,
            f"videos/{camera}/from_timestamp": e * LENGTH / FPS,
            f"videos/{camera}/to_timestamp": (e + 1) * LENGTH / FPS,
            "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
        })
        frames += episode_frames
    (out / "meta").mkdir(parents=True, exist_ok=True)
    if version == "v3.0":
        info["data_path"] = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
        info["video_path"] = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
        (out / "data/chunk-000").mkdir(parents=True, exist_ok=True)
        pq.write_table(frame_table(pa, all_rows), out / "data/chunk-000/file-000.parquet")
        encode(out / f"videos/{camera}/chunk-000/file-000.mp4", frames, codec)
        (out / "meta/episodes/chunk-000").mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(episode_rows), out / "meta/episodes/chunk-000/file-000.parquet")
        tasks = pd.DataFrame({"task_index": range(len(TASKS))}, index=pd.Index(TASKS, name="task"))
        tasks.to_parquet(out / "meta/tasks.parquet")
    else:
        info["data_path"] = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
        info["video_path"] = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
        info["total_chunks"], info["total_videos"] = 1, len(data)
        lines = [json.dumps({"episode_index": r["episode_index"], "tasks": r["tasks"], "length": r["length"]}) for r in episode_rows]
        (out / "meta/episodes.jsonl").write_text("\n".join(lines) + "\n")
        lines = [json.dumps({"task_index": i, "task": t}) for i, t in enumerate(TASKS)]
        (out / "meta/tasks.jsonl").write_text("\n".join(lines) + "\n")
    (out / "meta/info.json").write_text(json.dumps(info, indent=4))


def write_robomimic(out, task_only):
    """One robomimic file of one task's demos, as robomimic's tools write them."""
    import h5py

    data = [d for d in episodes() if d[0] == task_only]
    with h5py.File(out, "w") as f:
        group = f.create_group("data")
        names = []
        total = 0
        for e, (task, positions, actions) in enumerate(data):
            demo = group.create_group(f"demo_{e}")
            demo.attrs["num_samples"] = LENGTH
            demo.create_dataset("actions", data=actions.astype(np.float64))
            demo.create_dataset("states", data=positions.astype(np.float64))
            demo.create_dataset("rewards", data=np.zeros(LENGTH))
            demo.create_dataset("dones", data=np.eye(1, LENGTH, LENGTH - 1, dtype=np.int64)[0])
            obs = demo.create_group("obs")
            obs.create_dataset("agentview_image", data=np.stack([frame(p, task) for p in positions]))
            obs.create_dataset("robot0_eef_pos", data=positions.astype(np.float64))
            names.append(f"demo_{e}")
            total += LENGTH
        group.attrs["total"] = total
        env_args = {"env_name": TASKS[task_only], "type": 1, "env_kwargs": {"camera_names": ["agentview"]}}
        group.attrs["env_args"] = json.dumps(env_args)
        mask = f.create_group("mask")
        valid = names[-2:]
        mask.create_dataset("train", data=np.array([n for n in names if n not in valid], dtype="S"))
        mask.create_dataset("valid", data=np.array(valid, dtype="S"))


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("format", choices=["lerobot", "robomimic"])
    parser.add_argument("out")
    parser.add_argument("--version", default="v3.0", choices=["v3.0", "v2.1"])
    parser.add_argument("--codec", default="h264", choices=["h264", "av1", "mjpeg"])
    parser.add_argument("--task", type=int, default=0, help="robomimic: the task whose demos to write")
    args = parser.parse_args()
    if args.format == "lerobot":
        write_lerobot(args.out, args.version, args.codec)
    else:
        write_robomimic(args.out, args.task)
