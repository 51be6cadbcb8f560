"""Helpers for world tests: a heavy test ingredient and scripted tool handling."""

from __future__ import annotations

import math

import numpy as np

from toolsense.world import Kitchen
from toolsense.world.ingredients import parse_catalogue
from toolsense.world.kinematics import ArmIK
from toolsense.world.tools import LADLE_CUP_RADIUS, LEVEL_TILT, ladle_cup_frame
from toolsense.control.scripted import Segment, grip_pose_for_tool, hold, pick_from_rack, plan

HEAVY_SHOT = parse_catalogue('''
[[ingredient]]
name = "steel shot"
kind = "granular"
bulk_density = 3.0
friction = 0.5
color = [0.5, 0.5, 0.55]
particle_radius = 0.007
amounts = [40]
''', "test: steel shot")["steel shot"]


def carry_pose(kitchen: Kitchen, tool: str, height: float = 0.2) -> Segment:
    """Hold ``tool`` level, its working point ``height`` above the pot's centre."""
    lay = kitchen.layout
    point = np.array([*lay.pot_center, lay.pot_bottom_z + height])
    return Segment(2.0, grip_pose_for_tool(tool, point, LEVEL_TILT[tool]), 0.0, kitchen.command[7])


def pick_up_and_carry(kitchen: Kitchen, ik: ArmIK, tool: str, grip: float) -> Segment:
    """After the spatula is gone: take ``tool`` off the rack with ``grip`` N and hold it over the pot."""
    carry = carry_pose(kitchen, tool)
    carry = Segment(carry.duration, carry.pose, 0.0, grip)
    for action in plan(ik, kitchen.arm_angles, kitchen.command[6], kitchen.command[7],
                       pick_from_rack(kitchen.layout, tool, grip) + [carry]):
        kitchen.step(action)
    return carry


def run_hold(kitchen: Kitchen, ik: ArmIK, segment: Segment, seconds: float) -> None:
    for action in plan(ik, kitchen.arm_angles, kitchen.command[6], kitchen.command[7], [hold(segment, seconds)]):
        kitchen.step(action)


def positions_in_ladle_cup(kitchen: Kitchen, radius: float) -> np.ndarray:
    """A lattice of sphere centres filling the held ladle's cup from its bottom up."""
    origin, rotation = kitchen.tool_pose("ladle")
    bottom, opening = ladle_cup_frame()
    spacing = 2 * radius * 1.08
    usable = LADLE_CUP_RADIUS - radius - 0.003
    grid = np.arange(-usable, usable + 1e-9, spacing)
    slots = [(x, y) for x in grid for y in grid if math.hypot(x, y) <= usable]
    e1 = np.cross(opening, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(opening, e1)
    out = []
    for index in range(kitchen.count):
        level, slot = divmod(index, len(slots))
        x, y = slots[slot]
        local = bottom + opening * (radius + 0.004 + level * spacing) + e1 * x + e2 * y
        out.append(origin + rotation @ local)
    return np.array(out)
