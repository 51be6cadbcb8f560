"""Studies of closed-loop trials: recorded per trial, resumable, deterministic, invalid apart."""

from __future__ import annotations

import json

import pytest

import toolsense  # noqa: F401
from tiny_model import tiny_trained_model
from toolsense.experiments import evaluate as evaluation
from toolsense.experiments.evaluate import EvaluateSettings, TrialSpec, evaluate, wilson_interval
from toolsense.model import save_model
from toolsense.world import default_catalogue
from toolsense.world.kitchen import WorldUnstableError

TINY = EvaluateSettings(world_preset="tiny")
SPECS = [TrialSpec("rice", 300.0, 0), TrialSpec("bread", 1.0, 1)]


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tiny")
    model, _ = tiny_trained_model(folder)
    return save_model(model, folder / "saved")


def test_a_study_records_every_trial_resumes_and_repeats_byte_for_byte(model_dir, tmp_path):
    summary = evaluate(model_dir, tmp_path / "a", SPECS, ("fast", "mean"), workers=2, settings=TINY)
    for condition in ("fast", "mean"):
        result = summary["conditions"][condition]
        assert (result["planned"], result["valid"], result["invalid"]) == (2, 2, 0)
        assert result["seeds"] == [0, 1]
        assert set(result["stages"]) == {"tool_selection", "tool_grasping", "picking_up", "pouring", "success"}
        kinds = {spec.ingredient: default_catalogue()[spec.ingredient].kind.value for spec in SPECS}
        assert sum(entry["trials"] for entry in result["per_kind"].values()) == 2
        assert set(result["per_kind"]) == set(kinds.values())
    mean = [json.loads((tmp_path / "a" / "mean" / f"{s.stem}.json").read_text()) for s in SPECS]
    assert mean[0]["slow_state"] == mean[1]["slow_state"]  # no perception: one Cs(0) for all
    assert "search_seconds" not in mean[0] and "step_ms" not in mean[0]
    assert 0.0 <= mean[0]["generation_feedback_rate"] <= 1.0 and 0.0 <= mean[0]["entry_feedback_rate"] <= 1.0
    for spec in SPECS:  # what each trial's ingredient was taken for: the nearest training latent's pair
        nearest = json.loads((tmp_path / "a" / "fast" / f"{spec.stem}.json").read_text())["nearest_training"]
        entry = summary["conditions"]["fast"]["per_ingredient"][f"{spec.ingredient} {spec.amount:g}"]
        assert entry["nearest_training"] == {f"{nearest['ingredient']} {nearest['amount']:g}": 1}

    ran_again: list[str] = []
    evaluate(model_dir, tmp_path / "a", SPECS, ("fast", "mean"), workers=2, settings=TINY, progress=ran_again.append)
    assert ran_again == []  # everything was already recorded
    only_fast = evaluate(model_dir, tmp_path / "a", SPECS, ("fast",), workers=1, settings=TINY)
    assert list(only_fast["conditions"]) == ["fast", "mean"]  # the summary keeps what was recorded before

    evaluate(model_dir, tmp_path / "b", SPECS, ("fast", "mean"), workers=1, settings=TINY)
    for condition in ("fast", "mean"):
        for spec in SPECS:
            name = f"{condition}/{spec.stem}.json"
            assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


