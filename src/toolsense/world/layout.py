"""Where everything stands in the kitchen, and the robot's dimensions: fixed for every trial.

Frame: x points away from the robot, y to its left, z up; metres, kilograms, seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ARM_JOINTS = tuple(f"rarm_joint{i}" for i in range(6))
FINGER_JOINTS = ("finger_left", "finger_right")
TOOLS = ("ladle", "turner", "spatula")

# Nextage Open right arm: joint offsets from the parent joint (m) and axes, from its published
# kinematics; joint ranges rounded from its data sheet (rad).
NEXTAGE_CHEST_HEIGHT = 0.267
NEXTAGE_ARM = (
    # name, offset from parent, axis, range, armature, position gain, damping gain
    ("rarm_joint0", (0.04, -0.135, 0.1015), (0, 0, 1), (-1.53, 1.53), 0.10, 1500.0, 120.0),
    ("rarm_joint1", (0.0, 0.0, 0.066), (0, 1, 0), (-2.44, 1.05), 0.10, 1500.0, 120.0),
    ("rarm_joint2", (0.0, -0.095, -0.25), (0, 1, 0), (-2.75, 1.0), 0.08, 1000.0, 80.0),
    ("rarm_joint3", (0.1805, 0.0, -0.03), (1, 0, 0), (-2.87, 2.87), 0.03, 300.0, 20.0),
    ("rarm_joint4", (0.1495, 0.0, 0.0), (0, 1, 0), (-1.75, 1.75), 0.03, 300.0, 20.0),
    ("rarm_joint5", (0.0, 0.0, -0.1335), (0, 0, 1), (-2.84, 2.84), 0.02, 200.0, 14.0),
)
NEXTAGE_LINK_RADII = (0.05, 0.045, 0.04, 0.035, 0.03, 0.03)
NEXTAGE_LINK_MASSES = (1.2, 1.6, 1.2, 0.9, 0.6, 0.4)


@dataclass(frozen=True)
class KitchenLayout:
    """Where things stand. Fixed for every trial, as in the paper (the rack never moves)."""

    table_height: float = 0.70
    table_center: tuple[float, float] = (0.45, -0.05)
    table_half: tuple[float, float] = (0.32, 0.55)
    waist_height: float = 0.72  # shoulder about 0.45 m above the table, as at a Nextage workbench
    pot_center: tuple[float, float] = (0.47, -0.08)
    # A small pot (17 cm across) keeps a 300 ml bed deep enough for a ladle to scoop from.
    pot_radius: float = 0.085
    pot_height: float = 0.07
    bowl_center: tuple[float, float] = (0.45, 0.11)  # the right arm cannot tip a ladle out further left
    bowl_radius: float = 0.08
    bowl_height: float = 0.05
    # The rack: each tool hangs upright at a fixed place (x, y of its grasp point), right of the pot.
    ladle_rest: tuple[float, float] = (0.47, -0.27)
    turner_rest: tuple[float, float] = (0.31, -0.27)
    spatula_parking: tuple[float, float, float] = (0.0, -0.65, 0.05)
    head_eye: tuple[float, float, float] = (0.09, -0.035, 0.0)  # right eye, from the head joint
    camera_target: tuple[float, float, float] = (0.48, -0.04, 0.0)  # on the table surface
    camera_fovy: float = 58.0

    def inside_pot(self, points: np.ndarray, above_rim: float = 0.02) -> np.ndarray:
        """Which of ``points`` (N, 3) lie within the pot's radius and below its rim plus ``above_rim``."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        horizontal = np.linalg.norm(points[:, :2] - np.asarray(self.pot_center), axis=1)
        return (horizontal < self.pot_radius) & (points[:, 2] < self.pot_bottom_z + self.pot_height + above_rim)

    def rest_xy(self, tool: str) -> tuple[float, float]:
        return {"ladle": self.ladle_rest, "turner": self.turner_rest}[tool]

    @property
    def pot_bottom_z(self) -> float:
        return self.table_height + 0.006

    @property
    def head_position(self) -> np.ndarray:
        chest = np.array([0.0, 0.0, self.waist_height + NEXTAGE_CHEST_HEIGHT])
        return chest + np.array([0.0, 0.0, 0.302 + 0.066]) + np.array(self.head_eye)
