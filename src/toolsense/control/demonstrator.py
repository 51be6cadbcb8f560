"""The scripted demonstrator: ground-truth-informed tool use for the motion part of an episode.

It stands in for the paper's teleoperation. Given the kitchen right after the gap (spatula gone),
it knows the true ingredient, its amount and where it lies, and plans the whole motion part at
once (open loop, as a recorded demonstration is replayed): take the right tool off the rack, pick
the ingredient up from the pot, carry it over the bowl, tip it out, come home.

Choices, all derived from the ingredient's properties and state, with seeded natural variation:

- **tool**: ladle for granular and liquid, turner for blocks;
- **grip strength**: as light as holds the expected load, harder for heavier or higher-friction
  loads (the load's weight sets the moment the fingers' friction must resist; friction adds the
  drag of pushing through the ingredient);
- **tilt**: deep for a ladle (its rim must cut below the surface of the bed), small for a turner
  (its thin blade slides under a block along the pot bottom);
- **approach**: the ladle sweeps toward the pot's far wall, where the pushed grains pile up and
  spill over its rim; the turner lines up behind the block it targets (position and yaw from
  ground truth) and pushes it against the far wall so the blade slides under it.

Variants (by name) that must fail, to show the properties matter: ``wrong_tool`` (the other
tool), ``weak_grip`` (a grip fit for the lightest load only), ``wrong_tilt`` (the tool carried
tipped the wrong way, so the load slides off between pot and bowl).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Callable

import numpy as np

from ..world.ingredients import Kind
from ..world.kinematics import ArmIK
from ..world.kitchen import Kitchen
from ..world.geometry import quat_to_mat
from ..world.scene import LEVEL_ELEVATION, tool_rotation, working_point
from ..world.scripted import Segment, grip_pose_for_tool, hold, pick_from_rack, plan

VARIANTS = ("correct", "wrong_tool", "weak_grip", "wrong_tilt")

# Grip: the ladle held at 20 N keeps 120 g in its cup within 3 deg, 15 N lets it twist
# (tests/world/test_physics.py); the turner behaves alike. So the firmest needed is about 20 N
# plus a margin that grows with the load, capped by the gripper's 40 N.
GRIP_BASE = 18.0  # N, the empty tool with a margin
GRIP_PER_KG = 120.0  # N per kg of expected load
GRIP_PER_FRICTION = 6.0  # N per unit of the ingredient's friction (drag while scooping/pushing)
WEAK_GRIP = 7.0  # N: swings even a light load, drops a heavy one
LADLE_CAPACITY_ML = 120.0  # the cup's volume (radius 3.5 cm, depth 3.2 cm, flared walls)


@dataclass(frozen=True)
class DemoChoices:
    """What the demonstrator chose for one trial (JSON-able through ``to_dict``)."""

    variant: str
    tool: str
    grip: float  # N
    expected_load_g: float
    dig_tilt_deg: float  # forward tip of the working end while picking up (ladle: deep, turner: small)
    carry_tilt_deg: float  # forward tip while carrying (negative: tipped back toward the robot)
    carry_roll_deg: float  # sideways tip (wrist roll) while carrying: 0 unless the tilt is wrong
    pour_roll_deg: float  # wrist roll that tips the load out over the bowl
    approach_y: float  # m, world y of the sweep through the pot
    start_x: float  # m, working point x offsets from the pot centre: start and end of the sweep
    end_x: float
    yaw_deg: float  # tool yaw during the sweep (turner: lined up with the block)
    target_body: int | None  # the block aimed at (turner), else None
    speed: float  # duration multiplier (natural variation of tempo)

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


def _yaw_of(quat: np.ndarray) -> float:
    w, x, y, z = quat
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class Demonstrator:
    """Plans the motion part for one trial. ``rng`` gives the natural variation between trials."""

    def __init__(self, rng: np.random.Generator, variant: str = "correct") -> None:
        if variant not in VARIANTS:
            raise ValueError(f"unknown demonstrator variant {variant!r}; known: {', '.join(VARIANTS)}")
        self.rng = rng
        self.variant = variant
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
        grip = grip_for(kitchen) + 1.5 * jitter
        if self.variant == "weak_grip":
            grip = WEAK_GRIP + 0.5 * jitter
        grip = float(np.clip(grip, 1.0, kitchen.config.max_grip_force))
        px, py = kitchen.layout.pot_center
        target = None
        yaw = 0.0
        if kitchen.ingredient.kind is Kind.BLOCK:
            positions = kitchen.ingredient_positions()
            # the block nearest the pot's centre line: the turner reaches it without the wall in the way
            target = int(np.argmin(np.abs(positions[:, 1] - py) + 0.3 * np.abs(positions[:, 0] - px)))
            body = kitchen.model.body(f"ingredient_{target}").id
            block_yaw = _yaw_of(kitchen.data.xquat[body])
            yaw = float(np.clip(0.5 * block_yaw, -0.25, 0.25))  # partly lined up with the block's edge
            approach_y = float(positions[target, 1]) + rng.uniform(-0.005, 0.005)
            approach_y = float(np.clip(approach_y, py - 0.04, py + 0.04))
            # start with the blade's tip clear of the block's near edge (its half diagonal), so the
            # blade comes down on the bare bottom, not on the block (that twists the turner in the hand)
            half_diag = 0.5 * math.hypot(*kitchen.ingredient.block_size[:2])
            start_x = float(positions[target, 0] - px) - half_diag - 0.045 + rng.uniform(-0.004, 0.004)
            start_x = max(start_x, -kitchen.layout.pot_radius + 0.045)
            end_x = 0.035 + rng.uniform(-0.004, 0.004)
        else:
            approach_y = py + rng.uniform(-0.012, 0.012)
            start_x = -0.045 + rng.uniform(-0.005, 0.005)
            end_x = 0.05 + rng.uniform(-0.004, 0.004)
        if tool == "ladle":
            dig = 16.0 + rng.uniform(-2.0, 2.0)  # handle at <= 58 deg: beyond ~60 deg the arm cannot reach
            carry = -12.0 + rng.uniform(-2.0, 2.0)
        else:
            dig = 4.0 + rng.uniform(-1.0, 1.0)
            carry = -5.0 + rng.uniform(-1.0, 1.0)
        carry_roll = 0.0
        if self.variant == "wrong_tilt":
            # tipped sideways (a wrist roll: tipping forward that far is out of the arm's reach)
            # while lifting and carrying: the load slides off between pot and bowl
            carry_roll = (70.0 if tool == "ladle" else 45.0) + rng.uniform(-4.0, 4.0)
        pour = 110.0 + rng.uniform(-8.0, 8.0)  # roll toward the robot's left, where the bowl's middle is
        return DemoChoices(self.variant, tool, round(grip, 2), round(expected_load_g(kitchen), 1), round(dig, 2),
                           round(carry, 2), round(carry_roll, 2), round(pour, 2), round(approach_y, 4), round(start_x, 4), round(end_x, 4),
                           round(math.degrees(yaw), 2), target, round(float(rng.uniform(0.93, 1.07)), 3))

    # --- motion -----------------------------------------------------------------------------

    def segments(self, kitchen: Kitchen, c: DemoChoices) -> list[Segment]:
        lay = kitchen.layout
        tool, g, s = c.tool, c.grip, c.speed
        level = LEVEL_ELEVATION[tool]
        px, py = lay.pot_center
        bottom = lay.pot_bottom_z
        yaw = math.radians(c.yaw_deg)
        dig_e = level + math.radians(c.dig_tilt_deg)
        carry_e = level + math.radians(c.carry_tilt_deg)
        carry_roll = math.radians(c.carry_roll_deg)

        def at(x: float, y: float, z_low: float, elevation: float, yaw_: float = 0.0, roll: float = 0.0) -> np.ndarray:
            """Working-point position that puts the tool's lowest point at height ``z_low``."""
            return np.array([x, y, z_low - lowest_below_working_point(kitchen, tool, elevation, yaw_, roll)])

        def seg(duration: float, point: np.ndarray, elevation: float, yaw_: float = 0.0, roll: float = 0.0) -> Segment:
            return Segment(duration * s, grip_pose_for_tool(tool, point, elevation, yaw_, roll), 0.0, g)

        clearance = 0.003 if tool == "ladle" else 0.0015
        x0, x1, y = px + c.start_x, px + c.end_x, c.approach_y
        out = pick_from_rack(lay, tool, g)
        out += [
            seg(2.6, at(x0, y, bottom + 0.09, dig_e, yaw), dig_e, yaw),  # over the pot, tipped for the dig
            seg(1.6, at(x0, y, bottom + clearance, dig_e, yaw), dig_e, yaw),  # down to the bottom
            seg(3.0, at(x1, y, bottom + clearance, dig_e, yaw), dig_e, yaw),  # sweep to the far wall
            seg(1.6, at(x1 - 0.01, y, bottom + 0.03, carry_e), carry_e),  # tip back against the wall
            seg(1.6, at(x1 - 0.01, y, bottom + 0.12, carry_e, 0.0, carry_roll), carry_e, 0.0, carry_roll),  # lift
        ]
        bx, by = lay.bowl_center
        over_bowl = seg(3.0, at(bx, by, lay.table_height + 0.13, carry_e), carry_e)
        if carry_roll:
            midway = at(0.5 * (px + bx), 0.5 * (py + by), lay.table_height + 0.14, carry_e, 0.0, carry_roll)
            out.append(seg(1.5, midway, carry_e, 0.0, carry_roll))
        roll = math.radians(c.pour_roll_deg)
        poured = seg(2.0, at(bx, by - 0.01, lay.table_height + 0.12, carry_e, 0.0, roll), carry_e, 0.0, roll)
        out += [over_bowl, poured, hold(poured, 1.5), over_bowl]
        out.append(Segment(3.0 * s, self.ik(kitchen).forward(kitchen.home), 0.0, g))
        return out

    def plan(self, kitchen: Kitchen) -> tuple[np.ndarray, DemoChoices]:
        """(actions, choices): exactly ``config.motion_steps`` rows of 8, padded by holding still."""
        choices = self.choose(kitchen)
        actions = plan(self.ik(kitchen), kitchen.arm_angles, kitchen.command[6], kitchen.command[7],
                       self.segments(kitchen, choices), kitchen.config.control_hz)
        steps = kitchen.config.motion_steps
        if len(actions) < steps:
            actions = np.concatenate([actions, np.repeat(actions[-1:], steps - len(actions), axis=0)])
        return actions[:steps], choices


