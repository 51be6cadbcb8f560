"""Episodes become training sequences whose motor values are the commands sent or the measured angles."""

from __future__ import annotations

import numpy as np
import pytest

import toolsense  # noqa: F401
from tiny_model import still
from toolsense.data.episodes import read_episode, write_episode
from toolsense.data.recording import record_episode
from toolsense.experiments.datasets import load_sequences, work_in_pot
from toolsense.world import Kitchen, default_catalogue, world_preset
from toolsense.world.kinematics import ArmIK, Pose, pose_vector
from toolsense.world.layout import KitchenLayout
from toolsense.world.tools import LEVEL_TILT
from toolsense.control.scripted import ladle_scoop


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
    posed = load_sequences(tmp_path, world.image_height, world.image_width, "command", "grip_pose")[0]
    ik = ArmIK(KitchenLayout())
    expected = np.array([pose_vector(ik.forward(q)) for q in recorded.command[:, :6]])
    np.testing.assert_allclose(posed.joints[:, :6], expected, atol=1e-6)
    np.testing.assert_array_equal(posed.joints[:, 6], commanded.joints[:, 6])  # the opening passes through
    with pytest.raises(ValueError, match="motor_space"):
        load_sequences(tmp_path, world.image_height, world.image_width, "command", "cartesian")


def test_focus_marks_the_motion_steps_that_put_the_tool_to_work_in_the_pot():
    layout = KitchenLayout()
    ik = ArmIK(layout)
    sweep = ladle_scoop(layout, 35.0, layout.pot_center[0], LEVEL_TILT["ladle"])[1].pose  # cup on the pot's bottom
    above = Pose(sweep.position + np.array([0.0, 0.0, 0.15]), sweep.rotation)  # cup high above the rim
    q_in = ik.solve(sweep, np.zeros(6))
    q_up = ik.solve_near(above, q_in)
    cup_in, cup_up = ik.working_points(np.stack([q_in, q_up]), "ladle")
    assert layout.inside_pot(cup_in[None])[0] and not layout.inside_pot(cup_up[None])[0]
    commands = np.stack([q_in, q_in, q_up, q_in, q_up])
    np.testing.assert_array_equal(work_in_pot(ik, commands, "ladle", stir_steps=2),
                                  [False, False, False, True, False])  # the stirring is never focus


def test_sequences_get_focus_only_from_episodes_that_name_their_tool(tmp_path):
    world = world_preset("tiny").replace(stir_steps=10, motion_steps=4)
    bread = Kitchen(default_catalogue()["bread"], 1, world)
    unnamed, _ = record_episode(bread, seed=0, planner=still)
    named, _ = record_episode(bread, seed=0, planner=lambda kitchen: (still(kitchen)[0], {"tool": "turner"}))
    write_episode(tmp_path / "bread_1_rep0.h5", unnamed)
    write_episode(tmp_path / "bread_1_rep1.h5", named)
    first, second = load_sequences(tmp_path, world.image_height, world.image_width)
    assert first.focus is None
    assert second.focus.dtype == np.bool_ and second.focus.shape == (14,)
    assert not second.focus.any()  # held still at the stirring pose, a turner's blade would be 12 cm above the rim


def test_a_recovery_demonstration_feeds_the_perturbed_commands_and_asks_for_the_corrections(tmp_path):
    from toolsense.control.demonstrator import demonstrator_planner
    from toolsense.control.tracking import RECOVERY, smooth_joint_error

    world = world_preset("tiny").replace(stir_steps=10)
    kitchen = Kitchen(default_catalogue()["bread"], 1, world)
    planner = demonstrator_planner(np.random.default_rng(3), joint_error=0.015, tracking=RECOVERY)
    episode, _ = record_episode(kitchen, seed=3, planner=planner)
    kitchen.close()
    assert episode.meta.demonstrator["joint_error"] == 0.015
    offsets = smooth_joint_error(0.015, world.motion_steps, episode.meta.demonstrator["joint_error_seed"])
    stir = world.stir_steps
    np.testing.assert_array_equal(episode.executed[:stir], episode.command[:stir])
    sent_minus_recorded = episode.executed[stir:] - episode.command[stir:]
    # the perturbation is what separates them (rows the joints' speed limit clipped aside)
    close = np.all(np.abs(sent_minus_recorded - offsets) < 1e-5, axis=1)
    assert close.mean() > 0.9
    path = write_episode(tmp_path / "bread_1_rep0.h5", episode)
    np.testing.assert_array_equal(read_episode(path, images=False).executed, episode.executed.astype(np.float32))
    sequence = load_sequences(tmp_path, world.image_height, world.image_width, "command")[0]
    np.testing.assert_array_equal(sequence.joints, episode.command[:, :7].astype(np.float32))
    np.testing.assert_array_equal(sequence.motor_input, episode.executed[:, :7].astype(np.float32))
    np.testing.assert_array_equal(sequence.fed().joints, sequence.motor_input)
    assert load_sequences(tmp_path, world.image_height, world.image_width, "observed")[0].motor_input is None


