"""The scripted demonstrator: its choices follow the ingredient, and its trials are judged.

These are planning tests; whole judged trials are in ``test_demonstrator_trials.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

import toolsense  # noqa: F401
from toolsense.control.demonstrator import VARIANTS, Demonstrator, demonstrator_planner, grip_for, slide_direction
from toolsense.world import Kitchen, default_catalogue, world_preset


@pytest.fixture(scope="module")
def catalogue():
    return default_catalogue()


@pytest.fixture(scope="module")
def world():
    return world_preset("quick").replace(render=False, stir_steps=2)


def test_choices_follow_the_ingredient(catalogue, world):
    rice = Kitchen(catalogue["rice"], 600, world)
    bran = Kitchen(catalogue["roasted bran"], 600, world)
    tofu = Kitchen(catalogue["tofu"], 1, world)
    assert grip_for(rice) > grip_for(bran)  # heavier load, harder grip
    for kitchen in (rice, tofu):
        kitchen.perception_part(0)
    actions, ladle = Demonstrator(np.random.default_rng(0)).plan(rice)
    assert actions.shape == (world.motion_steps, 8) and np.all(np.isfinite(actions))
    _, turner = Demonstrator(np.random.default_rng(0)).plan(tofu)
    assert (ladle.tool, turner.tool) == ("ladle", "turner")
    assert abs(ladle.dig_tilt_deg) > 3 * abs(turner.dig_tilt_deg)  # deep for a ladle, small for a turner
    assert Demonstrator(np.random.default_rng(0), "wrong_tool").plan(rice)[1].tool == "turner"
    assert Demonstrator(np.random.default_rng(0), "weak_grip").plan(rice)[1].grip < 10
    assert abs(Demonstrator(np.random.default_rng(0), "wrong_tilt").plan(rice)[1].dig_tilt_deg) < 10  # a level cup
    # natural variation between repetitions, determinism for one generator seed
    a1, c1 = Demonstrator(np.random.default_rng(1)).plan(rice)
    a2, c2 = Demonstrator(np.random.default_rng(1)).plan(rice)
    a3, c3 = Demonstrator(np.random.default_rng(2)).plan(rice)
    assert c1 == c2 and np.array_equal(a1, a2) and c1 != c3
    actions, record = demonstrator_planner(np.random.default_rng(0))(rice)
    assert record["tool"] == "ladle" and record["policy"] == "scripted demonstrator"
    with pytest.raises(ValueError, match="variant"):
        Demonstrator(np.random.default_rng(0), "sloppy")
    assert set(VARIANTS) == {"correct", "wrong_tool", "weak_grip", "wrong_tilt"}


def test_a_grip_margin_grips_harder_by_that_much_and_leaves_the_weak_grip_weak(catalogue, world):
    bran = Kitchen(catalogue["roasted bran"], 600, world)  # a light load: the margin is not capped
    for variant in ("correct", "wrong_tool", "weak_grip"):
        plain = Demonstrator(np.random.default_rng(3), variant).choose(bran)
        firmer = Demonstrator(np.random.default_rng(3), variant, grip_margin=4.0).choose(bran)
        expected = plain.grip if variant == "weak_grip" else min(plain.grip + 4.0, world.max_grip_force)
        assert firmer.grip == pytest.approx(expected, abs=0.01)
    assert Demonstrator(np.random.default_rng(3), grip_margin=100.0).choose(bran).grip == world.max_grip_force
    with pytest.raises(ValueError, match="grip_margin"):
        Demonstrator(np.random.default_rng(0), grip_margin=-1.0)


def test_the_lip_skims_a_deep_bed_lower_when_it_is_light(catalogue, world):
    from toolsense.control.scripted import ScoopSettings
    scoop = ScoopSettings()
    assert scoop.press_for(300, 0.85) == scoop.press > 0  # a shallow bed: pressed onto the bottom
    assert scoop.press_for(600, 0.85) == scoop.deep_press < scoop.light_press < 0  # skimmed above it
    assert scoop.press_for(600, 0.30) == scoop.light_press
    lip = {name: Demonstrator(np.random.default_rng(0)).choose(Kitchen(catalogue[name], 600, world)).lip_press_mm
           for name in ("rice", "dog food", "roasted bran", "coffee beans")}
    assert lip["rice"] == lip["dog food"] == 1000 * scoop.deep_press
    assert lip["roasted bran"] == lip["coffee beans"] == 1000 * scoop.light_press


def test_the_slide_aims_under_a_block_and_its_settings_take_effect(catalogue, world):
    from toolsense.control.demonstrator import block_slide
    from toolsense.control.scripted import SlideSettings

    bread = Kitchen(catalogue["bread"], 1, world)
    bread.perception_part(3)
    block = bread.ingredient_positions()[0, :2]
    for settings in (SlideSettings(), SlideSettings(yaw_cost=1.0)):
        target, start, end, yaw = block_slide(bread, np.random.default_rng(0), slide=settings)
        direction = slide_direction(yaw)
        assert target == 0
        assert (block - start) @ direction > 0.02  # the blade starts short of the block ...
        assert (end - block) @ direction > -0.01  # ... and its centre ends about under it or beyond
    assert abs(np.degrees(yaw)) <= 3.0  # turning away from +y costs more than any room it gains
    forward = bread.ingredient_positions() + np.array([0.0, 0.03, 0.0])  # room enough behind it
    bread.set_ingredient_positions(forward)
    near, wall = (block_slide(bread, np.random.default_rng(0), slide=SlideSettings(yaw_cost=1.0, from_wall=from_wall))[1]
                  for from_wall in (False, True))
    assert near[1] - wall[1] > 0.01  # from the wall, the slide starts further back
    narrow = Demonstrator(np.random.default_rng(0), slide=SlideSettings(yaw_range_deg=(-15.0, 15.0))).plan(bread)[1]
    assert abs(narrow.yaw_deg) <= 18.0
    # backing off the wall moves where the blade tips up, and only that, against the slide's direction
    choices = Demonstrator(np.random.default_rng(0)).choose(bread)
    choices = Demonstrator(np.random.default_rng(0))._aim_slide(bread, choices, rank=0)
    tip_ups = [Demonstrator(np.random.default_rng(0), slide=SlideSettings(back_off=b)).segments(bread, choices)
               for b in (0.0, 0.02)]
    moved = [k for k, (a, b) in enumerate(zip(*tip_ups)) if not np.allclose(a.pose.position, b.pose.position)]
    assert moved and moved[0] == 3  # over the pot, down, slide: unchanged
    yaw = np.radians(choices.yaw_deg)
    shift = tip_ups[1][3].pose.position - tip_ups[0][3].pose.position
    assert np.allclose(shift[:2], -0.02 * slide_direction(yaw), atol=1e-9)
    # a slower turn back toward the bowl lasts longer the further the slide faced away
    turns = [sum(segment.duration for segment in Demonstrator(np.random.default_rng(0), slide=SlideSettings(
        turn_back_seconds_per_rad=rate)).segments(bread, choices)) for rate in (0.0, 1.0)]
    assert abs(yaw) > 0.01 and np.isclose(turns[1] - turns[0], abs(yaw) * choices.speed)


def test_a_ladle_that_foresees_too_small_a_catch_scoops_again_within_the_episode(catalogue, world):
    from toolsense.control.scripted import ScoopSettings, ladle_second_pass
    from toolsense.world.tools import LEVEL_TILT, lowest_below_working_point, working_point

    rice = Kitchen(catalogue["rice"], 300, world)
    rice.perception_part(0)
    once, one_pass = Demonstrator(np.random.default_rng(0)).plan(rice)
    assert one_pass.second_pass_x is None and one_pass.first_catch_ml is None  # off by default: nobody looks
    looked, seen = Demonstrator(np.random.default_rng(0), scoop=ScoopSettings(second_pass_below_ml=1e-9)).plan(rice)
    assert seen.first_catch_ml is not None and seen.second_pass_x is None and np.array_equal(looked, once)
    twice, two_passes = Demonstrator(np.random.default_rng(0), scoop=ScoopSettings(second_pass_below_ml=1e9)).plan(rice)
    assert two_passes.second_pass_x is not None and abs(two_passes.second_pass_x - one_pass.approach_x) <= 0.0201
    assert two_passes.speed < one_pass.speed  # quickened ...
    assert twice.shape == once.shape  # ... so that the longer motion fits the episode
    assert np.array_equal(twice[-2], twice[-1])  # its last step is already the padding: it ended in time
    # the way back keeps the tipped cup's lowest point above the bed and the cup inside the pot
    lay = rice.layout
    bed = 300e-6 / (np.pi * lay.pot_radius ** 2)
    segments = ladle_second_pass(lay, 20.0, lay.pot_center[0], lay.pot_center[0] - 0.02, LEVEL_TILT["ladle"], bed)
    scoop = ScoopSettings()
    entry = scoop.dig_tilt + scoop.entry_tip
    back_end = segments[4].pose  # rise, then the glide's four parts
    point = back_end.position + back_end.rotation @ working_point("ladle")
    assert point[2] + lowest_below_working_point("ladle", entry) == pytest.approx(lay.pot_bottom_z + bed + 0.01)
    assert np.hypot(*(point[:2] - np.array(lay.pot_center))) < lay.pot_radius - 0.03


def test_slide_settings_from_plain_values_refuse_unknown_fields():
    from toolsense.control.scripted import SlideSettings

    settings = SlideSettings.from_fields({"yaw_range_deg": [-30, 30], "press": 0.004})
    assert settings.yaw_range_deg == (-30.0, 30.0) and settings.press == 0.004
    assert np.allclose(np.degrees(settings.yaws()), [-30, -15, 0, 15, 30])
    with pytest.raises(ValueError, match="yaw_rang"):
        SlideSettings.from_fields({"yaw_rang": [0, 1]})
