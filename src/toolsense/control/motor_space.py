"""The arm's motor values in a model's motor space (``ModelConfig.motor_space``), and back.

``joints``: the 6 arm joint angles, as the paper's robot learns them. ``grip_pose``: the grip
point's position and the hand's rotation vector (`toolsense.world.kinematics.pose_vector`); the
robot still takes joint targets, so each generated pose goes through inverse kinematics,
warm-started at the previous command. The 7th value, the gripper opening, passes through.
"""

from __future__ import annotations

import numpy as np

from ..world.kinematics import ArmIK, pose_from_vector, pose_vector


def motor_values(ik: ArmIK | None, motor: np.ndarray, motor_space: str) -> np.ndarray:
    """(T, 7) rows of 6 arm joint angles and the opening, in ``motor_space``."""
    motor = np.asarray(motor, dtype=np.float64)
    if motor_space == "joints":
        return motor
    if ik is None:
        raise ValueError(f"motor space {motor_space!r}: needs the arm's kinematics (ArmIK)")
    poses = np.array([pose_vector(ik.forward(row[:6])) for row in motor]).reshape(-1, 6)
    return np.concatenate([poses, motor[:, 6:7]], axis=1)


def joint_targets(ik: ArmIK | None, values: np.ndarray, motor_space: str, previous_arm: np.ndarray) -> np.ndarray:
    """(7,) arm joint targets and opening for one row of motor values in ``motor_space``."""
    values = np.asarray(values, dtype=np.float64)
    if motor_space == "joints":
        return values.copy()
    if ik is None:
        raise ValueError(f"motor space {motor_space!r}: needs the arm's kinematics (ArmIK)")
    arm = ik.track(pose_from_vector(values[:6]), previous_arm)
    return np.concatenate([arm, values[6:7]])
