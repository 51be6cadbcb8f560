"""Episode recording, the HDF5 format, validation on load, and exact replay."""

from __future__ import annotations

import copy
import pickle

import h5py
import numpy as np
import pytest

import toolsense  # noqa: F401
from toolsense.data.episodes import DatasetError, list_episodes, read_episode, write_episode
from toolsense.data.recording import record_episode
from toolsense.world import Kitchen, default_catalogue, world_preset


def hold_still(kitchen: Kitchen):
    """A motion part that never moves: a valid episode that fails at tool selection."""
    return np.repeat(kitchen.command[None], kitchen.config.motion_steps, axis=0), {"policy": "hold still"}


@pytest.fixture(scope="module")
def recorded():
    config = world_preset("tiny").replace(stir_steps=12, motion_steps=8)
    kitchen = Kitchen(default_catalogue()["rice"], 300, config)
    episode, record = record_episode(kitchen, seed=4, planner=hold_still, repetition=1, preset="tiny")
    return kitchen, episode, record


def test_recorded_episode_has_every_modality_and_a_verdict(recorded):
    _, episode, record = recorded
    assert episode.steps == 20
    assert episode.obs["image"].shape == (20, 48, 64, 3) and episode.obs["image"].dtype == np.uint8
    assert episode.obs["force"].shape == (20, 6) and episode.command.shape == (20, 8)
    assert not record.success and record.failure == "tool_selection: no tool was grasped"
    assert episode.meta.stages["failure"] == record.failure and episode.meta.demonstrator == {"policy": "hold still"}


def test_write_read_roundtrip_is_exact(recorded, tmp_path):
    _, episode, _ = recorded
    path = write_episode(tmp_path / "ep.h5", episode)
    loaded = read_episode(path)
    for key, value in episode.obs.items():
        assert np.array_equal(loaded.obs[key], value.astype(loaded.obs[key].dtype)), key
    assert np.array_equal(loaded.state_motion, episode.state_motion)
    assert loaded.meta == episode.meta
    assert list_episodes(tmp_path) == [path]
    assert [p.name for p in tmp_path.iterdir()] == ["ep.h5"]  # no temporary file left behind


def test_replay_from_the_recorded_state_reproduces_the_motion_part(recorded):
    kitchen, episode, _ = recorded
    stir = episode.meta.stir_steps
    kitchen.restore(episode.state_motion, episode.command_motion)
    for t in range(stir, episode.steps):
        obs = kitchen.step(episode.command[t])
        assert np.array_equal(obs.force, episode.obs["force"][t]) and np.array_equal(obs.image, episode.obs["image"][t])


def _copy_with(path, tmp_path, edit) -> str:
    target = tmp_path / "bad.h5"
    target.write_bytes(path.read_bytes())
    with h5py.File(target, "a") as f:
        edit(f)
    return target


@pytest.mark.parametrize("edit, field", [
    (lambda f: f["obs"].pop("tactile"), "obs/tactile"),
    (lambda f: (f["obs"].pop("force"), f["obs"].create_dataset("force", data=np.zeros((20, 5)))), "obs/force"),
    (lambda f: (f["obs"].pop("joints"), f["obs"].create_dataset("joints", data=np.full((20, 7), np.nan))), "obs/joints"),
    (lambda f: f.attrs.__setitem__("format_version", 99), "format_version"),
    (lambda f: f.attrs.__setitem__("meta", "{not json"), "meta"),
    (lambda f: f.attrs.__setitem__("meta", '{"ingredient": "rice"}'), "meta.kind"),
])
def test_malformed_episodes_fail_with_one_line_naming_file_and_field(recorded, tmp_path, edit, field):
    _, episode, _ = recorded
    good = write_episode(tmp_path / "good.h5", episode)
    bad = _copy_with(good, tmp_path, edit)
    with pytest.raises(DatasetError) as info:
        read_episode(bad)
    message = str(info.value)
    assert "\n" not in message and str(bad) in message and f"'{field}'" in message


def test_truncated_and_pickled_files_are_refused_without_executing(recorded, tmp_path):
    _, episode, _ = recorded
    good = write_episode(tmp_path / "good.h5", episode)
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 3])
    with pytest.raises(DatasetError, match="truncated.h5"):
        read_episode(truncated)
    pickled = tmp_path / "pickled.h5"
    pickled.write_bytes(pickle.dumps({"obs": [1, 2, 3]}))
    with pytest.raises(DatasetError, match="pickled.h5: not a readable HDF5 episode"):
        read_episode(pickled)


def test_invalid_episode_is_never_written(recorded, tmp_path):
    _, episode, _ = recorded
    broken = copy.copy(episode)
    broken.obs = dict(episode.obs, force=np.full_like(episode.obs["force"], np.inf))
    with pytest.raises(DatasetError, match="obs/force"):
        write_episode(tmp_path / "x.h5", broken)
    assert list(tmp_path.iterdir()) == []



def test_dataset_cli_info_and_video(recorded, tmp_path):
    from typer.testing import CliRunner

    from toolsense.cli import app

    _, episode, _ = recorded
    write_episode(tmp_path / "rice_300_rep1.h5", episode)
    (tmp_path / "broken.h5").write_bytes(b"not hdf5")
    runner = CliRunner()
    info = runner.invoke(app, ["dataset", "info", str(tmp_path)])
    assert info.exit_code == 1  # one invalid file is reported, not hidden
    assert "rice" in info.output and "x1" in info.output and "invalid:" in info.output and "broken.h5" in info.output
    hz = episode.meta.world_config["control_hz"]
    fastest = float(np.abs(np.diff(episode.command[:, :6], axis=0)).max()) * hz
    assert f"fastest arm joint target: {fastest:.2f} rad/s" in info.output
    video = runner.invoke(app, ["dataset", "video", str(tmp_path), "rice_300_rep1", "--out", str(tmp_path / "v.gif")])
    assert video.exit_code == 0, video.output
    assert (tmp_path / "v.gif").stat().st_size > 1000
    missing = runner.invoke(app, ["dataset", "video", str(tmp_path), "nope"])
    assert missing.exit_code == 2 and "nope.h5" in missing.output
