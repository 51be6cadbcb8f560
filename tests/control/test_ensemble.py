"""Several models driving as one: identical members are the single model, the vote picks the drivers."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

import toolsense  # noqa: F401
from tiny_model import tiny_trained_model
from toolsense.control import ensemble as ensembles
from toolsense.control.closed_loop import ClosedLoop, LoopError, LoopSettings
from toolsense.control.ensemble import EnsembleGenerator, EnsembleLoop, majority, predicted_grasp
from toolsense.model import load_model, save_model
from toolsense.perception.error_regression import RegressionSettings
from toolsense.world import Kitchen, default_catalogue
from toolsense.world.kinematics import ArmIK, Pose

PER_TRIAL = ("search_seconds", "step_ms", "ensemble")  # wall-clock times, and what only an ensemble has


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tiny")
    model, world = tiny_trained_model(folder)
    other = load_model(save_model(model, folder / "saved"))
    with torch.no_grad():
        other.mtrnn.weight.add_(0.05 * torch.randn(other.mtrnn.weight.shape, generator=torch.Generator().manual_seed(3)))
    return model, other, world


def _trial(loop, world, seed: int = 2):
    kitchen = Kitchen(default_catalogue()["rice"], 300.0, world)
    try:
        return loop.run(kitchen, seed, keep_arrays=True)
    finally:
        kitchen.close()


def test_an_ensemble_of_one_model_twice_is_that_model_bit_for_bit(tiny):
    model, _, world = tiny
    single = _trial(ClosedLoop(model), world)
    twice = _trial(EnsembleLoop([model, model]), world)
    assert np.array_equal(single.arrays["command"], twice.arrays["command"])
    alone = {key: value for key, value in single.to_dict().items() if key not in PER_TRIAL}
    assert alone == {key: value for key, value in twice.to_dict().items() if key not in PER_TRIAL}
    assert single.ensemble is None and [entry["drove"] for entry in twice.ensemble] == [True, True]
    assert twice.ensemble[0]["slow_state"] == twice.ensemble[1]["slow_state"] == single.slow_state


def test_the_members_that_recognised_the_majoritys_tool_drive(tiny, monkeypatch):
    model, other, world = tiny
    votes = iter(["turner", "ladle", "ladle"])
    monkeypatch.setattr(ensembles, "predicted_grasp", lambda *_: next(votes))
    record = _trial(EnsembleLoop([model, other, model], names=["a", "b", "c"]), world)
    assert [(entry["model"], entry["grasp"], entry["drove"]) for entry in record.ensemble] == \
        [("a", "turner", False), ("b", "ladle", True), ("c", "ladle", True)]
    assert {entry["recognised_tool"] for entry in record.ensemble} <= {"ladle", "turner"}
    assert record.slow_state == record.ensemble[1]["slow_state"]  # the first driver's keys
    assert record.ensemble[0]["slide_frame"] is None and record.ensemble[1]["slide_frame"] is not None
    monkeypatch.undo()
    differing = _trial(EnsembleLoop([model, other]), world)  # the tiny models hold still: no grasp foreseen
    assert [(entry["grasp"], entry["drove"]) for entry in differing.ensemble] == [(None, True), (None, True)]
    assert not np.array_equal(differing.arrays["command"], _trial(ClosedLoop(model), world).arrays["command"])


def test_the_command_is_the_drivers_mean_and_their_median_opening():
    class Fixed:
        def __init__(self, action):
            self.action, self.seen = np.asarray(action, dtype=float), []

        def command(self, previous):
            return self.action

        def observe(self, observation, command):
            self.seen.append(command)

    members = [Fixed([0.0] * 6 + [0.00, 10.0]), Fixed([0.3] * 6 + [0.06, 20.0]), Fixed([0.6] * 6 + [0.05, 30.0])]
    generator = EnsembleGenerator(members)
    command = generator.command(np.zeros(7))
    assert np.allclose(command[:6], 0.3) and command[6] == 0.05 and command[7] == 20.0
    generator.observe(None, command)
    assert all(member.seen == [command] for member in members)  # every member sees what was sent
    assert majority(["ladle", "turner"]) == "ladle" and majority(["ladle", "turner", "turner"]) == "turner"
    assert majority([None, "ladle", None]) == "ladle" and majority([None, None]) is None


def test_a_foreseen_grasp_is_the_rack_place_where_the_gripper_would_close(tiny):
    _, _, world = tiny
    kitchen = Kitchen(default_catalogue()["rice"], 300.0, world)
    ik = ArmIK(kitchen.layout)
    home = ik.forward(kitchen.command[:6])
    rest = kitchen.layout.rest_xy("ladle")
    at_rack = ik.solve_near(Pose(np.array([rest[0], rest[1], home.position[2]]), home.rotation), kitchen.command[:6])
    kitchen.close()

    class Still:  # a network whose state never changes
        step = staticmethod(lambda internal, io_input: internal)
        prediction = staticmethod(lambda internal: internal)

    class Reaching:  # a loop whose hand, closed at first (the spatula's), opens, goes to the ladle's
        settings = LoopSettings()  # rack place and closes there after 3 steps
        model = SimpleNamespace(mtrnn=Still())

        def __init__(self, closes: bool) -> None:
            self.steps, self.closes = 0, closes

        def action_from(self, prediction, previous):
            self.steps += 1
            if self.steps == 1:
                return np.concatenate([previous[:6], [0.0, 20.0]])
            closed = self.closes and self.steps > 3
            return np.concatenate([at_rack, [0.0 if closed else 0.06, 20.0]])

    state = SimpleNamespace(internal=None, prediction=None)
    assert predicted_grasp(Reaching(closes=True), state, kitchen.command, ik) == "ladle"
    assert predicted_grasp(Reaching(closes=False), state, kitchen.command, ik) is None


def test_an_ensemble_needs_two_models_and_no_search_during_the_motion(tiny):
    model, other, _ = tiny
    with pytest.raises(LoopError, match="at least 2 models"):
        EnsembleLoop([model])
    with pytest.raises(LoopError, match="field 'regression'"):
        EnsembleLoop([model, other], LoopSettings(regression=RegressionSettings()))
