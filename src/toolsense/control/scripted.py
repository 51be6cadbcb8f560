"""Scripted arm motions in Cartesian space: the building block of demonstrators and tests.

A motion is a list of segments, each ending at a grip-point pose with a gripper opening and a grip
strength; in between, position eases smoothly, rotation is slerped, and IK (warm-started) turns
every 10 Hz sample into joint targets. Nothing here cheats: the resulting actions go through
``Kitchen.step`` like any policy's.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..world.kinematics import ArmIK, IKError, Pose
from ..world.layout import KitchenLayout
from ..world.tools import lowest_below_working_point, rest_pose, tool_rotation, working_point


@dataclass(frozen=True)
class Segment:
    """Move to ``pose`` over ``duration`` seconds, ramping opening (m) and grip (N) to the values."""

    duration: float
    pose: Pose
    opening: float
    grip: float


def grip_pose_for_tool(tool: str, point: np.ndarray, tilt: float, yaw: float = 0.0) -> Pose:
    """Grip-point pose that puts the held tool's working point at ``point`` (world)."""
    rotation = tool_rotation(tilt, yaw)
    return Pose(np.asarray(point, float) - rotation @ working_point(tool), rotation)


def pose_with_lowest_at(tool: str, x: float, y: float, z_lowest: float, tilt: float, yaw: float = 0.0) -> Pose:
    """Grip pose with the working point over (x, y) and the tool's lowest point at ``z_lowest``."""
    point = np.array([x, y, z_lowest - lowest_below_working_point(tool, tilt, yaw)])
    return grip_pose_for_tool(tool, point, tilt, yaw)


def rack_grasp_pose(layout: KitchenLayout, tool: str, lift: float = 0.0, back: float = 0.0,
                    aside: float = 0.0) -> Pose:
    """Grip pose around a hanging tool's handle, moved ``lift`` m up, ``back`` m toward the robot
    and ``aside`` m toward +y."""
    position, rotation = rest_pose(layout, tool)
    return Pose(position + np.array([-back, aside, lift]), rotation)


def _ease(s: float) -> float:
    return 0.5 - 0.5 * math.cos(math.pi * min(max(s, 0.0), 1.0))


def segment_steps(segment: Segment, control_hz: float) -> int:
    """How many control steps ``plan`` spends on ``segment`` (at least one)."""
    return max(1, int(round(segment.duration * control_hz)))


def plan(ik: ArmIK, start_q: np.ndarray, start_opening: float, start_grip: float, segments: list[Segment],
         control_hz: float = 10.0) -> np.ndarray:
    """Actions (N, 8) for the segments, starting from arm angles ``start_q``."""
    q = np.asarray(start_q, float).copy()
    pose = ik.forward(q)
    opening, grip = start_opening, start_grip
    actions = []
    for segment in segments:
        steps = segment_steps(segment, control_hz)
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


def pick_from_rack(layout: KitchenLayout, tool: str, grip: float, approach: float = 0.06,
                   lift: float = 0.08, slide: float = 0.035, aside: float = 0.06, speed: float = 1.0) -> list[Segment]:
    """Open above the hanging handle, come down onto it, close with ``grip`` N, lift the collar
    off the fork, slide the tool out of the fork's open end toward the robot, lift it and move it
    aside (toward the pot) so that nothing below the hand sweeps back over the fork."""
    steps = [(1.5, 0.0, approach, 0.0, 0.06, 2.0), (0.8, 0.0, 0.0, 0.0, 0.06, 2.0), (0.6, 0.0, 0.0, 0.0, 0.0, grip),
             (0.4, 0.0, 0.02, 0.0, 0.0, grip), (0.6, slide, 0.02, 0.0, 0.0, grip), (0.6, slide, lift, 0.0, 0.0, grip),
             (0.6, slide, lift, aside, 0.0, grip)]
    return [Segment(duration * speed, rack_grasp_pose(layout, tool, lift=up, back=back, aside=side), opening, strength)
            for duration, back, up, side, opening, strength in steps]


