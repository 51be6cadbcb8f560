"""Broken model directories end in one line of ModelFormatError naming the file, and run nothing."""

from __future__ import annotations

import csv
import io
import json
import pickle
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import safetensors.torch
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from refusals import FUZZ, edited, garbage, json_text, loaded_or_refused, refused, snapshot
from synthetic_sequences import two_families

from toolsense.model.cae import CAE
from toolsense.model.checkpoint import (CURVES_CSV, FORMAT_VERSION, LATENT_CODES, MODEL_JSON, WEIGHTS,
                                        ModelFormatError, load_model, save_model)
from toolsense.model.config import EXPERIMENT_2_INPUT_SETS, Modalities
from toolsense.model.presets import preset
from toolsense.model.mtrnn import MTRNN
from toolsense.model.normalize import IONormalizer
from toolsense.model.trained import TrainedModel, TrainingCurves, latent_codes_for
from toolsense.model.training import train_model

READ_FILES = (MODEL_JSON, WEIGHTS, LATENT_CODES, CURVES_CSV)


def tiny_model(modalities: Modalities) -> TrainedModel:
    """An untrained tiny-preset model (random weights), enough to exercise the loader."""
    config = preset("tiny", modalities)
    generator = torch.Generator().manual_seed(0)
    sequences = two_families(config.model.cae, per_family=2, length=6)
    cae = CAE(config.model.cae, generator=generator) if modalities.image else None
    mtrnn = MTRNN(config.model.io_size, config.model.mtrnn, generator=generator)
    table = torch.rand(len(sequences), config.model.mtrnn.slow_size, generator=generator)
    return TrainedModel(config=config, cae=cae, mtrnn=mtrnn,
                        normalizer=IONormalizer.fit(config.model.io_layout,
                                                    [s.blocks() for s in sequences]),
                        latent_codes=latent_codes_for(sequences, table), data_fingerprint="f" * 32,
                        curves=TrainingCurves((3.0, 2.0), (0.3, 0.2), (5.0,), (0.5,)))


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Two model directories: all modalities, and force + tactile only (no CAE)."""
    root = tmp_path_factory.mktemp("models")
    directories = {"full": save_model(tiny_model(Modalities()), root / "full"),
                   "blind": save_model(tiny_model(EXPERIMENT_2_INPUT_SETS[-1]), root / "blind")}
    for directory in directories.values():
        load_model(directory)
    return directories


@contextmanager
def copy_of(directory: Path) -> Iterator[Path]:
    with tempfile.TemporaryDirectory() as folder:
        copy = Path(folder) / "model"
        shutil.copytree(directory, copy)
        yield copy


def load_or_refuse(directory: Path, *names: object, **kwargs: Any) -> TrainedModel | None:
    """``load_model``'s result, or None after a one-line refusal naming the directory; the
    directory is left exactly as it was."""
    before = snapshot(directory)
    model = loaded_or_refused(ModelFormatError, lambda: load_model(directory, device="cpu", **kwargs),
                              directory, *names)
    assert snapshot(directory) == before
    return model


def refuses(directory: Path, *names: object, **kwargs: Any) -> str:
    before = snapshot(directory)
    message = refused(ModelFormatError, lambda: load_model(directory, device="cpu", **kwargs),
                      directory, *names)
    assert snapshot(directory) == before
    return message


variants = st.sampled_from(["full", "blind"])


@settings(FUZZ, max_examples=20)
@given(variant=variants, name=st.sampled_from(READ_FILES), as_folder=st.booleans())
def test_a_missing_file_is_named(saved, variant: str, name: str, as_folder: bool) -> None:
    with copy_of(saved[variant]) as directory:
        (directory / name).unlink()
        if as_folder:
            (directory / name).mkdir()
        refuses(directory, name)


def test_a_file_or_nothing_in_place_of_the_directory(tmp_path: Path) -> None:
    (tmp_path / "model").write_text("{}")
    refused(ModelFormatError, lambda: load_model(tmp_path / "model"), "model", "not a model directory")
    refused(ModelFormatError, lambda: load_model(tmp_path / "none"), "none")


@settings(FUZZ, max_examples=80)
@given(variant=variants, name=st.sampled_from(READ_FILES), content=garbage)
def test_garbage_in_any_file_is_refused_naming_it(saved, variant: str, name: str,
                                                 content: bytes) -> None:
    with copy_of(saved[variant]) as directory:
        (directory / name).write_bytes(content)
        refuses(directory, name)


@settings(FUZZ, max_examples=60)
@given(variant=variants, name=st.sampled_from(READ_FILES), fraction=st.floats(0.0, 0.99))
def test_a_truncated_file_is_refused_naming_it(saved, variant: str, name: str,
                                               fraction: float) -> None:
    with copy_of(saved[variant]) as directory:
        data = (directory / name).read_bytes()
        cut = int(len(data) * fraction)
        (directory / name).write_bytes(data[:cut])
        if name in (LATENT_CODES, CURVES_CSV):  # a number cut short may still be the same float32
            load_or_refuse(directory, name)
        else:
            refuses(directory, name)


@settings(FUZZ, max_examples=150)
@given(variant=variants, data=st.data())
def test_any_edit_of_model_json_loads_or_is_refused(saved, variant: str, data) -> None:
    with copy_of(saved[variant]) as directory:
        path = directory / MODEL_JSON
        document = edited(json.loads(path.read_text()), data)
        path.write_text(json_text(document))
        model = load_or_refuse(directory)
        if model is not None:
            assert model.config.model.io_size == model.mtrnn.io_size


@settings(FUZZ, max_examples=30)
@given(variant=variants, version=st.one_of(st.integers(), st.floats(), st.text(max_size=3),
                                           st.booleans(), st.none(), st.just([1])))
def test_another_format_version_is_refused(saved, variant: str, version: Any) -> None:
    if type(version) is int and version == 1:
        return
    with copy_of(saved[variant]) as directory:
        path = directory / MODEL_JSON
        document = json.loads(path.read_text())
        document["format_version"] = version
        path.write_text(json_text(document))
        refuses(directory, MODEL_JSON, "'format_version'")


@settings(FUZZ, max_examples=30)
@given(variant=variants, section=st.sampled_from(["cae", "mtrnn"]), data=st.data())
def test_dimensions_that_disagree_with_the_weights_are_refused(saved, variant: str, section: str,
                                                               data) -> None:
    with copy_of(saved[variant]) as directory:
        path = directory / MODEL_JSON
        document = json.loads(path.read_text())
        settings_ = document["config"]["model"][section]
        name = data.draw(st.sampled_from(["hidden_size", "feature_size", "channels"] if section == "cae"
                                         else ["fast_size", "slow_size"]))
        settings_[name] = data.draw(
            st.sampled_from([[4, 9], [4, 8, 16], [2**31], [10**6, 10**6]]) if name == "channels"
            else st.sampled_from([1, 2, 5, 10**6, 10**9, 2**62]).filter(lambda v: v != settings_[name]))
        if section == "cae" and name == "feature_size":  # the IO layout follows the feature size
            document["io_layout"] = None
        path.write_text(json.dumps(document))
        if variant == "blind" and section == "cae":
            load_or_refuse(directory)  # no CAE: its sizes are not in the weights
        else:
            refuses(directory)


def _rewrite_weights(path: Path, change) -> None:
    with safetensors.safe_open(str(path), framework="pt") as handle:
        metadata = dict(handle.metadata() or {})
        tensors = {name: handle.get_tensor(name) for name in handle.keys()}
    change(tensors, metadata)
    safetensors.torch.save_file(tensors, str(path), metadata=metadata)


@settings(FUZZ, max_examples=80)
@given(variant=variants, data=st.data())
def test_weights_of_another_shape_dtype_or_value_are_refused_naming_the_tensor(
        saved, variant: str, data) -> None:
    with copy_of(saved[variant]) as directory:
        path = directory / WEIGHTS
        names = sorted(safetensors.safe_open(str(path), framework="pt").keys())
        name = data.draw(st.sampled_from(names))
        how = data.draw(st.sampled_from(["shape", "dtype", "nan", "inf", "drop", "extra"]))

        shapes: list[tuple[int, ...]] = []

        def change(tensors: dict[str, torch.Tensor], metadata: dict[str, str]) -> None:
            tensor = tensors[name]
            shapes.append(tuple(tensor.shape))
            if how == "shape":
                tensors[name] = torch.zeros(tuple(data.draw(st.lists(st.integers(0, 5), max_size=3))))
            elif how == "dtype":
                tensors[name] = tensor.to(data.draw(st.sampled_from(
                    [torch.float64, torch.float16, torch.bfloat16, torch.int32, torch.bool])))
            elif how in ("nan", "inf"):
                flat = tensor.clone().reshape(-1)
                flat[data.draw(st.integers(0, flat.numel() - 1))] = float(how)
                tensors[name] = flat.reshape(tensor.shape)
            elif how == "drop":
                del tensors[name]
            else:
                tensors[data.draw(st.text(min_size=1, max_size=8))] = torch.zeros(2)
        _rewrite_weights(path, change)
        model = load_or_refuse(directory, WEIGHTS)
        unchanged = how == "shape" and name.startswith("cae.") and \
            tuple(safetensors.safe_open(str(path), framework="pt").get_slice(name).get_shape()) \
            == shapes[0]
        assert model is None or unchanged, f"{how} of {name!r} went unnoticed"


@settings(FUZZ, max_examples=20)
@given(variant=variants, metadata=st.one_of(st.none(), st.dictionaries(
    st.sampled_from(["format_version", "other"]), st.text(max_size=4), max_size=2)))
def test_weights_metadata_of_another_version_is_refused(saved, variant: str, metadata) -> None:
    if metadata and metadata.get("format_version") == str(FORMAT_VERSION):
        return
    with copy_of(saved[variant]) as directory:
        path = directory / WEIGHTS
        tensors = safetensors.torch.load_file(str(path))
        safetensors.torch.save_file(tensors, str(path), metadata=metadata)
        refuses(directory, WEIGHTS, "format_version")


class Payload:
    """Unpickling this creates the marker file: proof that a loader ran code from a file."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


