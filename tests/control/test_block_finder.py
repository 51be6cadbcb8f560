"""The head camera finds the blocks in the pot where they really lie, and no block in a bed."""

from __future__ import annotations

import math

import numpy as np
import pytest

import toolsense  # noqa: F401
from toolsense.control.block_finder import CameraGeometry, empty_pot_view, find_blocks
from toolsense.world import Kitchen, default_catalogue, world_preset
from toolsense.world.geometry import yaw_of


def _after_stirring(name: str, amount: float, seed: int) -> Kitchen:
    kitchen = Kitchen(default_catalogue()[name], amount, world_preset("smoke"))
    kitchen.reset(seed)
    kitchen.stir()
    kitchen.remove_spatula()
    return kitchen


@pytest.mark.parametrize("name, amount", [("bread", 1), ("corn", 2)])
def test_the_blocks_seen_lie_where_the_simulator_has_them(name, amount):
    kitchen = _after_stirring(name, amount, seed=0)
    before = kitchen.full_state()
    empty = empty_pot_view(kitchen)
    np.testing.assert_array_equal(kitchen.full_state(), before)  # the kitchen is left as it was
    seen = find_blocks(kitchen.render(), empty, CameraGeometry.of(kitchen), kitchen.layout)
    truth = kitchen.ingredient_positions()
    assert len(seen) == len(truth)
    for block in seen:
        distance = np.linalg.norm(truth[:, :2] - block.position[:2], axis=1)
        nearest = int(distance.argmin())
        assert distance[nearest] < 0.015
        true_yaw = yaw_of(kitchen.data.xquat[kitchen.model.body(f"ingredient_{nearest}").id])
        assert abs(math.remainder(block.yaw - true_yaw, math.pi)) < math.radians(30)  # a long side has no front
        assert block.size[0] >= block.size[1] > 0.0


def test_a_bed_of_grains_is_no_block():
    kitchen = _after_stirring("rice", 300, seed=0)
    assert find_blocks(kitchen.render(), empty_pot_view(kitchen), CameraGeometry.of(kitchen), kitchen.layout) == []


def test_a_pixel_ray_meets_the_plane_where_the_camera_projects_that_point():
    kitchen = _after_stirring("bread", 1, seed=0)
    camera = CameraGeometry.of(kitchen)
    point = camera.on_plane(np.array([camera.height // 2]), np.array([camera.width // 2]), kitchen.layout.table_height)[0]
    # the centre pixel looks along the camera's axis (its -z) onto the table
    axis = -camera.rotation[:, 2]
    offset = point - camera.position
    assert np.linalg.norm(np.cross(offset / np.linalg.norm(offset), axis)) < 0.02
    assert point[2] == pytest.approx(kitchen.layout.table_height)
