"""LeRobot v3.0 export of a tiny recorded dataset: layout, schema, every value against the HDF5 episodes."""

from __future__ import annotations

import json

import h5py
import imageio.v3 as iio
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

import toolsense  # noqa: F401
from toolsense.cli import app
from toolsense.data.episodes import DatasetError, read_episode, write_episode
from toolsense.data.lerobot import (LOWDIM_FEATURES, TASK, VIDEO_KEY, LerobotExportError, LerobotExportSettings,
                                    export_lerobot, feature_stats, lerobot_observation)
from toolsense.data.recording import record_episode
from toolsense.world import Kitchen, default_catalogue, world_preset

VIDEO = f"videos/{VIDEO_KEY}/chunk-000/file-000.mp4"
LAYOUT = ["data/chunk-000/file-000.parquet", "meta/episodes/chunk-000/file-000.parquet", "meta/info.json",
          "meta/stats.json", "meta/tasks.parquet", "meta/toolsense_sources.json", VIDEO]


def still(kitchen: Kitchen):
    return np.repeat(kitchen.command[None], kitchen.config.motion_steps, axis=0), {"policy": "still"}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Two tiny episodes (16 steps each) and their export."""
    root = tmp_path_factory.mktemp("lerobot")
    config = world_preset("tiny").replace(stir_steps=10, motion_steps=6)
    catalogue = default_catalogue()
    data = root / "data"
    for name, amount in (("rice", 300), ("bread", 1)):
        episode, _ = record_episode(Kitchen(catalogue[name], amount, config), seed=0, planner=still)
        write_episode(data / f"{name}_{amount}_rep0.h5", episode)
    out = root / "lerobot"
    result = export_lerobot(data, out)
    episodes = [read_episode(path) for path in result.sources]
    return data, out, result, episodes


def test_the_export_has_lerobots_layout_and_info(dataset):
    _, out, result, episodes = dataset
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()) == sorted(LAYOUT)
    assert [p.name for p in out.parent.iterdir() if p.name.startswith(".")] == []  # no temporary folder left
    info = json.loads((out / "meta/info.json").read_text())
    assert list(info) == ["codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks",
                          "chunks_size", "data_files_size_in_mb", "video_files_size_in_mb", "fps", "splits",
                          "data_path", "video_path", "features"]
    assert info["codebase_version"] == "v3.0" and info["fps"] == 10 and info["total_tasks"] == 1
    assert info["total_episodes"] == result.episodes == 2
    assert info["total_frames"] == result.frames == sum(e.steps - 1 for e in episodes) == 30
    assert info["splits"] == {"train": "0:2"} and info["chunks_size"] == 1000
    assert (info["data_files_size_in_mb"], info["video_files_size_in_mb"]) == (100, 200)
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    features = info["features"]
    assert list(features) == ["observation.state", "observation.force", "observation.tactile", "action", VIDEO_KEY,
                              "timestamp", "frame_index", "episode_index", "index", "task_index"]
    for key, size in (("observation.state", 8), ("observation.force", 6), ("observation.tactile", 4), ("action", 8)):
        assert features[key]["dtype"] == "float32" and features[key]["shape"] == [size]
        assert len(features[key]["names"]) == size and all(isinstance(n, str) for n in features[key]["names"])
    assert features["observation.state"]["names"][-2:] == ["gripper_opening", "grip_force"]
    assert features["action"]["names"] == features["observation.state"]["names"]
    for key in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        assert features[key] == {"dtype": "float32" if key == "timestamp" else "int64", "shape": [1], "names": None}
    video = features[VIDEO_KEY]
    assert video["dtype"] == "video" and video["shape"] == [48, 64, 3]
    assert video["names"] == ["height", "width", "channels"]
    assert video["info"] == {"video.height": 48, "video.width": 64, "video.codec": "h264", "video.pix_fmt": "yuv420p",
                             "video.is_depth_map": False, "video.fps": 10, "video.channels": 3, "has_audio": False}


def test_every_frame_holds_what_was_sensed_and_the_next_command(dataset):
    _, out, _, episodes = dataset
    table = pq.read_table(out / "data/chunk-000/file-000.parquet")
    for key, names in LOWDIM_FEATURES.items():
        assert table.schema.field(key).type == pa.list_(pa.float32(), len(names))
    assert table.schema.field("timestamp").type == pa.float32()
    for key in ("frame_index", "episode_index", "index", "task_index"):
        assert table.schema.field(key).type == pa.int64()
    assert table.column_names == [*LOWDIM_FEATURES, "timestamp", "frame_index", "episode_index", "index", "task_index"]
    hf = json.loads(table.schema.metadata[b"huggingface"])["info"]["features"]
    assert hf["action"] == {"feature": {"dtype": "float32", "_type": "Value"}, "length": 8, "_type": "List"}
    assert pq.ParquetFile(out / "data/chunk-000/file-000.parquet").num_row_groups == 2  # one per episode
    columns = {key: np.array(table.column(key).to_pylist()) for key in table.column_names}
    start = 0
    for index, episode in enumerate(episodes):
        n = episode.steps - 1
        rows = slice(start, start + n)
        state = np.concatenate([episode.obs["joints"], episode.obs["grip"]], axis=1)
        np.testing.assert_array_equal(columns["observation.state"][rows], state[:n].astype(np.float32))
        np.testing.assert_array_equal(columns["observation.force"][rows], episode.obs["force"][:n])
        np.testing.assert_array_equal(columns["observation.tactile"][rows], episode.obs["tactile"][:n])
        np.testing.assert_array_equal(columns["action"][rows], episode.command[1:])
        np.testing.assert_array_equal(columns["frame_index"][rows], np.arange(n))
        np.testing.assert_array_equal(columns["timestamp"][rows], (np.arange(n) / 10).astype(np.float32))
        assert (columns["episode_index"][rows] == index).all() and (columns["task_index"][rows] == 0).all()
        start += n
    np.testing.assert_array_equal(columns["index"], np.arange(start))


def test_episode_rows_locate_each_episodes_frames_and_carry_its_statistics(dataset):
    _, out, _, episodes = dataset
    table = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet")
    names = table.column_names
    video = f"videos/{VIDEO_KEY}"
    assert names[:11] == ["episode_index", "tasks", "length", "data/chunk_index", "data/file_index",
                          "dataset_from_index", "dataset_to_index", f"{video}/chunk_index", f"{video}/file_index",
                          f"{video}/from_timestamp", f"{video}/to_timestamp"]
    assert names[-2:] == ["meta/episodes/chunk_index", "meta/episodes/file_index"]
    stats_columns = {f"stats/{key}/{name}" for key in json.loads((out / "meta/info.json").read_text())["features"]
                     for name in ("min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99")}
    assert set(names[11:-2]) == stats_columns
    assert table.schema.field("tasks").type == pa.list_(pa.string())
    rows = table.to_pylist()
    start = 0
    for index, (row, episode) in enumerate(zip(rows, episodes)):
        n = episode.steps - 1
        assert row["episode_index"] == index and row["tasks"] == [TASK] and row["length"] == n
        assert (row["dataset_from_index"], row["dataset_to_index"]) == (start, start + n)
        assert (row["data/chunk_index"], row["data/file_index"], row[f"{video}/chunk_index"], row[f"{video}/file_index"]) \
            == (0, 0, 0, 0)
        assert row[f"{video}/from_timestamp"] == pytest.approx(start / 10)
        assert row[f"{video}/to_timestamp"] == pytest.approx((start + n) / 10)
        force = feature_stats(episode.obs["force"][:n])
        for name in ("min", "max", "mean", "std"):
            np.testing.assert_allclose(row[f"stats/observation.force/{name}"], force[name], rtol=1e-12)
        assert row["stats/action/count"] == [n] and row["stats/frame_index/max"] == [n - 1]
        assert np.array(row[f"stats/{VIDEO_KEY}/mean"]).shape == (3, 1, 1)
        start += n


def test_tasks_and_dataset_statistics(dataset):
    _, out, result, episodes = dataset
    tasks = pq.read_table(out / "meta/tasks.parquet")
    assert tasks.to_pylist() == [{"task_index": 0, "task": TASK}]
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]  # pandas reads it as the index
    assert "pot" in TASK and not any(e.meta.ingredient in TASK for e in episodes)
    stats = json.loads((out / "meta/stats.json").read_text())
    assert set(stats) == set(json.loads((out / "meta/info.json").read_text())["features"])
    actions = np.concatenate([e.command[1:] for e in episodes]).astype(np.float64)
    np.testing.assert_allclose(stats["action"]["mean"], actions.mean(axis=0), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(stats["action"]["std"], actions.std(axis=0), rtol=1e-6, atol=1e-9)
    np.testing.assert_array_equal(stats["action"]["min"], actions.min(axis=0))
    assert stats["action"]["count"] == [result.frames] and stats["index"]["max"] == [result.frames - 1]
    images = np.concatenate([e.obs["image"][: e.steps - 1] for e in episodes]).reshape(-1, 3) / 255.0
    np.testing.assert_allclose(np.array(stats[VIDEO_KEY]["mean"]).ravel(), images.mean(axis=0), rtol=1e-9)
    np.testing.assert_allclose(np.array(stats[VIDEO_KEY]["std"]).ravel(), images.std(axis=0), rtol=1e-9)
    sources = json.loads((out / "meta/toolsense_sources.json").read_text())["episodes"]
    assert [s["file"] for s in sources] == ["bread_1_rep0.h5", "rice_300_rep0.h5"]


def test_the_video_holds_every_frame_close_to_the_recorded_one(dataset):
    _, out, result, episodes = dataset
    frames = iio.imread(out / VIDEO, plugin="FFMPEG")
    meta = iio.immeta(out / VIDEO, plugin="FFMPEG")
    assert meta["fps"] == 10 and meta["size"] == (64, 48) and meta["codec"] == "h264"
    recorded = np.concatenate([e.obs["image"][: e.steps - 1] for e in episodes])
    assert frames.shape == recorded.shape == (result.frames, 48, 64, 3)
    error = np.abs(frames.astype(int) - recorded.astype(int))
    assert error.mean(axis=(1, 2, 3)).max() < 4.0  # lossy, but close in every frame
    assert np.median(error) <= 2


def test_a_second_export_replaces_the_first_and_small_files_roll_over(dataset, tmp_path):
    data, out, _, episodes = dataset
    rolled = tmp_path / "rolled"
    (rolled / "meta").mkdir(parents=True)
    (rolled / "meta" / "info.json").write_text("{}")  # an earlier export: replaced whole
    (rolled / "stale.txt").write_text("old")
    export_lerobot(data, rolled, LerobotExportSettings(data_files_size_in_mb=1e-6, video_files_size_in_mb=1e-6))
    assert not (rolled / "stale.txt").exists()
    assert (rolled / "data/chunk-000/file-001.parquet").is_file()
    assert (rolled / f"videos/{VIDEO_KEY}/chunk-000/file-001.mp4").is_file()
    rows = pq.read_table(rolled / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [(r["data/file_index"], r[f"videos/{VIDEO_KEY}/file_index"]) for r in rows] == [(0, 0), (1, 1)]
    assert [r[f"videos/{VIDEO_KEY}/from_timestamp"] for r in rows] == [0.0, 0.0]  # each file starts its own clock
    second = iio.imread(rolled / f"videos/{VIDEO_KEY}/chunk-000/file-001.mp4", plugin="FFMPEG")
    assert len(second) == episodes[1].steps - 1


def test_unreadable_datasets_and_occupied_output_folders_are_refused(dataset, tmp_path):
    data, _, _, _ = dataset
    with pytest.raises(DatasetError, match="not a dataset folder"):
        export_lerobot(tmp_path / "nowhere", tmp_path / "out")
    broken = tmp_path / "broken"
    broken.mkdir()
    for path in data.glob("*.h5"):
        (broken / path.name).write_bytes(path.read_bytes())
    with h5py.File(broken / "rice_300_rep0.h5", "a") as f:
        del f["obs/force"]
    with pytest.raises(DatasetError, match=r"rice_300_rep0.h5: field 'obs/force': missing"):
        export_lerobot(broken, tmp_path / "out")
    assert not (tmp_path / "out").exists()
    occupied = tmp_path / "occupied"
    occupied.mkdir()
    (occupied / "notes.txt").write_text("mine")
    with pytest.raises(LerobotExportError, match="not a LeRobot export"):
        export_lerobot(data, occupied)
    assert [p.name for p in occupied.iterdir()] == ["notes.txt"]

    runner = CliRunner()
    for args, words in (([str(broken), str(tmp_path / "cli")], "field 'obs/force': missing"),
                        ([str(tmp_path / "empty"), str(tmp_path / "cli")], "not a dataset folder"),
                        ([str(data), str(tmp_path / "cli"), "--format", "rlds"], "unknown format 'rlds'")):
        result = runner.invoke(app, ["dataset", "export", *args])
        assert result.exit_code == 2 and words in result.output and "Traceback" not in result.output
        assert len(result.output.strip().splitlines()) == 1
    done = runner.invoke(app, ["dataset", "export", str(data), str(tmp_path / "cli"), "--format", "lerobot"])
    assert done.exit_code == 0, done.output
    assert "2 episodes, 30 frames at 10 fps" in done.output and (tmp_path / "cli/meta/info.json").is_file()


def test_an_environment_observation_is_fed_under_the_exported_names(dataset):
    _, out, _, episodes = dataset
    features = json.loads((out / "meta/info.json").read_text())["features"]
    episode = episodes[0]
    t = 3
    fed = lerobot_observation({key: episode.obs[key][t] for key in ("image", "joints", "grip", "force", "tactile")})
    assert sorted(fed) == sorted(key for key in features if key.startswith("observation."))
    for key, value in fed.items():
        assert list(value.shape) == features[key]["shape"]
        assert value.dtype == (np.uint8 if features[key]["dtype"] == "video" else np.dtype(features[key]["dtype"]))
    row = pq.read_table(out / "data/chunk-000/file-000.parquet").slice(t, 1).to_pylist()[0]
    np.testing.assert_array_equal(fed["observation.state"], np.array(row["observation.state"], np.float32))
    np.testing.assert_array_equal(fed["observation.force"], np.array(row["observation.force"], np.float32))
