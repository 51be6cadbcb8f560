"""Export a dataset folder in LeRobot's dataset format v3.0, so LeRobot's policies train on it.

The layout, column types and ``meta/info.json`` follow LeRobot's own writer (``lerobot.datasets``,
``CODEBASE_VERSION = "v3.0"``, as lerobot 0.4.4 writes and reads it; see docs/dataset.md)::

    meta/info.json                                   schema, fps, totals, path templates
    meta/stats.json                                  per-feature statistics (normalisation)
    meta/tasks.parquet                               task string (index "task") -> task_index
    meta/episodes/chunk-000/file-000.parquet         one row per episode: length, where its rows
                                                     and frames are, its own statistics
    data/chunk-000/file-000.parquet                  one row per frame, one row group per episode
    videos/observation.images.head/chunk-000/file-000.mp4   every episode's frames, one after another

Frame t of an exported episode holds what the robot sensed after step t and the command it was
sent at step t + 1: LeRobot pairs each observation with the action taken after it, while an HDF5
row holds the command and what was sensed after it. An episode of T steps gives T - 1 frames.
``action`` is the demonstrator's command (``/action/command``): the label, also for a recovery
demonstration, whose perturbed commands are not exported. One task string serves every episode:
naming the ingredient would give away what active perception has to find out.

LeRobot itself is not needed: pyarrow writes the tables, imageio-ffmpeg's ffmpeg the video.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_folder
from ..errors import ToolsenseError
from .episodes import Episode, list_episodes, read_episode

CODEBASE_VERSION = "v3.0"
TASK = "serve the ingredient from the pot into the bowl"
VIDEO_KEY = "observation.images.head"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
TASKS_PATH = "meta/tasks.parquet"
SOURCES_PATH = "meta/toolsense_sources.json"
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)

JOINT_NAMES = (*(f"joint{i}" for i in range(1, 7)), "gripper_opening")
STATE_NAMES = (*JOINT_NAMES, "grip_force")  # the 7 measured joints and the grip strength in force
ACTION_NAMES = STATE_NAMES  # the 6 joint targets, the opening and the grip strength commanded
FORCE_NAMES = ("force_x", "force_y", "force_z", "torque_x", "torque_y", "torque_z")
TACTILE_NAMES = ("left_upper", "left_lower", "right_upper", "right_lower")
LOWDIM_FEATURES = {
    "observation.state": STATE_NAMES,
    "observation.force": FORCE_NAMES,
    "observation.tactile": TACTILE_NAMES,
    "action": ACTION_NAMES,
}
INDEX_FEATURES = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64", "index": "int64",
                  "task_index": "int64"}  # LeRobot's DEFAULT_FEATURES, in its order


class LerobotExportError(ToolsenseError, ValueError):
    """A dataset that cannot be exported as it is, or an output folder that must not be replaced."""


@dataclass(frozen=True)
class LerobotExportSettings:
    """What LeRobot's info.json records about file sizes, and how the video is encoded.

    The sizes are LeRobot's defaults: a data file or video file is closed and the next one begun
    once it reaches them, ``chunks_size`` files to a chunk folder. H.264 (one of the codecs LeRobot
    decodes) at a low CRF keeps the small frames close to the recorded ones; a key frame every
    ``gop`` frames, as LeRobot encodes, keeps random access to any frame cheap.
    """

    task: str = TASK
    robot_type: str = "toolsense_nextage"
    chunks_size: int = 1000
    data_files_size_in_mb: float = 100
    video_files_size_in_mb: float = 200
    crf: int = 18
    gop: int = 2


@dataclass(frozen=True)
class LerobotExport:
    """Where the export went and what it holds (the episodes in the order of ``sources``)."""

    root: Path
    episodes: int
    frames: int
    fps: int
    sources: tuple[str, ...]


def lerobot_features(height: int, width: int, fps: int) -> dict[str, dict[str, Any]]:
    """info.json's ``features``: each column's dtype, shape and per-dimension names, as LeRobot declares them."""
    features: dict[str, dict[str, Any]] = {
        key: {"dtype": "float32", "shape": [len(names)], "names": list(names)} for key, names in LOWDIM_FEATURES.items()
    }
    features[VIDEO_KEY] = {
        "dtype": "video",
        "shape": [height, width, 3],
        "names": ["height", "width", "channels"],
        "info": {
            "video.height": height, "video.width": width, "video.codec": "h264", "video.pix_fmt": "yuv420p",
            "video.is_depth_map": False, "video.fps": fps, "video.channels": 3, "has_audio": False,
        },
    }
    for key, dtype in INDEX_FEATURES.items():
        features[key] = {"dtype": dtype, "shape": [1], "names": None}
    return features


def _hf_features() -> dict[str, Any]:
    """The Hugging Face ``datasets`` schema LeRobot's writer stores with each data file (datasets 4's names)."""
    out: dict[str, Any] = {}
    for key, names in LOWDIM_FEATURES.items():
        out[key] = {"feature": {"dtype": "float32", "_type": "Value"}, "length": len(names), "_type": "List"}
    for key, dtype in INDEX_FEATURES.items():
        out[key] = {"dtype": dtype, "_type": "Value"}
    return {"info": {"features": out}}


def episode_frames(episode: Episode) -> dict[str, np.ndarray]:
    """One episode's LeRobot columns (without the index columns): observation t beside command t + 1."""
    frames = episode.steps - 1
    obs = episode.obs
    return {
        "observation.state": np.concatenate([obs["joints"], obs["grip"]], axis=1)[:frames].astype(np.float32),
        "observation.force": obs["force"][:frames].astype(np.float32),
        "observation.tactile": obs["tactile"][:frames].astype(np.float32),
        "action": episode.command[1:].astype(np.float32),
    }