def test_a_study_resumed_under_other_settings_or_another_model_is_refused_before_any_trial(model_dir, tmp_path):
    """Resuming must never mix two studies' records: ``study.json`` names what they rest on."""
    import dataclasses

    import torch

    from toolsense.experiments.evaluate import STUDY_JSON, StudyMismatchError
    from toolsense.model import load_model

    out, spec = tmp_path / "study", [SPECS[0]]
    evaluate(model_dir, out, spec, ("mean",), workers=1, settings=TINY)
    record = (out / "mean" / f"{SPECS[0].stem}.json").read_bytes()
    manifest = json.loads((out / STUDY_JSON).read_text())
    assert manifest["settings"]["world_preset"] == "tiny" and len(manifest["model_weights"]) == 64
    with pytest.raises(StudyMismatchError, match=r"study\.json: field 'settings\.wall_margin'"):
        evaluate(model_dir, out, SPECS, ("mean",), workers=1, settings=dataclasses.replace(TINY, wall_margin=0.01))
    other = load_model(model_dir)
    with torch.no_grad():
        other.mtrnn.weight.add_(0.01)
    other_dir = save_model(other, tmp_path / "other")
    with pytest.raises(StudyMismatchError, match="field 'model_weights'"):
        evaluate(other_dir, out, SPECS, ("mean",), workers=1, settings=TINY)
    assert not (out / "mean" / f"{SPECS[1].stem}.json").exists()  # refused before any trial ran
    assert (out / "mean" / f"{SPECS[0].stem}.json").read_bytes() == record
    ran: list[str] = []
    evaluate(model_dir, out, spec, ("mean",), workers=1, settings=TINY, progress=ran.append)
    assert ran == []  # the same study resumes as before

    manifest["settings"].pop("force_limit")  # a manifest written before a setting existed: its default
    (out / STUDY_JSON).write_text(json.dumps(manifest))
    evaluate(model_dir, out, spec, ("mean",), workers=1, settings=TINY)
    (out / STUDY_JSON).write_text("{ not json")
    with pytest.raises(StudyMismatchError, match="not a study manifest"):
        evaluate(model_dir, out, spec, ("mean",), workers=1, settings=TINY)


def test_unstable_physics_is_retried_and_counted_apart(model_dir, tmp_path, monkeypatch):
    from toolsense.control.closed_loop import ClosedLoop

    real_run = ClosedLoop.run
    tried: list[int] = []

    def flaky(self, kitchen, seed, keep_arrays=False):
        tried.append(seed)
        if seed in (0, 1000, 2000, 5):  # seed 0 never runs cleanly; seed 5 does on its first retry
            raise WorldUnstableError(f"a body moves at 99 m/s (seed {seed})")
        return real_run(self, kitchen, seed, keep_arrays)

    monkeypatch.setattr(ClosedLoop, "run", flaky)
    specs = [TrialSpec("rice", 300.0, 0), TrialSpec("rice", 300.0, 5)]
    evaluation._run_group(str(model_dir), "mean", specs, TINY, str(tmp_path), None)
    assert tried == [0, 1000, 2000, 5, 1005]
    never = json.loads((tmp_path / "mean" / "rice_300_seed0.json").read_text())
    assert never["status"] == "invalid" and [a["seed"] for a in never["invalid_attempts"]] == [0, 1000, 2000]
    retried = json.loads((tmp_path / "mean" / "rice_300_seed5.json").read_text())
    assert retried["status"] == "valid" and retried["seed"] == 1005 and retried["requested_seed"] == 5
    summary = evaluation.summarise(tmp_path, specs, ("mean",))["conditions"]["mean"]
    assert (summary["valid"], summary["invalid"], summary["reseeded"]) == (1, 1, 1)
    from toolsense.experiments.report import _tolerance_lines

    assert "1 valid trials re-seeded for unstable physics" in "\n".join(_tolerance_lines({"conditions": {"mean": summary}}))