@dataclass(frozen=True)
class ScoopSettings:
    """The ladle's scoop: sweep the cup through the bed facing forward, then turn it up and lift.

    Offsets (m) are from the pot's centre along +y, the direction of the sweep. A cup dipped
    level into a bed of grains this coarse pushes them aside and comes up empty; facing forward,
    its lowest wall is a ramp that the thin lip, pressed onto the bottom, slides under the grains.
    """

    dig_tilt: float = math.radians(-42.0)  # tool tilt while sweeping: the opening faces forward, 22 deg down
    # Coming down tipped further forward puts the lip, not the cup's belly, onto a bed one parcel
    # deep; the cup turns back to ``dig_tilt`` as it sweeps (benchmarks/ladle_scoop.py measures it).
    entry_tip: float = math.radians(-10.0)
    press: float = 0.004  # the lip's target below the pot bottom: the arm's stiffness keeps it on the bottom
    # A deep bed (``deep_bed_ml`` and more) is skimmed instead, the lip ``deep_press`` below the
    # bottom (negative: above it), or it resists the sweep until the fingers give and the ladle
    # is wrenched out (one height for both amounts serves fewer: docs/model.md).
    deep_bed_ml: float = 450.0
    deep_press: float = -0.01
    # A light deep bed (``light_bed_density`` g/ml and less) drags less on the cup, so it is skimmed
    # lower, ``light_press``: roasted bran (0.30 g/ml) and coffee beans (0.40) at 600 ml, 9 seeds
    # (benchmarks/demo_success.py --seeds 9 --amounts 600 --scoop '{"light_press": P}') serve 7 of
    # 18 at P = -10 mm and 14 at -5 mm (bran 2 and 8 of 9). Dog food (0.45 g/ml) gains nothing
    # lower: at 3 seeds (``--ingredients "dog food" --scoop '{"deep_press": P}'``) P = -10, -5 and
    # 0 mm serve it in 2, 0 and 2 of 3 trials, dropping the ladle in 1, 2 and 1.
    light_bed_density: float = 0.42
    light_press: float = -0.005
    start: float = -0.04  # cup centre at the start of the sweep
    end: float = 0.04  # ... and at its end: near the far wall, which stops what the cup pushes ahead
    rise: float = 0.03  # the lip rises this much while the cup turns up ...
    advance: float = 0.01  # ... and moves this much further forward
    turn_steps: int = 6
    turn_seconds: float = 2.4
    sweep_seconds: float = 3.0
    # A catch foreseen smaller than ``second_pass_below_ml`` (0: never) is scooped again, as a cook
    # who looks into the ladle would (``ladle_second_pass``, in a lane ``second_pass_lane`` m to
    # the side with more left in it), the whole motion's tempo quickened to end within the episode.
    # Measured, it loses the ladle at the second turn-up (docs/demonstrations.md), so it is off.
    second_pass_below_ml: float = 0.0
    second_pass_lane: float = 0.02
    second_pass_seconds: float = 7.5

    def press_for(self, amount_ml: float, bulk_density: float) -> float:
        """How far below the pot's bottom the lip is aimed for ``amount_ml`` of a bed this dense (g/ml)."""
        if amount_ml < self.deep_bed_ml:
            return self.press
        return self.light_press if bulk_density <= self.light_bed_density else self.deep_press


