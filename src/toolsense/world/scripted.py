"""Scripted arm motions in Cartesian space: the building block of demonstrators and tests.

A motion is a list of segments, each ending at a grip-point pose with a gripper opening and a grip
strength; in between, position eases smoothly, rotation is slerped, and IK (warm-started) turns
every 10 Hz sample into joint targets. Nothing here cheats: the resulting actions go through
``Kitchen.step`` like any policy's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from .kinematics import ArmIK, IKError, Pose
from .scene import GRASP_IN_GRIPPER, LEVEL_ELEVATION, KitchenLayout, rest_pose, tool_rotation, working_point


@dataclass(frozen=True)
class Segment:
    """Move to ``pose`` over ``duration`` seconds, ramping opening (m) and grip (N) to the values."""

    duration: float
    pose: Pose
    opening: float
    grip: float


def grip_pose_for_tool(tool: str, point: np.ndarray, elevation: float, yaw: float = 0.0,
                       roll: float = 0.0) -> Pose:
    """Grip-point pose that puts the held tool's working point at ``point`` (world)."""
    tool_rot = tool_rotation(elevation, yaw, roll)
    return Pose(np.asarray(point, float) - tool_rot @ working_point(tool), tool_rot @ GRASP_IN_GRIPPER[tool].T)


def rack_grasp_pose(layout: KitchenLayout, tool: str, lift: float = 0.0) -> Pose:
    """Grip pose around a resting tool's handle, ``lift`` m above it."""
    position, rotation = rest_pose(layout, tool)
    return Pose(position + np.array([0.0, 0.0, lift]), rotation @ GRASP_IN_GRIPPER[tool].T)


def _ease(s: float) -> float:
    return 0.5 - 0.5 * math.cos(math.pi * min(max(s, 0.0), 1.0))


def plan(ik: ArmIK, start_q: np.ndarray, start_opening: float, start_grip: float, segments: list[Segment],
         control_hz: float = 10.0) -> np.ndarray:
    """Actions (N, 8) for the segments, starting from arm angles ``start_q``."""
    q = np.asarray(start_q, float).copy()
    pose = ik.forward(q)
    opening, grip = start_opening, start_grip
    actions = []
    for segment in segments:
        steps = max(1, int(round(segment.duration * control_hz)))
        slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([pose.rotation, segment.pose.rotation])))
        try:
            path = []
            q_k = q
            for k in range(1, steps + 1):
                s = _ease(k / steps)
                target = Pose(pose.position + (segment.pose.position - pose.position) * s, slerp([s]).as_matrix()[0])
                q_k = ik.solve(target, q_k, tolerance=1e-3, rotation_tolerance=1e-2)
                path.append(q_k)
        except IKError:
            # The straight Cartesian path leaves the warm-started branch: move in joint space to
            # the segment's end instead (still eased, so no step in the joint targets).
            end = ik.solve_near(segment.pose, q, tolerance=1e-3, rotation_tolerance=1e-2)
            path = [q + (end - q) * _ease(k / steps) for k in range(1, steps + 1)]
        for k, q_k in enumerate(path, start=1):
            actions.append(np.concatenate([q_k, [opening + (segment.opening - opening) * k / steps,
                                                 grip + (segment.grip - grip) * k / steps]]))
        q = path[-1]
        pose, opening, grip = segment.pose, segment.opening, segment.grip
    return np.array(actions)


def pick_from_rack(layout: KitchenLayout, tool: str, grip: float, approach: float = 0.08,
                   lift: float = 0.10) -> list[Segment]:
    """Open above the resting handle, come down onto it, close with ``grip`` N, lift it clear."""
    return [
        Segment(2.0, rack_grasp_pose(layout, tool, lift=approach), 0.06, 2.0),
        Segment(1.0, rack_grasp_pose(layout, tool), 0.06, 2.0),
        Segment(0.8, rack_grasp_pose(layout, tool), 0.0, grip),
        Segment(1.0, rack_grasp_pose(layout, tool, lift=lift), 0.0, grip),
    ]


def scoop(layout: KitchenLayout, tool: str, grip: float, *, start: float, end: float, depth: float,
          tilt: float, y: float | None = None, carry_height: float = 0.20) -> list[Segment]:
    """Dip the held tool into the pot and drag it away from the robot, levelling it, then lift.

    ``start``/``end`` are x offsets from the pot centre for the working point, ``depth`` its height
    above the pot bottom while dragging, ``tilt`` (rad) how far the tool is tipped forward on entry
    (a deep tilt for a ladle's rim to cut into grain, a small one for a turner's blade to slide
    under a block). Dragging away from the robot keeps the handle clear of the pot's near rim.
    """
    level = LEVEL_ELEVATION[tool]
    px, py = layout.pot_center
    y = py if y is None else y
    bottom = layout.pot_bottom_z
    return [
        Segment(2.0, grip_pose_for_tool(tool, np.array([px + start, y, bottom + 0.15]), level + tilt), 0.0, grip),
        Segment(1.5, grip_pose_for_tool(tool, np.array([px + start, y, bottom + depth]), level + tilt), 0.0, grip),
        Segment(2.0, grip_pose_for_tool(tool, np.array([px + end, y, bottom + depth]), level + 0.3 * tilt), 0.0, grip),
        Segment(1.0, grip_pose_for_tool(tool, np.array([px + end, y, bottom + depth + 0.02]), level), 0.0, grip),
        Segment(2.0, grip_pose_for_tool(tool, np.array([px + end, y, bottom + carry_height]), level), 0.0, grip),
    ]


def hold(segment: Segment, seconds: float) -> Segment:
    """Stay where ``segment`` ended for ``seconds``."""
    return Segment(seconds, segment.pose, segment.opening, segment.grip)
