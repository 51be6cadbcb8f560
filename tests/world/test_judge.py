"""The four-stage judge on staged situations (the demonstrator's own trials are tested elsewhere)."""

from __future__ import annotations

import numpy as np

from toolsense.world import Kitchen, KitchenTruth
from toolsense.world.judge import TrialMonitor
from toolsense.world.kinematics import ArmIK
from toolsense.world.tools import LADLE_CUP_DEPTH, LADLE_CUP_RADIUS, LEVEL_TILT, ladle_cup_frame
from toolsense.world.scene import ingredient_extent
from toolsense.world.truth import LOCATIONS
from toolsense.control.scripted import Segment, grip_pose_for_tool, pick_from_rack, plan

from world_helpers import positions_in_ladle_cup


def _after_gap(catalogue, tiny, name: str, amount: float) -> tuple[Kitchen, ArmIK, TrialMonitor]:
    kitchen = Kitchen(catalogue[name], amount, tiny.replace(render=False, stir_steps=2, particle_radius_scale=1.0))
    kitchen.reset(seed=0)
    kitchen.step(kitchen.stir_action(0))
    kitchen.remove_spatula()
    return kitchen, ArmIK(kitchen.layout), TrialMonitor(KitchenTruth(kitchen))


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


class _ScriptedWorld:
    """The judge's view of a kitchen, step by step from a script: which tool is held, where its working
    end is, and how many bodies lie where. The judge's rules are tested on it exactly at their thresholds;
    the tests above stage the same situations in the simulator."""

    def __init__(self, catalogue, name: str, amount: float, script: list[dict]):
        from toolsense.world.layout import KitchenLayout

        self.ingredient = catalogue[name]
        self.amount = float(amount)
        self.layout = KitchenLayout()
        self.script = script
        self.index = -1

    def advance(self) -> None:
        self.index += 1

    @property
    def _now(self) -> dict:
        return self.script[self.index]

    def held_tool(self):
        return self._now.get("held")

    def tool_working_point(self, tool: str) -> np.ndarray:
        lay = self.layout
        height = self._now.get("end_height", 0.3)  # above the pot's bottom
        return np.array([*lay.pot_center, lay.pot_bottom_z + height])

    def ground_truth(self):
        from toolsense.world.truth import GroundTruth

        counts = dict(self._now.get("counts", {}))
        tool = self.ingredient.best_tool
        return GroundTruth(held_tool=self.held_tool(), tool_positions={}, tool_on_rack={"ladle": tool != "ladle" or
                           self._now.get("on_rack", False), "turner": tool != "turner" or self._now.get("on_rack", False),
                           "spatula": False}, ingredient_positions=np.zeros((0, 3)), location_counts=counts,
                           amount_per_body=1.0 if self.ingredient.kind.value == "block" else 10.0,
                           unit=self.ingredient.kind.amount_unit)


def _judge_script(catalogue, name: str, amount: float, script: list[dict]):
    world = _ScriptedWorld(catalogue, name, amount, script)
    monitor = TrialMonitor(world)
    for _ in script:
        world.advance()
        monitor.observe()
    return monitor.verdict()


def _serve(tool: str, loads: list[int], bowl: int, spilled: int = 0, gap: tuple[int, int] | None = None) -> list[dict]:
    """Grasp ``tool`` on the rack, then one dip into the pot and out per load (bodies on the tool as it
    leaves), then the bowl's and the spill's final counts; ``gap``: steps (first, count) out of the hand."""
    script = [{"held": tool, "on_rack": True}] * 3
    for load in loads:
        script += [{"held": tool, "end_height": 0.05}] * 2 + [{"held": tool, "end_height": 0.3, "counts": {tool: load}}]
    script += [{"held": tool, "counts": {"bowl": bowl, "spilled": spilled}}] * 3
    if gap is not None:
        first, count = gap
        script = script[:first] + [{**row, "held": None} for row in script[first:first + count]] + script[first + count:]
    return script


def test_a_dropped_and_grasped_again_tool_fails_at_grasping(catalogue):
    served = _judge_script(catalogue, "rice", 300, _serve("ladle", [8], bowl=8))
    assert served.success and served.stage_steps["dropped"] is None
    flicker = _judge_script(catalogue, "rice", 300, _serve("ladle", [8], bowl=8, gap=(5, 2)))
    assert flicker.success  # out of the hand for less than debounce_steps (3): contact noise, not a drop
    dropped = _judge_script(catalogue, "rice", 300, _serve("ladle", [8], bowl=8, gap=(5, 3)))
    assert dropped.tool_selection and not dropped.tool_grasping and not dropped.success
    assert dropped.failure == "tool_grasping: dropped at motion step 6, grasped again later"
    assert dropped.held_at_end == "ladle" and dropped.stage_steps["dropped"] == 6


def test_spill_just_within_and_just_beyond_the_tolerance(catalogue):
    within = _judge_script(catalogue, "rice", 300, _serve("ladle", [8], bowl=8, spilled=3))  # 30 ml
    assert within.success and within.spilled_amount == 30
    beyond = _judge_script(catalogue, "rice", 300, _serve("ladle", [8], bowl=8, spilled=4))  # 40 ml
    assert beyond.picking_up and not beyond.pouring
    assert beyond.failure == "pouring: spilled 40 ml (tolerance 30)"
    scant = _judge_script(catalogue, "rice", 300, _serve("ladle", [8], bowl=5))  # 50 ml is not more than 50
    assert scant.picking_up and not scant.pouring and scant.failure == "pouring: 50 ml in the bowl"


