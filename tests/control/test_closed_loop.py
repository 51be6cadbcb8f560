"""The closed loop end to end on tiny sizes: stir, search Cs(0), generate online, judge.

The model here is trained on tiny recorded episodes whose motion part holds still, so the trial
is not expected to succeed: these tests check the mechanics, determinism and refusals.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import torch

import toolsense  # noqa: F401
from tiny_model import tiny_trained_model
from toolsense.control.closed_loop import ClosedLoop, LoopError, LoopSettings, MotionGenerator, baseline_generator
from toolsense.perception import SearchSettings
from toolsense.perception.error_regression import RegressionSettings
from toolsense.world import Kitchen, default_catalogue
from toolsense.world.layout import KitchenLayout


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    model, world = tiny_trained_model(tmp_path_factory.mktemp("tiny"))
    return model, world, default_catalogue()


def test_one_trial_runs_both_parts_and_is_judged(setup):
    model, world, catalogue = setup
    loop = ClosedLoop(model, LoopSettings(search=SearchSettings(mode="fast", fast_max_iterations=50)))
    record = loop.run(Kitchen(catalogue["milk"], 600, world), seed=3, keep_arrays=True)
    assert record.search_iterations >= 1 and np.isfinite(record.search_loss)
    assert record.nearest_training["ingredient"] in ("rice", "bread")
    assert set(record.stages) >= {"tool_selection", "tool_grasping", "picking_up", "pouring", "failure"}
    assert record.arrays["image"].shape[0] == world.episode_steps and record.arrays["force"].shape == (world.episode_steps, 6)
    json.dumps(record.to_dict())  # the trial record is plain JSON
    assert record.step_ms > 0
    # the tiny model holds the arm still: no tool is grasped, so no working tilt is reported
    assert record.first_tool is None and record.work_tilt_deg is None


def test_same_seed_same_trial(setup):
    model, world, catalogue = setup
    loop = ClosedLoop(model, LoopSettings(search=SearchSettings(mode="fast", fast_max_iterations=30)))
    first = loop.run(Kitchen(catalogue["rice"], 300, world), seed=5).to_dict()
    second = loop.run(Kitchen(catalogue["rice"], 300, world), seed=5).to_dict()
    for record in (first, second):
        record.pop("search_seconds"), record.pop("step_ms")
    assert first == second


def test_the_random_baseline_draws_per_trial_and_records_the_draw(setup):
    """Seeded by the trial: the same trial draws the same training sequence; other ingredients and
    amounts of the same seed draw independently; the record names the sequence drawn."""
    model, world, catalogue = setup
    loop = ClosedLoop(model, LoopSettings(search=SearchSettings(mode="random")))
    record = loop.run(Kitchen(catalogue["rice"], 300, world), seed=5).to_dict()
    again = loop.run(Kitchen(catalogue["rice"], 300, world), seed=5).to_dict()
    drawn = record["drawn_training"]
    assert drawn is not None and drawn == again["drawn_training"]
    code = model.latent_codes[drawn["index"]]
    assert record["slow_state"] == list(code.initial_slow_state) and drawn["ingredient"] == code.ingredient
    fast = ClosedLoop(model, LoopSettings(search=SearchSettings(mode="fast", fast_max_iterations=5)))
    assert fast.run(Kitchen(catalogue["rice"], 300, world), seed=5).drawn_training is None
    draws = {baseline_generator(name, amount, 0).integers(48) for name, amount in
             (("rice", 300), ("rice", 600), ("sesame", 300), ("bacon", 1), ("bread", 2), ("corn", 1))}
    assert len(draws) > 1  # not one draw for every trial of a seed


def test_a_world_whose_camera_does_not_fit_the_model_is_refused(setup):
    model, world, catalogue = setup
    odd = world.replace(image_width=50, image_height=40)
    with pytest.raises(LoopError, match="do not reduce"):
        ClosedLoop(model).run(Kitchen(catalogue["rice"], 300, odd), seed=0)


def test_run_command_prints_choices_and_writes_the_trial(setup, tmp_path):
    from typer.testing import CliRunner

    from toolsense.cli import app
    from toolsense.model import save_model

    model, _, _ = setup
    save_model(model, tmp_path / "model")
    result = CliRunner().invoke(app, ["run", "--model", str(tmp_path / "model"), "--ingredient", "milk",
                                      "--seed", "1", "--preset", "tiny", "--out", str(tmp_path / "trials"),
                                      "--video", str(tmp_path / "trial.gif"), "--sensor-balance", "per_modality",
                                      "--feedback-rate", "0.9"])
    assert result.exit_code == 0, result.output
    assert "stages: tool_selection" in result.output and "Cs(0) = [" in result.output
    assert "tilt in the pot (median): " in result.output and "mean grip" in result.output
    record = json.loads((tmp_path / "trials" / "milk_600_seed1.json").read_text())
    assert record["ingredient"] == "milk" and len(record["slow_state"]) == model.config.model.mtrnn.slow_size
    assert record["sensor_balance"] == "per_modality" and record["generation_feedback_rate"] == 0.9
    assert (tmp_path / "trial.gif").stat().st_size > 1000
    missing = CliRunner().invoke(app, ["run", "--model", str(tmp_path / "nope"), "--ingredient", "milk"])
    assert missing.exit_code == 2 and "nope" in missing.output and "Traceback" not in missing.output
    odd = CliRunner().invoke(app, ["run", "--model", str(tmp_path / "model"), "--ingredient", "milk",
                                   "--sensor-balance", "loudest"])
    assert odd.exit_code == 2 and "--sensor-balance" in odd.output and "Traceback" not in odd.output


def test_the_gripper_latches_closed_until_the_prediction_clearly_opens(setup, monkeypatch):
    model, _, _ = setup
    loop = ClosedLoop(model)
    predicted = [0.06, 0.03, 0.015, 0.03, 0.04, 0.05, 0.03, 0.01]
    sent = []
    for opening in predicted:
        monkeypatch.setattr(model, "split_io", lambda _, o=opening: {"motor": np.array([0.0] * 6 + [o]),
                                                                       "grip": np.array([25.0])})
        sent.append(float(loop.action_from([None], np.zeros(6))[6]))
    assert sent == [0.06, 0.03, 0.0, 0.0, 0.0, 0.05, 0.03, 0.0]
    raw = ClosedLoop(model, LoopSettings(close_below=None))
    assert float(raw.action_from([None], np.zeros(6))[6]) == 0.01


def test_the_motor_rows_are_the_commands_sent_or_the_measured_angles_as_the_model_was_trained(setup):

    from toolsense.world.kitchen import Observation

    model, world, catalogue = setup
    observation = Observation(np.zeros((world.image_height, world.image_width, 3), np.uint8),
                              joints=np.full(7, 0.01), grip=np.array([20.0]), force=np.zeros(6), tactile=np.zeros(4))
    command = np.array([0.1, -0.2, 0.3, -0.1, 0.2, 0.05, 0.04, 20.0])
    assert model.config.model.motor_source == "command"
    rows = ClosedLoop(model).io_rows([observation], [command])
    np.testing.assert_allclose(model.split_io(rows[0])["motor"], command[:7], atol=1e-5)
    observed = dataclasses.replace(model, config=dataclasses.replace(
        model.config, model=dataclasses.replace(model.config.model, motor_source="observed")))
    rows = ClosedLoop(observed).io_rows([observation], [command])
    np.testing.assert_allclose(observed.split_io(rows[0])["motor"], observation.joints, atol=1e-5)
    record = ClosedLoop(model, LoopSettings(search=SearchSettings(fast_max_iterations=5))).run(
        Kitchen(catalogue["rice"], 300, world), seed=1, keep_arrays=True)
    assert record.arrays["command"].shape == (world.motion_steps, 8)


def test_a_grip_pose_model_reads_poses_and_sends_joint_targets_by_inverse_kinematics(tmp_path, monkeypatch):
    from toolsense.world.kinematics import ArmIK, pose_vector
    from toolsense.world.kitchen import Observation

    model, world = tiny_trained_model(tmp_path, motor_space="grip_pose")
    assert model.config.model.motor_space == "grip_pose"
    kitchen = Kitchen(default_catalogue()["rice"], 300, world)
    ik = ArmIK(kitchen.layout)
    loop = ClosedLoop(model, LoopSettings(search=SearchSettings(fast_max_iterations=5), close_below=None))
    loop.use_layout(kitchen.layout)
    command = np.array([0.1, -0.2, 0.3, -0.1, 0.2, 0.05, 0.04, 20.0])
    observation = Observation(np.zeros((world.image_height, world.image_width, 3), np.uint8),
                              joints=command[:7], grip=np.array([20.0]), force=np.zeros(6), tactile=np.zeros(4))
    motor = model.split_io(loop.io_rows([observation], [command])[0])["motor"]
    np.testing.assert_allclose(motor[:6], pose_vector(ik.forward(command[:6])), atol=1e-5)
    np.testing.assert_allclose(motor[6], command[6], atol=1e-6)

    target = np.array([0.12, -0.18, 0.33, -0.12, 0.18, 0.07])  # a pose near the command's
    monkeypatch.setattr(model, "split_io", lambda _: {"motor": np.concatenate([pose_vector(ik.forward(target)), [0.03]]),
                                                      "grip": np.array([25.0])})
    action = loop.action_from([None], command[:6])
    assert np.linalg.norm(ik.forward(action[:6]).position - ik.forward(target).position) < 1e-3
    assert action[6] == pytest.approx(0.03) and action[7] == pytest.approx(25.0)
    monkeypatch.undo()

    record = loop.run(kitchen, seed=1, keep_arrays=True)
    sent = record.arrays["command"]
    assert sent.shape == (world.motion_steps, 8) and np.all(np.isfinite(sent))
    low, high = ik.model.jnt_range[:6, 0], ik.model.jnt_range[:6, 1]
    assert np.all((sent[:, :6] >= low - 1e-6) & (sent[:, :6] <= high + 1e-6))
    assert np.abs(np.diff(sent[:, :6], axis=0)).max() < 0.2  # warm-started: no jump to another IK branch


def test_feedback_rates_outside_zero_to_one_are_refused(setup):
    model, _, _ = setup
    assert ClosedLoop(model, LoopSettings(generation_feedback_rate=1.0)).entry_rate == 1.0
    with pytest.raises(LoopError, match="generation_feedback_rate"):
        ClosedLoop(model, LoopSettings(generation_feedback_rate=1.5))
    with pytest.raises(LoopError, match="entry_feedback_rate"):
        ClosedLoop(model, LoopSettings(entry_feedback_rate=-0.1))


def test_error_regression_re_runs_the_network_from_the_new_code_over_the_inputs_it_was_given(setup):
    model, world, catalogue = setup
    regression = RegressionSettings(every=8, first_step=4, iterations=5)
    loop = ClosedLoop(model, LoopSettings(search=SearchSettings(mode="fast", fast_max_iterations=30), regression=regression))
    first = loop.run(Kitchen(catalogue["rice"], 300, world), seed=5).to_dict()
    sensed = [entry["sensed_steps"] for entry in first["regressions"]]
    assert sensed == [s for s in range(1, world.motion_steps + 1) if regression.due(s)] and sensed
    assert first["regression_settings"]["every"] == 8 and len(first["final_slow_state"]) == len(first["slow_state"])
    assert all(entry["loss_after"] <= entry["loss_before"] for entry in first["regressions"])
    second = loop.run(Kitchen(catalogue["rice"], 300, world), seed=5).to_dict()
    for record in (first, second):
        record.pop("search_seconds"), record.pop("step_ms")
    assert first == second  # deterministic with the regression too
    # the replay from a code equals the online stepping that code drove
    kitchen = Kitchen(catalogue["rice"], 300, world)
    kitchen.reset(5)
    loop.prepare(kitchen)
    commands: list[np.ndarray] = []
    stirring = kitchen.stir(on_step=lambda _: commands.append(kitchen.command))
    observed, search = loop.perceive(kitchen, 5, stirring, commands)
    quiet = ClosedLoop(model, LoopSettings(regression=RegressionSettings(first_step=1000)))
    quiet.prepare(kitchen)
    generator = MotionGenerator(quiet, search.slow_state, observed, world.stir_steps)
    for _ in range(6):
        observation = kitchen.step(generator.command(kitchen.command[:6]))
        generator.observe(observation, kitchen.command)
    internal, prediction = generator._run(generator.slow_state, generator.inputs)
    assert generator.inputs.shape[0] == world.stir_steps + 6 and not generator.regressions
    assert torch.allclose(internal, generator.internal, atol=1e-6) and torch.allclose(prediction, generator.prediction, atol=1e-6)


def test_a_slide_frame_model_lines_its_slide_up_with_the_block_and_leaves_grains_as_they_are(tmp_path):
    model, world = tiny_trained_model(tmp_path, motor_space="slide_frame")
    loop = ClosedLoop(model, LoopSettings(search=SearchSettings(fast_max_iterations=5)))
    catalogue = default_catalogue()
    bread = loop.run(Kitchen(catalogue["bread"], 1, world), seed=2, keep_arrays=True)
    frame = bread.slide_frame
    assert frame is not None and math.hypot(frame["offset_x"], frame["offset_y"]) < KitchenLayout().pot_radius
    assert (frame["offset_x"], frame["offset_y"], frame["yaw_deg"]) != (0.0, 0.0, 0.0)
    assert np.all(np.isfinite(bread.arrays["command"]))
    again = ClosedLoop(model, LoopSettings(search=SearchSettings(fast_max_iterations=5))).run(
        Kitchen(catalogue["bread"], 1, world), seed=2, keep_arrays=True)
    assert again.slide_frame == frame
    np.testing.assert_array_equal(again.arrays["command"], bread.arrays["command"])
    rice = loop.run(Kitchen(catalogue["rice"], 300, world), seed=2)
    assert rice.slide_frame == {"offset_x": 0.0, "offset_y": 0.0, "yaw_deg": 0.0, "stretch": 1.0, "rise_mm": 0.0,
                                "line_up": "camera", "blocks_seen": 0, "wall_margin": None, "frame_weight": "command",
                                "line_up_slide": {}}  # a bed: no block seen
    assert frame["line_up"] == "camera" and frame["blocks_seen"] == 1
    truth = ClosedLoop(model, LoopSettings(search=SearchSettings(fast_max_iterations=5), line_up="simulator")).run(
        Kitchen(catalogue["bread"], 1, world), seed=2).slide_frame
    assert truth["line_up"] == "simulator" and truth["stretch"] != 1.0
    with pytest.raises(LoopError, match="line_up"):
        LoopSettings(line_up="oracle")
    posed = dataclasses.replace(model, config=dataclasses.replace(
        model.config, model=dataclasses.replace(model.config.model, motor_space="grip_pose")))
    assert ClosedLoop(posed, LoopSettings(search=SearchSettings(fast_max_iterations=5))).run(
        Kitchen(catalogue["bread"], 1, world), seed=2).slide_frame is None


@pytest.mark.parametrize("source", ["command", "observed"])
def test_a_slide_frame_weighs_each_live_row_by_the_row_before_it_as_its_training_data(tmp_path, monkeypatch, source):
    from toolsense.control import motor_space
    from toolsense.control.motor_space import SlideFrame

    model, world = tiny_trained_model(tmp_path, motor_space="slide_frame")
    model = dataclasses.replace(model, config=dataclasses.replace(
        model.config, model=dataclasses.replace(model.config.model, motor_source=source)))
    # a weight that changes from step to step wherever the arm is (the real one is 0 out of the pot)
    monkeypatch.setattr(motor_space, "frame_weights",
                        lambda layout, pose, opening, space: (0.5 + 0.5 * math.sin(40.0 * float(pose.position[0])), 0.0))
    kitchen = Kitchen(default_catalogue()["bread"], 1, world)
    loop = ClosedLoop(model, LoopSettings(search=SearchSettings(fast_max_iterations=5), close_below=None,
                                          regression=RegressionSettings(first_step=1000)))  # keeps the live rows
    kitchen.reset(2)
    loop.prepare(kitchen)
    commands: list[np.ndarray] = []
    stirring = kitchen.stir(on_step=lambda _: commands.append(kitchen.command))
    observed, search = loop.perceive(kitchen, 2, stirring, commands)
    loop._frame = SlideFrame(offset=(0.02, -0.01), yaw=1.0, stretch=1.2)
    generator = MotionGenerator(loop, search.slow_state, observed, world.stir_steps)
    sensed, sent = [], []
    for _ in range(world.motion_steps):
        observation = kitchen.step(generator.command(kitchen.command[:7]))
        generator.observe(observation, kitchen.command)
        sensed.append(observation)
        sent.append(kitchen.command)
    rows = generator.inputs[world.stir_steps:].numpy()
    np.testing.assert_allclose(rows[1:], loop.io_rows(sensed[1:], sent[1:], sent[0] if source == "command" else sensed[0].joints),
                               atol=1e-5)  # each row seen through the frame at the weight of the one before it
    assert not np.allclose(rows[1:], loop.io_rows(sensed[1:], sent[1:]), atol=1e-5)  # the weight matters here


def test_the_line_up_chooses_among_the_slides_its_settings_allow(tmp_path):
    from toolsense.control.scripted import SlideSettings

    model, world = tiny_trained_model(tmp_path, motor_space="slide_frame")
    kitchen = Kitchen(default_catalogue()["bread"], 1, world)
    narrow = SlideSettings(yaw_range_deg=(-30.0, 30.0))
    for source in ("simulator", "camera"):
        wide = ClosedLoop(model, LoopSettings(line_up=source))
        wide.prepare(kitchen)
        kitchen.perception_part(0)  # the block lies where the best slide of all faces away from +y
        assert abs(math.degrees(wide.line_up(kitchen, 0).yaw)) > 90.0
        lined = ClosedLoop(model, LoopSettings(line_up=source, line_up_slide=narrow))
        assert abs(math.degrees(lined.line_up(kitchen, 0).yaw)) <= 33.0  # the range and the demonstrator's 3 deg jitter
    record = lined.run(kitchen, 0)
    assert record.slide_frame["line_up_slide"] == {"yaw_range_deg": (-30.0, 30.0)}


def test_a_task_frame_model_raises_its_scoop_over_the_deep_bed_perception_recognised(tmp_path):
    from toolsense.control.motor_space import scoop_rise
    from toolsense.model.trained import LatentCode

    model, world = tiny_trained_model(tmp_path, motor_space="task_frame")
    loop = ClosedLoop(model, LoopSettings(search=SearchSettings(fast_max_iterations=5)))
    catalogue = default_catalogue()
    kitchen = Kitchen(catalogue["rice"], 600, world)
    loop.prepare(kitchen)
    kitchen.perception_part(3)

    def code(ingredient: str, amount: float) -> LatentCode:
        return LatentCode(0, f"{ingredient}_{amount:g}_rep0", ingredient, amount, (0.0,))

    deep = loop.line_up(kitchen, 3, code("dog food", 600.0))
    assert deep.rise == pytest.approx(scoop_rise(600.0, catalogue["dog food"].bulk_density)) and deep.rise > 0.005
    assert loop.line_up(kitchen, 3, code("rice", 300.0)).rise == 0.0  # a shallow bed: the reference scoop
    assert loop.line_up(kitchen, 3, code("bacon", 1.0)).rise == 0.0  # a block: no scoop
    assert loop.line_up(kitchen, 3, code("no such grain", 600.0)).rise == 0.0
    assert loop.line_up(kitchen, 3, None).rise == 0.0
    truth = ClosedLoop(model, LoopSettings(search=SearchSettings(fast_max_iterations=5), line_up="simulator"))
    assert truth.line_up(kitchen, 3, code("rice", 300.0)).rise == pytest.approx(scoop_rise(600.0, catalogue["rice"].bulk_density))
    record = loop.run(Kitchen(catalogue["rice"], 600, world), seed=3)
    assert record.slide_frame["rise_mm"] >= 0.0 and record.slide_frame["blocks_seen"] == 0
    sliding = ClosedLoop(dataclasses.replace(model, config=dataclasses.replace(
        model.config, model=dataclasses.replace(model.config.model, motor_space="slide_frame"))))
    sliding.prepare(kitchen)
    assert sliding.line_up(kitchen, 3, code("dog food", 600.0)).rise == 0.0  # a slide-frame model has no rise


def test_the_arm_eases_off_where_the_wrist_feels_more_than_the_force_limit():
    from toolsense.control.closed_loop import ease_off

    measured, targets = np.zeros(6), np.full(6, 0.02)
    np.testing.assert_array_equal(ease_off(targets, measured, np.array([0.0, 0.0, -30.0]), 60.0), targets)
    eased = ease_off(targets, measured + 0.01, np.array([0.0, 0.0, -120.0]), 60.0)
    np.testing.assert_allclose(eased, 0.01 + 0.5 * (targets - 0.01))  # twice the limit: half the push