def lerobot_observation(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """An observation of ``toolsense/Kitchen-v0`` under the exported feature names, as a LeRobot
    policy trained on an export is fed (``lerobot.utils.control_utils.predict_action`` takes it)."""
    return {
        "observation.state": np.concatenate([obs["joints"], obs["grip"]]).astype(np.float32),
        "observation.force": np.asarray(obs["force"], dtype=np.float32),
        "observation.tactile": np.asarray(obs["tactile"], dtype=np.float32),
        VIDEO_KEY: np.asarray(obs["image"], dtype=np.uint8),
    }


def quantiles(flat: np.ndarray) -> list[np.ndarray]:
    """Each column's QUANTILES as LeRobot's ``RunningQuantileStats`` estimates them from one batch:
    a 5000-bin histogram over the column's range, interpolated within the bin."""
    bins = 5000
    count = len(flat)
    out = np.empty((len(QUANTILES), flat.shape[1]))
    for column in range(flat.shape[1]):
        values = flat[:, column]
        edges = np.linspace(values.min() - 1e-10, values.max() + 1e-10, bins + 1)
        cumulative = np.cumsum(np.histogram(values, bins=edges)[0])
        for row, q in enumerate(QUANTILES):
            target = q * count
            i = int(np.searchsorted(cumulative, target))
            if i == 0:
                out[row, column] = edges[0]
            elif i >= len(cumulative):
                out[row, column] = edges[-1]
            else:
                before = cumulative[i - 1]
                inside = cumulative[i] - before
                out[row, column] = edges[i] if inside == 0 else \
                    edges[i] + (target - before) / inside * (edges[i + 1] - edges[i])
    return list(out)


def _stats(flat: np.ndarray, count: int) -> dict[str, np.ndarray]:
    """LeRobot's statistics of (samples, columns) values: with fewer than 2 samples the quantiles are the mean."""
    stats = {"min": flat.min(axis=0), "max": flat.max(axis=0), "mean": flat.mean(axis=0), "std": flat.std(axis=0),
             "count": np.array([count])}
    estimates = quantiles(flat) if len(flat) >= 2 else [stats["mean"].copy() for _ in QUANTILES]
    stats.update(zip(_quantile_keys(), estimates))
    return stats


def feature_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """min, max, mean, std, count and quantiles over the first axis, as LeRobot's ``get_feature_stats``
    keeps them for a column (a 1-D column keeps a length-1 axis)."""
    array = np.asarray(values, dtype=np.float64)
    return _stats(array.reshape(len(array), -1), len(array))


def sample_indices(length: int) -> np.ndarray:
    """The frames LeRobot samples for image statistics (``compute_stats.sample_indices``): all of a
    short episode, about length ** 0.75 (at least 100) of a longer one, evenly spaced."""
    count = length if length < 100 else max(100, min(int(length ** 0.75), 10_000))
    return np.round(np.linspace(0, length - 1, count)).astype(int)


def image_stats(frames: np.ndarray) -> dict[str, np.ndarray]:
    """Per-channel statistics of sampled frames in [0, 1], shaped (3, 1, 1) as LeRobot's are."""
    chosen = frames[sample_indices(len(frames))]
    stats = _stats(chosen.reshape(-1, 3).astype(np.float64), len(chosen))
    return {key: value if key == "count" else value.reshape(3, 1, 1) / 255.0 for key, value in stats.items()}


def _quantile_keys() -> tuple[str, ...]:
    return tuple(f"q{round(q * 100):02d}" for q in QUANTILES)


def aggregate_stats(episodes: list[dict[str, dict[str, np.ndarray]]]) -> dict[str, dict[str, np.ndarray]]:
    """The dataset's statistics from its episodes', as LeRobot's ``aggregate_stats`` combines them:
    count-weighted mean and pooled variance, extreme min and max, count-weighted mean quantiles."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for key in episodes[0]:
        parts = [stats[key] for stats in episodes]
        counts = np.stack([p["count"] for p in parts]).astype(np.float64)
        means = np.stack([p["mean"] for p in parts])
        weights = counts.reshape(-1, *([1] * (means.ndim - 1)))
        total = counts.sum()
        mean = (means * weights).sum(axis=0) / total
        variance = ((np.stack([p["std"] for p in parts]) ** 2 + (means - mean) ** 2) * weights).sum(axis=0) / total
        combined = {
            "min": np.min(np.stack([p["min"] for p in parts]), axis=0),
            "max": np.max(np.stack([p["max"] for p in parts]), axis=0),
            "mean": mean, "std": np.sqrt(variance), "count": np.array([int(total)]),
        }
        for name in _quantile_keys():
            combined[name] = (np.stack([p[name] for p in parts]) * weights).sum(axis=0) / total
        out[key] = combined
    return out


def _plain(stats: dict[str, dict[str, np.ndarray]]) -> dict[str, dict[str, list]]:
    return {key: {name: value.tolist() for name, value in values.items()} for key, values in stats.items()}


class _Rolling:
    """A run of files under one path template: the next file begins once the current one reaches
    its size limit, ``chunks_size`` files to a chunk (LeRobot's ``update_chunk_file_indices``)."""

    def __init__(self, chunks_size: int, limit_mb: float) -> None:
        self.chunks_size = chunks_size
        self.limit_mb = limit_mb
        self.chunk = 0
        self.file = 0

    def full(self, path: Path) -> bool:
        return path.exists() and path.stat().st_size / 1024 ** 2 >= self.limit_mb

    def advance(self) -> None:
        if self.file == self.chunks_size - 1:
            self.chunk, self.file = self.chunk + 1, 0
        else:
            self.file += 1


class _VideoFile:
    """One growing mp4 of the head camera, written by imageio-ffmpeg's bundled ffmpeg."""

    def __init__(self, path: Path, height: int, width: int, fps: int, settings: LerobotExportSettings) -> None:
        import imageio_ffmpeg

        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.frames = 0
        self._writer = imageio_ffmpeg.write_frames(
            str(path), (width, height), pix_fmt_in="rgb24", pix_fmt_out="yuv420p", fps=fps, quality=None,
            codec="libx264", macro_block_size=1, ffmpeg_log_level="error",
            output_params=["-crf", str(settings.crf), "-g", str(settings.gop), "-bf", "0"])
        self._writer.send(None)

    def append(self, frames: np.ndarray) -> None:
        for frame in frames:
            self._writer.send(np.ascontiguousarray(frame))
        self.frames += len(frames)

    def close(self) -> None:
        self._writer.close()


def _check_out(out: Path) -> None:
    """Refuse to replace anything but an earlier export (or an empty folder)."""
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise LerobotExportError(f"{out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / "meta" / "info.json").is_file():
        raise LerobotExportError(f"{out}: not empty and not a LeRobot export; choose another output folder")


def _episode_shape(episode: Episode, where: str) -> tuple[int, int, int]:
    """(height, width, fps) of an episode, refusing what LeRobot's video cannot hold."""
    _, height, width, _ = episode.obs["image"].shape
    if height % 2 or width % 2:
        raise LerobotExportError(f"{where}: field 'obs/image': {height}x{width} frames, the video needs even sides")
    hz = episode.meta.world_config.get("control_hz", 10)
    if isinstance(hz, bool) or not isinstance(hz, (int, float)) or not float(hz).is_integer() or hz < 1:
        raise LerobotExportError(f"{where}: field 'meta.world_config.control_hz': expected a whole number of "
                                 f"steps per second, got {hz!r}")
    if episode.steps < 2:
        raise LerobotExportError(f"{where}: one step, no observation followed by a command")
    return height, width, int(hz)


def export_lerobot(folder: str | Path, out: str | Path,
                   settings: LerobotExportSettings = LerobotExportSettings()) -> LerobotExport:
    """Write every episode of ``folder`` as one LeRobot v3.0 dataset in ``out`` (replaced whole, atomically).

    Any unreadable episode stops the export with its one-line DatasetError: a dataset with an
    episode silently missing would train a different policy.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder, out = Path(folder), Path(out)
    paths = list_episodes(folder)
    if not paths:
        raise LerobotExportError(f"{folder}: no episodes to export")
    _check_out(out)
    schema_metadata = {b"huggingface": json.dumps(_hf_features()).encode()}
    data_files = _Rolling(settings.chunks_size, settings.data_files_size_in_mb)
    video_files = _Rolling(settings.chunks_size, settings.video_files_size_in_mb)
    shape: tuple[int, int, int] | None = None
    rows: list[dict[str, Any]] = []
    episode_stats: list[dict[str, dict[str, np.ndarray]]] = []
    sources: list[dict[str, Any]] = []
    total = 0
    with atomic_folder(out) as root:
        data_writer: Any = None
        data_path: Path | None = None
        video: _VideoFile | None = None
        try:
            for index, path in enumerate(paths):
                episode = read_episode(path)
                here = _episode_shape(episode, str(path))
                if shape is None:
                    shape = here
                elif here != shape:
                    raise LerobotExportError(f"{path}: {here[0]}x{here[1]} frames at {here[2]} Hz, the episodes "
                                             f"before it have {shape[0]}x{shape[1]} at {shape[2]} Hz")
                height, width, fps = shape
                columns = episode_frames(episode)
                length = len(columns["action"])
                frame_index = np.arange(length, dtype=np.int64)
                indices = {
                    "timestamp": (frame_index / fps).astype(np.float32),
                    "frame_index": frame_index,
                    "episode_index": np.full(length, index, dtype=np.int64),
                    "index": np.arange(total, total + length, dtype=np.int64),
                    "task_index": np.zeros(length, dtype=np.int64),
                }

                if data_writer is not None and data_files.full(data_path):
                    data_writer.close()
                    data_writer = None
                    data_files.advance()
                if data_writer is None:
                    data_path = root / DATA_PATH.format(chunk_index=data_files.chunk, file_index=data_files.file)
                    data_path.parent.mkdir(parents=True, exist_ok=True)
                arrays = [pa.FixedSizeListArray.from_arrays(pa.array(columns[key].reshape(-1)), len(names))
                          for key, names in LOWDIM_FEATURES.items()]
                arrays += [pa.array(indices[key]) for key in INDEX_FEATURES]
                table = pa.Table.from_arrays(arrays, names=[*LOWDIM_FEATURES, *INDEX_FEATURES]) \
                    .replace_schema_metadata(schema_metadata)
                if data_writer is None:
                    data_writer = pq.ParquetWriter(data_path, table.schema, compression="snappy", use_dictionary=True)
                data_writer.write_table(table, row_group_size=length)  # one row group per episode

                if video is not None and video_files.full(video.path):
                    video.close()
                    video = None
                    video_files.advance()
                if video is None:
                    video = _VideoFile(root / VIDEO_PATH.format(video_key=VIDEO_KEY, chunk_index=video_files.chunk,
                                                                file_index=video_files.file), height, width, fps, settings)
                start_frame = video.frames
                images = episode.obs["image"][:length]
                video.append(images)

                stats = {key: feature_stats(value) for key, value in columns.items()}
                stats[VIDEO_KEY] = image_stats(images)
                stats.update({key: feature_stats(value) for key, value in indices.items()})
                stats = {key: stats[key] for key in lerobot_features(height, width, fps)}  # LeRobot's order
                episode_stats.append(stats)
                row: dict[str, Any] = {
                    "episode_index": index, "tasks": [settings.task], "length": length,
                    "data/chunk_index": data_files.chunk, "data/file_index": data_files.file,
                    "dataset_from_index": total, "dataset_to_index": total + length,
                    f"videos/{VIDEO_KEY}/chunk_index": video_files.chunk,
                    f"videos/{VIDEO_KEY}/file_index": video_files.file,
                    f"videos/{VIDEO_KEY}/from_timestamp": start_frame / fps,
                    f"videos/{VIDEO_KEY}/to_timestamp": (start_frame + length) / fps,
                }
                for key, values in stats.items():
                    for name, value in values.items():
                        row[f"stats/{key}/{name}"] = value.tolist()
                row["meta/episodes/chunk_index"] = 0
                row["meta/episodes/file_index"] = 0
                rows.append(row)
                meta = episode.meta
                sources.append({"episode_index": index, "file": path.name, "ingredient": meta.ingredient,
                                "amount": meta.amount, "unit": meta.unit, "seed": meta.seed,
                                "success": meta.success, "steps": episode.steps})
                total += length
        finally:
            if data_writer is not None:
                data_writer.close()
            if video is not None:
                video.close()

        assert shape is not None
        height, width, fps = shape
        table = pa.Table.from_pydict({key: [row[key] for row in rows] for key in rows[0]})
        episodes_path = root / EPISODES_PATH.format(chunk_index=0, file_index=0)
        episodes_path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, episodes_path, compression="snappy")
        _write_tasks(root / TASKS_PATH, [settings.task])
        info = {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": settings.robot_type,
            "total_episodes": len(rows),
            "total_frames": total,
            "total_tasks": 1,
            "chunks_size": settings.chunks_size,
            "data_files_size_in_mb": settings.data_files_size_in_mb,
            "video_files_size_in_mb": settings.video_files_size_in_mb,
            "fps": fps,
            "splits": {"train": f"0:{len(rows)}"},
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH,
            "features": lerobot_features(height, width, fps),
        }
        _write_json(root / "meta" / "info.json", info)
        _write_json(root / "meta" / "stats.json", _plain(aggregate_stats(episode_stats)))
        _write_json(root / SOURCES_PATH, {
            "source": str(folder),
            "frames": "frame t: what was sensed after step t, action: the command of step t + 1",
            "episodes": sources,
        })
    return LerobotExport(out, len(rows), total, fps, tuple(str(p) for p in paths))


def _write_json(path: Path, value: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(value, indent=4, ensure_ascii=False) + "\n")


def _write_tasks(path: Path, tasks: list[str]) -> None:
    """tasks.parquet as pandas writes LeRobot's table: the task strings are the index (named
    "task"), ``task_index`` the one column; the pandas metadata restores the index on reading."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    pandas = {
        "index_columns": ["task"],
        "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object",
                            "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
             "metadata": None},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), "task": pa.array(tasks, pa.string())})
    table = table.replace_schema_metadata({b"pandas": json.dumps(pandas).encode()})
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path)