@dataclass(frozen=True)
class SlideSettings:
    """The turner's slide under a block: along its blade, toward the wall that stops the block.

    The slide's direction is the tool's yaw. The demonstrator tries directions from
    ``yaw_range_deg[0]`` to ``yaw_range_deg[1]`` in ``yaw_step_deg`` steps and takes the one that
    leaves the blade most room behind the block; the default range is the wrist's reach. Over
    it, the four demonstrations of one block may go off in four directions, one backwards. Kept
    within 30 deg of +y (``(-30, 30)``, the way a person demonstrating slides each time), the
    demonstrator served 27 of 36 block trials against 30 (``benchmarks/demo_success.py --slide``),
    and a quick model trained on such demonstrations served 2 of 24 closed-loop trials against 6
    (``toolsense reproduce --preset quick`` at commit 20a09ae, where it was the default): consistent
    directions did not make the slide easier to learn here.

    ``press``: the blade aimed 2 mm below the bottom; aimed deeper, so that a policy's error
    lifting the arm would still leave it on the bottom, the stiff arm presses it hard onto the
    bottom and fewer blocks get on: over bacon, corn and bread at 1 and 2 blocks, 3 seeds,
    executed with a smooth joint error of 0, 0.01 and 0.025 rad (``benchmarks/demo_success.py --variants correct --ingredients bacon,corn,bread
    --joint-error E --slide '{"press": P}'``) it served 15, 9 and 1 of 18 at 2 mm, 3, 3 and 0 at
    8 mm, 4, 6 and 2 at 15 mm. ``yaw_cost``: how much room behind the block a direction nearer +y
    is worth. A block lying near the pot's centre fits nearly as well either way, so the tiny
    default lets a millimetre decide between opposite directions (bacon at 1 block in the quick
    data: +18, +13, +166 and -18 deg); making directions consistent costs room where the round
    wall meets the blade's corners: over the six blocks at both amounts, 3 seeds
    (``--ingredients "bacon,corn,bread,plain bread,croissant,tofu" --slide '{"yaw_cost": C}'``),
    30 of 36 served at 0.0005 m/rad, 27 at 0.01, 25 at 0.03. ``from_wall``: the same run with
    ``'{"from_wall": true}'`` serves 19 of 36 (corn 0 of 6): a block pushed across the pot gets on
    the blade less often than one the blade starts just short of. ``back_off``: backing off the
    wall by 1 or 2 cm while tipping up, so that a block longer than the blade clears the wall on
    the way up (``'{"back_off": 0.01}'``), serves 27 and 25 of the 36 instead of 30.
    ``turn_back_seconds_per_rad``: turning back toward the bowl more slowly the further the slide
    faced away (``'{"turn_back_seconds_per_rad": 0.5}'`` and ``1.0``, 80 and 88 s) serves 30 of 36
    either way, as the one-second turn does.
    """

    yaw_range_deg: tuple[float, float] = (-120.0, 180.0)
    yaw_step_deg: float = 15.0
    press: float = 0.002  # m: the blade is aimed this far below the pot's bottom while it slides
    # m the blade's tip comes down short of the block's near edge (where the room behind it allows)
    tip_margin: float = 0.006
    # deg between the directions of the slides tried one after the other under one block
    rank_spread_deg: float = 45.0
    # m of lost room worth a blade that would come down on another block's core (0: not looked at):
    # with two blocks, the blade lined up for one may land on the other and be wrenched out of the
    # hand (bread at 2 blocks, seed 1). Measured over the three trained blocks at 2 blocks, 5 seeds
    # (``--amounts 2 --slide '{"landing_cost": C}'``): 9 of 15 served at 1.0 against 13 at 0 (the
    # slides that keep clear of the other block serve worse), so it stays 0.
    landing_cost: float = 0.0
    yaw_cost: float = 0.0005  # m of lost room behind the block worth one radian of turning away from +y
    # m of lost room worth one radian between the slide and the pot's radius through the block
    # (pushed off its radius, a block against the round wall may slide along it; docs/demonstrations.md)
    radial_cost: float = 0.0
    # m of lost room worth one m of the block's extent along the slide: pushed against the wall, a
    # block that lies along the slide overhangs the blade's heel and slides off it as the blade tips
    # up. Measured over the six blocks, 3 seeds: 26 of 36 served at 1.0, 29 at 0.3, 28 at 0.
    extent_cost: float = 0.0
    # Start with the heel at the near wall wherever the block lies along the slide (the blade then
    # pushes it to the far wall), instead of with the tip 6 mm short of the block.
    from_wall: bool = False
    # m the blade backs off the far wall while it tips up (0: it tips up against the wall).
    back_off: float = 0.0
    # Lifted, the turner turns back to face the bowl in this many seconds, plus this many per
    # radian it turns (then in steps of at most 30 deg).
    turn_back_seconds: float = 1.0
    turn_back_seconds_per_rad: float = 0.0
    # How many times a slide that got under no block is tried again (0: never): with the blade
    # tipped up in the pot the demonstrator foresees the lift, and if it would bring no block out
    # it lifts the turner out of the blocks' way, aims a new slide at where they lie now and
    # slides again, the way there quickened for the pour to end within the episode (no quicker
    # than ``retry_min_speed`` times the plan's tempo; a retry that cannot fit is not tried).
    retries: int = 0
    retry_min_speed: float = 0.6

    def __post_init__(self) -> None:
        if not (isinstance(self.retries, int) and self.retries >= 0):
            raise ValueError(f"slide.retries: must be a whole number of at least 0, got {self.retries!r}")
        if not 0.0 < self.retry_min_speed <= 1.0:
            raise ValueError(f"slide.retry_min_speed: must be within (0, 1], got {self.retry_min_speed!r}")

    @classmethod
    def from_fields(cls, fields: dict) -> "SlideSettings":
        """Settings from plain values (JSON: ``yaw_range_deg`` a list); unknown fields refused."""
        fields = dict(fields)
        if "yaw_range_deg" in fields:
            fields["yaw_range_deg"] = tuple(float(v) for v in fields["yaw_range_deg"])
        unknown = set(fields) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"slide settings: unknown field(s) {', '.join(sorted(unknown))}")
        return cls(**fields)

    def changes(self) -> dict[str, Any]:
        """The fields set otherwise than by default, by name (what a record keeps of them)."""
        default = type(self)()
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if getattr(self, f.name) != getattr(default, f.name)}

    def yaws(self) -> np.ndarray:
        """The candidate directions (rad)."""
        low, high = self.yaw_range_deg
        return np.radians(np.arange(low, high + 1e-9, self.yaw_step_deg))


