"""The arm's motor values in a model's motor space (``ModelConfig.motor_space``), and back.

``joints``: the 6 arm joint angles, as the paper's robot learns them. ``grip_pose``: the grip
point's position and the hand's rotation vector (`toolsense.world.kinematics.pose_vector`); the
robot still takes joint targets, so each generated pose goes through inverse kinematics,
warm-started at the previous command. ``slide_frame``: the grip pose, but while a held turner
works in the pot, seen from the frame of the slide it should make (`SlideFrame`): a network
trained so learns one slide, which the loop then lines up with the block it sees. The 7th value,
the gripper opening, passes through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..world.kinematics import ArmIK, Pose, held_tool_point, pose_from_vector, pose_vector
from ..world.layout import KitchenLayout
from ..world.tools import TURNER_BLADE, turner_blade_axes, working_point

# The slide frame's weight falls from 1 to 0 as the turner's blade centre leaves the pot: full
# within the pot's radius and this margin, none this far from the pot's centre (the bowl's pour
# point is 0.175 m away, the rack 0.25 m), smooth between.
FRAME_FULL_MARGIN = 0.005
FRAME_NONE_AT = 0.15
# ... and as the blade rises out of the pot: full up to where the demonstrator lines the blade up
# over the pot (0.10 m above its bottom), none from just below the carrying height (0.16 m), so
# that the frame is gone before the tool turns back toward the bowl and comes home (0.19 m) ...
FRAME_FULL_BELOW_HEIGHT = 0.105
FRAME_NONE_ABOVE_HEIGHT = 0.155
# ... and is there only while the gripper holds something: a closed gripper opens about 0 m, an
# open one 0.06 m or more (the hand at home or at the rack reaching for a tool is not in any slide).
FRAME_CLOSED_BELOW = 0.01
FRAME_OPEN_ABOVE = 0.03


# The reference slide's length (m, the blade centre's travel): a frame stretches it to the slide's own.
REFERENCE_SLIDE_LENGTH = 0.07


@dataclass(frozen=True)
class SlideFrame:
    """Where the turner's slide under a block starts, which way it goes and how far, relative to
    the reference slide: from the pot's centre along +y (tool yaw 0), ``REFERENCE_SLIDE_LENGTH`` long.

    The demonstrator lines its slide up with the block it aims at (`block_slide`) and ends it
    with the blade's tip at the far wall, so the demonstrations' slides differ in place, direction
    and length; each seen from its own slide's frame they are one slide. ``offset`` (m, x and y):
    the slide's start (blade centre) minus the pot's centre; ``yaw`` (rad): its direction's yaw;
    ``stretch``: its length over the reference's. The identity leaves every pose as it is: the
    ladle's scoops, and any trial with no block to slide under.

    The frame moves the held tool as a body: its blade centre stretched along the reference slide
    from its start, then turned about the vertical and shifted, the hand following the blade.
    It is weighed by where the held tool is (`frame_weight`): full while the blade lines up over
    the pot, slides and tips up, fading as it is lifted out, none at the rack, over the bowl or at
    home (the lifted tool's turn back to the bowl and everything after are seen as they are: the
    same in every demonstration).
    """

    offset: tuple[float, float] = (0.0, 0.0)
    yaw: float = 0.0
    stretch: float = 1.0

    @property
    def identity(self) -> bool:
        return self.offset == (0.0, 0.0) and self.yaw == 0.0 and self.stretch == 1.0

    def to_dict(self) -> dict[str, float]:
        return {"offset_x": self.offset[0], "offset_y": self.offset[1], "yaw_deg": math.degrees(self.yaw),
                "stretch": self.stretch}


def slide_frame_of(layout: KitchenLayout, start_xy: tuple[float, float], end_xy: tuple[float, float],
                   yaw: float) -> SlideFrame:
    """The frame of a slide whose blade centre goes from ``start_xy`` to ``end_xy`` (world) heading ``yaw``."""
    length = math.hypot(end_xy[0] - start_xy[0], end_xy[1] - start_xy[1])
    return SlideFrame(offset=(float(start_xy[0] - layout.pot_center[0]), float(start_xy[1] - layout.pot_center[1])),
                      yaw=float(yaw), stretch=max(length, 0.01) / REFERENCE_SLIDE_LENGTH)


def frame_weight(layout: KitchenLayout, grip_pose: Pose, opening: float) -> float:
    """How much of the slide frame applies to a hand at ``grip_pose`` (world) with ``opening``."""
    blade = held_tool_point(grip_pose, "turner")
    distance = float(np.linalg.norm(blade[:2] - np.asarray(layout.pot_center)))
    near = _falling(distance, layout.pot_radius + FRAME_FULL_MARGIN, FRAME_NONE_AT)
    low = _falling(float(blade[2] - layout.pot_bottom_z), FRAME_FULL_BELOW_HEIGHT, FRAME_NONE_ABOVE_HEIGHT)
    return near * low * _falling(float(opening), FRAME_CLOSED_BELOW, FRAME_OPEN_ABOVE)


def _falling(value: float, full_below: float, none_above: float) -> float:
    """1 below ``full_below``, 0 above ``none_above``, a smooth step between."""
    s = min(max((value - full_below) / (none_above - full_below), 0.0), 1.0)
    return 1.0 - s * s * (3.0 - 2.0 * s)


def _frame_parts(layout: KitchenLayout, frame: SlideFrame, weight: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    turn = Rotation.from_rotvec([0.0, 0.0, weight * frame.yaw]).as_matrix()
    centre = np.array([layout.pot_center[0], layout.pot_center[1], 0.0])
    shift = weight * np.array([frame.offset[0], frame.offset[1], 0.0])
    return turn, centre, shift, 1.0 + weight * (frame.stretch - 1.0)


def _moved(layout: KitchenLayout, pose: Pose, frame: SlideFrame, weight: float) -> Pose:
    """``pose`` (a hand holding the turner) moved by the frame at ``weight``: the blade centre
    stretched along +y from the pot's centre, the tool turned about the vertical through the pot's
    centre and shifted (the reference slide onto the frame's)."""
    turn, centre, shift, stretch = _frame_parts(layout, frame, weight)
    blade = held_tool_point(pose, "turner")
    blade[1] = centre[1] + stretch * (blade[1] - centre[1])
    rotation = turn @ pose.rotation
    return Pose(centre + shift + turn @ (blade - centre) - rotation @ working_point("turner"), rotation)


def _unmoved(layout: KitchenLayout, pose: Pose, frame: SlideFrame, weight: float) -> Pose:
    """Inverse of `_moved` at the same weight."""
    turn, centre, shift, stretch = _frame_parts(layout, frame, weight)
    blade = centre + turn.T @ (held_tool_point(pose, "turner") - centre - shift)
    blade[1] = centre[1] + (blade[1] - centre[1]) / stretch
    rotation = turn.T @ pose.rotation
    return Pose(blade - rotation @ working_point("turner"), rotation)


def to_slide_frame(layout: KitchenLayout, grip_pose: Pose, frame: SlideFrame, weight: float) -> Pose:
    """A world grip pose as the slide frame at ``weight`` sees it."""
    return grip_pose if frame.identity else _unmoved(layout, grip_pose, frame, weight)


def from_slide_frame(layout: KitchenLayout, framed: Pose, frame: SlideFrame, weight: float) -> Pose:
    """Inverse of `to_slide_frame` at the same weight."""
    return framed if frame.identity else _moved(layout, framed, frame, weight)


def inside_the_wall(layout: KitchenLayout, grip_pose: Pose, margin: float) -> Pose:
    """``grip_pose`` shifted toward the pot's centre, if need be, so that a held turner's blade in the
    pot (its centre within the rim) keeps the ends of its centre line ``margin`` inside the pot's wall (the demonstrator's
    own slides end so: `block_slide`). A slide generated a centimetre too long otherwise drives the
    blade into the wall, which wrenches the tool out of the fingers."""
    along, _ = turner_blade_axes()
    centre = np.asarray(layout.pot_center)
    blade = held_tool_point(grip_pose, "turner")
    if not layout.inside_pot(blade, above_rim=0.0)[0]:  # the hand away from the pot (at the rack, say)
        return grip_pose
    half = grip_pose.rotation @ along * (TURNER_BLADE[0] / 2)
    radial = max(((end[:2] - centre) for end in (blade + half, blade - half)), key=np.linalg.norm)
    distance = float(np.linalg.norm(radial))
    excess = distance - (layout.pot_radius - margin)
    if excess <= 0.0:
        return grip_pose
    return Pose(grip_pose.position - np.append(radial / distance * excess, 0.0), grip_pose.rotation)


def motor_values(ik: ArmIK | None, motor: np.ndarray, motor_space: str,
                 frame: SlideFrame = SlideFrame(), before: np.ndarray | None = None) -> np.ndarray:
    """(T, 7) rows of 6 arm joint angles and the opening, in ``motor_space``.

    A ``slide_frame`` space sees each row in ``frame`` at the weight of the row before it (the
    first: ``before``, the command in force before them, else itself), as `joint_targets` turns
    a generated row back into joints with the weight of the command in force: both directions
    are then explicit, and a demonstration goes through them and back unchanged."""
    motor = np.asarray(motor, dtype=np.float64)
    if motor_space == "joints":
        return motor
    if ik is None:
        raise ValueError(f"motor space {motor_space!r}: needs the arm's kinematics (ArmIK)")
    poses = [ik.forward(row[:6]) for row in motor]
    if motor_space == "slide_frame" and not frame.identity and len(motor):
        first = motor[0] if before is None else np.asarray(before, dtype=np.float64)
        weights = [frame_weight(ik.layout, ik.forward(first[:6]), first[6])]
        weights += [frame_weight(ik.layout, pose, row[6]) for pose, row in zip(poses[:-1], motor[:-1])]
        poses = [to_slide_frame(ik.layout, pose, frame, weight) for pose, weight in zip(poses, weights)]
    vectors = np.array([pose_vector(pose) for pose in poses]).reshape(-1, 6)
    return np.concatenate([vectors, motor[:, 6:7]], axis=1)


def joint_targets(ik: ArmIK | None, values: np.ndarray, motor_space: str, previous: np.ndarray,
                  frame: SlideFrame = SlideFrame(), wall_margin: float | None = None) -> np.ndarray:
    """(7,) arm joint targets and opening for one row of motor values in ``motor_space``;
    ``previous``, the command in force (6 arm joint targets, and its opening if given), starts
    the inverse kinematics and gives a slide frame's weight (the new opening stands in for a
    missing one). ``wall_margin`` (m): where a slide frame weighs (the gripper closed on the
    turner over the pot), its blade is kept that far inside the pot's wall (`inside_the_wall`);
    None: as generated."""
    values = np.asarray(values, dtype=np.float64)
    previous = np.asarray(previous, dtype=np.float64)
    if motor_space == "joints":
        return values.copy()
    if ik is None:
        raise ValueError(f"motor space {motor_space!r}: needs the arm's kinematics (ArmIK)")
    pose = pose_from_vector(values[:6])
    if motor_space == "slide_frame" and not frame.identity:
        opening = float(previous[6]) if len(previous) > 6 else float(values[6])
        pose = from_slide_frame(ik.layout, pose, frame, frame_weight(ik.layout, ik.forward(previous[:6]), opening))
        if wall_margin is not None and frame_weight(ik.layout, pose, float(values[6])) > 0.0:  # a held turner
            pose = inside_the_wall(ik.layout, pose, wall_margin)
    arm = ik.track(pose, previous[:6])
    return np.concatenate([arm, values[6:7]])
