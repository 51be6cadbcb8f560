"""Experiment 2 on tiny sizes: one model per input set, each studied, one table in the report."""

from __future__ import annotations

import json

from typer.testing import CliRunner

import toolsense  # noqa: F401
from tiny_model import tiny_trained_model
from toolsense.cli import app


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
    bad = CliRunner().invoke(app, [*command[:-4], "--sets", "smell", "--workers", "1"])
    assert bad.exit_code == 2 and "smell" in bad.output
