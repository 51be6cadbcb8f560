"""RecordEpisode: a policy's rollouts through the Gymnasium environment become episodes the tools read."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from typer.testing import CliRunner

import toolsense
from toolsense.cli import app
from toolsense.data import RecordEpisode
from toolsense.data.episodes import list_episodes, read_episode
from toolsense.data.lerobot import export_lerobot


def hold_after_stirring(env: gym.Env, t: int) -> np.ndarray:
    """Stir as the task asks, then hold the last stirring command (a policy that never serves)."""
    unwrapped = env.unwrapped
    return unwrapped.stir_action(min(t, unwrapped.config.stir_steps - 1))


@pytest.fixture(scope="module")
def rollouts(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rollouts")
    env = RecordEpisode(gym.make(toolsense.ENV_ID, preset="tiny"), folder, policy={"policy": "hold after stirring"},
                        preset="tiny")
    seen = []
    obs, info = env.reset(seed=3, options={"ingredient": "bread", "amount": 1})
    world_seed = info["world_seed"]
    truncated, t = False, 0
    while not truncated:
        obs, _, _, truncated, info = env.step(hold_after_stirring(env, t))
        seen.append(obs)
        t += 1
    last = info
    env.reset(seed=4, options={"ingredient": "bread", "amount": 1})  # abandoned half-way: not written
    for t in range(5):
        env.step(hold_after_stirring(env, t))
    env.reset(seed=5, options={"ingredient": "bread", "amount": 1})
    truncated, t = False, 0
    while not truncated:
        _, _, _, truncated, second = env.step(hold_after_stirring(env, t))
        t += 1
    yield folder, env, seen, last, second, world_seed
    env.close()


def test_a_recorded_rollout_reads_back_as_the_policy_saw_it(rollouts):
    folder, env, seen, last, _, world_seed = rollouts
    path = folder / "bread_1_rep0.h5"
    assert last["episode_file"] == str(path) and env.written[0] == path
    episode = read_episode(path)
    config = env.unwrapped.config
    assert episode.steps == config.episode_steps == len(seen) == 70
    for key in ("image", "joints", "grip", "force", "tactile"):
        np.testing.assert_array_equal(episode.obs[key], np.stack([obs[key] for obs in seen]))
    meta = episode.meta
    assert (meta.ingredient, meta.amount, meta.unit, meta.kind) == ("bread", 1, "blocks", "block")
    assert (meta.stir_steps, meta.motion_steps, meta.seed, meta.preset) == (30, 40, world_seed, "tiny")
    assert meta.demonstrator == {"policy": "hold after stirring"} and meta.stages == last["stages"]
    assert not meta.success and meta.stages["failure"] == "tool_selection: no tool was grasped"
    assert meta.world_config == config.to_dict() and meta.ingredient_entry["name"] == "bread"
    np.testing.assert_array_equal(episode.command[0], env.unwrapped.stir_action(0))  # within the speed limit
    assert episode.qpos.shape[0] == 70 and episode.state_reset is not None and episode.executed is None


def test_the_recorded_states_replay_the_motion_part(rollouts):
    folder, env, *_ = rollouts
    episode = read_episode(folder / "bread_1_rep0.h5")
    kitchen = env.unwrapped.kitchen
    kitchen.restore(episode.state_motion, episode.command_motion)
    for t in range(episode.meta.stir_steps, episode.steps):
        observation = kitchen.step(episode.command[t])
        np.testing.assert_array_equal(observation.force.astype(np.float32), episode.obs["force"][t])
        np.testing.assert_array_equal(observation.image, episode.obs["image"][t])


def test_only_whole_episodes_are_written_and_the_tools_read_them(rollouts, tmp_path):
    folder, env, _, _, second, _ = rollouts
    assert [p.name for p in list_episodes(folder)] == ["bread_1_rep0.h5", "bread_1_rep1.h5"]
    assert second["episode_file"].endswith("bread_1_rep1.h5") and len(env.written) == 2
    info = CliRunner().invoke(app, ["dataset", "info", str(folder)])
    assert info.exit_code == 0, info.output
    assert "2 episode files" in info.output and "bread" in info.output and "steps 70 (30+40)" in info.output
    exported = export_lerobot(folder, tmp_path / "lerobot")
    assert (exported.episodes, exported.frames) == (2, 138)


def test_only_the_kitchen_environment_is_wrapped_and_its_description_must_be_json(tmp_path):
    with pytest.raises(TypeError, match="toolsense/Kitchen-v0"):
        RecordEpisode(gym.make("CartPole-v1"), tmp_path)
    with pytest.raises(TypeError):
        RecordEpisode(gym.make(toolsense.ENV_ID, preset="tiny"), tmp_path, policy={"net": object()})
