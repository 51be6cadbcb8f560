"""Episodes on disk: one HDF5 file per demonstration, validated on load.

Layout of ``<name>.h5`` (``FORMAT_VERSION`` 1; see docs/dataset.md):

    /obs/image       uint8   (T, H, W, 3)  head camera, gzip, one chunk per frame
    /obs/joints      float32 (T, 7)        6 arm angles (rad) + gripper opening (m)
    /obs/grip        float32 (T, 1)        grip strength (N)
    /obs/force       float32 (T, 6)        wrist force (N) / torque (N m), 40 Hz mean of 4
    /obs/tactile     float32 (T, 4)        finger-pad touch points (N), 40 Hz mean of 4
    /action/command  float32 (T, 8)        the demonstrator's command at each step
    /action/executed float32 (T, 8)        optional: the command sent, where a perturbation was
                                           added to the demonstrator's (recovery demonstrations)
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
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from ..atomic import atomic_path, finished_files
from ..errors import ToolsenseError
from ..messages import finite_number, first_line, shown, shown_name

FORMAT_VERSION = 1
LOWDIM = {"joints": 7, "grip": 1, "force": 6, "tactile": 4}
MODALITIES = ("image", *LOWDIM)


class DatasetError(ToolsenseError, ValueError):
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
    # the commands sent, where they differ from the demonstrator's own (``command``): a recovery
    # demonstration executes the demonstrator's correction plus a perturbation it must answer
    executed: np.ndarray | None = None

    @property
    def steps(self) -> int:
        return int(self.command.shape[0])

    @property
    def sent(self) -> np.ndarray:
        """(T, 8) the commands the robot executed (what a replay steps with)."""
        return self.command if self.executed is None else self.executed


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
        action = f.create_group("action")
        action.create_dataset("command", data=episode.command.astype(np.float32))
        if episode.executed is not None:
            action.create_dataset("executed", data=episode.executed.astype(np.float32))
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
    if episode.executed is not None and (episode.executed.shape != (steps, 8) or not np.all(np.isfinite(episode.executed))):
        raise DatasetError(f"{where}: field 'action/executed': expected ({steps}, 8) finite numbers, got "
                           f"shape {episode.executed.shape}")
    for key in MODALITIES:
        if key not in episode.obs:
            raise DatasetError(f"{where}: field 'obs/{key}': missing")
        value = episode.obs[key]
        if key == "image":
            if value.dtype != np.uint8 or value.ndim != 4 or value.shape[0] != steps or value.shape[-1] != 3 \
                    or min(value.shape[1:3]) < 1:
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
    for key in ("qpos", "state_reset", "state_motion", "command_motion"):
        value = getattr(episode, key)
        if value is not None and not np.all(np.isfinite(value)):
            raise DatasetError(f"{where}: field 'sim/{key}': contains NaN or inf")
    if episode.command_motion is not None and np.shape(episode.command_motion) != (8,):
        raise DatasetError(f"{where}: field 'sim/command_motion': expected shape (8,), got {np.shape(episode.command_motion)}")


MAX_STEPS = 100_000
"""Longest episode a file may declare (almost 3 hours at 10 Hz; the paper's has 434 steps)."""
MAX_IMAGE_SIDE = 4096
_TEXT_FIELDS = ("ingredient", "kind", "unit", "preset")
_COUNT_FIELDS = ("seed", "repetition", "stir_steps", "motion_steps", "attempts", "format_version")
_TABLE_FIELDS = ("ingredient_entry", "world_config", "demonstrator", "stages")


def _meta_from(raw: Any, where: str) -> EpisodeMeta:
    """The ``meta`` attribute as an EpisodeMeta, every field of the right type (a file may hold anything)."""
    try:
        values = json.loads(raw)
    except (TypeError, ValueError) as error:
        raise DatasetError(f"{where}: field 'meta': not valid JSON ({first_line(error)})") from None
    except RecursionError:
        raise DatasetError(f"{where}: field 'meta': not valid JSON (nested too deeply)") from None
    if not isinstance(values, dict):
        raise DatasetError(f"{where}: field 'meta': expected a JSON object")

    def fail(name: str, problem: str) -> DatasetError:
        return DatasetError(f"{where}: field 'meta.{name}': {problem}, got {shown(values[name])}")

    for name in ("ingredient", "kind", "amount", "unit", "seed", "repetition", "stir_steps", "motion_steps"):
        if name not in values:
            raise DatasetError(f"{where}: field 'meta.{name}': missing")
    unknown = sorted(shown_name(name) for name in values if name not in EpisodeMeta.__dataclass_fields__)
    if unknown:
        raise DatasetError(f"{where}: field 'meta.{unknown[0]}': unknown")
    for name in _COUNT_FIELDS:
        value = values.get(name, 0)
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise fail(name, "expected a non-negative integer")
    for name in ("stir_steps", "motion_steps"):
        if not 1 <= values[name] <= MAX_STEPS:
            raise fail(name, f"expected 1 to {MAX_STEPS} steps")
    for name in _TEXT_FIELDS:
        if not isinstance(values.get(name, ""), str):
            raise fail(name, "expected a string")
    if not values["ingredient"]:
        raise fail("ingredient", "expected a name")
    for name in _TABLE_FIELDS:
        if not isinstance(values.get(name, {}), dict):
            raise fail(name, "expected a JSON object")
    if not isinstance(values.get("success", False), bool):
        raise fail("success", "expected true or false")
    amount = finite_number(values["amount"])
    if amount is None or amount <= 0:
        raise fail("amount", "expected a positive number")
    return EpisodeMeta(**values)


def _format_version(attrs: h5py.AttributeManager, where: str) -> None:
    """Refuse anything but the integer FORMAT_VERSION (h5py hands back numpy scalars or arrays)."""
    version = attrs.get("format_version")
    if version is None:
        raise DatasetError(f"{where}: field 'format_version': missing")
    if isinstance(version, np.ndarray) and version.shape == ():
        version = version[()]
    if isinstance(version, np.generic):
        version = version.item()
    if not isinstance(version, int) or isinstance(version, bool):
        raise DatasetError(f"{where}: field 'format_version': expected an integer, got {shown(version)}")
    if version != FORMAT_VERSION:
        raise DatasetError(f"{where}: field 'format_version': {shown(version)} is not supported (expected {FORMAT_VERSION})")


def _layout(steps: int) -> dict[str, tuple[int | None, ...]]:
    """Every dataset's expected shape (None: any positive size); ``sim/`` ones and
    ``action/executed`` are optional."""
    return {
        "obs/image": (steps, None, None, 3),
        **{f"obs/{key}": (steps, size) for key, size in LOWDIM.items()},
        "action/command": (steps, 8),
        "action/executed": (steps, 8),
        "sim/qpos": (steps, None),
        "sim/state_reset": (None,),
        "sim/state_motion": (None,),
        "sim/command_motion": (8,),
    }


def _dataset_node(f: h5py.File, name: str, shape: tuple[int | None, ...], where: str) -> h5py.Dataset | None:
    """The dataset ``name`` with its declared shape checked before anything is read, or None if absent.

    Links (which could point into other files) and virtual datasets are refused: an episode is one
    self-contained file.
    """
    group = name.split("/")[0]
    for part in (group, name):
        link = f.get(part, getlink=True)
        if link is None:
            return None
        if not isinstance(link, h5py.HardLink):
            raise DatasetError(f"{where}: field '{part}': is a link, expected data stored in the file")
        if part == group and not isinstance(f[group], h5py.Group):
            raise DatasetError(f"{where}: field '{group}': expected a group")
    node = f[name]
    if not isinstance(node, h5py.Dataset):
        raise DatasetError(f"{where}: field '{name}': expected a dataset, got a group")
    if node.is_virtual:
        raise DatasetError(f"{where}: field '{name}': a virtual dataset, expected data stored in the file")
    declared = node.shape
    fits = declared is not None and len(declared) == len(shape) and all(
        size == want if want is not None else 1 <= size for size, want in zip(declared, shape))
    if fits and name == "obs/image":
        fits = max(declared[1:3]) <= MAX_IMAGE_SIDE
    if not fits:
        wanted = ", ".join("n" if want is None else str(want) for want in shape)
        raise DatasetError(f"{where}: field '{name}': expected shape ({wanted}), got {declared}")
    kind = node.dtype.kind
    if name == "obs/image" and node.dtype != np.uint8:
        raise DatasetError(f"{where}: field '{name}': expected uint8, got {node.dtype}")
    if name != "obs/image" and kind != "f":
        raise DatasetError(f"{where}: field '{name}': expected floats, got {node.dtype}")
    return node


def _read_open(f: h5py.File, where: str, images: bool) -> Episode:
    _format_version(f.attrs, where)
    meta = _meta_from(f.attrs.get("meta"), where)
    arrays: dict[str, np.ndarray | None] = {}
    for name, shape in _layout(meta.steps).items():
        node = _dataset_node(f, name, shape, where)
        if node is None and not name.startswith("sim/") and name != "action/executed":
            raise DatasetError(f"{where}: field '{name}': missing")
        if node is None or (name == "obs/image" and not images):
            arrays[name] = None
            continue
        try:
            value = node[()]
        except (OSError, ValueError, RuntimeError) as error:
            raise DatasetError(f"{where}: field '{name}': unreadable ({first_line(error)})") from None
        # the format stores float32 observations and commands, float64 simulator states
        arrays[name] = value.astype(np.float32) if name.startswith(("obs/", "action/")) and name != "obs/image" \
            else value
    obs = {key: arrays[f"obs/{key}"] for key in LOWDIM}
    # without images, a placeholder of the right length (the real frames are never read)
    obs["image"] = arrays["obs/image"] if images else np.zeros((meta.steps, 1, 1, 3), np.uint8)
    return Episode(meta, obs, arrays["action/command"], arrays["sim/qpos"], arrays["sim/state_reset"],
                   arrays["sim/state_motion"], arrays["sim/command_motion"], arrays["action/executed"])


def read_episode(path: str | Path, *, images: bool = True) -> Episode:
    """Load and validate one episode; any problem is a one-line DatasetError naming file and field.

    A damaged HDF5 file fails in many ways (OSError, KeyError, RuntimeError from the library, on
    opening or on any later access); each becomes a DatasetError, so one bad file never stops a study.
    """
    path = Path(path)
    where = str(path)
    try:
        handle = h5py.File(path, "r")
    except (OSError, ValueError, KeyError, RuntimeError) as error:
        raise DatasetError(f"{where}: not a readable HDF5 episode ({error.__class__.__name__}: {first_line(error)})") from None
    try:
        with handle as f:
            episode = _read_open(f, where, images)
    except DatasetError:
        raise
    except (OSError, ValueError, KeyError, RuntimeError, TypeError) as error:
        raise DatasetError(f"{where}: damaged HDF5 file ({error.__class__.__name__}: {first_line(error)})") from None
    _validate(episode, where)
    return episode


def list_episodes(folder: str | Path) -> list[Path]:
    """Finished episode files in a dataset folder (hidden temporary files are never listed)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DatasetError(f"{folder}: not a dataset folder")
    return finished_files(folder, "*.h5")