def ladle_scoop(layout: KitchenLayout, grip: float, x: float, level_tilt: float,
                settings: ScoopSettings = ScoopSettings(), speed: float = 1.0) -> list[Segment]:
    """From above the pot: down into the bed, sweep, turn level (``level_tilt``) and rise."""
    s = settings
    above = _scoop_pose(layout, x, s.start, layout.pot_bottom_z + layout.pot_height + 0.03, s.dig_tilt + s.entry_tip)
    return [Segment(2.0 * speed, above, 0.0, grip),
            *_dig(layout, grip, x, level_tilt, s, speed, (1.5, s.sweep_seconds, s.turn_seconds))]


def ladle_second_pass(layout: KitchenLayout, grip: float, from_x: float, x: float, level_tilt: float,
                      bed_depth: float, settings: ScoopSettings = ScoopSettings(), speed: float = 1.0) -> list[Segment]:
    """After ``ladle_scoop`` (in the lane at ``from_x``): scoop again in the lane at ``x``.

    The cup rises and glides back over the bed, ``bed_depth`` m deep, tipping forward on the way
    (tipped in place at the far wall, the grip point would be beyond the arm's reach; turned in one
    segment, the rim would swing through the bottom), then digs as the first pass did, its sweep
    shortened to keep the rim off the round wall; ``second_pass_seconds`` in all.
    """
    s = settings
    offset = x - layout.pot_center[0]
    room = math.sqrt(max((layout.pot_radius - LADLE_WALL_CLEARANCE) ** 2 - offset ** 2, 0.0))
    lane = dataclasses.replace(s, start=max(s.start, -room), end=min(s.end, room - s.advance))
    rise, back, down, sweep, turn = (s.second_pass_seconds * share for share in SECOND_PASS_SHARES)
    entry = s.dig_tilt + s.entry_tip
    # the working point's height that keeps the tipped cup's lowest point 1 cm over the bed
    z = layout.pot_bottom_z + bed_depth + 0.01 - lowest_below_working_point("ladle", entry)
    _, py = layout.pot_center
    turned_up = np.array([from_x, py + s.end + s.advance, z])
    return [Segment(rise * speed, grip_pose_for_tool("ladle", turned_up, level_tilt), 0.0, grip),
            *glide("ladle", turned_up, np.array([x, py + lane.start, z]), grip, back * speed, (level_tilt, entry), steps=4),
            *_dig(layout, grip, x, level_tilt, lane, speed, (down, sweep, turn))]


