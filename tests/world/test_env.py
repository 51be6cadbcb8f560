"""The Gymnasium contract of toolsense/Kitchen-v0."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import toolsense
from toolsense.world import ENV_ID, WorldConfig


@pytest.fixture()
def env():
    environment = gym.make(ENV_ID, preset="tiny")
    yield environment
    environment.close()


@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")  # physical units, by design
def test_check_env_passes(env):
    env.unwrapped.action_space.seed(0)  # the checker steps with sampled actions: the same ones every run
    check_env(env.unwrapped, skip_render_check=False)


def test_episode_runs_both_parts_and_reports_ground_truth(env):
    obs, info = env.reset(seed=2, options={"ingredient": "bread", "amount": 1})
    assert obs["image"].shape == (48, 64, 3) and obs["image"].dtype == np.uint8
    assert {k: v.shape for k, v in obs.items() if k != "image"} == {"joints": (7,), "grip": (1,), "force": (6,), "tactile": (4,)}
    assert info["right_tool"] == "turner" and info["phase"] == "stir"
    unwrapped = env.unwrapped
    steps = unwrapped.config.episode_steps
    truncated = False
    for t in range(steps):
        action = unwrapped.stir_action(t) if t < unwrapped.config.stir_steps else unwrapped.stir_action(unwrapped.config.stir_steps - 1)
        obs, reward, terminated, truncated, info = env.step(action)
        assert reward == 0.0 and not terminated
    assert truncated and info["phase"] == "motion"
    assert info["tool_positions"]["spatula"][2] < 0.2  # the spatula was taken away in the gap
    assert set(info["location_counts"]) >= {"pot", "bowl", "ladle", "turner", "spilled"}
    # the judge watched the motion part: still stirring grasps no tool
    assert info["stages"]["failure"] == "tool_selection: no tool was grasped" and not info["stages"]["success"]
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(action)


def test_unknown_reset_option_and_ingredient_are_refused(env):
    with pytest.raises(ValueError, match="unknown reset option 'colour'"):
        env.reset(seed=0, options={"colour": "red"})
    with pytest.raises(ValueError, match="unknown ingredient 'caviar'"):
        env.reset(seed=0, options={"ingredient": "caviar"})


def test_random_actions_move_the_arm_no_faster_than_its_servos(env):
    """Seeded random actions from the action space (targets anywhere in the joint ranges, every
    step) flung the arm and what it held past 10 m/s before the joints' speed limit; now each
    step's commanded change stays within ``max_joint_speed`` and the world stays stable."""
    unwrapped = env.unwrapped
    reach = unwrapped.config.max_joint_speed / unwrapped.config.control_hz
    for seed in (0, 2):  # two that broke the simulation within 25 steps without the limit
        env.reset(seed=seed)
        env.action_space.seed(seed)
        before = unwrapped.kitchen.command
        for _ in range(30):
            env.step(env.action_space.sample())
            after = unwrapped.kitchen.command
            assert np.abs(after[:6] - before[:6]).max() <= reach + 1e-9
            before = after


def test_import_toolsense_alone_registers_the_id_without_importing_torch():
    code = ("import json, sys, gymnasium as gym, toolsense\n"
            "env = gym.make('toolsense/Kitchen-v0', preset='tiny')\n"
            "obs, info = env.reset(seed=0)\n"
            "print(json.dumps([env.spec.max_episode_steps, list(obs['image'].shape), 'torch' in sys.modules]))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout.splitlines()[-1]) == [434, [48, 64, 3], False]


def test_the_spec_limits_an_episode_to_the_default_worlds_length():
    assert gym.spec(ENV_ID).max_episode_steps == WorldConfig().episode_steps == toolsense.EPISODE_STEPS == 434
    assert toolsense.ENV_ID == ENV_ID


@pytest.mark.filterwarnings("ignore:.*render_mode")
def test_render_modes_follow_gymnasium():
    plain = gym.make(ENV_ID, preset="tiny")
    assert plain.unwrapped.render_mode is None and plain.metadata["render_modes"] == ["rgb_array"]
    assert plain.metadata["render_fps"] == 10
    plain.reset(seed=1)
    assert plain.unwrapped.render() is None  # no render mode: the observation carries the image
    plain.close()
    rgb = gym.make(ENV_ID, preset="tiny", render_mode="rgb_array")
    obs, _ = rgb.reset(seed=1)
    frame = rgb.render()
    assert frame.dtype == np.uint8 and frame.shape == (48, 64, 3) and np.array_equal(frame, obs["image"])
    obs, *_ = rgb.step(rgb.unwrapped.stir_action(0))
    assert np.array_equal(rgb.render(), obs["image"])  # the head camera's latest frame
    rgb.close()
    with pytest.raises(ValueError, match="unknown render_mode 'ansi'"):
        gym.make(ENV_ID, preset="tiny", render_mode="ansi")
