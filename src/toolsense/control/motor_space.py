"""The arm's motor values in a model's motor space (``ModelConfig.motor_space``), and back.

``joints``: the 6 arm joint angles, as the paper's robot learns them. ``grip_pose``: the grip
point's position and the hand's rotation vector (`toolsense.world.kinematics.pose_vector`); the
robot still takes joint targets, so each generated pose goes through inverse kinematics,
warm-started at the previous command. ``slide_frame``: the grip pose, but while a held turner
works in the pot, seen from the frame of the slide it should make (`SlideFrame`): a network
trained so learns one slide, which the loop then lines up with the block it sees.
``task_frame``: the slide frame, and while a held ladle works in the pot, its scoop seen from
the height the bed calls for (`SlideFrame.rise`): a network trained so learns one scoop, which
the loop then raises over a deep bed. The 7th value, the gripper opening, passes through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..world.kinematics import ArmIK, Pose, held_tool_point, pose_from_vector, pose_vector
from ..world.layout import KitchenLayout
from ..world.tools import TURNER_BLADE, turner_blade_axes, working_end_outline, working_point
from .scripted import ScoopSettings

# The motor spaces that see the motion part in a task frame (`SlideFrame`).
FRAMED_SPACES = ("slide_frame", "task_frame")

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
    # m: a ``task_frame`` space's held ladle raised this much while it works in the pot, over its
    # reference scoop (the shallow bed's: `scoop_rise`), weighed by where the cup is
    # (`frame_weight` on the ladle)
    rise: float = 0.0

    @property
    def identity(self) -> bool:
        return self.offset == (0.0, 0.0) and self.yaw == 0.0 and self.stretch == 1.0 and self.rise == 0.0

    def to_dict(self) -> dict[str, float]:
        return {"offset_x": self.offset[0], "offset_y": self.offset[1], "yaw_deg": math.degrees(self.yaw),
                "stretch": self.stretch, "rise_mm": 1000.0 * self.rise}


def scoop_rise(amount_ml: float, bulk_density: float, scoop: ScoopSettings = ScoopSettings()) -> float:
    """How much higher (m) the demonstrator's scoop runs over a bed of ``amount_ml`` this dense
    (g/ml) than over a shallow one: a deep bed is skimmed, not dug (`ScoopSettings.press_for`)."""
    return rise_of_press(scoop.press_for(amount_ml, bulk_density), scoop)


def rise_of_press(press: float, scoop: ScoopSettings = ScoopSettings()) -> float:
    """The rise (m) of a scoop whose lip is aimed ``press`` below the pot's bottom, over the
    shallow bed's scoop (``scoop.press``)."""
    return scoop.press - press


def slide_frame_of(layout: KitchenLayout, start_xy: tuple[float, float], end_xy: tuple[float, float],
                   yaw: float) -> SlideFrame:
    """The frame of a slide whose blade centre goes from ``start_xy`` to ``end_xy`` (world) heading ``yaw``."""
    length = math.hypot(end_xy[0] - start_xy[0], end_xy[1] - start_xy[1])
    return SlideFrame(offset=(float(start_xy[0] - layout.pot_center[0]), float(start_xy[1] - layout.pot_center[1])),
                      yaw=float(yaw), stretch=max(length, 0.01) / REFERENCE_SLIDE_LENGTH)


def frame_weight(layout: KitchenLayout, grip_pose: Pose, opening: float, tool: str = "turner") -> float:
    """How much of the slide frame applies to a hand at ``grip_pose`` (world) with ``opening``
    (``tool`` "ladle": how much of its rise, the same fades on the cup's centre)."""
    point = held_tool_point(grip_pose, tool)
    distance = float(np.linalg.norm(point[:2] - np.asarray(layout.pot_center)))
    near = _falling(distance, layout.pot_radius + FRAME_FULL_MARGIN, FRAME_NONE_AT)
    low = _falling(float(point[2] - layout.pot_bottom_z), FRAME_FULL_BELOW_HEIGHT, FRAME_NONE_ABOVE_HEIGHT)
    return near * low * _falling(float(opening), FRAME_CLOSED_BELOW, FRAME_OPEN_ABOVE)


