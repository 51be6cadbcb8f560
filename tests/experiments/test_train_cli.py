"""`toolsense train` on a tiny recorded dataset: trains, writes the model folder, resumes, refuses bad data."""

from __future__ import annotations

import json

import numpy as np
from typer.testing import CliRunner

import toolsense  # noqa: F401
from toolsense.cli import app
from toolsense.data.episodes import write_episode
from toolsense.data.recording import record_episode
from toolsense.world import Kitchen, default_catalogue, world_preset


def still(kitchen: Kitchen):
    return np.repeat(kitchen.command[None], kitchen.config.motion_steps, axis=0), {"policy": "still"}


def test_train_on_recorded_episodes_then_resume(tmp_path):
    config = world_preset("tiny").replace(stir_steps=10, motion_steps=6)
    catalogue = default_catalogue()
    data = tmp_path / "data"
    for name, amount in (("rice", 300), ("bread", 1)):
        kitchen = Kitchen(catalogue[name], amount, config)
        episode, _ = record_episode(kitchen, seed=0, planner=still)
        write_episode(data / f"{name}_{amount}_rep0.h5", episode)
    runner = CliRunner()
    args = ["train", "--data", str(data), "--out", str(tmp_path / "model"), "--preset", "tiny"]
    first = runner.invoke(app, args)
    assert first.exit_code == 0, first.output
    assert "trained on 2 sequences" in first.output
    written = sorted(p.name for p in (tmp_path / "model").iterdir())
    assert any(name.endswith(".safetensors") for name in written) and any(name.endswith(".json") for name in written)
    again = runner.invoke(app, args)  # complete: returns the same model without retraining
    assert again.exit_code == 0 and again.output.splitlines()[-1] == first.output.splitlines()[-1]
    bad = runner.invoke(app, ["train", "--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "m2"), "--preset", "tiny"])
    assert bad.exit_code == 2 and "nowhere" in bad.output and "Traceback" not in bad.output
    wrong = runner.invoke(app, args[:-2] + ["--preset", "tiny", "--modalities", "smell"])
    assert wrong.exit_code == 2 and "smell" in wrong.output
    short = runner.invoke(app, ["train", "--data", str(data), "--out", str(tmp_path / "short"), "--preset", "tiny",
                                "--mtrnn-epochs", "7", "--seed", "3"])
    assert short.exit_code == 0, short.output
    document = json.loads((tmp_path / "short" / "model.json").read_text())
    assert document["config"]["train"]["mtrnn_epochs"] == 7 and document["config"]["train"]["seed"] == 3
    assert len([line for line in (tmp_path / "short" / "training_curves.csv").read_text().splitlines()
                if line.startswith("mtrnn,")]) == 7
    continued = runner.invoke(app, ["train", "--data", str(data), "--out", str(tmp_path / "continued"), "--preset",
                                    "tiny", "--start-from", str(tmp_path / "model"), "--mtrnn-epochs", "5",
                                    "--mtrnn-learning-rate", "0.001", "--mtrnn-motor-weight", "3"])
    assert continued.exit_code == 0, continued.output
    train = json.loads((tmp_path / "continued" / "model.json").read_text())["config"]["train"]
    assert (train["mtrnn_epochs"], train["mtrnn_learning_rate"], train["mtrnn_motor_weight"]) == (5, 0.001, 3.0)
    provenance = json.loads((tmp_path / "continued" / "model.json").read_text())["continued_from"]
    assert provenance["model"] == str(tmp_path / "model") and len(provenance["mtrnn_digest"]) == 32
    refused = runner.invoke(app, ["train", "--data", str(data), "--out", str(tmp_path / "c2"), "--preset", "tiny",
                                  "--mtrnn-final-learning-rate", "1"])  # above the starting rate
    assert refused.exit_code == 2 and "mtrnn_final_learning_rate" in refused.output
    recipe = runner.invoke(app, ["train", "--data", str(data), "--out", str(tmp_path / "recipe"), "--preset", "tiny",
                                 "--mtrnn-epochs", "3", "--encoder", "keypoints", "--mtrnn-input-noise", "0.1",
                                 "--mtrnn-input-noise-blocks", "image+motor", "--train-feedback-rate", "0.5"])
    assert recipe.exit_code == 0, recipe.output
    config = json.loads((tmp_path / "recipe" / "model.json").read_text())["config"]
    assert config["model"]["cae"]["encoder"] == "keypoints" and config["model"]["mtrnn"]["feedback_rate_train"] == 0.5
    assert (config["train"]["mtrnn_input_noise"], config["train"]["mtrnn_input_noise_blocks"]) == (0.1, ["image", "motor"])
    for flag, value, field in (("--encoder", "vit", "cae.encoder"), ("--mtrnn-input-noise", "-1", "mtrnn_input_noise"),
                               ("--mtrnn-input-noise-blocks", "image,smell", "mtrnn_input_noise_blocks")):
        refused = runner.invoke(app, ["train", "--data", str(data), "--out", str(tmp_path / "r"), "--preset", "tiny",
                                      flag, value])
        assert refused.exit_code == 2 and field in refused.output and "Traceback" not in refused.output, refused.output