def test_a_clean_demonstration_records_no_executed_commands(tmp_path):
    world = world_preset("tiny").replace(stir_steps=10, motion_steps=4)
    episode, _ = record_episode(Kitchen(default_catalogue()["bread"], 1, world), seed=0, planner=still)
    assert episode.executed is None
    path = write_episode(tmp_path / "bread_1_rep0.h5", episode)
    assert read_episode(path, images=False).executed is None
    assert load_sequences(tmp_path, world.image_height, world.image_width, "command")[0].motor_input is None


def test_a_turner_episode_on_a_block_is_seen_from_its_own_slide_and_a_ladle_episode_as_it_is():
    import math

    from toolsense.control.motor_space import SlideFrame
    from toolsense.experiments.datasets import demonstrated_slide_frame

    layout = KitchenLayout()
    slide = {"tool": "turner", "target_body": 1, "approach_x": 0.49, "approach_y": -0.12, "yaw_deg": 30.0,
             "end_x": 0.46, "end_y": -0.068}
    frame = demonstrated_slide_frame(layout, slide)
    assert frame.stretch == pytest.approx(math.hypot(0.03, 0.052) / 0.07)
    assert frame.offset == pytest.approx((0.49 - layout.pot_center[0], -0.12 - layout.pot_center[1]))
    assert frame.yaw == pytest.approx(math.radians(30.0))
    assert demonstrated_slide_frame(layout, {**slide, "tool": "ladle"}).identity
    # a task frame's ladle: its scoop seen from the shallow bed's height (the lip aimed 4 mm below the bottom)
    deep = {"tool": "ladle", "lip_press_mm": -10.0}
    assert demonstrated_slide_frame(layout, deep, scoops=True) == SlideFrame(rise=pytest.approx(0.014))
    assert demonstrated_slide_frame(layout, {**deep, "lip_press_mm": 4.0}, scoops=True).identity
    assert demonstrated_slide_frame(layout, deep).identity
    assert demonstrated_slide_frame(layout, slide, scoops=True) == frame
    assert demonstrated_slide_frame(layout, {**slide, "target_body": None}).identity
    assert demonstrated_slide_frame(layout, {}).identity


def test_a_slide_frame_sequence_frames_the_motion_part_only(tmp_path):
    import dataclasses

    from toolsense.control.motor_space import frame_weight, to_slide_frame
    from toolsense.experiments.datasets import demonstrated_slide_frame

    world = world_preset("tiny").replace(stir_steps=10, motion_steps=4)
    episode, _ = record_episode(Kitchen(default_catalogue()["bread"], 1, world), seed=0, planner=still)
    slide = {"tool": "turner", "target_body": 0, "approach_x": 0.49, "approach_y": -0.12, "yaw_deg": 30.0,
             "end_x": 0.46, "end_y": -0.068}
    episode = dataclasses.replace(episode, meta=dataclasses.replace(episode.meta, demonstrator=slide))
    write_episode(tmp_path / "bread_1_rep0.h5", episode)
    posed = load_sequences(tmp_path, world.image_height, world.image_width, "command", "grip_pose")[0]
    framed = load_sequences(tmp_path, world.image_height, world.image_width, "command", "slide_frame")[0]
    np.testing.assert_array_equal(framed.joints[:10], posed.joints[:10])
    ik = ArmIK(KitchenLayout())
    frame = demonstrated_slide_frame(ik.layout, slide)
    command = read_episode(tmp_path / "bread_1_rep0.h5", images=False).command
    weights = [frame_weight(ik.layout, ik.forward(row[:6]), row[6]) for row in command[9:-1]]  # the row before
    expected = [pose_vector(to_slide_frame(ik.layout, ik.forward(row[:6]), frame, w)) for row, w in zip(command[10:], weights)]
    np.testing.assert_allclose(framed.joints[10:, :6], np.array(expected), atol=1e-6)
