"""Collection bookkeeping: seeds, retries, giving up, skipping what is complete, the manifest.

The demonstrator's own success is tested with the demonstrator; here the motion part is a policy
that never moves, so every trial fails at tool selection and is retried.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import toolsense  # noqa: F401
from toolsense.data.episodes import write_episode
from toolsense.data.recording import record_episode
from toolsense.experiments.collect import CollectSettings, EpisodeSpec, collect, plan_specs, trial_seed
from toolsense.world import Kitchen, default_catalogue, world_preset


def still_planner_factory(kitchen: Kitchen, rng: np.random.Generator):
    def plan(k: Kitchen):
        return np.repeat(k.command[None], k.config.motion_steps, axis=0), {"policy": "still"}

    return plan


SETTINGS = CollectSettings(world_preset="tiny", repetitions=2, max_attempts=2, ingredients=("bread",), amounts=(1.0,))


def test_paper_plan_is_48_episodes_with_distinct_seeds():
    specs = plan_specs(CollectSettings())
    assert len(specs) == 48
    assert len({(s.ingredient, s.amount) for s in specs}) == 12
    seeds = {trial_seed(0, s, a) for s in specs for a in range(3)}
    assert len(seeds) == 48 * 3
    assert trial_seed(0, specs[5], 1) == trial_seed(0, specs[5], 1)


def test_more_repetitions_extend_a_collection_without_changing_its_episodes():
    four = plan_specs(CollectSettings())
    eight = plan_specs(dataclasses.replace(CollectSettings(), repetitions=8))
    assert len(eight) == 96 and {s.name for s in four} < {s.name for s in eight}
    by_name = {s.name: s for s in eight}
    assert all(trial_seed(0, s, a) == trial_seed(0, by_name[s.name], a) for s in four for a in range(3))


def test_failed_trials_are_retried_then_given_up_and_recorded(tmp_path):
    report = collect(tmp_path, SETTINGS, workers=1, planner_factory=still_planner_factory)
    assert report.kept == 0 and report.retries == 4 and sorted(report.failed) == ["bread_1_rep0", "bread_1_rep1"]
    manifest = json.loads((tmp_path / "collect.json").read_text())
    assert manifest["planned"] == ["bread_1_rep0", "bread_1_rep1"] and manifest["complete"] == []
    assert all("tool_selection" in failure for e in manifest["episodes"] for failure in e["failures"])
    assert not list(tmp_path.glob("*.h5")) and not list(tmp_path.glob(".*.part*"))


def test_complete_episodes_are_skipped_on_rerun(tmp_path):
    config = world_preset("tiny")
    kitchen = Kitchen(default_catalogue()["bread"], 1, config)
    episode, _ = record_episode(kitchen, seed=1, planner=still_planner_factory(kitchen, np.random.default_rng(0)))
    write_episode(tmp_path / f"{EpisodeSpec('bread', 1.0, 0, 0).name}.h5", episode)
    report = collect(tmp_path, SETTINGS, workers=1, planner_factory=still_planner_factory)
    assert report.skipped == 1 and report.failed == ["bread_1_rep1"]
    manifest = json.loads((tmp_path / "collect.json").read_text())
    assert manifest["complete"] == ["bread_1_rep0"]


def _unreachable(k: Kitchen):
    from toolsense.world.kinematics import IKError

    raise IKError("grip point cannot reach [9, 9, 9]")


def unreachable_factory(kitchen: Kitchen, rng: np.random.Generator):
    return _unreachable


def test_a_trial_without_a_reachable_plan_is_a_failed_attempt_not_a_crash(tmp_path):
    report = collect(tmp_path, SETTINGS, workers=1, planner_factory=unreachable_factory)
    assert report.kept == 0 and sorted(report.failed) == ["bread_1_rep0", "bread_1_rep1"]
    manifest = json.loads((tmp_path / "collect.json").read_text())
    assert all("no plan" in failure for e in manifest["episodes"] for failure in e["failures"])


def _exploding(k: Kitchen):
    from toolsense.world.kitchen import WorldUnstableError

    raise WorldUnstableError("a body moves at 99.0 m/s at t=1.000 s (limit 8.0)")


def exploding_factory(kitchen: Kitchen, rng: np.random.Generator):
    return _exploding


def test_unstable_trials_are_retried_and_counted_apart(tmp_path):
    report = collect(tmp_path, SETTINGS, workers=1, planner_factory=exploding_factory)
    assert report.kept == 0 and report.invalid == 4 and report.retries == 4
    manifest = json.loads((tmp_path / "collect.json").read_text())
    assert all(e["invalid"] == 2 for e in manifest["episodes"])
    assert all("unstable" in failure for e in manifest["episodes"] for failure in e["failures"])


def test_a_folder_collected_with_another_perturbation_is_not_resumed_into(tmp_path):
    from toolsense.control.tracking import RECOVERY
    from toolsense.data.episodes import DatasetError
    from toolsense.experiments.collect import _check_resumable

    (tmp_path / "collect.json").write_text(json.dumps({"settings": dataclasses.asdict(SETTINGS)}))
    perturbed = dataclasses.replace(SETTINGS, joint_error=0.01, tracking=RECOVERY)
    with pytest.raises(DatasetError, match=r"collect\.json: field 'settings\.joint_error'"):
        collect(tmp_path, perturbed, workers=1)  # refused before any trial
    with pytest.raises(DatasetError, match=r"field 'settings\.base_seed'"):
        _check_resumable(tmp_path, dataclasses.replace(SETTINGS, base_seed=7))
    _check_resumable(tmp_path, dataclasses.replace(SETTINGS, repetitions=3, max_attempts=9))  # more of the same
    from toolsense.control.scripted import SlideSettings

    with pytest.raises(DatasetError, match=r"field 'settings\.slide'"):
        _check_resumable(tmp_path, dataclasses.replace(SETTINGS, slide=SlideSettings.from_fields({"yaw_range_deg": [-30, 30]})))
    with pytest.raises(DatasetError, match=r"field 'settings\.policy'"):
        _check_resumable(tmp_path, dataclasses.replace(SETTINGS, policy="runs/model"))
    with pytest.raises(DatasetError, match=r"field 'settings\.rehearsals'"):
        _check_resumable(tmp_path, dataclasses.replace(SETTINGS, rehearsals=4))
    with pytest.raises(DatasetError, match=r"field 'settings\.grip_margin'"):
        _check_resumable(tmp_path, dataclasses.replace(SETTINGS, grip_margin=4.0))


def test_a_grip_margin_is_a_force_within_the_grippers_and_not_beside_a_policy():
    for bad in (-1.0, 41.0, float("nan")):
        with pytest.raises(ValueError, match="grip_margin"):
            dataclasses.replace(SETTINGS, grip_margin=bad)
    with pytest.raises(ValueError, match="grip_margin"):
        dataclasses.replace(SETTINGS, grip_margin=4.0, policy="runs/model")


def test_rehearsals_are_a_whole_number_and_not_beside_a_policy():
    with pytest.raises(ValueError, match="rehearsals"):
        dataclasses.replace(SETTINGS, rehearsals=0)
    with pytest.raises(ValueError, match="rehearsals"):
        dataclasses.replace(SETTINGS, rehearsals=2.5)
    with pytest.raises(ValueError, match="rehearsals"):
        dataclasses.replace(SETTINGS, rehearsals=3, policy="runs/model")