def frame_weights(layout: KitchenLayout, grip_pose: Pose, opening: float, motor_space: str) -> tuple[float, float]:
    """The slide frame's weight (`frame_weight`) and the ladle's rise's (a ``task_frame`` space's
    only), for a hand at ``grip_pose``."""
    rise = frame_weight(layout, grip_pose, opening, "ladle") if motor_space == "task_frame" else 0.0
    return frame_weight(layout, grip_pose, opening), rise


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


def to_slide_frame(layout: KitchenLayout, grip_pose: Pose, frame: SlideFrame, weight: float,
                   rise_weight: float = 0.0) -> Pose:
    """A world grip pose as the slide frame at ``weight`` sees it, lowered by its rise at
    ``rise_weight`` (a vertical shift: it commutes with the slide's turn, shift and stretch)."""
    if frame.identity:
        return grip_pose
    pose = _unmoved(layout, grip_pose, frame, weight)
    return Pose(pose.position - np.array([0.0, 0.0, rise_weight * frame.rise]), pose.rotation)


def from_slide_frame(layout: KitchenLayout, framed: Pose, frame: SlideFrame, weight: float,
                     rise_weight: float = 0.0) -> Pose:
    """Inverse of `to_slide_frame` at the same weights."""
    if frame.identity:
        return framed
    pose = _moved(layout, framed, frame, weight)
    return Pose(pose.position + np.array([0.0, 0.0, rise_weight * frame.rise]), pose.rotation)


def inside_the_wall(layout: KitchenLayout, grip_pose: Pose, margin: float, tool: str = "turner") -> Pose:
    """``grip_pose`` shifted toward the pot's centre, if need be, so that the held ``tool``'s
    working end in the pot (its working point within the rim) keeps ``margin`` inside the pot's
    wall (a negative margin lets it reach that far past the wall). Measured on the turner's blade
    centre line (the demonstrator ends its slides 1 cm inside: `block_slide`) or the ladle cup's
    outline below the rim (the demonstrator presses the cup's rim against the wall as it scoops
    up: its commands reach 12-19 mm past it, `benchmarks/demo_contact.py`). A slide or a scoop
    generated a centimetre too long otherwise drives the tool into the wall, which wrenches it out
    of the fingers."""
    radial = _farthest_from_centre(layout, grip_pose, tool)
    if radial is None:
        return grip_pose
    distance = float(np.linalg.norm(radial))
    excess = distance - (layout.pot_radius - margin)
    if excess <= 0.0:
        return grip_pose
    return Pose(grip_pose.position - np.append(radial / distance * excess, 0.0), grip_pose.rotation)


def wall_points(layout: KitchenLayout, grip_pose: Pose, tool: str) -> np.ndarray:
    """(N, 3) world points of ``tool`` (held at ``grip_pose``) that `inside_the_wall` keeps off
    the pot's wall: the turner blade's centre-line ends, the ladle cup's outline below the rim."""
    if tool == "turner":
        along, _ = turner_blade_axes()
        blade = held_tool_point(grip_pose, "turner")
        half = grip_pose.rotation @ along * (TURNER_BLADE[0] / 2)
        return np.array([blade + half, blade - half])
    if tool == "ladle":
        points = grip_pose.position + (grip_pose.rotation @ working_end_outline("ladle").T).T
        return points[points[:, 2] < layout.pot_bottom_z + layout.pot_height]
    raise ValueError(f"no wall points for tool {tool!r}")


def _farthest_from_centre(layout: KitchenLayout, grip_pose: Pose, tool: str) -> np.ndarray | None:
    """(2,) the horizontal offset from the pot's centre of the held ``tool``'s wall point farthest
    from it; None with its working point out of the pot (at the rack, say), or nothing below the rim."""
    if not layout.inside_pot(held_tool_point(grip_pose, tool), above_rim=0.0)[0]:
        return None
    points = wall_points(layout, grip_pose, tool)
    if not len(points):
        return None
    offsets = points[:, :2] - np.asarray(layout.pot_center)
    return offsets[int(np.argmax(np.linalg.norm(offsets, axis=1)))]


