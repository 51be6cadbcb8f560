"""The plan follower: it sees the arm's deviation, corrects it, and its recorded command answers it."""

from __future__ import annotations

import numpy as np
import pytest

from toolsense.control.demonstrator import Demonstrator
from toolsense.control.tracking import (BLIND, RECOVERY, ROBUST, PlanFollower, TrackingSettings, expected_arm_path,
                                        smooth_joint_error)
from toolsense.world import Kitchen, default_catalogue, world_preset

SEED = 0


@pytest.fixture(scope="module")
def kitchen():
    world = world_preset("quick").replace(render=False, stir_steps=30)
    kitchen = Kitchen(default_catalogue()["bacon"], 1, world)
    yield kitchen
    kitchen.close()


def _motion(kitchen: Kitchen) -> np.ndarray:
    kitchen.perception_part(SEED)
    actions, _ = Demonstrator(np.random.default_rng(SEED)).plan(kitchen)
    return actions


def test_the_servo_response_the_follower_assumes_is_the_arms(kitchen):
    kitchen.reset(SEED)
    hold = np.concatenate([kitchen.arm_angles, kitchen.command[6:]])
    for _ in range(3):
        kitchen.step(hold)
    before = kitchen.arm_angles
    moved = hold.copy()
    moved[:6] += 0.01
    response = []
    for _ in TrackingSettings().servo_response:
        kitchen.step(moved)
        response.append(float(np.mean(kitchen.arm_angles - before)) / 0.01)
    assert np.allclose(response, TrackingSettings().servo_response, atol=0.08), response


def test_a_constant_joint_error_is_taken_back_within_a_few_steps(kitchen):
    actions = _motion(kitchen)
    expected = expected_arm_path(kitchen, actions)
    offsets = np.zeros_like(actions)
    offsets[:, :6] = 0.02
    follower = PlanFollower(kitchen, actions, ROBUST, offsets)
    deviations = []
    for step in range(40):
        kitchen.step(follower(step)[1])
        deviations.append(np.abs(kitchen.arm_angles - expected[step]).max())
    assert deviations[0] > 0.005  # the error shows before it is answered ...
    assert max(deviations[10:]) < 0.002, np.round(deviations, 4)  # ... and is gone once it is


def test_a_smooth_drift_is_rejected_and_blind_execution_keeps_it(kitchen):
    actions = _motion(kitchen)
    expected = expected_arm_path(kitchen, actions)
    offsets = smooth_joint_error(0.025, len(actions), SEED)
    largest = {}
    for name, settings in (("blind", BLIND), ("robust", ROBUST)):
        kitchen.perception_part(SEED)
        follower = PlanFollower(kitchen, actions, settings, offsets)
        worst = 0.0
        for step in range(120):
            kitchen.step(follower(step)[1])
            if step >= 30:
                worst = max(worst, float(np.abs(kitchen.arm_angles - expected[step]).max()))
        largest[name] = worst
    assert largest["blind"] > 0.02 and largest["robust"] < 0.2 * largest["blind"], largest


def test_a_recovery_command_depends_only_on_the_deviation_it_answers(kitchen):
    """The recorded command is the plan minus the gain times the measured deviation: the
    perturbation sent on top of it is not in it, so it averages out of what a learner learns."""
    actions = _motion(kitchen)
    expected = expected_arm_path(kitchen, actions)
    offsets = smooth_joint_error(0.015, len(actions), SEED)
    follower = PlanFollower(kitchen, actions, RECOVERY, offsets)
    for step in range(30):
        deviation = kitchen.arm_angles - expected[step - 1] if step else np.zeros(6)
        command, sent = follower(step)
        assert np.allclose(command[:6], actions[step, :6] - RECOVERY.proportional * deviation)
        assert np.allclose(command[6:], actions[step, 6:])
        assert np.allclose(sent, command + offsets[step])
        kitchen.step(sent)


def test_a_plan_replaced_midway_is_followed_with_the_drift_still_rejected(kitchen):
    """From the step a replanner answers, the commands are the new plan's, and the disturbance
    the follower had estimated carries over: the arm does not jump when the plan changes."""
    actions = _motion(kitchen)
    at = 40
    rest = np.repeat(actions[at - 1:at], len(actions) - at, axis=0)  # hold still from there on
    rest[:, 0] += np.linspace(0.0, 0.1, len(rest))  # ... but turn the base slowly
    asked = []

    def replanner(kitchen_, step, planned):
        asked.append(step)
        assert planned.shape == actions.shape
        return rest if step == at else None

    offsets = np.zeros_like(actions)
    offsets[:, :6] = 0.02
    follower = PlanFollower(kitchen, actions, ROBUST, offsets, replanner)
    deviations = []
    for step in range(at + 30):
        command, sent = follower(step)
        if step >= at:
            assert np.allclose(command[6:], rest[step - at, 6:])
            deviations.append(np.abs(kitchen.arm_angles - follower.expected[step - 1]).max())
        kitchen.step(sent)
    assert asked == list(range(at + 30)) and follower.replanned_at == [at]
    assert np.array_equal(follower.plan[at:], rest) and np.array_equal(follower.plan[:at], actions[:at])
    assert max(deviations) < 0.002, np.round(deviations, 4)


def test_settings_out_of_range_are_refused():
    with pytest.raises(ValueError, match="tracking.rejection"):
        TrackingSettings(rejection=1.5)
    with pytest.raises(ValueError, match="tracking.servo_response"):
        TrackingSettings(servo_response=(0.5, 0.2))