@settings(FUZZ, max_examples=20)
@given(variant=variants, name=st.sampled_from(READ_FILES), protocol=st.integers(0, 5),
       how=st.sampled_from(["pickle", "torch"]))
def test_a_pickle_anywhere_is_refused_and_never_run(saved, variant: str, name: str, protocol: int,
                                                    how: str) -> None:
    with copy_of(saved[variant]) as directory, tempfile.TemporaryDirectory() as elsewhere:
        marker = Path(elsewhere) / "ran"
        payload = {"mtrnn.weight": Payload(marker)}
        if how == "pickle":
            (directory / name).write_bytes(pickle.dumps(payload, protocol=protocol))
        else:
            torch.save(payload, directory / name, pickle_protocol=max(protocol, 2))
        refuses(directory, name)
        assert not marker.exists()


def _csv_rows(path: Path) -> list[list[str]]:
    return list(csv.reader(io.StringIO(path.read_text())))


@settings(FUZZ, max_examples=80)
@given(variant=variants, name=st.sampled_from([LATENT_CODES, CURVES_CSV]), data=st.data())
def test_an_edited_csv_cell_or_row_loads_or_is_refused_naming_the_file(saved, variant: str,
                                                                       name: str, data) -> None:
    with copy_of(saved[variant]) as directory:
        path = directory / name
        rows = _csv_rows(path)
        row = data.draw(st.integers(0, len(rows) - 1))
        how = data.draw(st.sampled_from(["cell", "drop row", "add row", "drop cell"]))
        if how == "cell":
            column = data.draw(st.integers(0, len(rows[row]) - 1))
            rows[row][column] = data.draw(st.one_of(
                st.text(max_size=8), st.sampled_from(["nan", "inf", "-1", "1e999", "", "\x00"])))
        elif how == "drop row":
            del rows[row]
        elif how == "add row":
            rows.insert(row, data.draw(st.lists(st.text(max_size=4), max_size=8)))
        else:
            rows[row] = rows[row][:-1]
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerows(rows)
        path.write_bytes(buffer.getvalue().encode("utf-8", "surrogatepass"))
        load_or_refuse(directory, name)


