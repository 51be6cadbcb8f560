"""Episodes on disk: one HDF5 file per demonstration, validated on load.

Layout of ``<name>.h5`` (``FORMAT_VERSION`` 1; see docs/dataset.md):

    /obs/image       uint8   (T, H, W, 3)  head camera, gzip, one chunk per frame
    /obs/joints      float32 (T, 7)        6 arm angles (rad) + gripper opening (m)
    /obs/grip        float32 (T, 1)        grip strength (N)
    /obs/force       float32 (T, 6)        wrist force (N) / torque (N m), 40 Hz mean of 4
    /obs/tactile     float32 (T, 4)        finger-pad touch points (N), 40 Hz mean of 4
    /action/command  float32 (T, 8)        the demonstrator's command at each step
    /sim/qpos        float32 (T, nq)       simulator positions after each step (re-rendering)
    /sim/state_reset float64 (n,)          full MuJoCo state after reset (replay the stirring)
    /sim/state_motion float64 (n,)         full state after the gap (replay the motion part)
    /sim/command_motion float64 (8,)       the command in force after the gap (the ramp's start)
    attrs: format_version, meta (JSON: ingredient entry, amount, seed, preset, world config,
           demonstrator choices, stage record, attempts)

T = stir_steps + motion_steps (142 + 292 in the paper). Observation row t is what the robot
sensed after command row t was executed. Files are written to a temporary name in the same
folder and renamed, so a half-written episode never has the final name.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from ..atomic import atomic_path

FORMAT_VERSION = 1
LOWDIM = {"joints": 7, "grip": 1, "force": 6, "tactile": 4}
MODALITIES = ("image", *LOWDIM)


class DatasetError(ValueError):
    """A malformed episode file or dataset folder; the message names the file and the field."""


@dataclass
class EpisodeMeta:
    ingredient: str
    kind: str
    amount: float
    unit: str
    seed: int
    repetition: int
    stir_steps: int
    motion_steps: int
    preset: str = ""
    attempts: int = 1
    success: bool = False
    ingredient_entry: dict[str, Any] = field(default_factory=dict)
    world_config: dict[str, Any] = field(default_factory=dict)
    demonstrator: dict[str, Any] = field(default_factory=dict)
    stages: dict[str, Any] = field(default_factory=dict)
    format_version: int = FORMAT_VERSION

    @property
    def steps(self) -> int:
        return self.stir_steps + self.motion_steps


@dataclass
class Episode:
    """One recorded demonstration: per-step observations, commands and simulator positions."""

    meta: EpisodeMeta
    obs: dict[str, np.ndarray]
    command: np.ndarray
    qpos: np.ndarray | None = None
    state_reset: np.ndarray | None = None
    state_motion: np.ndarray | None = None
    command_motion: np.ndarray | None = None

    @property
    def steps(self) -> int:
        return int(self.command.shape[0])


def episode_name(ingredient: str, amount: float, repetition: int) -> str:
    return f"{ingredient.replace(' ', '_')}_{amount:g}_rep{repetition}"


def write_episode(path: str | Path, episode: Episode) -> Path:
    """Validate, then write atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    _validate(episode, str(path))
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["meta"] = json.dumps(asdict(episode.meta), sort_keys=True)
        obs = f.create_group("obs")
        image = episode.obs["image"]
        obs.create_dataset("image", data=image, dtype=np.uint8, compression="gzip", compression_opts=4,
                           chunks=(1, *image.shape[1:]))
        for key in LOWDIM:
            obs.create_dataset(key, data=episode.obs[key].astype(np.float32))
        f.create_group("action").create_dataset("command", data=episode.command.astype(np.float32))
        sim = f.create_group("sim")
        if episode.qpos is not None:
            sim.create_dataset("qpos", data=episode.qpos.astype(np.float32), compression="gzip", compression_opts=4)
        for key in ("state_reset", "state_motion", "command_motion"):
            value = getattr(episode, key)
            if value is not None:
                sim.create_dataset(key, data=np.asarray(value, dtype=np.float64))
    return path


