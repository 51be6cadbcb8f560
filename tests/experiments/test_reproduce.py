"""The one-command study on the smoke preset: every step runs, the report holds the figures, and
a rerun finds everything done and rebuilds the same report."""

from __future__ import annotations

import json
import re

from typer.testing import CliRunner

import toolsense  # noqa: F401
from toolsense.cli import app


def test_reproduce_runs_every_step_and_a_rerun_changes_nothing(tmp_path):
    runner = CliRunner()
    first = runner.invoke(app, ["reproduce", "--preset", "smoke", "--out", str(tmp_path), "--workers", "2"])
    assert first.exit_code == 0, first.output
    for step in ("collect", "train", "study of trained ingredients", "study of untrained ingredients", "shown trials",
                 "latent space", "report"):  # each step's bar, drawn once at the end without a terminal
        assert re.search(rf"(?m)^{step} .* \d+/\d+ ", first.output), step
    assert re.search(r"(?m)^collect .* 4/4 ", first.output) and "latent space: PCA of Cs(0)" in first.output
    assert len(list((tmp_path / "data").glob("*.h5"))) == 4
    assert (tmp_path / "model" / "weights.safetensors").exists()
    summary = json.loads((tmp_path / "eval_trained" / "summary.json").read_text())
    assert set(summary["conditions"]) == {"fast", "random", "mean", "demonstrator"}
    assert summary["conditions"]["fast"]["planned"] == 3  # bread 1 and 2 blocks, tofu 1 block
    report = (tmp_path / "report.md").read_text()
    for needle in ("## trained ingredients", "## untrained ingredients", "## Latent space", "## Beside the paper",
                   "71.7 %", "no active perception", "the ceiling", "Wilson", "## Looked at closely",
                   "nearest training latent (trials)", "drawn at random", "block: right tool first / served"):
        assert needle in report, needle
    timings = json.loads((tmp_path / "timings.json").read_text())
    assert list(timings) == ["collect", "train", "study of trained ingredients", "study of untrained ingredients",
                             "shown trials", "latent space"] and all(seconds >= 0 for seconds in timings.values())
    assert "Wall time per step" in report and "min in all" in report
    assert (tmp_path / "stages.png").stat().st_size > 10_000 and (tmp_path / "latent" / "latent_pca.png").exists()
    showcase = tmp_path / "showcase"
    for name in ("latent_search.png", "trajectories.png", "videos/milk_600_seed0.mp4"):
        assert (showcase / name).stat().st_size > 10_000, name
    search = json.loads((showcase / "showcase.json").read_text())["search"]
    assert search["paper"]["iterations"] == 200 and search["fast"]["final_loss"] <= search["paper"]["final_loss"]
    shown = json.loads((showcase / "trials" / "milk_600_seed0.json").read_text())
    studied = json.loads((tmp_path / "eval_untrained" / "fast" / "milk_600_seed0.json").read_text())
    assert shown["slow_state"] == studied["slow_state"] and shown["stages"] == studied["stages"]

    records = {p: p.read_bytes() for p in tmp_path.rglob("*.json") if "eval_" in str(p) and p.name != "summary.json"}
    again = runner.invoke(app, ["reproduce", "--preset", "smoke", "--out", str(tmp_path), "--workers", "2"])
    assert again.exit_code == 0, again.output
    assert "0 recorded, 4 already there" in again.output
    assert {p: p.read_bytes() for p in records} == records
    assert (tmp_path / "report.md").read_text() == report  # the rerun did nothing: the times stay the first run's
    assert json.loads((tmp_path / "timings.json").read_text()) == timings