def test_two_blocks_succeed_with_one_served_and_none_spilled(catalogue):
    one = _judge_script(catalogue, "bread", 2, _serve("turner", [1], bowl=1))
    assert one.success and one.bowl_amount == 1
    one_spilled = _judge_script(catalogue, "bread", 2, _serve("turner", [2], bowl=1, spilled=1))
    assert one_spilled.picking_up and not one_spilled.success
    assert one_spilled.failure.startswith("pouring: spilled 1 ") and one_spilled.failure.endswith("(tolerance 0)")


def test_a_second_scoop_after_an_empty_first_picks_the_ingredient_up(catalogue):
    record = _judge_script(catalogue, "rice", 300, _serve("ladle", [1, 8], bowl=8))
    assert record.pot_exits == 2 and record.picked_amount == 80
    assert record.picking_up and record.success
    empty = _judge_script(catalogue, "rice", 300, _serve("ladle", [0, 2], bowl=2))
    assert empty.pot_exits == 2 and not empty.picking_up
    assert empty.failure == "picking_up: 20 ml on the tool when it left the pot"


def test_what_the_bowl_gained_was_picked_up_even_if_it_rode_outside_the_cup(catalogue):
    """Grains on the cup's outside leave the pot uncounted and drop into the bowl on the way: the
    bowl's gain over the motion part is a load the tool carried out."""
    outside = _judge_script(catalogue, "rice", 300, _serve("ladle", [4], bowl=6))  # 40 ml counted, 60 served
    assert outside.picking_up and outside.success and outside.picked_amount == 60
    before = [{"held": None, "counts": {"bowl": 2}}]  # 20 ml in the bowl before the motion part (the stirring's)
    gained = _judge_script(catalogue, "rice", 300, before + _serve("ladle", [4], bowl=6))
    assert gained.picked_amount == 40 and not gained.picking_up
    never_out = _judge_script(catalogue, "rice", 300, [{"held": "ladle", "on_rack": True}] * 3
                              + [{"held": "ladle", "end_height": 0.05, "counts": {"bowl": 6}}] * 3)
    assert never_out.failure == "picking_up: the tool never left the pot with a load"


def test_a_tool_dropped_in_the_simulator_and_put_back_fails_at_grasping(catalogue, tiny):
    kitchen, ik, monitor = _after_gap(catalogue, tiny, "rice", 300)
    lay = kitchen.layout
    above = np.array([lay.pot_center[0], lay.pot_center[1], lay.pot_bottom_z + 0.2])
    pose = grip_pose_for_tool("ladle", above, LEVEL_TILT["ladle"])
    _run(kitchen, ik, monitor, pick_from_rack(lay, "ladle", 30.0) + [Segment(1.5, pose, 0.0, 30.0)])
    assert monitor.held == "ladle" and monitor.dropped_step is None
    _run(kitchen, ik, monitor, [Segment(0.5, pose, 0.06, 30.0)])  # the fingers open: it falls
    assert monitor.held is None and monitor.dropped_step is not None
    kitchen.place_tool_in_hand("ladle")  # grasped again (put back in the hand)
    close = kitchen.command.copy()
    close[6], close[7] = 0.0, 30.0
    for _ in range(5):
        kitchen.step(close)
        monitor.observe()
    record = monitor.verdict()
    assert record.held_at_end == "ladle" and not record.tool_grasping
    assert record.failure.startswith("tool_grasping: dropped at motion step") and record.failure.endswith("grasped again later")


def test_a_heap_over_the_ladles_rim_is_its_load(catalogue, tiny):
    """The top of a heaped load rides with the cup to the bowl: a parcel over the rim counts as the
    ladle's within a 45 deg cone over the opening, not beyond it, nor beside the rim."""
    kitchen = Kitchen(catalogue["rice"], 300, tiny.replace(render=False, stir_steps=2))
    kitchen.reset(seed=0)
    truth = KitchenTruth(kitchen)
    origin, rotation = kitchen.tool_pose("ladle")
    bottom, opening = ladle_cup_frame()
    across = np.cross(opening, [1.0, 0.0, 0.0])
    across /= np.linalg.norm(across)
    rim = LADLE_CUP_DEPTH + ingredient_extent(kitchen.ingredient, kitchen.config) + 0.01  # past one parcel's allowance
    places = {"in the cup": (0.5 * LADLE_CUP_DEPTH, 0.0), "heap's top": (rim, 0.0),
              "heap's flank": (rim, LADLE_CUP_RADIUS - 0.02), "beside the rim": (rim, LADLE_CUP_RADIUS + 0.005),
              "high above": (rim + LADLE_CUP_RADIUS + 0.01, 0.0)}
    positions = kitchen.ingredient_positions()
    for index, (height, side) in enumerate(places.values()):
        positions[index] = origin + rotation @ (bottom + opening * height + across * side)
    kitchen.set_ingredient_positions(positions)
    where = truth.classify_ingredient()[:len(places)]
    in_ladle = {name: bool(where[i] == LOCATIONS.index("ladle")) for i, name in enumerate(places)}
    assert in_ladle == {"in the cup": True, "heap's top": True, "heap's flank": True, "beside the rim": False,
                        "high above": False}