def past_the_wall(layout: KitchenLayout, grip_pose: Pose, tool: str) -> float | None:
    """How far (m) the held ``tool``'s `wall_points` reach past the pot's wall (negative: inside
    it); None with its working point out of the pot, or nothing below the rim."""
    radial = _farthest_from_centre(layout, grip_pose, tool)
    return None if radial is None else float(np.linalg.norm(radial)) - layout.pot_radius


def deepest_past_the_wall(ik: ArmIK, commands: np.ndarray, tool: str) -> float:
    """The most (m) that rows of commanded joints put a held ``tool`` past the pot's wall
    (`past_the_wall`); -inf if none puts it in the pot."""
    reaches = [past_the_wall(ik.layout, ik.forward(np.asarray(row[:6], dtype=np.float64)), tool) for row in commands]
    return max((reach for reach in reaches if reach is not None), default=-math.inf)


# The hand has closed on a tool when its grip point is this near the tool's rack place (m; the
# rack's two places are 0.16 m apart).
RACK_REACH = 0.04
RACK_TOOLS = ("ladle", "turner")


def tool_in_hand(layout: KitchenLayout, grip_point: np.ndarray) -> str | None:
    """The tool a hand closing at ``grip_point`` takes: the one whose rack place it is at, if any.
    The robot knows its rack, so this is proprioception, not a look at the simulator."""
    for tool in RACK_TOOLS:
        if math.dist(layout.rest_xy(tool), (float(grip_point[0]), float(grip_point[1]))) < RACK_REACH:
            return tool
    return None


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
    if motor_space in FRAMED_SPACES and not frame.identity and len(motor):
        first = motor[0] if before is None else np.asarray(before, dtype=np.float64)
        weights = [frame_weights(ik.layout, ik.forward(first[:6]), first[6], motor_space)]
        weights += [frame_weights(ik.layout, pose, row[6], motor_space) for pose, row in zip(poses[:-1], motor[:-1])]
        poses = [to_slide_frame(ik.layout, pose, frame, *weight) for pose, weight in zip(poses, weights)]
    vectors = np.array([pose_vector(pose) for pose in poses]).reshape(-1, 6)
    return np.concatenate([vectors, motor[:, 6:7]], axis=1)


def joint_targets(ik: ArmIK | None, values: np.ndarray, motor_space: str, previous: np.ndarray,
                  frame: SlideFrame = SlideFrame(), wall_margin: float | None = None,
                  held_tool: str | None = None, weigh_generated: bool = False) -> np.ndarray:
    """(7,) arm joint targets and opening for one row of motor values in ``motor_space``;
    ``previous``, the command in force (6 arm joint targets, and its opening if given), starts
    the inverse kinematics and gives a slide frame's weight (the new opening stands in for a
    missing one), or with ``weigh_generated`` the generated row itself does (its pose as the frame
    sees it, and its opening): a command in force that the arm's top speed cut short then does
    not weigh the next one. ``wall_margin`` (m): the ``held_tool``'s working end in the pot is kept
    that far inside the pot's wall (`inside_the_wall`; a pose space only); None, or no tool held:
    as generated."""
    values = np.asarray(values, dtype=np.float64)
    previous = np.asarray(previous, dtype=np.float64)
    if motor_space == "joints":
        return values.copy()
    if ik is None:
        raise ValueError(f"motor space {motor_space!r}: needs the arm's kinematics (ArmIK)")
    pose = pose_from_vector(values[:6])
    if motor_space in FRAMED_SPACES and not frame.identity:
        if weigh_generated:
            weights = frame_weights(ik.layout, pose, float(values[6]), motor_space)
        else:
            opening = float(previous[6]) if len(previous) > 6 else float(values[6])
            weights = frame_weights(ik.layout, ik.forward(previous[:6]), opening, motor_space)
        pose = from_slide_frame(ik.layout, pose, frame, *weights)
    if wall_margin is not None and held_tool is not None:
        pose = inside_the_wall(ik.layout, pose, wall_margin, held_tool)
    arm = ik.track(pose, previous[:6])
    return np.concatenate([arm, values[6:7]])