def lowest_below_working_point(kitchen: Kitchen, tool: str, elevation: float, yaw: float = 0.0,
                               roll: float = 0.0) -> float:
    """Height of the tool's lowest point relative to its working point in that attitude (<= 0).

    From the corners of the bounding boxes of the tool's geoms (less the handle): slightly
    conservative for round parts, which only adds a millimetre or two of clearance.
    """
    m = kitchen.model
    body = m.body(tool).id
    rotation = tool_rotation(elevation, yaw, roll)
    wp = working_point(tool)
    lowest = 0.0
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    for geom in np.flatnonzero(m.geom_bodyid == body):
        if m.geom(geom).name.endswith("_handle"):
            continue
        centre, half = m.geom_aabb[geom, :3], m.geom_aabb[geom, 3:]
        local = m.geom_pos[geom] + (quat_to_mat(m.geom_quat[geom]) @ (centre + signs * half).T).T
        lowest = min(lowest, float(np.min((rotation @ (local - wp).T)[2])))
    return lowest


def demonstrator_planner(rng: np.random.Generator, variant: str = "correct") -> Callable[[Kitchen], tuple[np.ndarray, dict]]:
    """A ``MotionPlanner`` for ``toolsense.data.recording``: kitchen -> (actions, choices dict)."""
    demonstrator = Demonstrator(rng, variant)

    def planner(kitchen: Kitchen) -> tuple[np.ndarray, dict]:
        actions, choices = demonstrator.plan(kitchen)
        return actions, choices.to_dict()

    return planner


__all__ = ["DemoChoices", "Demonstrator", "VARIANTS", "demonstrator_planner", "expected_load_g", "grip_for",
           "lowest_below_working_point"]
