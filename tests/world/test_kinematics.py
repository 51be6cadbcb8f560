"""The arm's kinematics: grip poses as vectors, and tracking a pose from the previous command."""

from __future__ import annotations

import numpy as np

import toolsense  # noqa: F401
from toolsense.world.kinematics import ArmIK, Pose, pose_from_vector, pose_vector
from toolsense.world.layout import KitchenLayout
from toolsense.world.tools import tilt_of, tool_rotation


def test_a_grip_pose_survives_the_round_trip_through_its_vector():
    ik = ArmIK(KitchenLayout())
    for q in (np.zeros(6), np.array([0.3, -0.5, 0.8, -0.2, 0.6, 0.4]), np.array([-0.4, 0.2, -0.3, 0.5, -0.7, -1.0])):
        pose = ik.forward(q)
        back = pose_from_vector(pose_vector(pose))
        np.testing.assert_allclose(back.position, pose.position, atol=1e-12)
        np.testing.assert_allclose(back.rotation, pose.rotation, atol=1e-9)
    level = pose_vector(Pose(np.zeros(3), tool_rotation(0.0, 0.0)))
    np.testing.assert_allclose(level[3:], 0.0, atol=1e-12)  # the upright hand is the reference
    tilted = pose_vector(Pose(np.zeros(3), tool_rotation(np.radians(70.0), 0.0)))
    assert abs(np.linalg.norm(tilted[3:]) - np.radians(70.0)) < 1e-9


def test_a_tools_tilt_is_read_back_from_its_rotation_at_any_yaw():
    for tilt in (-1.2, -0.73, 0.0, 0.07, 1.22, 2.0):  # the ladle's sweep, upright, the turner's slide, level
        for yaw in (-2.5, -0.5, 0.0, 0.9, 3.0):
            assert abs(tilt_of(tool_rotation(tilt, yaw)) - tilt) < 1e-9


def test_tracking_reaches_a_nearby_pose_and_approaches_an_unreachable_one():
    ik = ArmIK(KitchenLayout())
    start = np.array([0.3, -0.5, 0.8, -0.2, 0.6, 0.4])
    goal = start + np.array([0.05, -0.04, 0.06, 0.03, -0.05, 0.04])
    q = ik.track(ik.forward(goal), start)
    assert np.linalg.norm(ik.forward(q).position - ik.forward(goal).position) < 5e-4
    far = ik.forward(start)
    far = Pose(far.position + np.array([0.0, 0.0, 2.0]), far.rotation)  # 2 m above: out of reach
    before = np.linalg.norm(ik.forward(start).position - far.position)
    q = ik.track(far, start)
    low, high = ik.model.jnt_range[:6, 0], ik.model.jnt_range[:6, 1]
    assert np.all((q >= low - 1e-9) & (q <= high + 1e-9))
    assert np.linalg.norm(ik.forward(q).position - far.position) < before - 0.05
