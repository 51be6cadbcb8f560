"""The four-stage judge on staged situations (the demonstrator's own trials are tested elsewhere)."""

from __future__ import annotations

import numpy as np

from toolsense.world import Kitchen
from toolsense.world.judge import TrialMonitor
from toolsense.world.kinematics import ArmIK
from toolsense.world.scene import LEVEL_TILT
from toolsense.world.scripted import Segment, grip_pose_for_tool, pick_from_rack, plan

from world_helpers import positions_in_ladle_cup


def _after_gap(catalogue, tiny, name: str, amount: float) -> tuple[Kitchen, ArmIK, TrialMonitor]:
    kitchen = Kitchen(catalogue[name], amount, tiny.replace(render=False, stir_steps=2, particle_radius_scale=1.0))
    kitchen.reset(seed=0)
    kitchen.step(kitchen.stir_action(0))
    kitchen.remove_spatula()
    return kitchen, ArmIK(kitchen.layout), TrialMonitor(kitchen)


def _run(kitchen: Kitchen, ik: ArmIK, monitor: TrialMonitor, segments: list[Segment]) -> None:
    for action in plan(ik, kitchen.arm_angles, kitchen.command[6], kitchen.command[7], segments):
        kitchen.step(action)
        monitor.observe()


def test_no_tool_fails_at_selection(catalogue, tiny):
    kitchen, _, monitor = _after_gap(catalogue, tiny, "rice", 300)
    for _ in range(5):
        kitchen.step(kitchen.command)
        monitor.observe()
    record = monitor.verdict()
    assert record.stages() == dict.fromkeys(record.stages(), False)
    assert record.failure == "tool_selection: no tool was grasped"


def test_wrong_tool_fails_at_selection(catalogue, tiny):
    kitchen, ik, monitor = _after_gap(catalogue, tiny, "rice", 300)
    _run(kitchen, ik, monitor, pick_from_rack(kitchen.layout, "turner", 25.0))
    record = monitor.verdict()
    assert record.first_tool == "turner" and not record.tool_selection
    assert "took the turner, needed the ladle" in record.failure


def test_right_tool_through_all_four_stages(catalogue, tiny):
    """Staged: the ladle dips into the pot, is loaded there, leaves it, and the load is set in the bowl."""
    kitchen, ik, monitor = _after_gap(catalogue, tiny, "rice", 300)
    lay = kitchen.layout
    level = LEVEL_TILT["ladle"]
    in_pot = np.array([lay.pot_center[0], lay.pot_center[1] + 0.04, lay.pot_bottom_z + 0.05])  # where a scoop ends
    above = in_pot + np.array([0.0, 0.0, 0.15])
    segments = pick_from_rack(lay, "ladle", 30.0) + [
        Segment(2.0, grip_pose_for_tool("ladle", above, level), 0.0, 30.0),
        Segment(1.5, grip_pose_for_tool("ladle", in_pot, level), 0.0, 30.0),
    ]
    _run(kitchen, ik, monitor, segments)
    assert monitor.picked_amount is None
    load = 14  # about 70 ml
    positions = kitchen.ingredient_positions()
    positions[:load] = positions_in_ladle_cup(kitchen, kitchen.ingredient.particle_radius)[:load]
    kitchen.set_ingredient_positions(positions)
    _run(kitchen, ik, monitor, [Segment(1.5, grip_pose_for_tool("ladle", above, level), 0.0, 30.0)])
    assert monitor.picked_amount is not None and monitor.picked_amount > 50
    record = monitor.verdict()
    assert record.tool_selection and record.tool_grasping and record.picking_up and not record.pouring
    assert record.failure.startswith("pouring:")
    # the load arrives in the bowl (placed there: this tests the judge, not the pouring)
    bowl = np.array([*lay.bowl_center, lay.table_height + 0.02])
    positions = kitchen.ingredient_positions()
    positions[:load] = bowl + np.stack([np.linspace(-0.03, 0.03, load), np.zeros(load), 0.022 * (np.arange(load) % 2)], 1)
    kitchen.set_ingredient_positions(positions)
    for _ in range(5):
        kitchen.step(kitchen.command)
        monitor.observe()
    record = monitor.verdict()
    assert record.success and record.failure == "", record.failure
    assert record.bowl_amount > 50 and record.spilled_amount == 0
    assert '"success": true' in record.to_json()
