"""The scripted demonstrator: ground-truth-informed tool use for the motion part of an episode.

It stands in for the paper's teleoperation. Given the kitchen right after the gap (spatula gone),
it knows the true ingredient, its amount and where it lies, and plans the whole motion part at
once (open loop, as a recorded demonstration is replayed): take the right tool off the rack, pick
the ingredient up from the pot, carry it over the bowl, tip it out, come home.

Choices, all derived from the ingredient's properties and state, with seeded natural variation:

- **tool**: ladle for granular and liquid, turner for blocks;
- **grip strength**: as light as holds the expected load, harder for heavier or higher-friction
  loads (the load's weight sets the moment the fingers must resist; friction adds the drag of
  pushing through the ingredient);
- **tilt**: deep for a ladle (its cup sweeps through the bed facing forward, tipped far from
  level, then turns up), small for a turner (its blade slides along the bottom under a block);
- **approach**: the ladle sweeps across the pot along +y at a jittered x; the turner lines up with
  the block it targets (position and yaw from ground truth) and slides toward the nearest wall,
  which stops the block so the blade gets under it.

Variants (by name) that must fail, to show the properties matter: ``wrong_tool`` (the other
tool), ``weak_grip`` (a grip fit for the lightest load only), ``wrong_tilt`` (each tool picks up
the wrong way for its load: a nearly level ladle cup dragged through the bed, which collects
nothing; a turner that slides under the block as it should but tips its blade 40 deg tip-down,
past any block's friction angle, before it lifts it out of the pot, so the block slides back in;
tipped only on the way up, a block held on until the blade was above the rim and slid off its tip
toward the bowl, a clumsy serve but a serve).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass
from typing import Any, Callable

import numpy as np

from ..world.geometry import yaw_of
from ..world.ingredients import Kind
from ..world.kinematics import ArmIK, IKError, Pose
from ..world.judge import StageRecord, TrialMonitor
from ..world.kitchen import Kitchen, Observation
from ..world.layout import KitchenLayout
from ..world.tools import LEVEL_TILT, TURNER_BLADE
from ..world.truth import LOCATIONS, KitchenTruth
from .scripted import (Segment, ScoopSettings, SlideSettings, grip_pose_for_tool, hold, ladle_scoop, ladle_second_pass,
                       pick_from_rack, plan, pose_with_lowest_at, segment_steps, turn_in_place)
from .tracking import BLIND, PlanFollower, Replanner, TrackingSettings, smooth_joint_error

VARIANTS = ("correct", "wrong_tool", "weak_grip", "wrong_tilt")

# Grip: see tests/world/test_physics.py for what holds a loaded ladle; the firmest needed is about
# 20 N plus a margin that grows with the load, capped by the gripper's 40 N.
GRIP_BASE = 18.0  # N, the empty tool with a margin
GRIP_PER_KG = 120.0  # N per kg of expected load
GRIP_PER_FRICTION = 6.0  # N per unit of the ingredient's friction (drag while scooping/pushing)
WEAK_GRIP = 7.0  # N: swings even a light load, drops a heavy one
LADLE_CAPACITY_ML = 150.0  # the cup's volume (radius 3.5 cm, depth 4.5 cm, flared walls), rounded down
CARRY_HEIGHT = 0.16  # working point above the pot bottom / bowl while carrying (m)
TURNER_DIG_DEG = -6.0  # the blade's tip a little down, onto the bottom, while sliding under a block
WRONG_TURNER_CARRY_DEG = -40.0  # wrong_tilt: tan(40 deg) = 0.84, beyond every block's friction


@dataclass(frozen=True)
class DemoChoices:
    """What the demonstrator chose for one trial (JSON-able through ``to_dict``)."""

    variant: str
    tool: str
    grip: float  # N
    expected_load_g: float
    dig_tilt_deg: float  # tip from level while picking up (ladle: deep, its cup facing forward; turner: small)
    carry_tilt_deg: float  # tilt from level while carrying (natural variation only)
    pour_tilt_deg: float  # tool tilt that tips the load out over the bowl
    pour_yaw_deg: float  # tool yaw while pouring (turned toward the robot: the right arm reaches further)
    approach_x: float  # m, world x of the ladle's sweep or the turner's slide start
    approach_y: float  # m, world y of the same
    end_x: float  # m, world x and y where the sweep or slide ends
    end_y: float
    yaw_deg: float  # tool yaw while picking up (turner: slides along its blade toward a wall)
    lip_press_mm: float  # ladle: how far below the pot's bottom the lip is aimed (negative: above it)
    target_body: int | None  # the block aimed at (turner), else None
    speed: float  # duration multiplier (natural variation of tempo; quickened to fit a second pass)
    first_catch_ml: float | None = None  # ladle: what the first pass was foreseen to catch, if looked at
    second_pass_x: float | None = None  # ladle: world x of the second pass's lane, None: one pass
    rehearsals: int = 0  # plans rehearsed (0: none); the one shown is the first that served, else the first
    # (rehearsed under joint errors too: the first that served every rehearsal, else the one that served most)
    rehearsal_served: bool | None = None  # whether its rehearsal served (None: not rehearsed)
    # with ``rehearsal_error``: how many of the shown plan's rehearsals served, the clean one and
    # those under drawn joint errors (None: rehearsed clean only, or not at all)
    rehearsals_served: int | None = None
    # turner on a block with ``SlideSettings.retries``: the motion step at which the tipped-up blade
    # is looked at (None: it is not), and how many slides were tried again (filled in after the trial)
    slide_check_step: int | None = None
    slide_retries: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {"policy": "scripted demonstrator", **asdict(self)}


def expected_load_g(kitchen: Kitchen) -> float:
    """Grams the tool will carry: one ladleful (at most the amount), or the heaviest block."""
    ingredient = kitchen.ingredient
    if ingredient.kind is Kind.BLOCK:
        return 1000.0 * ingredient.block_mass
    return min(LADLE_CAPACITY_ML, kitchen.amount) * ingredient.bulk_density


def grip_for(kitchen: Kitchen) -> float:
    """As light as holds the load: a base plus terms for its weight and its friction."""
    load = expected_load_g(kitchen) / 1000.0
    grip = GRIP_BASE + GRIP_PER_KG * load + GRIP_PER_FRICTION * kitchen.ingredient.friction
    return float(min(grip, kitchen.config.max_grip_force))


def slide_missed(kitchen: Kitchen, lift: np.ndarray) -> bool:
    """Whether the turner's slide, its blade tipped up in the pot, got under no block: lifting it
    (``lift``, the plan's next commands, foreseen with `Kitchen.lookahead`) leaves every block in
    the pot. The cook's feel for the weight as the lift begins: a block the blade got only half
    under comes up a little and falls back; one that comes out on the blade, or is thrown out of
    the pot (into the bowl, or onto the table), is not slid under again, nor is anything slid
    under with a turner no longer in the hand."""
    in_pot = LOCATIONS.index("pot")
    truth = KitchenTruth(kitchen)
    if truth.held_tool() != "turner":
        return False
    with kitchen.lookahead(lift):
        return bool(np.all(truth.classify_ingredient() == in_pot))


def slide_direction(yaw: float) -> np.ndarray:
    """Unit (x, y) direction a turner at ``yaw`` slides in: along its blade, +y at yaw 0."""
    return np.array([-math.sin(yaw), math.cos(yaw)])


def block_slide(kitchen: Kitchen, rng: np.random.Generator, rank: int = 0,
                slide: SlideSettings = SlideSettings(), alternative: int = 0) -> tuple[int, np.ndarray, np.ndarray, float]:
    """(block, start, end, yaw) of the turner's slide: blade-centre positions (x, y) and tool yaw.

    The blade slides along its own length (the grasp resists that push with the pads' normals),
    so the slide's direction is the tool's yaw, within ``slide``'s range. For each
    block on the bottom and each candidate direction, the blade should start with its tip
    ``slide.tip_margin`` short of the block's near edge and its heel clear of the pot's wall, and end with its tip
    beyond the block's middle; the choice comes closest to both (``rank`` 1, 2, ...: the next
    best, for when the best is out of the arm's reach). ``alternative`` 1, 2, ... starts the
    ranking at the next best slide that differs from the better ones, another block or a direction
    ``slide.rank_spread_deg`` away (after a failed rehearsal: the slide 15 deg beside a failed one
    fails the same way). The slide ends with the tip at the far
    wall, which stops the block so the blade gets under it.
    """
    positions = kitchen.ingredient_positions()
    yaws = [yaw_of(kitchen.data.xquat[kitchen.model.body(f"ingredient_{index}").id]) for index in range(len(positions))]
    sx, sy, _ = kitchen.ingredient.block_size
    return slide_under(kitchen.layout, positions, np.asarray(yaws), (sx, sy), rng, rank, slide, alternative)


def slide_under(lay: KitchenLayout, positions: np.ndarray, yaws: np.ndarray, block_size: tuple[float, float],
                rng: np.random.Generator, rank: int = 0, slide: SlideSettings = SlideSettings(),
                alternative: int = 0) -> tuple[int, np.ndarray, np.ndarray, float]:
    """`block_slide` for blocks at ``positions`` (N, 3, world) turned by ``yaws`` (N,, rad) about
    the vertical, each ``block_size`` (m, its x and y extents): from the simulator's poses or from
    what a camera sees (`toolsense.control.block_finder`)."""
    centre = np.array(lay.pot_center)
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    on_bottom = np.flatnonzero(positions[:, 2] < positions[:, 2].min() + 0.01)
    length, width = TURNER_BLADE
    sx, sy = block_size
    # where the blade must not come down, only looked at when a landing there costs something
    cores = ([_rectangle(positions[index, :2], yaws[index], LANDING_CORE * sx / 2, LANDING_CORE * sy / 2)
              for index in range(len(positions))] if slide.landing_cost > 0 and len(positions) > 1 else None)
    candidates: list[tuple[float, int, float, float, float, np.ndarray]] = []
    for body_index in on_bottom:
        offset = positions[body_index, :2] - centre
        block_yaw = yaws[body_index]
        long_axis = np.array([math.cos(block_yaw), math.sin(block_yaw)])
        short_axis = np.array([-long_axis[1], long_axis[0]])
        for yaw in slide.yaws():
            direction = slide_direction(yaw)
            half_extent = 0.5 * (sx * abs(long_axis @ direction) + sy * abs(short_axis @ direction))
            along = float(offset @ direction)
            side = abs(float(offset @ np.array([direction[1], -direction[0]]))) + width / 2
            if side >= lay.pot_radius - 0.01:
                continue
            reach = math.sqrt((lay.pot_radius - 0.006) ** 2 - side ** 2)  # heel and tip stay this close to the centre line
            wanted_heel = along - half_extent - slide.tip_margin - length
            heel = max(wanted_heel, -reach)
            short_of_centre = max(0.0, along + 0.01 - (reach - 0.004))  # the tip must end beyond the block's middle
            off_radius = abs(math.atan2(offset[0] * direction[1] - offset[1] * direction[0], offset @ direction))
            score = ((heel - wanted_heel) + 2.0 * short_of_centre + slide.yaw_cost * abs(yaw)
                     + slide.radial_cost * off_radius + slide.extent_cost * 2.0 * half_extent)
            start_heel = -reach if slide.from_wall else heel
            perpendicular = offset - along * direction  # from the pot's centre to the slide's line
            if cores is not None:
                blade = _rectangle(centre + perpendicular + direction * (start_heel + length / 2), yaw + math.pi / 2,
                                   length / 2, width / 2)
                if any(_overlap(blade, core) for other, core in enumerate(cores) if other != body_index):
                    score += slide.landing_cost
            candidates.append((score, int(body_index), yaw, start_heel, reach - 0.004, perpendicular))
    if not candidates:
        raise IKError("no block lies on the pot's bottom where a turner could slide under it")
    candidates.sort(key=lambda candidate: candidate[0])
    # the alternatives: another block, or a direction at least ``rank_spread_deg`` from the better ones
    heads: list[int] = []
    for index, candidate in enumerate(candidates):
        if all(candidate[1] != candidates[head][1] or abs(math.remainder(candidate[2] - candidates[head][2], 2 * math.pi))
               >= math.radians(slide.rank_spread_deg) for head in heads):
            heads.append(index)
    first = heads[min(alternative, len(heads) - 1)]
    _, target, yaw, heel, tip_end, perpendicular = candidates[min(first + rank, len(candidates) - 1)]
    yaw += math.radians(rng.uniform(-3.0, 3.0))
    direction = slide_direction(yaw)
    start = centre + perpendicular + direction * (heel + length / 2 + rng.uniform(0.0, 0.003))
    end = centre + perpendicular + direction * (tip_end - length / 2)
    return target, start, end, yaw


# The turner's motion on a block (``Demonstrator.segments``) begins with these segments: over the
# pot lined up, blade down, slide under the block; the motion of every tool ends with these: the
# tool tipped back up over the bowl in two turns of three, then above home and home.
SLIDE_SEGMENTS = 3
AFTER_POUR = 8

# The part of another block's footprint the blade must not come down on (``SlideSettings.landing_cost``):
# its core, since a thin blade lands harmlessly on a rounded or soft block's edge, or slides under it.
LANDING_CORE = 0.6


def _rectangle(centre: np.ndarray, yaw: float, half_x: float, half_y: float) -> np.ndarray:
    """(4, 2) corners of a rectangle in the plane, its x half-extent along ``yaw``."""
    axis = np.array([math.cos(yaw), math.sin(yaw)])
    normal = np.array([-axis[1], axis[0]])
    return np.array([centre + sx * half_x * axis + sy * half_y * normal for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1))])


def _overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two convex quadrilaterals (corners in order) overlap (separating axes)."""
    for corners in (a, b):
        for k in range(4):
            edge = corners[(k + 1) % 4] - corners[k]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = a @ axis, b @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


class Demonstrator:
    """Plans the motion part for one trial. ``rng`` gives the natural variation between trials.

    ``grip_margin``: newtons gripped harder than `grip_for`'s rule by every variant but the weak
    grip (0: the rule; docs/demonstrations.md, "A firmer grip", measures 4).
    """

    def __init__(self, rng: np.random.Generator, variant: str = "correct",
                 scoop: ScoopSettings = ScoopSettings(), slide: SlideSettings = SlideSettings(),
                 rehearsals: int = 1, rehearsal_error: float = 0.0, rehearsal_draws: int = 2,
                 tracking: TrackingSettings = BLIND, grip_margin: float = 0.0) -> None:
        if variant not in VARIANTS:
            raise ValueError(f"unknown demonstrator variant {variant!r}; known: {', '.join(VARIANTS)}")
        if not (isinstance(rehearsals, int) and rehearsals >= 1):
            raise ValueError(f"rehearsals: must be a whole number of at least 1, got {rehearsals!r}")
        if not (np.isfinite(rehearsal_error) and rehearsal_error >= 0.0):
            raise ValueError(f"rehearsal_error: must be a finite number of rad >= 0, got {rehearsal_error!r}")
        if not (isinstance(rehearsal_draws, int) and rehearsal_draws >= 1):
            raise ValueError(f"rehearsal_draws: must be a whole number of at least 1, got {rehearsal_draws!r}")
        if not (np.isfinite(grip_margin) and grip_margin >= 0.0):
            raise ValueError(f"grip_margin: must be a finite number of N >= 0, got {grip_margin!r}")
        self.rng = rng
        self.variant = variant
        self.grip_margin = grip_margin
        self.scoop = scoop
        self.slide = slide
        self.rehearsals = rehearsals
        self.rehearsal_error = rehearsal_error
        self.rehearsal_draws = rehearsal_draws
        self.tracking = tracking
        self._ik: dict[Any, ArmIK] = {}

    def ik(self, kitchen: Kitchen) -> ArmIK:
        key = kitchen.layout
        if key not in self._ik:
            self._ik[key] = ArmIK(kitchen.layout)
        return self._ik[key]

    # --- choices --------------------------------------------------------------------------

    def choose(self, kitchen: Kitchen) -> DemoChoices:
        rng = self.rng
        right = kitchen.ingredient.best_tool
        tool = {"ladle": "turner", "turner": "ladle"}[right] if self.variant == "wrong_tool" else right
        jitter = rng.uniform(-1.0, 1.0)  # one draw for every variant: the same trial otherwise
        grip = grip_for(kitchen) + self.grip_margin + 1.5 * jitter
        if self.variant == "weak_grip":
            grip = WEAK_GRIP + 0.5 * jitter
        grip = float(np.clip(grip, 1.0, kitchen.config.max_grip_force))
        px, py = kitchen.layout.pot_center
        target, yaw = None, 0.0
        if tool == "turner" and kitchen.ingredient.kind is Kind.BLOCK:
            start = end = np.array([px, py])  # aimed in ``plan``, where the block lies once the turner is off the rack
        elif tool == "turner":  # the wrong tool for grains: slide it across the pot all the same
            start, end = np.array([px, py - 0.04]), np.array([px, py + 0.045])
        else:
            x = px + rng.uniform(-0.008, 0.008)
            start = np.array([x, py + self.scoop.start + rng.uniform(-0.004, 0.004)])
            end = np.array([x, py + self.scoop.end + rng.uniform(-0.004, 0.004)])
            if self.variant == "wrong_tilt":  # a nearly level cup can only be dragged where the arm reaches it
                start, end = np.array([x, py + 0.02]), np.array([x, py + 0.035])
        deep = math.degrees(self.scoop.dig_tilt - LEVEL_TILT["ladle"])  # the ladle's: its cup faces forward
        wrong = self.variant == "wrong_tilt"  # the tool tipped the wrong way for its load
        if tool == "ladle":
            dig = -6.0 + rng.uniform(-1.0, 1.0) if wrong else deep + rng.uniform(-2.0, 2.0)
            pour = -40.0 + rng.uniform(-4.0, 4.0)  # the opening faces 20 deg below horizontal
        else:
            dig = TURNER_DIG_DEG + rng.uniform(-1.0, 1.0)
            pour = math.degrees(LEVEL_TILT["turner"]) - 52.0 + rng.uniform(-3.0, 3.0)  # blade 52 deg tip down
        pour_yaw = 30.0 + rng.uniform(-3.0, 3.0)
        carry = rng.uniform(-2.0, 2.0)
        if wrong and tool == "turner":
            carry += WRONG_TURNER_CARRY_DEG
        return DemoChoices(self.variant, tool, round(grip, 2), round(expected_load_g(kitchen), 1), round(dig, 2),
                           round(carry, 2), round(pour, 2), round(pour_yaw, 2), round(float(start[0]), 4), round(float(start[1]), 4),
                           round(float(end[0]), 4), round(float(end[1]), 4), round(math.degrees(yaw), 2),
                           1000.0 * self.scoop.press_for(kitchen.amount, kitchen.ingredient.bulk_density), target,
                           round(float(rng.uniform(0.93, 1.07)), 3))

    def _aim_slide(self, kitchen: Kitchen, choices: DemoChoices, rank: int, alternative: int = 0) -> DemoChoices:
        target, start, end, yaw = block_slide(kitchen, self.rng, rank, self.slide, alternative)
        return dataclasses.replace(choices, approach_x=round(float(start[0]), 4), approach_y=round(float(start[1]), 4),
                                   end_x=round(float(end[0]), 4), end_y=round(float(end[1]), 4),
                                   yaw_deg=round(math.degrees(yaw), 2), target_body=target)

    # --- motion -----------------------------------------------------------------------------

    def segments(self, kitchen: Kitchen, c: DemoChoices) -> list[Segment]:
        """The motion after the tool is off the rack: pick up, carry, pour, come home (the last
        ``AFTER_POUR`` segments tip the tool back and bring it home)."""
        lay = kitchen.layout
        tool, g, s = c.tool, c.grip, c.speed
        level = LEVEL_TILT[tool]
        bottom = lay.pot_bottom_z
        rim = bottom + lay.pot_height
        yaw = math.radians(c.yaw_deg)
        dig = level + math.radians(c.dig_tilt_deg)
        carry = level + math.radians(c.carry_tilt_deg)

        def low(duration: float, x: float, y: float, z_lowest: float, tilt: float, yaw_: float = 0.0) -> Segment:
            return Segment(duration * s, pose_with_lowest_at(tool, x, y, z_lowest, tilt, yaw_), 0.0, g)

        def wp(duration: float, x: float, y: float, z: float, tilt: float, yaw_: float = 0.0) -> Segment:
            return Segment(duration * s, grip_pose_for_tool(tool, np.array([x, y, z]), tilt, yaw_), 0.0, g)

        out: list[Segment] = []
        if tool == "ladle":
            scoop = dataclasses.replace(self.scoop, dig_tilt=dig, start=c.approach_y - lay.pot_center[1],
                                        end=c.end_y - lay.pot_center[1], press=c.lip_press_mm / 1000.0,
                                        entry_tip=0.0 if c.variant == "wrong_tilt" else self.scoop.entry_tip)
            out += ladle_scoop(lay, g, c.approach_x, level, scoop, speed=s)
            if c.second_pass_x is not None:
                bed_depth = kitchen.amount * 1e-6 / (math.pi * lay.pot_radius ** 2)
                out += ladle_second_pass(lay, g, c.approach_x, c.second_pass_x, level, bed_depth, scoop, speed=s)
            # rise straight up, but with the level cup's rim clear of the far wall
            end_x = c.approach_x if c.second_pass_x is None else c.second_pass_x
            end_y = min(c.end_y + scoop.advance, lay.pot_center[1] + lay.pot_radius - 0.052)
        else:
            press = bottom - self.slide.press
            # the blade tips up before it rises (wrong_tilt: down, so it leaves the pot already tipped)
            tip = carry if c.variant == "wrong_tilt" else level + math.radians(6.0)
            out += [
                low(2.5, c.approach_x, c.approach_y, rim + 0.03, dig, yaw),  # over the pot, lined up
                low(2.0, c.approach_x, c.approach_y, press, dig, yaw),  # blade down on the bottom
                low(3.0, c.end_x, c.end_y, press, dig, yaw),  # slide under the block, against the wall
            ]
            end_x, end_y = np.array([c.end_x, c.end_y]) - self.slide.back_off * slide_direction(yaw)  # off the wall
            out.append(low(1.2, end_x, end_y, bottom + 0.01, tip, yaw))  # tip up
        lifted = np.array([end_x, end_y, bottom + CARRY_HEIGHT])
        out.append(wp(1.8, *lifted, carry, yaw if tool == "turner" else 0.0))
        if tool == "turner" and abs(yaw) > 1e-6:  # face the bowl again before carrying the load there
            turn = self.slide.turn_back_seconds + self.slide.turn_back_seconds_per_rad * abs(yaw)
            steps = max(4, int(math.ceil(abs(yaw) / math.radians(30.0)))) if self.slide.turn_back_seconds_per_rad else 4
            out += turn_in_place(tool, lifted, g, turn * s, (carry, carry), (yaw, 0.0), steps=steps)
        bx, by = lay.bowl_center
        table = lay.table_height
        pour_yaw = math.radians(c.pour_yaw_deg)
        pour_tilt = math.radians(c.pour_tilt_deg)
        pour_point = np.array([bx, by - 0.015, table + CARRY_HEIGHT])
        over_bowl = wp(2.5, *pour_point, carry)
        # tip first, then turn toward the robot as well: the arm cannot turn a level ladle there
        upright = LEVEL_TILT["turner"] if tool == "turner" else 0.0
        tip_out = (turn_in_place(tool, pour_point, g, 0.8 * s, (carry, upright), steps=3)
                   + turn_in_place(tool, pour_point, g, 0.8 * s, (upright, pour_tilt), (0.0, pour_yaw), steps=3))
        tip_back = (turn_in_place(tool, pour_point, g, 0.6 * s, (pour_tilt, upright), (pour_yaw, 0.0), steps=3)
                    + turn_in_place(tool, pour_point, g, 0.6 * s, (upright, carry), steps=3))
        out += [over_bowl, *tip_out, hold(tip_out[-1], 1.2 * s), *tip_back]
        home = self.ik(kitchen).forward(kitchen.home)
        above_home = Pose(home.position + np.array([0.0, 0.0, 0.06]), home.rotation)  # the tool clears the pot's rim
        out += [Segment(1.5 * s, above_home, 0.0, g), Segment(1.0 * s, home, 0.0, g)]
        return out

    def plan(self, kitchen: Kitchen, attempts: int = 8) -> tuple[np.ndarray, DemoChoices]:
        """(actions, choices): exactly ``config.motion_steps`` rows of 8, padded by holding still.

        Some draws of the natural variation put a pose just out of the arm's reach (the cup
        sweeps close to the right arm's limits); the demonstrator then draws again, as a person
        would adjust, up to ``attempts`` times.

        With ``rehearsals`` above 1 the correct variant rehearses each plan before acting on it:
        the whole motion part simulated ahead (``Kitchen.lookahead``, exactly what executing it
        would do) under the judge, and, if the rehearsal fails, a new plan (a fresh draw of the
        natural variation; for a block, the next slide that differs, ``block_slide``'s ``alternative``), up to
        ``rehearsals`` plans. None served: the first plan is kept. It is the demonstrator with
        the world's own model in its head, a privileged teacher: the motion of each plan is
        unchanged, only which of them is shown. The wrong variants never rehearse (they must
        fail as their choice makes them).

        With ``rehearsal_error`` above 0 (rad) each plan is rehearsed ``rehearsal_draws`` more
        times, executed under a smooth joint error of that size (a fresh draw each time, not the
        one the trial will have) and corrected with ``tracking``, as the demonstrator will execute
        it: a plan that serves only when executed exactly is a plan a perturbation undoes (a
        slide under a block can fail at 2 mrad). The demonstrator acts on the first plan that
        serves every rehearsal, else on the one that served the most (the earliest of those).
        """
        if self.rehearsals == 1 or self.variant != "correct":
            return self._plan(kitchen, attempts)
        best: tuple[int, np.ndarray, DemoChoices] | None = None
        runs = 1 + (self.rehearsal_draws if self.rehearsal_error > 0 else 0)
        for rehearsal in range(self.rehearsals):
            try:
                actions, choices = self._plan(kitchen, attempts, alternative=rehearsal)
            except IKError:
                if best is None and rehearsal == self.rehearsals - 1:
                    raise
                continue
            served = self.rehearse(kitchen, actions).success
            score = served + sum(self.rehearse(kitchen, actions, self._drawn_error(len(actions)), self.tracking).success
                                 for _ in range(runs - 1))
            choices = dataclasses.replace(choices, rehearsals=rehearsal + 1, rehearsal_served=served,
                                          rehearsals_served=score if runs > 1 else None)
            if score == runs:
                return actions, choices
            if best is None or score > best[0]:
                best = score, actions, choices
        assert best is not None
        return best[1], dataclasses.replace(best[2], rehearsals=self.rehearsals)

    def _drawn_error(self, steps: int) -> np.ndarray:
        return smooth_joint_error(self.rehearsal_error, steps, int(self.rng.integers(2**31)))

    @staticmethod
    def rehearse(kitchen: Kitchen, actions: np.ndarray, offsets: np.ndarray | None = None,
                 tracking: TrackingSettings = BLIND) -> StageRecord:
        """The judge's verdict on ``actions`` simulated ahead from the kitchen as it is (left as it
        is), executed as they are, or with ``offsets`` added to every command and ``tracking``'s
        corrections (`PlanFollower`)."""
        monitor = TrialMonitor(KitchenTruth(kitchen))
        if offsets is None and not tracking.active:
            with kitchen.lookahead(actions, on_step=lambda _: monitor.observe()):
                return monitor.verdict()
        follower = PlanFollower(kitchen, actions, tracking, offsets)
        with kitchen.lookahead(lambda step: follower(step)[1], on_step=lambda _: monitor.observe(), steps=len(follower)):
            return monitor.verdict()

    def _plan(self, kitchen: Kitchen, attempts: int, alternative: int = 0) -> tuple[np.ndarray, DemoChoices]:
        """One plan (``plan`` without rehearsing); ``alternative``: which of the block's distinct slides
        to start from (``block_slide``)."""
        for attempt in range(attempts):
            choices = self.choose(kitchen)
            try:
                actions, choices = self._plan_choices(kitchen, choices, attempt, alternative)
                if (self.scoop.second_pass_below_ml > 0 and choices.tool == "ladle" and choices.variant == "correct"
                        and kitchen.ingredient.kind is not Kind.BLOCK):
                    actions, choices = self._with_second_pass(kitchen, actions, choices, attempt)
                break
            except IKError:
                if attempt == attempts - 1:
                    raise
        steps = kitchen.config.motion_steps
        if len(actions) < steps:
            actions = np.concatenate([actions, np.repeat(actions[-1:], steps - len(actions), axis=0)])
        return actions[:steps], choices

    def _plan_choices(self, kitchen: Kitchen, choices: DemoChoices, attempt: int,
                      alternative: int = 0) -> tuple[np.ndarray, DemoChoices]:
        """The whole motion for ``choices`` (the turner's slide aimed where the block will lie)."""
        hz = kitchen.config.control_hz
        rack = plan(self.ik(kitchen), kitchen.arm_angles, kitchen.command[6], kitchen.command[7],
                    pick_from_rack(kitchen.layout, choices.tool, choices.grip, speed=choices.speed), hz)
        if choices.tool == "turner" and kitchen.ingredient.kind is Kind.BLOCK:
            with kitchen.lookahead(rack):  # a block may still be rolling: aim where it lies then
                choices = self._aim_slide(kitchen, choices, rank=attempt, alternative=alternative)
        last = rack[-1]
        segments = self.segments(kitchen, choices)
        rest = plan(self.ik(kitchen), last[:6], last[6], last[7], segments, hz)
        if self._retries_slide(kitchen, choices):
            choices = dataclasses.replace(choices, slide_check_step=len(rack) + self._steps_to_check(segments, hz))
        return np.concatenate([rack, rest]), choices

    # --- trying a slide again -----------------------------------------------------------------

    def _retries_slide(self, kitchen: Kitchen, choices: DemoChoices) -> bool:
        return (self.slide.retries > 0 and choices.variant == "correct" and choices.tool == "turner"
                and kitchen.ingredient.kind is Kind.BLOCK)

    @staticmethod
    def _steps_to_check(segments: list[Segment], hz: float, before: int = 0) -> int:
        """Steps until the blade has tipped up in the pot under the block: ``before`` segments,
        then the slide's and the tip up."""
        return sum(segment_steps(segment, hz) for segment in segments[:before + SLIDE_SEGMENTS + 1])

    def slide_replanner(self, choices: DemoChoices | None,
                        on_retry: Callable[[int], None] | None = None) -> Replanner | None:
        """For a `PlanFollower`: at ``choices.slide_check_step`` foresee the lift (`slide_missed`);
        if it would bring no block out, slide again (`retry_slide`), up to ``SlideSettings.retries``
        times, telling ``on_retry`` how many so far. None where nothing is looked at (another
        tool, variant or kind, or retries off)."""
        if choices is None or choices.slide_check_step is None:
            return None
        state = {"choices": choices, "check": choices.slide_check_step, "left": self.slide.retries}

        def replanner(kitchen: Kitchen, step: int, planned: np.ndarray) -> np.ndarray | None:
            if step != state["check"] or state["left"] == 0:
                return None
            lift = segment_steps(self.segments(kitchen, state["choices"])[SLIDE_SEGMENTS + 1], kitchen.config.control_hz)
            if not slide_missed(kitchen, planned[step:step + lift]):
                return None
            retry = self.retry_slide(kitchen, state["choices"], planned[step - 1], kitchen.config.motion_steps - step)
            if retry is None:
                return None
            rest, state["choices"], to_check = retry
            state["check"], state["left"] = step + to_check, state["left"] - 1
            if on_retry is not None:
                on_retry(self.slide.retries - state["left"])
            return rest

        return replanner

    def retry_slide(self, kitchen: Kitchen, choices: DemoChoices, last: np.ndarray,
                    steps_left: int) -> tuple[np.ndarray, DemoChoices, int] | None:
        """The rest of the motion after a slide that got under no block: the blade straight up out
        of the blocks' way, a new slide aimed at where they lie now (the turner comes down onto it
        from above the pot) and the motion after it, from the plan's last command ``last``, within
        ``steps_left`` steps.

        Everything that moves a load keeps the plan's tempo (a quickened lift let a block it had
        got under fall back); the way to the new slide and the slide itself are quickened as
        far as needed, no further than ``retry_min_speed``, for the pour to be over by the episode's
        end, and the tipping back and the way home are cut where the episode ends.

        Returns (actions, choices of the new slide, steps until its blade is looked at), or None
        when no slide fits (out of the arm's reach, or the retry would have to be quicker).
        """
        hz = kitchen.config.control_hz
        lay = kitchen.layout
        ik = self.ik(kitchen)
        here = ik.forward(last[:6])
        up = Segment(1.0 * choices.speed, Pose(here.position + np.array([0.0, 0.0, lay.pot_height + 0.02]),
                                               here.rotation), 0.0, choices.grip)  # the blade over the rim
        for rank in range(3):
            try:
                aimed = self._aim_slide(kitchen, choices, rank)
            except IKError:
                return None  # no block lies where a turner could slide under it
            segments = [up] + self.segments(kitchen, aimed)
            approach = sum(segment_steps(segment, hz) for segment in segments[:1 + SLIDE_SEGMENTS])
            poured = sum(segment_steps(segment, hz) for segment in segments[:-AFTER_POUR])
            quicken = min(1.0, (steps_left - 1 - (poured - approach)) / approach)
            if quicken < self.slide.retry_min_speed:
                return None
            segments = [dataclasses.replace(segment, duration=segment.duration * quicken)
                        for segment in segments[:1 + SLIDE_SEGMENTS]] + segments[1 + SLIDE_SEGMENTS:]
            try:
                actions = plan(ik, last[:6], last[6], last[7], segments, hz)
            except IKError:
                continue
            return actions[:steps_left], aimed, self._steps_to_check(segments, hz, before=1)
        return None

    def _with_second_pass(self, kitchen: Kitchen, actions: np.ndarray, choices: DemoChoices,
                          attempt: int) -> tuple[np.ndarray, DemoChoices]:
        """Look into the ladle as the first pass turns up; scoop again beside it if it caught too little.

        The look is a lookahead of the plan to the end of the first pass's turn-up, counting what
        lies in the cup (ground truth, as a cook sees it). The second lane goes to the side of the
        first with more of the ingredient left in the pot (a lane beyond the arm's reach gives way
        to the other side, then to the same lane, then to one pass); the tempo quickens so that
        the longer motion still ends within the episode.
        """
        hz = kitchen.config.control_hz
        parts = (pick_from_rack(kitchen.layout, "ladle", choices.grip, speed=choices.speed)
                 + ladle_scoop(kitchen.layout, choices.grip, choices.approach_x, LEVEL_TILT["ladle"], self.scoop,
                               speed=choices.speed))
        scooped = sum(segment_steps(segment, hz) for segment in parts)
        with kitchen.lookahead(actions[:scooped]):
            truth = KitchenTruth(kitchen)
            caught = truth.ground_truth().amount("ladle")
            left = kitchen.ingredient_positions()[truth.classify_ingredient() == LOCATIONS.index("pot")]
        choices = dataclasses.replace(choices, first_catch_ml=round(caught, 1))
        if caught >= self.scoop.second_pass_below_ml:
            return actions, choices
        side = 1.0 if np.sum(left[:, 0] > choices.approach_x) >= np.sum(left[:, 0] < choices.approach_x) else -1.0
        for lane in (choices.approach_x + side * self.scoop.second_pass_lane,
                     choices.approach_x - side * self.scoop.second_pass_lane, choices.approach_x):
            try:
                return self._fit_in_episode(kitchen, dataclasses.replace(choices, second_pass_x=round(lane, 4)), attempt)
            except IKError:
                continue
        return actions, choices

    def _fit_in_episode(self, kitchen: Kitchen, choices: DemoChoices, attempt: int) -> tuple[np.ndarray, DemoChoices]:
        """The plan for ``choices`` at the tempo that ends it within the episode (steps scale with it)."""
        budget = kitchen.config.motion_steps - 1
        for _ in range(3):  # up to the steps' rounding
            actions, planned = self._plan_choices(kitchen, choices, attempt)
            if len(actions) <= budget:
                break
            choices = dataclasses.replace(choices, speed=round(choices.speed * budget / len(actions), 3))
        return actions, planned


def demonstration_trial(kitchen: Kitchen, seed: int, variant: str = "correct",
                        rng: np.random.Generator | None = None,
                        scoop: ScoopSettings = ScoopSettings(), slide: SlideSettings = SlideSettings(),
                        offsets: np.ndarray | None = None, tracking: TrackingSettings = BLIND,
                        on_step: Callable[[Observation], None] | None = None, rehearsals: int = 1,
                        rehearsal_error: float = 0.0, grip_margin: float = 0.0) -> tuple[StageRecord, DemoChoices | None]:
    """One judged trial of the demonstrator (the ceiling a learned policy is measured against).

    The fixed stirring, the gap, then the planned motion part; the natural variation draws from
    ``rng`` (default: seeded with ``seed``), the ladle scoops with ``scoop``, the turner slides
    with ``slide``. ``offsets`` (steps, 8) are added to every command sent (how precisely a
    policy must follow the plan); ``tracking`` says how the demonstrator corrects what it sees
    of them (`toolsense.control.tracking`; blind by default). ``rehearsals``: how many plans the
    demonstrator may rehearse before it acts, ``rehearsal_error`` the joint error it rehearses
    them under too (`Demonstrator.plan`), ``grip_margin`` the N it grips harder than its rule.
    A plan out of the arm's reach is a trial in which nothing was grasped, and its record says why.
    ``on_step`` is handed every observation, the stirring's once it is over, then each motion
    step's after the judge saw it (to keep what the trial sensed; it changes nothing in the trial).
    """
    stirring = kitchen.perception_part(seed)
    if on_step is not None:
        for observation in stirring:
            on_step(observation)
    monitor = TrialMonitor(KitchenTruth(kitchen))
    demonstrator = Demonstrator(rng if rng is not None else np.random.default_rng(seed), variant, scoop, slide,
                                rehearsals, rehearsal_error, tracking=tracking, grip_margin=grip_margin)
    try:
        actions, choices = demonstrator.plan(kitchen)
    except IKError as error:
        return dataclasses.replace(monitor.verdict(), failure=f"no plan: {error}"), None
    follower = PlanFollower(kitchen, actions, tracking, offsets, demonstrator.slide_replanner(choices))
    for step in range(len(follower)):
        observation = kitchen.step(follower(step)[1])
        monitor.observe()
        if on_step is not None:
            on_step(observation)
    return monitor.verdict(), dataclasses.replace(choices, slide_retries=len(follower.replanned_at))


def demonstrator_planner(rng: np.random.Generator, variant: str = "correct", joint_error: float = 0.0,
                         tracking: TrackingSettings = BLIND,
                         slide: SlideSettings = SlideSettings(),
                         rehearsals: int = 1, rehearsal_error: float = 0.0,
                         grip_margin: float = 0.0) -> Callable[[Kitchen], tuple[Any, dict]]:
    """A ``MotionPlanner`` for ``toolsense.data.recording``: kitchen -> (motion, choices dict).

    ``slide``: how the turner slides under a block (`SlideSettings`); ``rehearsals``: how many
    plans it may rehearse before it acts, ``rehearsal_error`` the joint error it rehearses them
    under too (`Demonstrator.plan`), ``grip_margin`` the N it grips harder than its rule.
    ``joint_error`` > 0 (rad) perturbs every command sent by a smooth error of that size, seeded
    from ``rng``, and ``tracking`` is how the demonstrator answers it: a recovery demonstration
    (the recorded command is the demonstrator's, the perturbed one is recorded as executed).
    """
    demonstrator = Demonstrator(rng, variant, slide=slide, rehearsals=rehearsals, rehearsal_error=rehearsal_error,
                                tracking=tracking, grip_margin=grip_margin)

    def planner(kitchen: Kitchen) -> tuple[Any, dict]:
        actions, choices = demonstrator.plan(kitchen)
        description = choices.to_dict()
        # the retries are known only once the motion ran: record_episode describes the episode after it
        replanner = demonstrator.slide_replanner(choices, lambda retries: description.update(slide_retries=retries))
        if joint_error <= 0.0 and not tracking.active and replanner is None:
            return actions, description
        offsets = None
        if joint_error > 0.0 or tracking.active:
            seed = int(rng.integers(2**31))
            offsets = smooth_joint_error(joint_error, len(actions), seed) if joint_error > 0.0 else None
            description.update(joint_error=joint_error, joint_error_seed=seed, tracking=dataclasses.asdict(tracking))
        return PlanFollower(kitchen, actions, tracking, offsets, replanner), description

    return planner


__all__ = ["DemoChoices", "Demonstrator", "VARIANTS", "block_slide", "demonstration_trial", "demonstrator_planner",
           "expected_load_g",
           "grip_for", "slide_direction", "slide_missed"]
