"""Experiment 2 on tiny sizes: one model per input set, each studied, one table in the report."""

from __future__ import annotations

import json
import shutil

from typer.testing import CliRunner

import toolsense  # noqa: F401
from tiny_model import tiny_trained_model
from toolsense.cli import app
from toolsense.experiments.datasets import load_sequences
from toolsense.model.config import RunConfig
from toolsense.model.training import train_model


def test_ablation_trains_and_studies_each_input_set(tmp_path):
    tiny_trained_model(tmp_path / "tiny")  # records the tiny episodes in tiny/data
    out = tmp_path / "ablation"
    command = ["experiment", "ablation", "--data", str(tmp_path / "tiny" / "data"), "--out", str(out),
               "--preset", "tiny", "--world", "tiny", "--trials", "rice", "--seeds", "1",
               "--sets", "image,force,tactile;force,tactile", "--workers", "2"]
    result = CliRunner().invoke(app, command)
    assert result.exit_code == 0, result.output
    for folder in ("image+force+tactile", "force+tactile"):
        summary = json.loads((out / folder / "eval" / "summary.json").read_text())
        assert summary["conditions"]["fast"]["planned"] == 2  # rice 300 and 600 ml
        model = json.loads((out / folder / "model" / "model.json").read_text())
        assert model["config"]["model"]["modalities"]["image"] == folder.startswith("image")
    report = (out / "report.md").read_text()
    assert "## Modality ablation" in report and "| force+tactile |" in report and "| image+force+tactile |" in report
    assert "more than double every other" in report
    assert "(ablation_stages.png)" in report and (out / "ablation_stages.png").stat().st_size > 0
    bad = CliRunner().invoke(app, [*command[:-4], "--sets", "smell", "--workers", "1"])
    assert bad.exit_code == 2 and "smell" in bad.output


def test_ablation_takes_a_finished_models_recipe(tmp_path):
    """``--recipe MODEL``: every set trains with MODEL's configuration (its modalities replaced),
    MODEL stands for its own set, and a model trained on other data is refused in one line."""
    tiny_trained_model(tmp_path / "tiny")
    recipe = tmp_path / "tiny" / "model"
    config = json.loads((recipe / "model.json").read_text())["config"]
    config["train"]["mtrnn_epochs"] = 40  # a recipe that differs from the preset it came from
    config["train"]["mtrnn_input_noise"] = 0.1
    changed = tmp_path / "changed"
    changed.mkdir()
    (changed / "config.json").write_text(json.dumps(config))
    run = RunConfig.from_json((changed / "config.json").read_text())
    sequences = load_sequences(tmp_path / "tiny" / "data", run.model.cae.image_height, run.model.cae.image_width,
                               run.model.motor_source, run.model.motor_space)
    train_model(sequences, run, changed / "model")
    out = tmp_path / "ablation"
    command = ["experiment", "ablation", "--data", str(tmp_path / "tiny" / "data"), "--out", str(out),
               "--recipe", str(changed / "model"), "--world", "tiny", "--trials", "rice", "--seeds", "1",
               "--sets", "image,force,tactile;force,tactile", "--workers", "1"]
    result = CliRunner().invoke(app, command)
    assert result.exit_code == 0, result.output
    assert not (out / "image+force+tactile" / "model").exists()  # the recipe's own model stands for its set
    trained = json.loads((out / "force+tactile" / "model" / "model.json").read_text())["config"]
    assert trained["train"] == config["train"]
    assert trained["model"]["modalities"] == {"image": False, "force": True, "tactile": True}
    assert "the recipe of" in (out / "report.md").read_text()

    # --study: the recipe model's own finished study stands for its set (its trials are not run
    # again); --wall-margin reaches every set's trials
    study = tmp_path / "study"
    evaluate = ["evaluate", "--model", str(changed / "model"), "--out", str(study), "--preset", "tiny",
                "--trials", "rice", "--seeds", "1", "--conditions", "fast", "--workers", "1", "--wall-margin", "0.01"]
    assert CliRunner().invoke(app, evaluate).exit_code == 0
    before = {path.name: path.read_bytes() for path in (study / "fast").glob("*.json")}
    given = tmp_path / "given"
    result = CliRunner().invoke(app, [*command[:4], "--out", str(given), *command[6:], "--study", str(study),
                                      "--wall-margin", "0.01"])
    assert result.exit_code == 0, result.output
    assert not (given / "image+force+tactile").exists()
    assert {path.name: path.read_bytes() for path in (study / "fast").glob("*.json")} == before
    records = [json.loads(path.read_text()) for path in (given / "force+tactile" / "eval" / "fast").glob("*.json")]
    assert len(records) == 2 and all(record["guards"]["wall_margin"] == 0.01 for record in records)
    report = (given / "report.md").read_text()
    assert f"its study `{study}`" in report and "wall margin 0.01 m" in report
    mixed = CliRunner().invoke(app, [*command[:4], "--out", str(tmp_path / "mixed"), *command[6:], "--study",
                                     str(study)])  # the study ran with the margin, the other sets would not
    assert mixed.exit_code == 2 and "settings.wall_margin" in mixed.output and "Traceback" not in mixed.output
    no_recipe = CliRunner().invoke(app, ["experiment", "ablation", "--data", str(tmp_path / "tiny" / "data"),
                                         "--out", str(tmp_path / "none"), "--study", str(study)])
    assert no_recipe.exit_code == 2 and "--study" in no_recipe.output and "Traceback" not in no_recipe.output

    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(tmp_path / "tiny" / "data" / "rice_300_rep0.h5", other)  # one of the two episodes only
    refused = CliRunner().invoke(app, ["experiment", "ablation", "--data", str(other), "--out", str(tmp_path / "no"),
                                       "--recipe", str(changed / "model"), "--world", "tiny", "--trials", "rice"])
    assert refused.exit_code == 2 and "trained on other data" in refused.output and "Traceback" not in refused.output