@settings(FUZZ, max_examples=12)
@given(variant=variants, expected=st.sampled_from(EXPERIMENT_2_INPUT_SETS))
def test_modalities_other_than_the_callers_are_refused(saved, variant: str,
                                                       expected: Modalities) -> None:
    saved_modalities = Modalities() if variant == "full" else EXPERIMENT_2_INPUT_SETS[-1]
    with copy_of(saved[variant]) as directory:
        model = load_or_refuse(directory, MODEL_JSON, "'modalities'", modalities=expected)
        assert (model is not None) == (expected == saved_modalities)


@pytest.mark.parametrize("entry", [None, "model", {"model": 3, "mtrnn_digest": "ab"}, {"mtrnn_digest": "ab"},
                                   {"model": None, "mtrnn_digest": 5}, {"model": "m", "mtrnn_digest": "ab", "x": 1}])
def test_a_malformed_continued_from_is_refused(saved, entry: Any) -> None:
    with copy_of(saved["full"]) as directory:
        path = directory / MODEL_JSON
        document = json.loads(path.read_text())
        document["continued_from"] = entry
        path.write_text(json_text(document))
        refuses(directory, MODEL_JSON, "'continued_from'")
        document["continued_from"] = {"model": None, "mtrnn_digest": "ab"}
        path.write_text(json_text(document))
        assert load_model(directory).continued_from.mtrnn_digest == "ab"


def test_another_models_json_beside_these_weights_is_refused(saved) -> None:
    with copy_of(saved["full"]) as directory:
        shutil.copyfile(saved["blind"] / MODEL_JSON, directory / MODEL_JSON)
        refuses(directory, WEIGHTS)


@pytest.mark.parametrize("device", ["cuda", "cuda:7"])
def test_a_cuda_device_this_machine_lacks_falls_back_to_the_cpu(saved, device: str) -> None:
    with copy_of(saved["full"]) as directory:
        path = directory / MODEL_JSON
        document = json.loads(path.read_text())
        document["config"]["train"]["device"] = device
        path.write_text(json.dumps(document))
        present = torch.cuda.is_available() and torch.cuda.device_count() > int(device[5:] or 0)
        before = snapshot(directory)
        assert load_model(directory).device.type == ("cuda" if present else "cpu")
        assert snapshot(directory) == before


def test_training_into_a_broken_model_directory_never_overwrites_it(saved) -> None:
    config = preset("tiny")
    sequences = two_families(config.model.cae, per_family=1, length=6)
    with copy_of(saved["full"]) as directory:
        (directory / MODEL_JSON).write_text("{")
        before = snapshot(directory)
        refused(ModelFormatError, lambda: train_model(sequences, config, directory), MODEL_JSON)
        assert snapshot(directory) == before
