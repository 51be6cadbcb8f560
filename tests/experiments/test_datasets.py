"""Episodes become training sequences whose motor values are the commands sent or the measured angles."""

from __future__ import annotations

import numpy as np
import pytest

import toolsense  # noqa: F401
from tiny_model import still
from toolsense.data.episodes import read_episode, write_episode
from toolsense.data.recording import record_episode
from toolsense.experiments.datasets import load_sequences
from toolsense.world import Kitchen, default_catalogue, world_preset


def test_the_motor_values_follow_the_motor_source(tmp_path):
    world = world_preset("tiny").replace(stir_steps=10, motion_steps=4)
    episode, _ = record_episode(Kitchen(default_catalogue()["bread"], 1, world), seed=0, planner=still)
    path = write_episode(tmp_path / "bread_1_rep0.h5", episode)
    recorded = read_episode(path, images=False)
    commanded = load_sequences(tmp_path, world.image_height, world.image_width, "command")[0]
    measured = load_sequences(tmp_path, world.image_height, world.image_width, "observed")[0]
    np.testing.assert_array_equal(commanded.joints, recorded.command[:, :7].astype(np.float32))
    np.testing.assert_array_equal(measured.joints, recorded.obs["joints"].astype(np.float32))
    assert np.abs(commanded.joints - measured.joints).max() > 1e-3  # the servos trail the stirring's targets
    np.testing.assert_array_equal(commanded.force, measured.force)
    with pytest.raises(ValueError, match="motor_source"):
        load_sequences(tmp_path, world.image_height, world.image_width, "planned")
