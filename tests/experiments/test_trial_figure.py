"""The trial viewer: one picture per trial, drawn from what the trial kept, changing no record."""

from __future__ import annotations

import json

import imageio.v3 as iio
import numpy as np
import pytest

import toolsense  # noqa: F401
from tiny_model import tiny_trained_model
from toolsense.control.closed_loop import ClosedLoop, LoopSettings
from toolsense.experiments.evaluate import EvaluateSettings, TrialSpec, evaluate
from toolsense.experiments.trial_figure import (FRAMES_TITLE, LOSS_TITLE, TRACES_TITLE, VERDICT_TITLE, draw_trial,
                                                stage_marks, trial_figure)
from toolsense.model import save_model
from toolsense.perception import SearchSettings
from toolsense.world import Kitchen, default_catalogue


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tiny")
    model, world = tiny_trained_model(folder)
    return model, world, save_model(model, folder / "saved")


def _without_times(record: dict) -> dict:
    return {key: value for key, value in record.items() if key not in ("search_seconds", "step_ms")}


def test_a_kept_trial_is_the_same_trial_and_its_figure_shows_frames_traces_loss_and_verdict(tiny, tmp_path):
    model, world, _ = tiny
    loop = ClosedLoop(model, LoopSettings(search=SearchSettings(mode="fast", fast_max_iterations=30)))
    kitchen = Kitchen(default_catalogue()["rice"], 300, world)
    plain = loop.run(kitchen, seed=2)
    kept = loop.run(kitchen, seed=2, keep_arrays=True)
    kitchen.close()
    assert _without_times(kept.to_dict()) == _without_times(plain.to_dict())  # keeping arrays changes nothing
    steps = world.stir_steps + world.motion_steps
    assert kept.arrays["image"].shape[0] == steps and kept.arrays["bowl"].shape == (world.motion_steps,)

    record = kept.to_dict()
    figure = draw_trial(record, kept.arrays, world.stir_steps, world.control_hz)
    titles = [axis.get_title(loc="left") or axis.get_title() for axis in figure.axes]
    frames = [title for title in titles if title.startswith(FRAMES_TITLE)]
    marks = stage_marks(record, steps, world.stir_steps, kept.arrays["bowl"])
    assert len(frames) == len(marks) >= 3  # at least the start, the end of stirring and the end
    assert any("stirring ends" in title for title in frames) and "end" in frames[-1]
    traces = [axis for axis in figure.axes if axis.get_ylabel()]
    assert any(title.startswith(TRACES_TITLE) for title in titles) and len(traces) >= 5
    mark_times = {mark.frame / world.control_hz for mark in marks}
    for axis in traces:  # every trace panel carries every stage as a vertical line
        vertical = {line.get_xdata()[0] for line in axis.get_lines() if len(set(line.get_xdata())) == 1}
        assert mark_times <= vertical
    loss = next(axis for axis in figure.axes if axis.get_title(loc="left") == LOSS_TITLE)
    assert loss.get_yscale() == "log" and len(loss.get_lines()[0].get_xdata()) == len(kept.arrays["search_loss"])
    verdict = next(axis for axis in figure.axes if axis.get_title(loc="left") == VERDICT_TITLE)
    text = verdict.texts[0].get_text()
    assert ("NOT SERVED" if not kept.success else "SERVED") in text and "right tool" in text and "first tool" in text

    path = trial_figure(record, kept.arrays, tmp_path / "trial.png", world.stir_steps, world.control_hz)
    image = iio.imread(path)
    assert image.ndim == 3 and image.shape[0] >= 800 and image.shape[1] >= 1000
    assert [p.name for p in tmp_path.iterdir()] == ["trial.png"]  # written atomically, no leftovers


def test_stage_marks_follow_the_judge_and_merge_one_step():
    record = {"first_tool": "ladle", "stages": {"unit": "ml", "picked_amount": 72.0,
                                                "stage_steps": {"grasped": 3, "left_pot": 5, "dropped": None}}}
    bowl = np.array([0, 0, 0, 0, 0, 0, 10.0, 20.0])
    marks = stage_marks(record, frames=18, stir_steps=10, bowl=bowl)
    assert [(m.label, m.frame) for m in marks] == [
        ("start", 0), ("stirring ends", 9), ("grasped the ladle", 12), ("left the pot with 72 ml", 14),
        ("first in the bowl", 16), ("end", 17)]
    record["stages"]["stage_steps"]["left_pot"] = 8  # the last motion step: one frame, both labels
    assert stage_marks(record, 18, 10)[-1].label == "left the pot with 72 ml / end"


def test_a_study_with_figures_writes_one_picture_per_trial_and_the_same_records(tiny, tmp_path):
    _, _, model_dir = tiny
    specs = [TrialSpec("rice", 300.0, 0)]
    settings = EvaluateSettings(world_preset="tiny")
    conditions = ("fast", "demonstrator")  # two trials: a model's and the demonstrator's
    evaluate(model_dir, tmp_path / "with", specs, conditions, workers=1, settings=settings, figures=True)
    evaluate(model_dir, tmp_path / "without", specs, conditions, workers=1, settings=settings)
    for condition in conditions:
        stem = specs[0].stem
        with_figure = tmp_path / "with" / condition
        without = tmp_path / "without" / condition
        assert (with_figure / f"{stem}.json").read_bytes() == (without / f"{stem}.json").read_bytes()
        assert sorted(p.name for p in with_figure.iterdir()) == [f"{stem}.json", f"{stem}.png"]
        assert iio.imread(with_figure / f"{stem}.png").shape[1] >= 1000
        assert not (without / f"{stem}.png").exists()


def test_the_report_links_the_studies_pictures_of_the_shown_trials(tmp_path):
    from toolsense.experiments.report import write_report

    study = tmp_path / "eval_trained"
    (study / "fast").mkdir(parents=True)
    (study / "fast" / "rice_600_seed0.png").write_bytes(b"png")
    showcase = tmp_path / "showcase"
    showcase.mkdir()
    search = {"final_loss": 0.1, "iterations": 3, "seconds": 1.0}
    (showcase / "showcase.json").write_text(json.dumps({
        "files": [], "search": {"trial": "milk 600 ml", "seed": 0, "paper": search, "fast": search},
        "trials": {"rice_600_seed0": {"first_tool": "ladle", "success": True, "failure": ""},
                   "milk_600_seed0": {"first_tool": None, "success": False, "failure": "tool_selection: no tool"}}}))
    report = write_report(tmp_path, {"trained ingredients": study}, showcase_dir=showcase).read_text()
    assert "| record | video | figure |" in report
    assert "[png](eval_trained/fast/rice_600_seed0.png)" in report and "milk_600_seed0.png" not in report
