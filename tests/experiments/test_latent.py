"""The latent experiment: PCA of the learned Cs(0) and the tool's separability on one component."""

from __future__ import annotations

import json

import numpy as np
import pytest

import toolsense  # noqa: F401
from tiny_model import tiny_trained_model
from toolsense.experiments.latent import threshold_separability
from toolsense.model import save_model


def test_threshold_separability_counts_the_best_single_cut():
    labels = np.array([1, 1, 1, 0, 0, 0], bool)
    assert threshold_separability(np.array([0.1, 0.2, 0.3, 0.7, 0.8, 0.9]), labels) == 1.0
    assert threshold_separability(np.array([0.9, 0.8, 0.7, 0.3, 0.2, 0.1]), labels) == 1.0  # either orientation
    assert threshold_separability(np.array([0.1, 0.8, 0.3, 0.7, 0.2, 0.9]), labels) == pytest.approx(4 / 6)


def test_latent_command_writes_the_figure_and_the_numbers(tmp_path):
    from typer.testing import CliRunner

    from toolsense.cli import app

    model, _ = tiny_trained_model(tmp_path / "tiny")
    model_dir = save_model(model, tmp_path / "model")
    result = CliRunner().invoke(app, ["experiment", "latent", "--model", str(model_dir), "--out", str(tmp_path / "latent")])
    assert result.exit_code == 0, result.output
    document = json.loads((tmp_path / "latent" / "latent.json").read_text())
    # two training sequences (rice: ladle, bread: turner): the first component always splits them
    assert document["contribution"][0] == pytest.approx(1.0) and document["tool_separability"][0] == 1.0
    assert sorted(t["tool"] for t in document["training"]) == ["ladle", "turner"]
    assert (tmp_path / "latent" / "latent_pca.png").stat().st_size > 10_000
