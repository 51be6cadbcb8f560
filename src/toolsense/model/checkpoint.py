"""The model directory: writing it atomically and reading it back without executing code.

Files (``FORMAT_VERSION`` 2; 2 added ``config.model.motor_source``):

- ``model.json``: format and version, the full `RunConfig` (sizes, modalities, training), the
  IO layout, the normalisation bounds, and what the training data were (count, length,
  fingerprint), and for a continued training ``continued_from``: the start model's folder and a
  digest of its MTRNN weights and Cs(0) table. Written last, so its presence marks a complete model.
- ``weights.safetensors``: ``cae.*`` (absent without the image modality), ``mtrnn.weight``,
  ``mtrnn.bias`` and ``latent.initial_slow_states``, the Cs(0) table (sequences x slow).
- ``latent_codes.csv``: the same Cs(0) table with each training sequence's index, name,
  ingredient and amount, for analysis (e.g. the PCA of experiment 1).
- ``training_curves.csv`` and ``training_curves.png``: loss per epoch of both stages.

Loading only parses JSON, CSV and safetensors (no pickle); every file is checked against the
configuration, and any mismatch raises `ModelFormatError` naming the file and the field.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import safetensors.torch
import torch
from torch import Tensor

from ..atomic import atomic_path
from ..errors import ToolsenseError
from ..messages import first_line, shown
from .cae import CAE
from .config import ConfigError, Modalities, RunConfig
from .mtrnn import MTRNN
from .normalize import IONormalizer
from .trained import (ContinuedFrom, LatentCode, TrainedModel, TrainingCurves,

                                     resolve_device)

FORMAT_NAME = "toolsense-model"
FORMAT_VERSION = 2
MODEL_JSON = "model.json"
WEIGHTS = "weights.safetensors"
LATENT_CODES = "latent_codes.csv"
CURVES_CSV = "training_curves.csv"
CURVES_PNG = "training_curves.png"
CURVE_COLUMNS = ("stage", "epoch", "loss", "loss_per_value")


class ModelFormatError(ToolsenseError, ValueError):
    """A model directory is missing a file, or a file disagrees with the model's format."""


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` through `atomic_path`, flushed to disk before the rename: readers never see half."""
    with atomic_path(path) as temporary, open(temporary, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())


def atomic_save_tensors(path: Path, tensors: dict[str, Tensor],
                        metadata: dict[str, str] | None = None) -> None:
    contiguous = {name: tensor.detach().cpu().contiguous() for name, tensor in tensors.items()}
    atomic_write_bytes(path, safetensors.torch.save(contiguous, metadata=metadata))


def read_tensors(path: Path) -> tuple[dict[str, Tensor], dict[str, str]]:
    """Tensors and metadata of a safetensors file, or `ModelFormatError` naming the file."""
    if not path.is_file():
        raise ModelFormatError(f"{path}: missing")
    try:
        with safetensors.safe_open(str(path), framework="pt") as handle:
            metadata = dict(handle.metadata() or {})
            tensors = {name: handle.get_tensor(name) for name in handle.keys()}
    except Exception as error:  # safetensors raises its own error type for malformed headers
        raise ModelFormatError(f"{path}: not a readable safetensors file "
                               f"({first_line(error)[:200]})") from None
    return tensors, metadata


def expected_weight_shapes(config: RunConfig, sequence_count: int) -> dict[str, tuple[int, ...]]:
    """Every tensor ``weights.safetensors`` must hold for this configuration, with its shape."""
    shapes: dict[str, tuple[int, ...]] = {}
    if config.model.modalities.image:  # on the meta device: a file's sizes cannot exhaust memory
        cae = CAE(config.model.cae, generator=None, device="meta")
        shapes.update({f"cae.{name}": tuple(value.shape)
                       for name, value in cae.state_dict().items()})
    units = config.model.io_size + config.model.mtrnn.fast_size + config.model.mtrnn.slow_size
    shapes["mtrnn.weight"] = (units, units)
    shapes["mtrnn.bias"] = (units,)
    shapes["latent.initial_slow_states"] = (sequence_count, config.model.mtrnn.slow_size)
    return shapes


def save_model(model: TrainedModel, directory: Path | str) -> Path:
    """Write ``model`` to ``directory`` (created if needed); return the directory."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    tensors: dict[str, Tensor] = {}
    if model.cae is not None:
        tensors.update({f"cae.{name}": value for name, value in model.cae.state_dict().items()})
    tensors["mtrnn.weight"] = model.mtrnn.weight
    tensors["mtrnn.bias"] = model.mtrnn.bias
    tensors["latent.initial_slow_states"] = model.initial_slow_states()
    atomic_save_tensors(directory / WEIGHTS, tensors, {"format_version": str(FORMAT_VERSION)})
    atomic_write_bytes(directory / LATENT_CODES, _latent_codes_csv(model).encode())
    atomic_write_bytes(directory / CURVES_CSV, _curves_csv(model.curves).encode())
    atomic_write_bytes(directory / CURVES_PNG, _curves_png(model.curves))
    document = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "modalities": model.config.model.modalities.label,
        "io_layout": [[block.name, block.start, block.stop]
                      for block in model.config.model.io_layout],
        "config": model.config.to_dict(),
        "normalization": model.normalizer.to_dict(),
        "training_data": {"sequence_count": len(model.latent_codes),
                          "fingerprint": model.data_fingerprint},
    }
    if model.continued_from is not None:
        document["continued_from"] = dataclasses.asdict(model.continued_from)
    atomic_write_bytes(directory / MODEL_JSON, (json.dumps(document, indent=2) + "\n").encode())
    return directory


def load_model(directory: Path | str, *, device: torch.device | str | None = None,
               modalities: Modalities | None = None) -> TrainedModel:
    """Read a model directory (or ``builtin:NAME``, a shipped one), checking every file;
    ``modalities`` (if given) must match.

    ``device`` defaults to the configuration's (``auto``: CUDA when present); a CUDA device this
    machine lacks (a model trained elsewhere) falls back to the CPU.
    """
    from .builtin import model_path  # the shipped models live in a subpackage that imports this one

    directory = model_path(directory)
    if not directory.is_dir():
        raise ModelFormatError(f"{directory}: not a model directory")
    document = _read_model_json(directory / MODEL_JSON)
    config, normalizer, sequence_count, fingerprint = _parse_model_json(document,
                                                                        directory / MODEL_JSON)
    continued_from = _parse_continued_from(document, directory / MODEL_JSON)
    if modalities is not None and modalities != config.model.modalities:
        raise ModelFormatError(f"{directory / MODEL_JSON}: field 'modalities' is "
                               f"{config.model.modalities.label}, expected {modalities.label}")
    try:
        expected = expected_weight_shapes(config, sequence_count)
    except RuntimeError as error:  # layer sizes beyond what any tensor can hold
        raise ModelFormatError(f"{directory / MODEL_JSON}: field 'config.model.cae': sizes no "
                               f"network can have ({first_line(error)[:120]})") from None
    tensors, metadata = read_tensors(directory / WEIGHTS)
    _check_tensors(tensors, metadata, expected, directory / WEIGHTS)
    table = tensors["latent.initial_slow_states"]
    latent_codes = _read_latent_codes(directory / LATENT_CODES, table)
    curves = _read_curves(directory / CURVES_CSV)

    target = _available(resolve_device(config.train.device)) if device is None \
        else torch.device(device)
    cae = None
    if config.model.modalities.image:
        cae = CAE(config.model.cae, generator=None)
        cae.load_state_dict({name[len("cae."):]: value for name, value in tensors.items()
                             if name.startswith("cae.")})
        cae = cae.to(target).eval()
    mtrnn = MTRNN(config.model.io_size, config.model.mtrnn, generator=None, device=target)
    with torch.no_grad():
        mtrnn.weight.copy_(tensors["mtrnn.weight"])
        mtrnn.bias.copy_(tensors["mtrnn.bias"])
    return TrainedModel(config=config, cae=cae, mtrnn=mtrnn, normalizer=normalizer,
                        latent_codes=latent_codes, data_fingerprint=fingerprint, curves=curves,
                        continued_from=continued_from, source=str(directory))


def _parse_continued_from(document: dict[str, Any], path: Path) -> ContinuedFrom | None:
    """The optional provenance of a continued training (absent: trained from scratch)."""
    if "continued_from" not in document:
        return None
    entry = document["continued_from"]
    if not isinstance(entry, dict) or set(entry) != {"model", "mtrnn_digest"} or \
            not (entry["model"] is None or isinstance(entry["model"], str)) or \
            not isinstance(entry["mtrnn_digest"], str):
        raise ModelFormatError(f"{path}: field 'continued_from' must hold 'model' (a folder or null) "
                               f"and an 'mtrnn_digest' string")
    return ContinuedFrom(**entry)


def _available(device: torch.device) -> torch.device:
    """``device``, or the CPU for a CUDA device this machine lacks (a model trained elsewhere)."""
    if device.type == "cuda" and not (torch.cuda.is_available() and
                                      (device.index or 0) < torch.cuda.device_count()):
        return torch.device("cpu")
    return device


def _read_text(path: Path) -> str:
    """A text file's contents, or `ModelFormatError` naming it (missing, a folder, not UTF-8)."""
    if not path.is_file():
        raise ModelFormatError(f"{path}: missing")
    try:
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as error:
        raise ModelFormatError(f"{path}: not UTF-8 text ({error.reason} at byte "
                               f"{error.start})") from None
    except OSError as error:
        raise ModelFormatError(f"{path}: unreadable ({first_line(error)})") from None


def _read_csv(path: Path) -> list[list[str]]:
    try:
        return list(csv.reader(io.StringIO(_read_text(path))))
    except csv.Error as error:
        raise ModelFormatError(f"{path}: not valid CSV ({first_line(error)})") from None


def _read_model_json(path: Path) -> dict[str, Any]:
    text = _read_text(path)
    try:
        document = json.loads(text)
    except json.JSONDecodeError as error:
        raise ModelFormatError(f"{path}: not valid JSON ({error})") from None
    except RecursionError:
        raise ModelFormatError(f"{path}: not valid JSON (nested too deeply)") from None
    if not isinstance(document, dict):
        raise ModelFormatError(f"{path}: must hold a JSON object")
    return document


def _parse_model_json(document: dict[str, Any], path: Path
                      ) -> tuple[RunConfig, IONormalizer, int, str]:
    def field(name: str) -> Any:
        if name not in document:
            raise ModelFormatError(f"{path}: field '{name}' is missing")
        return document[name]

    if field("format") != FORMAT_NAME:
        raise ModelFormatError(f"{path}: field 'format' is {shown(document['format'])}, "
                               f"expected {FORMAT_NAME!r}")
    version = field("format_version")
    if type(version) is not int or version != FORMAT_VERSION:
        raise ModelFormatError(f"{path}: field 'format_version' is {shown(version)}, this "
                               f"version of toolsense reads {FORMAT_VERSION}")
    try:
        config = RunConfig.from_dict(field("config"))
    except ConfigError as error:
        raise ModelFormatError(f"{path}: {error}") from None
    if field("modalities") != config.model.modalities.label:
        raise ModelFormatError(f"{path}: field 'modalities' is {shown(document['modalities'])} "
                               f"but the configuration says {config.model.modalities.label!r}")
    layout = [[block.name, block.start, block.stop] for block in config.model.io_layout]
    if field("io_layout") != layout:
        raise ModelFormatError(f"{path}: field 'io_layout' does not match the configuration's "
                               f"{layout}")
    try:
        normalizer = IONormalizer.from_dict(field("normalization"), config.model.io_layout,
                                            "normalization")
    except ValueError as error:
        raise ModelFormatError(f"{path}: field {error}") from None
    data = field("training_data")
    if not isinstance(data, dict) or set(data) != {"sequence_count", "fingerprint"} or \
            type(data["sequence_count"]) is not int or data["sequence_count"] < 1 or \
            not isinstance(data["fingerprint"], str):
        raise ModelFormatError(f"{path}: field 'training_data' must hold a positive "
                               f"'sequence_count' and a 'fingerprint' string")
    return config, normalizer, data["sequence_count"], data["fingerprint"]


def _check_tensors(tensors: dict[str, Tensor], metadata: dict[str, str],
                   expected: dict[str, tuple[int, ...]], path: Path) -> None:
    if metadata.get("format_version") != str(FORMAT_VERSION):
        raise ModelFormatError(f"{path}: metadata 'format_version' is "
                               f"{shown(metadata.get('format_version'))}, expected {FORMAT_VERSION}")
    missing = sorted(set(expected) - set(tensors))
    if missing:
        raise ModelFormatError(f"{path}: tensor '{missing[0]}' is missing")
    extra = sorted(set(tensors) - set(expected))
    if extra:
        raise ModelFormatError(f"{path}: tensor {shown(extra[0])} does not belong to this "
                               f"configuration")
    for name, shape in expected.items():
        tensor = tensors[name]
        if tuple(tensor.shape) != shape:
            raise ModelFormatError(f"{path}: tensor '{name}' has shape {tuple(tensor.shape)}, "
                                   f"the configuration needs {shape}")
        if tensor.dtype != torch.float32:
            raise ModelFormatError(f"{path}: tensor '{name}' is {tensor.dtype}, expected "
                                   f"torch.float32")
        if not torch.isfinite(tensor).all():
            raise ModelFormatError(f"{path}: tensor '{name}' contains NaN or infinity")


def _latent_codes_csv(model: TrainedModel) -> str:
    slow = model.config.model.mtrnn.slow_size
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["index", "name", "ingredient", "amount",
                     *[f"cs0_{i}" for i in range(slow)]])
    for code in model.latent_codes:
        writer.writerow([code.index, code.name, code.ingredient, repr(code.amount),
                         *[repr(v) for v in code.initial_slow_state]])
    return buffer.getvalue()


def _read_latent_codes(path: Path, table: Tensor) -> tuple[LatentCode, ...]:
    count, slow = table.shape
    header = ["index", "name", "ingredient", "amount", *[f"cs0_{i}" for i in range(slow)]]
    rows = _read_csv(path)
    if not rows or rows[0] != header:
        raise ModelFormatError(f"{path}: header must be {','.join(header)}")
    if len(rows) - 1 != count:
        raise ModelFormatError(f"{path}: has {len(rows) - 1} rows, {WEIGHTS} has {count} "
                               f"sequences")
    codes = []
    expected = table.numpy()
    for number, row in enumerate(rows[1:]):
        try:
            index, amount = int(row[0]), float(row[3])
            values = tuple(float(v) for v in row[4:])
        except (ValueError, IndexError):
            raise ModelFormatError(f"{path}: row {number + 1} is malformed") from None
        if index != number or len(values) != slow or not math.isfinite(amount):
            raise ModelFormatError(f"{path}: row {number + 1} must have index {number}, a "
                                   f"finite amount and {slow} Cs(0) values")
        if not np.array_equal(np.asarray(values, dtype=np.float32), expected[number]):
            raise ModelFormatError(f"{path}: row {number + 1}: Cs(0) differs from "
                                   f"'latent.initial_slow_states' in {WEIGHTS}")
        codes.append(LatentCode(index=index, name=row[1], ingredient=row[2], amount=amount,
                                initial_slow_state=values))
    return tuple(codes)


def _curves_csv(curves: TrainingCurves) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CURVE_COLUMNS)
    for stage, losses, per_value in (("cae", curves.cae_loss, curves.cae_loss_per_value),
                                     ("mtrnn", curves.mtrnn_loss, curves.mtrnn_loss_per_value)):
        for epoch, (loss, value) in enumerate(zip(losses, per_value), start=1):
            writer.writerow([stage, epoch, repr(loss), repr(value)])
    return buffer.getvalue()


def _read_curves(path: Path) -> TrainingCurves:
    rows = _read_csv(path)
    if not rows or tuple(rows[0]) != CURVE_COLUMNS:
        raise ModelFormatError(f"{path}: header must be {','.join(CURVE_COLUMNS)}")
    columns: dict[str, tuple[list[float], list[float]]] = {"cae": ([], []), "mtrnn": ([], [])}
    for number, row in enumerate(rows[1:], start=1):
        try:
            losses, per_value = columns[row[0]]
            losses.append(float(row[2]))
            per_value.append(float(row[3]))
        except (KeyError, ValueError, IndexError):
            raise ModelFormatError(f"{path}: row {number} is malformed") from None
    return TrainingCurves(cae_loss=tuple(columns["cae"][0]),
                          cae_loss_per_value=tuple(columns["cae"][1]),
                          mtrnn_loss=tuple(columns["mtrnn"][0]),
                          mtrnn_loss_per_value=tuple(columns["mtrnn"][1]))


def _curves_png(curves: TrainingCurves) -> bytes:
    """Both stages' loss per value against epoch, log scale, as PNG bytes (Agg renderer)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # no pyplot: no global state
    from matplotlib.figure import Figure

    figure = Figure(figsize=(9, 3.5), layout="constrained")
    FigureCanvasAgg(figure)
    for axes, title, values in zip(figure.subplots(1, 2), ("CAE (Eq. 1)", "MTRNN (Eq. 5)"),
                                   (curves.cae_loss_per_value, curves.mtrnn_loss_per_value)):
        if values:
            axes.plot(np.arange(1, len(values) + 1), values)
            axes.set_yscale("log")
        axes.set_title(title)
        axes.set_xlabel("epoch")
        axes.set_ylabel("loss per value")
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=100)
    return buffer.getvalue()