def _validate(episode: Episode, where: str) -> None:
    meta = episode.meta
    steps = meta.steps
    if episode.command.shape != (steps, 8):
        raise DatasetError(f"{where}: field 'action/command': expected shape ({steps}, 8), got {episode.command.shape}")
    if not np.all(np.isfinite(episode.command)):
        raise DatasetError(f"{where}: field 'action/command': contains NaN or inf")
    for key in MODALITIES:
        if key not in episode.obs:
            raise DatasetError(f"{where}: field 'obs/{key}': missing")
        value = episode.obs[key]
        if key == "image":
            if value.dtype != np.uint8 or value.ndim != 4 or value.shape[0] != steps or value.shape[-1] != 3:
                raise DatasetError(f"{where}: field 'obs/image': expected uint8 ({steps}, H, W, 3), got {value.dtype} {value.shape}")
        else:
            if value.shape != (steps, LOWDIM[key]):
                raise DatasetError(f"{where}: field 'obs/{key}': expected shape ({steps}, {LOWDIM[key]}), got {value.shape}")
            if not np.issubdtype(value.dtype, np.floating):
                raise DatasetError(f"{where}: field 'obs/{key}': expected floats, got {value.dtype}")
            if not np.all(np.isfinite(value)):
                raise DatasetError(f"{where}: field 'obs/{key}': contains NaN or inf")
    if episode.qpos is not None and (episode.qpos.ndim != 2 or episode.qpos.shape[0] != steps):
        raise DatasetError(f"{where}: field 'sim/qpos': expected ({steps}, nq), got {episode.qpos.shape}")


def _meta_from(raw: Any, where: str) -> EpisodeMeta:
    try:
        values = json.loads(raw)
    except (TypeError, ValueError) as error:
        raise DatasetError(f"{where}: field 'meta': not valid JSON ({error})") from None
    if not isinstance(values, dict):
        raise DatasetError(f"{where}: field 'meta': expected a JSON object")
    known = {f for f in EpisodeMeta.__dataclass_fields__}
    for name in ("ingredient", "kind", "amount", "unit", "seed", "repetition", "stir_steps", "motion_steps"):
        if name not in values:
            raise DatasetError(f"{where}: field 'meta.{name}': missing")
    unknown = set(values) - known
    if unknown:
        raise DatasetError(f"{where}: field 'meta.{sorted(unknown)[0]}': unknown")
    for name in ("seed", "repetition", "stir_steps", "motion_steps"):
        if not isinstance(values[name], int) or isinstance(values[name], bool) or values[name] < 0:
            raise DatasetError(f"{where}: field 'meta.{name}': expected a non-negative integer, got {values[name]!r}")
    if not isinstance(values["amount"], (int, float)) or not math.isfinite(values["amount"]) or values["amount"] <= 0:
        raise DatasetError(f"{where}: field 'meta.amount': expected a positive number, got {values['amount']!r}")
    return EpisodeMeta(**values)


def read_episode(path: str | Path, *, images: bool = True) -> Episode:
    """Load and validate one episode; any problem is a one-line DatasetError naming file and field."""
    path = Path(path)
    where = str(path)
    try:
        handle = h5py.File(path, "r")
    except (OSError, ValueError) as error:
        raise DatasetError(f"{where}: not a readable HDF5 episode ({error.__class__.__name__}: {str(error).splitlines()[0]})") from None
    with handle as f:
        version = f.attrs.get("format_version")
        if version is None:
            raise DatasetError(f"{where}: field 'format_version': missing")
        if int(version) != FORMAT_VERSION:
            raise DatasetError(f"{where}: field 'format_version': {int(version)} is not supported (expected {FORMAT_VERSION})")
        meta = _meta_from(f.attrs.get("meta"), where)

        def dataset(name: str) -> np.ndarray:
            if name not in f or not isinstance(f[name], h5py.Dataset):
                raise DatasetError(f"{where}: field '{name}': missing")
            try:
                return f[name][()]
            except (OSError, ValueError) as error:
                raise DatasetError(f"{where}: field '{name}': unreadable ({str(error).splitlines()[0]})") from None

        obs = {key: dataset(f"obs/{key}") for key in LOWDIM}
        if images:
            obs["image"] = dataset("obs/image")
        else:
            shape = f["obs/image"].shape if "obs/image" in f else None
            if shape is None:
                raise DatasetError(f"{where}: field 'obs/image': missing")
            obs["image"] = np.zeros((meta.steps, 1, 1, 3), np.uint8)  # placeholder of the right length
        command = dataset("action/command")
        qpos = dataset("sim/qpos") if "sim/qpos" in f else None
        state_reset = dataset("sim/state_reset") if "sim/state_reset" in f else None
        state_motion = dataset("sim/state_motion") if "sim/state_motion" in f else None
        command_motion = dataset("sim/command_motion") if "sim/command_motion" in f else None
    episode = Episode(meta, obs, command, qpos, state_reset, state_motion, command_motion)
    _validate(episode, where)
    return episode


def list_episodes(folder: str | Path) -> list[Path]:
    """Finished episode files in a dataset folder (hidden temporary files are never listed)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DatasetError(f"{folder}: not a dataset folder")
    return sorted(p for p in folder.glob("*.h5") if not p.name.startswith("."))
