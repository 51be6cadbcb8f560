"""Inverse kinematics of the arm with mink, on a robot-only copy of the kitchen model.

A separate small model keeps IK independent of how many ingredient bodies the scene holds; the
arm's joints come first in both models, so joint vectors carry over unchanged. The copy's wrist
is rigid: with ``WorldConfig.wrist_spring`` set, plans are for the compliant wrist at its stop.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ToolsenseError
from .layout import ARM_JOINTS, KitchenLayout
from .scene import add_fixtures, add_robot
from .tools import working_point


class IKError(ToolsenseError, RuntimeError):
    """The arm cannot reach a requested pose within tolerance."""


@dataclass(frozen=True)
class Pose:
    """A target for the grip point: position (m) and rotation matrix of the gripper frame."""

    position: np.ndarray
    rotation: np.ndarray


def pose_vector(pose: Pose) -> np.ndarray:
    """(6,): the grip point's position (m) and its rotation vector (rad) in the world frame.

    The world frame is the upright hand of the stirring (``tool_rotation(0, 0)`` is the
    identity), and every tilt the tasks use stays well within 180 deg of it, where rotation
    vectors are smooth.
    """
    return np.concatenate([pose.position, Rotation.from_matrix(pose.rotation).as_rotvec()])


def pose_from_vector(vector: np.ndarray) -> Pose:
    """Inverse of `pose_vector`."""
    vector = np.asarray(vector, dtype=np.float64)
    return Pose(vector[:3].copy(), Rotation.from_rotvec(vector[3:6]).as_matrix())


def held_tool_point(pose: Pose, tool: str) -> np.ndarray:
    """World position of ``tool``'s working point (cup or blade centre) in a hand at ``pose``,
    held the way the rack presents it."""
    return pose.position + pose.rotation @ working_point(tool)


def build_robot_model(layout: KitchenLayout) -> mujoco.MjModel:
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    add_fixtures(spec, layout)
    add_robot(spec, layout)
    return spec.compile()


class ArmIK:
    """Differential IK (mink + daqp) for the grip point, with joint limits and a posture prior."""

    def __init__(self, layout: KitchenLayout, posture: np.ndarray | None = None) -> None:
        self.layout = layout
        self.model = build_robot_model(layout)
        self.configuration = mink.Configuration(self.model)
        self.task = mink.FrameTask("grip_point", "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3)
        self.posture_task = mink.PostureTask(self.model, cost=1e-3)
        q = np.zeros(self.model.nq)
        if posture is not None:
            q[: len(posture)] = posture
        self.posture_task.set_target(q)
        self.limits = [mink.ConfigurationLimit(self.model)]
        self.arm_qpos = np.array([self.model.joint(name).qposadr[0] for name in ARM_JOINTS])

    def forward(self, arm_q: np.ndarray) -> Pose:
        """Grip-point pose for arm joint angles."""
        q = np.zeros(self.model.nq)
        q[self.arm_qpos] = arm_q
        self.configuration.update(q)
        data = self.configuration.data
        site = self.model.site("grip_point").id
        return Pose(data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy())

    def working_points(self, arm_targets: np.ndarray, tool: str) -> np.ndarray:
        """(steps, 3) world positions of ``tool``'s working point (cup or blade centre) if held as
        the rack presents it, at each row's first 6 values (arm joint angles)."""
        return np.array([held_tool_point(self.forward(np.asarray(row[:6], dtype=np.float64)), tool)
                         for row in arm_targets]).reshape(-1, 3)

    def solve(self, target: Pose, initial: np.ndarray, *, tolerance: float = 1e-3,
              rotation_tolerance: float = 1e-2, max_iterations: int = 300, dt: float = 0.05,
              accept: float = 5.0) -> np.ndarray:
        """Arm joint angles reaching ``target`` from ``initial``.

        Iterates until within tolerance; after ``max_iterations`` a residual up to ``accept`` times
        the tolerances is still returned (a path sample a millimetre off is harmless), anything
        worse raises IKError.
        """
        position_error, rotation_error = self._descend(target, initial, max_iterations, dt, tolerance,
                                                       rotation_tolerance)
        if position_error < accept * tolerance and rotation_error < accept * rotation_tolerance:
            return self.configuration.q[self.arm_qpos].copy()
        raise IKError(f"grip point cannot reach {np.round(target.position, 3).tolist()}: "
                      f"residual {position_error * 1000:.1f} mm, {rotation_error:.3f} rad")

    def track(self, target: Pose, previous: np.ndarray, iterations: int = 30, dt: float = 0.05,
              tolerance: float = 2e-4, rotation_tolerance: float = 2e-3) -> np.ndarray:
        """Arm joint angles moved from ``previous`` toward ``target``: differential IK steps within
        the joint limits, as close as they get in ``iterations``. Never refuses: a control loop
        must send a command every step, even toward a pose the arm cannot quite reach."""
        self._descend(target, previous, iterations, dt, tolerance, rotation_tolerance)
        return self.configuration.q[self.arm_qpos].copy()

    def _descend(self, target: Pose, initial: np.ndarray, iterations: int, dt: float, tolerance: float,
                 rotation_tolerance: float) -> tuple[float, float]:
        """Differential IK steps from ``initial`` until within tolerance or out of iterations;
        leaves the result in ``self.configuration`` and returns its (position, rotation) error."""
        q = np.zeros(self.model.nq)
        q[self.arm_qpos] = initial
        self.configuration.update(q)
        se3 = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(target.rotation), target.position)
        self.task.set_target(se3)
        for _ in range(iterations):
            error = self.task.compute_error(self.configuration)
            if np.linalg.norm(error[:3]) < tolerance and np.linalg.norm(error[3:]) < rotation_tolerance:
                break
            velocity = mink.solve_ik(self.configuration, [self.task, self.posture_task], dt, solver="daqp",
                                     damping=1e-3, limits=self.limits)
            self.configuration.integrate_inplace(velocity, dt)
        error = self.task.compute_error(self.configuration)
        return float(np.linalg.norm(error[:3])), float(np.linalg.norm(error[3:]))

    def solve_near(self, target: Pose, previous: np.ndarray, seeds: list[np.ndarray] | None = None,
                   **kwargs) -> np.ndarray:
        """IK warm-started at ``previous``; if that fails, the solution nearest it from other seeds.

        Differential IK from one start can stall at a joint limit although the pose is reachable
        from another branch; the seeds (fixed, so results stay deterministic) find that branch.
        """
        try:
            return self.solve(target, previous, **kwargs)
        except IKError as first:
            candidates = []
            for seed in (seeds if seeds is not None else self.default_seeds()):
                try:
                    candidates.append(self.solve(target, seed, **kwargs))
                except IKError:
                    continue
            if not candidates:
                raise first
            return min(candidates, key=lambda q: float(np.linalg.norm(q - previous)))

    def default_seeds(self) -> list[np.ndarray]:
        rng = np.random.default_rng(12345)
        low, high = self.model.jnt_range[:6, 0], self.model.jnt_range[:6, 1]
        return [np.zeros(6)] + [rng.uniform(0.6 * low, 0.6 * high) for _ in range(12)]
