"""Checks a LeRobotDataset v3.0 directory against the schema LeRobot's loader relies on, field by
field (docs/datasets.md lists the rules and where LeRobot's code sets them):

    python check_lerobot.py DATASET_DIR
"""

import json
import pathlib
import subprocess
import sys

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

DEFAULT = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64",
           "index": "int64", "task_index": "int64"}
ARROW = {"float32": pa.float32(), "int64": pa.int64(), "bool": pa.bool_()}


def check(root):
    root = pathlib.Path(root)
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    for key in ["fps", "chunks_size", "data_files_size_in_mb", "video_files_size_in_mb"]:
        assert info[key] > 0, key
    assert info["splits"] == {"train": f"0:{info['total_episodes']}"}
    features = info["features"]
    for name, dtype in DEFAULT.items():
        assert features[name] == {"dtype": dtype, "shape": [1], "names": None}, name
    assert all("/" not in name for name in features)
    videos = [k for k, f in features.items() if f["dtype"] == "video"]
    for key in videos:
        f = features[key]
        assert f["names"] == ["height", "width", "channels"] and len(f["shape"]) == 3
        for field in ["video.height", "video.width", "video.codec", "video.pix_fmt", "video.fps", "video.channels", "has_audio"]:
            assert field in f["info"], field

    # The frames: exactly the non-video features, as scalars or fixed-size lists.
    data = pq.read_table(sorted((root / "data").glob("*/*.parquet")))
    columns = {k: f for k, f in features.items() if f["dtype"] != "video"}
    assert set(data.column_names) == set(columns), (data.column_names, list(columns))
    for name, f in columns.items():
        arrow = data.schema.field(name).type
        if f["shape"] == [1]:
            assert arrow == ARROW[f["dtype"]], (name, arrow)
        else:
            assert pa.types.is_fixed_size_list(arrow) and arrow.list_size == f["shape"][0], (name, arrow)
            assert arrow.value_type == ARROW[f["dtype"]], (name, arrow)
    frame = data["frame_index"].to_numpy()
    stamp = data["timestamp"].to_numpy()
    assert np.allclose(stamp, (frame / info["fps"]).astype(np.float32))
    assert (data["index"].to_numpy() == np.arange(len(data))).all(), "index is global and positional"
    assert len(data) == info["total_frames"]

    # The episodes: positional, contiguous, and each span matching its rows and its video.
    episodes = pq.read_table(sorted((root / "meta/episodes").glob("*/*.parquet"))).to_pandas()
    assert (episodes["episode_index"] == np.arange(len(episodes))).all()
    assert len(episodes) == info["total_episodes"]
    assert (episodes["dataset_to_index"] - episodes["dataset_from_index"] == episodes["length"]).all()
    assert (episodes["dataset_from_index"].to_numpy()[1:] == episodes["dataset_to_index"].to_numpy()[:-1]).all()
    episode_of = data["episode_index"].to_numpy()
    for row in episodes.itertuples():
        span = slice(row.dataset_from_index, row.dataset_to_index)
        assert (episode_of[span] == row.episode_index).all()
        assert (frame[span] == np.arange(row.length)).all()
    for key in videos:
        for (chunk, file), rows in episodes.groupby([f"videos/{key}/chunk_index", f"videos/{key}/file_index"]):
            path = root / info["video_path"].format(video_key=key, chunk_index=chunk, file_index=file)
            count = int(subprocess.run(
                ["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0",
                 "-show_entries", "stream=nb_read_frames", "-of", "csv=p=0", str(path)],
                capture_output=True, text=True, check=True).stdout.strip())
            start = rows[f"videos/{key}/from_timestamp"].to_numpy()
            end = rows[f"videos/{key}/to_timestamp"].to_numpy()
            assert start[0] == 0 and (start[1:] == end[:-1]).all(), "videos are contiguous"
            assert np.allclose(end - start, rows["length"] / info["fps"])
            assert count == rows["length"].sum(), (path, count)

    # The tasks: the task string is the pandas index, row i holds task_index i.
    tasks = pd.read_parquet(root / "meta/tasks.parquet")
    assert tasks.index.name == "task" and list(tasks["task_index"]) == list(range(len(tasks)))
    assert tasks.index.is_unique, "LeRobot looks tasks up by their string"
    assert len(tasks) == info["total_tasks"]
    for i, names in enumerate(episodes["tasks"]):
        assert tasks.iloc[int(data["task_index"].to_numpy()[episodes["dataset_from_index"][i]])].name == names[0]

    stats = json.loads((root / "meta/stats.json").read_text())
    for name in ["action", "observation.state", *videos]:
        assert {"min", "max", "mean", "std", "count"} <= set(stats[name]), name
    for key in videos:
        assert np.array(stats[key]["mean"]).shape == (3, 1, 1)


if __name__ == "__main__":
    check(sys.argv[1])
    print("ok")
