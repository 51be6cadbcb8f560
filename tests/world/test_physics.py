"""What the simulated kitchen must make true (issue: the simulated kitchen), at tiny settings."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from toolsense.data.stirring import record_stirring
from toolsense.world import Kitchen, KitchenTruth, WorldUnstableError
from toolsense.world.kinematics import ArmIK
from toolsense.world.tools import (
    LADLE_CUP_RADIUS, LEVEL_TILT, TURNER_BLADE, turner_blade_axes, turner_blade_centre,
)
from toolsense.world.kinematics import Pose
from toolsense.control.scripted import Segment, ladle_scoop, pick_from_rack, plan

from world_helpers import HEAVY_SHOT, pick_up_and_carry, positions_in_ladle_cup, run_hold


def _stir_force(record) -> float:
    """Mean |F - F_rest| (N) while the spatula is in the ingredient."""
    force = record.arrays["force"][:, :3]
    rest = force[:3].mean(axis=0)
    return float(np.abs(force[12:50] - rest).sum(axis=1).mean())


def _touch_variation(record) -> float:
    """How much the total pressure on the four touch points varies while the load pushes back."""
    return float(record.arrays["tactile"][12:50].sum(axis=1).std())


@pytest.fixture(scope="module")
def stir_world(tiny):
    return tiny.replace(stir_steps=60)


def test_stirring_keeps_every_particle_in_the_pot_and_the_spatula_in_hand(catalogue, stir_world):
    for name in ("rice", "milk"):
        kitchen = Kitchen(catalogue[name], 600, stir_world)
        record = record_stirring(kitchen, seed=1)
        assert record.in_pot_before == record.in_pot_after == kitchen.count
        for key, values in record.arrays.items():
            assert np.all(np.isfinite(values)), key
        assert KitchenTruth(kitchen).held_tool() == "spatula"
        assert record.arrays["tactile"][12:50].sum(axis=1).min() > 1.0  # the fingers feel the handle
        kitchen.close()


def test_an_exploding_world_raises_instead_of_returning_garbage(catalogue, tiny, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its own warning to MUJOCO_LOG.TXT in the working folder
    kitchen = Kitchen(catalogue["rice"], 300, tiny.replace(render=False))
    kitchen.reset(seed=0)
    body = kitchen.model.body("ingredient_0")
    dof = kitchen.model.jnt_dofadr[body.jntadr[0]]
    kitchen.data.qvel[dof + 2] = 60.0  # a grain shot upward at 60 m/s
    with pytest.raises(WorldUnstableError, match="m/s"):
        kitchen.step(kitchen.stir_action(0))
    kitchen.reset(seed=0)
    kitchen.data.qpos[kitchen.model.jnt_qposadr[body.jntadr[0]]] = np.nan
    with pytest.raises(WorldUnstableError, match="NaN|warning"):
        kitchen.step(kitchen.stir_action(0))


def test_heavy_and_light_ingredients_feel_different(catalogue, stir_world):
    """Rice (0.85 g/ml) against roasted bran (0.30 g/ml), both 600 ml, same stirring."""
    heavy = record_stirring(Kitchen(catalogue["rice"], 600, stir_world), seed=0)
    light = record_stirring(Kitchen(catalogue["roasted bran"], 600, stir_world), seed=0)
    force_ratio = _stir_force(heavy) / _stir_force(light)
    touch_ratio = _touch_variation(heavy) / _touch_variation(light)
    print(f"force ratio {force_ratio:.2f}, touch ratio {touch_ratio:.2f}")
    assert force_ratio > 2.0  # measured 3.0 at the tiny preset (seed 0)
    assert touch_ratio > 2.0  # measured 3.0 (seed 1: 4.1)


def test_colour_alone_changes_the_image(catalogue, tiny):
    """Same ingredient, same seed, only the colour differs: same physics, different pixels."""
    rice = catalogue["rice"]
    brown = dataclasses.replace(rice, name="brown rice", color=(0.45, 0.28, 0.15))
    a = Kitchen(rice, 300, tiny).reset(seed=3).image.astype(int)
    b = Kitchen(brown, 300, tiny).reset(seed=3).image.astype(int)
    changed = np.abs(a - b).sum(axis=2) > 30
    assert 0.01 < changed.mean() < 0.5  # the grain bed changed, the rest of the scene did not


def test_same_seed_same_observations_other_seed_differs(catalogue, tiny):
    def trajectory(seed: int) -> list[np.ndarray]:
        kitchen = Kitchen(catalogue["sesame"], 300, tiny)
        first = kitchen.reset(seed=seed)
        out = [np.concatenate([first.image.ravel(), first.force, first.tactile, first.joints])]
        for t in range(8):
            obs = kitchen.step(kitchen.stir_action(t))
            out.append(np.concatenate([obs.image.ravel(), obs.force, obs.tactile, obs.joints]))
        return out

    first, again, other = trajectory(5), trajectory(5), trajectory(6)
    assert all(np.array_equal(x, y) for x, y in zip(first, again))
    assert not all(np.array_equal(x, y) for x, y in zip(first, other))


def _grip_twist_deg(kitchen: Kitchen, tool: str) -> float:
    """How far the tool has turned in the hand from its grasp (degrees)."""
    site = kitchen.model.site("grip_point").id
    grip_rotation = kitchen.data.site_xmat[site].reshape(3, 3)
    _, tool_rotation = kitchen.tool_pose(tool)
    relative = grip_rotation.T @ tool_rotation  # the tool frame is the grip frame while held
    return float(np.degrees(np.arccos(np.clip((np.trace(relative) - 1) / 2, -1, 1))))


@pytest.mark.parametrize("grip, holds", [(10.0, False), (40.0, True)])
def test_a_weak_grip_slips_under_a_heavy_load_that_a_firm_grip_holds(tiny, grip, holds):
    """A ladle taken off the rack by friction alone, then 120 g of steel shot put into its cup.

    Measured (twist of the ladle in the hand, empty -> loaded, after 2 s): 7 N: 0.6 -> 38 deg;
    10 N: 0.5 -> 34 deg and out of the fingers; 15, 20 and 40 N: 0.5 -> 0.8 deg.
    """
    config = tiny.replace(render=False, stir_steps=2, particle_radius_scale=1.0)
    kitchen = Kitchen(HEAVY_SHOT, 40, config)
    kitchen.reset(seed=0)
    kitchen.step(kitchen.stir_action(0))
    kitchen.remove_spatula()
    ik = ArmIK(kitchen.layout)
    carry = pick_up_and_carry(kitchen, ik, "ladle", grip)
    empty_twist = _grip_twist_deg(kitchen, "ladle")
    assert KitchenTruth(kitchen).held_tool() == "ladle" and empty_twist < 10  # both grips hold the empty ladle
    kitchen.set_ingredient_positions(positions_in_ladle_cup(kitchen, HEAVY_SHOT.particle_radius))
    assert KitchenTruth(kitchen).ground_truth().location_counts["ladle"] >= kitchen.count - 1
    run_hold(kitchen, ik, carry, 2.0)
    loaded_twist = _grip_twist_deg(kitchen, "ladle")
    if holds:
        assert KitchenTruth(kitchen).held_tool() == "ladle" and loaded_twist < 8
        assert abs(math.degrees(kitchen.tool_tilt("ladle") - LEVEL_TILT["ladle"])) < 3  # carried level
        assert KitchenTruth(kitchen).ground_truth().location_counts["ladle"] == kitchen.count
    else:
        assert KitchenTruth(kitchen).held_tool() is None or loaded_twist - empty_twist > 10


def test_a_slotted_turner_cannot_carry_grains_but_carries_a_block(catalogue, tiny):
    config = tiny.replace(render=False, stir_steps=2, particle_radius_scale=1.0)
    carried = {}
    for name, amount in (("rice", 300), ("bread", 1)):
        kitchen = Kitchen(catalogue[name], amount, config)
        kitchen.reset(seed=0)
        kitchen.step(kitchen.stir_action(0))
        assert math.degrees(kitchen.tool_tilt("spatula")) < 3  # stirring: the handle upright
        kitchen.remove_spatula()
        ik = ArmIK(kitchen.layout)
        carry = pick_up_and_carry(kitchen, ik, "turner", 30.0)
        assert abs(math.degrees(kitchen.tool_tilt("turner") - LEVEL_TILT["turner"])) < 3  # the blade level
        over_pot = np.array([*kitchen.layout.pot_center, kitchen.layout.pot_bottom_z + 0.2])  # where carry_pose puts it
        assert np.linalg.norm(kitchen.tool_working_point("turner") - over_pot) < 0.01
        origin, rotation = kitchen.tool_pose("turner")
        along, normal = turner_blade_axes()
        centre = turner_blade_centre()
        count = min(kitchen.count, 12)
        spots = np.linspace(-0.3, 0.3, 4)
        if kitchen.ingredient.kind.is_particles:  # a lattice of grains over the whole blade
            local = [centre + normal * 0.03 + along * (TURNER_BLADE[0] * spots[i % 4]) +
                     np.array([TURNER_BLADE[1] * spots[(i // 4) % 4], 0.0, 0.0]) + normal * 0.025 * (i // 16)
                     for i in range(count)]
        else:  # the block laid on the blade, its near side clear of the handle (the blade is shorter)
            clear = kitchen.ingredient.block_size[1] / 2 - TURNER_BLADE[0] / 2 + 0.012
            local = [centre + along * clear + normal * (kitchen.ingredient.block_size[2] / 2 + 0.004)]
        positions = kitchen.ingredient_positions()
        positions[:count] = origin + np.array(local) @ rotation.T
        kitchen.set_ingredient_positions(positions)
        run_hold(kitchen, ik, carry, 1.5)
        truth = KitchenTruth(kitchen).ground_truth()
        assert truth.held_tool == "turner"
        carried[name] = truth.location_counts["turner"] / count
    assert carried["rice"] == 0.0
    assert carried["bread"] == 1.0


def test_a_ladle_scoop_cannot_lift_a_block_larger_than_its_cup(catalogue, tiny):
    """The ladle's full scoop (the one that lifts grains) run on plain bread, 8 x 5.5 cm: the
    block is longer than the cup is wide (7 cm); it never rides in the cup and stays in the pot."""
    block = catalogue["plain bread"]
    assert max(block.block_size[:2]) > 2 * LADLE_CUP_RADIUS
    kitchen = Kitchen(block, 1, tiny.replace(render=False, stir_steps=2))
    kitchen.reset(seed=0)
    kitchen.step(kitchen.stir_action(0))
    kitchen.remove_spatula()
    lay = kitchen.layout
    ik = ArmIK(lay)
    # 4 mm toward the robot from the centre line: the arm reaches the far wall's end of the sweep from there
    x = lay.pot_center[0] - 0.004
    segments = pick_from_rack(lay, "ladle", 35.0) + ladle_scoop(lay, 35.0, x, LEVEL_TILT["ladle"])
    turned = segments[-1].pose
    segments.append(Segment(1.8, Pose(turned.position + np.array([0.0, 0.0, 0.12]), turned.rotation), 0.0, 35.0))
    held, highest = 0, 0.0
    for action in plan(ik, kitchen.arm_angles, kitchen.command[6], kitchen.command[7], segments):
        kitchen.step(action)
        held += KitchenTruth(kitchen).held_tool() == "ladle"
        highest = max(highest, float(kitchen.ingredient_positions()[0, 2]) - lay.pot_bottom_z)
    assert held > 80  # the ladle was in hand through the sweep (the block may wrench it out as it turns)
    assert highest < 0.5 * lay.pot_height  # never lifted toward the rim
    assert KitchenTruth(kitchen).ground_truth().location_counts["pot"] == 1
