"""Experiment 1 (generalisation): its trials, a whole small study with its report, the command's refusals."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

import toolsense  # noqa: F401
from tiny_model import tiny_trained_model
from toolsense.cli import app
from toolsense.errors import ToolsenseError
from toolsense.experiments.evaluate import EvaluateSettings, evaluate
from toolsense.experiments.generalization import generalization, generalization_trials, random_ingredient_file
from toolsense.model import load_model, save_model
from toolsense.world import default_catalogue, load_catalogue
from toolsense.world.ingredients import random_ingredients

OWN = '''
[[ingredient]]
name = "cheese slice"
kind = "block"
block_mass = 0.03
block_size = [0.06, 0.04, 0.01]
friction = 0.5
color = [0.95, 0.8, 0.2]
amounts = [1, 2]
'''


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tiny")
    model, _ = tiny_trained_model(folder)
    return save_model(model, folder / "saved")


@pytest.fixture()
def own_file(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(OWN)
    return path


def test_the_trials_are_the_untrained_ingredients_at_their_largest_amount():
    catalogue = default_catalogue()
    specs = generalization_trials(5)
    untrained = {i.name for i in catalogue.untrained()}
    assert len(untrained) == 9 and {s.ingredient for s in specs} == untrained
    assert len(specs) == 45 and sorted({s.seed for s in specs}) == [0, 1, 2, 3, 4]
    for spec in specs:  # 600 ml or 1 block, as in the paper's experiment 1
        assert spec.amount == max(catalogue[spec.ingredient].amounts) and spec.amount in (600.0, 1.0)


def test_a_users_file_takes_the_place_of_the_untrained_ingredients(own_file):
    specs = generalization_trials(2, str(own_file))
    assert [(s.ingredient, s.amount, s.seed) for s in specs] == [("cheese slice", 2.0, 0), ("cheese slice", 2.0, 1)]


def test_a_small_study_writes_records_latents_and_a_report_and_resumes(model_dir, own_file, tmp_path):
    out = tmp_path / "generalization"
    report = generalization(model_dir, out, seeds=1, world_preset="tiny", conditions=("fast", "mean"),
                            ingredients_file=str(own_file), workers=1)
    summary = json.loads((out / "summary.json").read_text())
    for condition in ("fast", "mean"):
        assert summary["conditions"][condition]["planned"] == 1
        assert (out / condition / "cheese_slice_2_seed0.json").exists()
    latent = json.loads((out / "latent" / "latent.json").read_text())
    assert list(latent["found_legend"].values())[0].startswith("cheese slice 2 seed 0")
    text = report.read_text()
    assert report == out / "report.md" and "cheese slice" in text and "Wilson" in text and "mean" in text
    assert (out / "stages.png").exists() and (out / "latent" / "latent_pca.png").exists()
    # what each row rests on: the model, each condition's Cs(0) and feedback rate
    assert summary["model"]["training_sequences"] == len(load_model(model_dir).latent_codes)
    assert summary["conditions"]["fast"]["rests_on"]["slow_context"].startswith("the fast search from the learned")
    assert summary["conditions"]["mean"]["rests_on"]["slow_context"] == "the mean of the training codes"
    assert summary["conditions"]["fast"]["rests_on"]["generation_feedback_rates"] == [
        load_model(model_dir).config.model.mtrnn.feedback_rate_generation]
    assert "| condition | Cs(0) from | generation feedback rate |" in text and "no demonstrator in this study" in text
    assert f"The model conditions ran `{model_dir}`" in text

    ran_again: list[str] = []
    generalization(model_dir, out, seeds=1, world_preset="tiny", conditions=("fast", "mean"),
                   ingredients_file=str(own_file), workers=1, progress=ran_again.append)
    assert ran_again == []  # every trial was already recorded


def test_the_command_refuses_a_bad_preset_conditions_or_ingredient_file(model_dir, tmp_path):
    runner = CliRunner()
    base = ["experiment", "generalization", "--model", str(model_dir), "--out", str(tmp_path / "g")]
    bad_preset = runner.invoke(app, base + ["--preset", "huge"])
    assert bad_preset.exit_code == 2 and "huge" in bad_preset.output
    bad_condition = runner.invoke(app, base + ["--conditions", "guess"])
    assert bad_condition.exit_code == 2 and "guess" in bad_condition.output
    broken = tmp_path / "broken.toml"
    broken.write_text("[[ingredient]]\nname = 'x'\n")
    bad_file = runner.invoke(app, base + ["--ingredients", str(broken)])
    assert bad_file.exit_code == 2 and str(broken) in bad_file.output and "Traceback" not in bad_file.output
    assert not (tmp_path / "g").exists()


def test_random_ingredients_run_beside_the_others_written_down_and_resumable(model_dir, own_file, tmp_path):
    out = tmp_path / "generalization"
    report = generalization(model_dir, out, seeds=1, world_preset="tiny", conditions=("mean",),
                            ingredients_file=str(own_file), random_count=2, random_seed=3, workers=1)
    drawn = out / "random_ingredients" / "ingredients.toml"
    names = load_catalogue(drawn).names()
    assert names == random_ingredients(default_catalogue(), 2, 3).names()
    summary = json.loads((out / "random_ingredients" / "summary.json").read_text())
    assert summary["conditions"]["mean"]["planned"] == 2
    assert sorted(summary["conditions"]["mean"]["per_ingredient"]) == sorted(
        f"{name} {'1' if 'block' in name else '600'}" for name in names)
    text = report.read_text()
    assert "## Side by side" in text and "random ingredients (2, seed 3): right tool first / served" in text
    assert "untrained ingredients: right tool first / served" in text

    ran_again: list[str] = []
    generalization(model_dir, out, seeds=1, world_preset="tiny", conditions=("mean",),
                   ingredients_file=str(own_file), random_count=2, random_seed=3, workers=1, progress=ran_again.append)
    assert ran_again == []
    with pytest.raises(ToolsenseError, match=r"ingredients\.toml: field 'ingredient': drawn with other settings"):
        random_ingredient_file(out / "random_ingredients", 2, 4)
    other_seed: list[str] = []
    with pytest.raises(ToolsenseError, match="drawn with other settings"):  # refused before any trial runs
        generalization(model_dir, out, seeds=2, world_preset="tiny", conditions=("mean",),
                       ingredients_file=str(own_file), random_count=2, random_seed=4, workers=1,
                       progress=other_seed.append)
    assert other_seed == []


def test_a_demonstrator_only_run_keeps_what_the_summary_said_of_the_model(model_dir, own_file, tmp_path):
    out = tmp_path / "study"
    specs = generalization_trials(1, str(own_file))
    first = evaluate(model_dir, out, specs, ("mean",), workers=1, ingredients_file=str(own_file),
                     settings=EvaluateSettings(world_preset="tiny"))
    again = evaluate(model_dir, out, specs, ("demonstrator",), workers=1, ingredients_file=str(own_file),
                     settings=EvaluateSettings(world_preset="tiny"))
    assert again["model"] == first["model"] and set(again["conditions"]) == {"mean", "demonstrator"}
    assert again["conditions"]["demonstrator"]["rests_on"]["slow_context"].startswith("none")