# Closest the ladle cup's centre comes to the pot's wall (m): the rim's radius and a few mm.
LADLE_WALL_CLEARANCE = 0.04
# The second pass's parts, as shares of its duration: rise, back (tipping forward), down, sweep, turn up.
SECOND_PASS_SHARES = (0.08, 0.253, 0.134, 0.293, 0.24)


def _scoop_pose(layout: KitchenLayout, x: float, y: float, z_lowest: float, tilt: float) -> Pose:
    return pose_with_lowest_at("ladle", x, layout.pot_center[1] + y, z_lowest, tilt)


def _dig(layout: KitchenLayout, grip: float, x: float, level_tilt: float, s: ScoopSettings, speed: float,
         seconds: tuple[float, float, float]) -> list[Segment]:
    """Down onto the bottom at the sweep's start, sweep along +y, turn the cup up and rise."""
    down, sweep, turn = seconds
    bottom = layout.pot_bottom_z - s.press
    out = [Segment(down * speed, _scoop_pose(layout, x, s.start, bottom, s.dig_tilt + s.entry_tip), 0.0, grip),
           Segment(sweep * speed, _scoop_pose(layout, x, s.end, bottom, s.dig_tilt), 0.0, grip)]
    for j in range(1, s.turn_steps + 1):
        f = j / s.turn_steps
        pose = _scoop_pose(layout, x, s.end + s.advance * f, bottom + s.rise * f,
                           s.dig_tilt + (level_tilt - s.dig_tilt) * f)
        out.append(Segment(turn / s.turn_steps * speed, pose, 0.0, grip))
    return out


def turn_in_place(tool: str, point: np.ndarray, grip: float, duration: float, tilts: tuple[float, float],
                  yaws: tuple[float, float] = (0.0, 0.0), steps: int = 5) -> list[Segment]:
    """Turn the tool from one attitude to another keeping its working point at ``point``.

    In short segments: one long segment would move the grip point in a straight line while the
    rotation turns, swinging the working end through whatever lies below it.
    """
    return glide(tool, point, point, grip, duration, tilts, yaws, steps)


def glide(tool: str, start: np.ndarray, end: np.ndarray, grip: float, duration: float, tilts: tuple[float, float],
          yaws: tuple[float, float] = (0.0, 0.0), steps: int = 5) -> list[Segment]:
    """Move the working point from ``start`` to ``end`` while turning, in ``steps`` short segments
    (the working end then follows the line instead of swinging about the grip point)."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    out = []
    for j in range(1, steps + 1):
        f = j / steps
        tilt = tilts[0] + (tilts[1] - tilts[0]) * f
        yaw = yaws[0] + (yaws[1] - yaws[0]) * f
        out.append(Segment(duration / steps, grip_pose_for_tool(tool, start + (end - start) * f, tilt, yaw), 0.0, grip))
    return out


def hold(segment: Segment, seconds: float) -> Segment:
    """Stay where ``segment`` ended for ``seconds``."""
    return Segment(seconds, segment.pose, segment.opening, segment.grip)
