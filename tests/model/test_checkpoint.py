"""The model directory: every bad file is refused with one line naming the file and field."""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import pytest
import safetensors.torch
import torch

from toolsense.model.checkpoint import FORMAT_VERSION, ModelFormatError, load_model
from toolsense.model.config import Modalities


@pytest.fixture
def model_dir(tiny_trained, tmp_path) -> Path:
    """A private copy of the tiny model directory, free to break."""
    copy = tmp_path / "model"
    shutil.copytree(tiny_trained.directory, copy, ignore=shutil.ignore_patterns("training_state"))
    return copy


def refused(directory: Path, *fragments: str, **kwargs) -> str:
    with pytest.raises(ModelFormatError) as error:
        load_model(directory, **kwargs)
    message = str(error.value)
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, message
    return message


def edit_json(directory: Path, change) -> None:
    path = directory / "model.json"
    document = json.loads(path.read_text())
    change(document)
    path.write_text(json.dumps(document))


def test_the_directory_holds_the_documented_files(model_dir: Path) -> None:
    names = {p.name for p in model_dir.iterdir()}
    assert names == {"model.json", "weights.safetensors", "latent_codes.csv",
                     "training_curves.csv", "training_curves.png"}
    assert (model_dir / "training_curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    header = (model_dir / "latent_codes.csv").read_text().splitlines()[0]
    assert header == "index,name,ingredient,amount,cs0_0,cs0_1,cs0_2"
    document = json.loads((model_dir / "model.json").read_text())
    assert document["format_version"] == FORMAT_VERSION and document["modalities"] == "image+force+tactile"
    assert set(document["normalization"]) == {"motor", "tactile", "force", "grip"}


@pytest.mark.parametrize("name", ["model.json", "weights.safetensors", "latent_codes.csv",
                                  "training_curves.csv"])
def test_a_missing_file_is_named(model_dir: Path, name: str) -> None:
    (model_dir / name).unlink()
    refused(model_dir, name, "missing")


def test_not_a_directory(tmp_path: Path) -> None:
    refused(tmp_path / "nothing", "not a model directory")


def test_a_pickle_in_place_of_safetensors_is_refused_without_being_unpickled(
        model_dir: Path, tmp_path: Path) -> None:
    marker = tmp_path / "unpickled"

    class Payload:
        def __reduce__(self):
            return (Path.touch, (marker,))

    (model_dir / "weights.safetensors").write_bytes(pickle.dumps({"mtrnn.weight": Payload()}))
    refused(model_dir, "weights.safetensors", "not a readable safetensors file")
    assert not marker.exists()
    torch.save({"mtrnn.weight": torch.zeros(3)}, model_dir / "weights.safetensors")
    refused(model_dir, "weights.safetensors", "not a readable safetensors file")


def test_dimensions_that_do_not_match_the_configuration(model_dir: Path) -> None:
    edit_json(model_dir, lambda d: d["config"]["model"]["mtrnn"].update(fast_size=13))
    refused(model_dir, "weights.safetensors", "'mtrnn.weight'", "(36, 36)", "(37, 37)")


def test_a_changed_cs0_table_size_and_a_missing_tensor(model_dir: Path) -> None:
    path = model_dir / "weights.safetensors"
    tensors = safetensors.torch.load_file(path)
    tensors["latent.initial_slow_states"] = tensors["latent.initial_slow_states"][:5]
    safetensors.torch.save_file(tensors, path, metadata={"format_version": str(FORMAT_VERSION)})
    refused(model_dir, "weights.safetensors", "'latent.initial_slow_states'", "(5, 3)")
    del tensors["mtrnn.bias"]
    safetensors.torch.save_file(tensors, path, metadata={"format_version": str(FORMAT_VERSION)})
    refused(model_dir, "weights.safetensors", "'mtrnn.bias'", "missing")


def test_another_format_version_is_refused(model_dir: Path) -> None:
    edit_json(model_dir, lambda d: d.update(format_version=FORMAT_VERSION + 1))
    refused(model_dir, "model.json", "'format_version'", str(FORMAT_VERSION + 1))


def test_modalities_must_match_what_the_caller_expects(model_dir: Path) -> None:
    refused(model_dir, "model.json", "'modalities'", "image+force",
            modalities=Modalities(image=True, force=True, tactile=False))
    assert load_model(model_dir, modalities=Modalities()).config.model.modalities == Modalities()


def test_modalities_that_contradict_the_weights_are_refused(model_dir: Path) -> None:
    def drop_tactile(document):
        document["config"]["model"]["modalities"]["tactile"] = False
        document["modalities"] = "image+force"
    edit_json(model_dir, drop_tactile)
    refused(model_dir, "model.json", "'io_layout'")


@pytest.mark.parametrize("change, fragments", [
    (lambda d: d["normalization"]["motor"].update(lower=[0.0] * 6),
     ("model.json", "normalization.motor.lower")),
    (lambda d: d["config"]["model"]["mtrnn"].update(slow_tau=0.0),
     ("model.json", "'mtrnn.slow_tau'")),
    (lambda d: d.pop("training_data"), ("model.json", "'training_data'", "missing")),
    (lambda d: d.update(format="something-else"), ("model.json", "'format'")),
])
def test_bad_model_json_fields_are_named(model_dir: Path, change, fragments) -> None:
    edit_json(model_dir, change)
    refused(model_dir, *fragments)


def test_invalid_json_and_bad_latent_codes(model_dir: Path) -> None:
    codes = model_dir / "latent_codes.csv"
    lines = codes.read_text().splitlines()
    fields = lines[2].split(",")
    fields[4] = "0.125"
    codes.write_text("\n".join(lines[:2] + [",".join(fields)] + lines[3:]) + "\n")
    refused(model_dir, "latent_codes.csv", "row 2", "differs")
    codes.write_text("\n".join(lines[:-1]) + "\n")
    refused(model_dir, "latent_codes.csv", "rows")
    (model_dir / "model.json").write_text("{")
    refused(model_dir, "model.json", "not valid JSON")
