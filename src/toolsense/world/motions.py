"""The world's fixed motions: the stirring of the active perception part and the home pose.

The paper stirs "back and forth from the right end to the left end of the pot with a wooden
spatula", the same motion every trial, for 14.2 s (142 steps at 10 Hz). Here the motion is a
Cartesian path of the grip point, turned into joint targets by IK once per layout: descend into
the pot at its centre (straight down at a wall would wedge the grains against it), sweep to the
right end, to the left end and back, and rise out again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .kinematics import ArmIK, Pose
from .layout import KitchenLayout
from .tools import SPATULA_BLADE_HALF, SPATULA_HANDLE_BELOW_GRIP


@dataclass(frozen=True)
class StirSettings:
    """Shape of the stirring motion (the paper's is fixed; so is ours, but it is a setting)."""

    amplitude: float = 0.03  # half the right-left sweep (m): the blade never comes within a block of the wall
    period: float = 2.4  # one right-left-right sweep (s)
    descend_seconds: float = 1.2
    rise_seconds: float = 1.2
    lift: float = 0.10  # height above stirring depth at the start and end (m)
    blade_clearance: float = 0.012  # blade bottom above the pot bottom while stirring (m)


def _smooth(s: float) -> float:
    """Cosine ease from 0 to 1, zero velocity at both ends (no jerk into the F/T sensor)."""
    s = min(max(s, 0.0), 1.0)
    return 0.5 - 0.5 * math.cos(math.pi * s)


def stir_grip_path(layout: KitchenLayout, steps: int, control_hz: float, settings: StirSettings) -> np.ndarray:
    """Grip-point positions (steps + 1, 3): the pose before the first step, then one per step."""
    blade_bottom_below_grip = SPATULA_HANDLE_BELOW_GRIP + 2 * SPATULA_BLADE_HALF[2]
    depth_z = layout.pot_bottom_z + settings.blade_clearance + blade_bottom_below_grip
    x, y_centre = layout.pot_center
    duration = steps / control_hz
    rise_start = max(duration - settings.rise_seconds, settings.descend_seconds)
    path = []
    for k in range(steps + 1):
        t = k / control_hz
        if t <= settings.descend_seconds:
            y = y_centre
            z = depth_z + settings.lift * (1 - _smooth(t / settings.descend_seconds))
        else:
            phase = (min(t, rise_start) - settings.descend_seconds) / settings.period
            y = y_centre - settings.amplitude * math.sin(2 * math.pi * phase)  # right (-y) first
            z = depth_z + settings.lift * _smooth((t - rise_start) / settings.rise_seconds) if t > rise_start else depth_z
        path.append((x, y, z))
    return np.array(path)


HAND_DOWN = np.eye(3)  # gripper frame aligned with the world: fingers down, closing along y


@lru_cache(maxsize=8)
def _stir_joint_targets(layout: KitchenLayout, steps: int, control_hz: float, settings: StirSettings) -> np.ndarray:
    ik = ArmIK(layout)
    path = stir_grip_path(layout, steps, control_hz, settings)
    q = np.zeros(6)
    targets = []
    for position in path:
        q = ik.solve(Pose(position, HAND_DOWN), q, tolerance=2e-4, rotation_tolerance=2e-3)
        targets.append(q)
    return np.array(targets)


def stir_joint_targets(layout: KitchenLayout, steps: int, control_hz: float,
                       settings: StirSettings = StirSettings()) -> np.ndarray:
    """Arm joint targets (steps + 1, 6); row 0 is the home pose the episode starts from."""
    return _stir_joint_targets(layout, steps, control_hz, settings).copy()


def home_pose(layout: KitchenLayout, control_hz: float = 10.0, settings: StirSettings = StirSettings()) -> np.ndarray:
    """The home joint angles: hand down above the pot's centre (where stirring starts)."""
    return stir_joint_targets(layout, 1, control_hz, settings)[0]