def test_wilson_interval_matches_the_textbook_values():
    low, high = wilson_interval(43, 60)  # 71.7 %, the paper's best figure over 60 trials
    assert low == pytest.approx(0.5924, abs=1e-3) and high == pytest.approx(0.8151, abs=1e-3)
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_evaluate_command_refuses_bad_conditions_and_models(model_dir, tmp_path):
    from typer.testing import CliRunner

    from toolsense.cli import app

    runner = CliRunner()
    bad = runner.invoke(app, ["evaluate", "--model", str(model_dir), "--out", str(tmp_path), "--conditions", "guess"])
    assert bad.exit_code == 2 and "guess" in bad.output and "Traceback" not in bad.output
    missing = runner.invoke(app, ["evaluate", "--model", str(tmp_path / "nope"), "--out", str(tmp_path)])
    assert missing.exit_code == 2 and "nope" in missing.output
    member = runner.invoke(app, ["evaluate", "--model", str(model_dir), "--out", str(tmp_path),
                                 "--ensemble", str(tmp_path / "gone")])
    assert member.exit_code == 2 and "gone" in member.output and "Traceback" not in member.output
    weight = runner.invoke(app, ["evaluate", "--model", str(model_dir), "--out", str(tmp_path),
                                 "--frame-weight", "measured"])
    assert weight.exit_code == 2 and "--frame-weight" in weight.output and "Traceback" not in weight.output
    assert not (tmp_path / "summary.json").exists()


def test_an_ensemble_study_records_its_members(model_dir, tmp_path):
    import dataclasses

    import torch

    from toolsense.experiments.evaluate import STUDY_JSON, StudyMismatchError
    from toolsense.model import load_model

    other = load_model(model_dir)
    with torch.no_grad():
        other.mtrnn.weight.add_(0.05)
    member = str(save_model(other, tmp_path / "member"))
    settings = dataclasses.replace(TINY, ensemble=(member,))
    summary = evaluate(model_dir, tmp_path / "study", [SPECS[0]], ("fast",), workers=1, settings=settings)
    record = json.loads((tmp_path / "study" / "fast" / f"{SPECS[0].stem}.json").read_text())
    assert [entry["model"] for entry in record["ensemble"]] == [str(model_dir), member]
    assert summary["model"]["ensemble"] == [str(model_dir), member]
    manifest = json.loads((tmp_path / "study" / STUDY_JSON).read_text())
    assert manifest["settings"]["ensemble"] == [member] and len(manifest["ensemble_weights"]) == 1
    with pytest.raises(StudyMismatchError, match="settings.ensemble"):
        evaluate(model_dir, tmp_path / "study", [SPECS[0]], ("fast",), workers=1, settings=TINY)


def test_a_world_the_model_cannot_see_is_refused_before_any_trial(model_dir, tmp_path, monkeypatch):
    from toolsense.control.closed_loop import LoopError
    from toolsense.world import world_preset

    odd = world_preset("tiny").replace(image_width=50, image_height=40)
    monkeypatch.setattr(evaluation, "world_preset", lambda name: odd)
    with pytest.raises(LoopError, match="do not reduce"):
        evaluate(model_dir, tmp_path / "study", SPECS, ("fast",), workers=1, settings=TINY)
    assert not (tmp_path / "study").exists()


def test_every_model_condition_names_a_search():
    for condition in evaluation.CONDITIONS:
        if condition == "demonstrator":
            continue
        settings = evaluation.search_settings(condition, "per_modality")
        assert settings.sensor_balance == "per_modality" and condition.startswith(settings.mode)
    assert evaluation.search_settings("fast").fast_start == "learned"
    assert evaluation.search_settings("fast_from_zero").fast_start == "zero"
    assert evaluation.search_settings("fast_from_random").fast_start == "random"


def test_a_study_with_the_error_regression_says_so_in_its_summary(model_dir, tmp_path):
    from toolsense.perception.error_regression import RegressionSettings

    settings = EvaluateSettings(world_preset="tiny", regression=RegressionSettings(every=10, iterations=3))
    summary = evaluate(model_dir, tmp_path, SPECS[:1], ("fast",), workers=1, settings=settings)
    record = json.loads((tmp_path / "fast" / f"{SPECS[0].stem}.json").read_text())
    assert record["regression_settings"]["every"] == 10 and record["regressions"]
    assert [json.loads(entry)["iterations"] for entry in summary["conditions"]["fast"]["rests_on"]["regression"]] == [3]
    plain = evaluate(model_dir, tmp_path / "plain", SPECS[:1], ("fast",), workers=1, settings=TINY)
    assert plain["conditions"]["fast"]["rests_on"]["regression"] == []
