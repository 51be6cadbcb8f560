"""Killed part-way (SIGKILL: no cleanup runs), a rerun of the same command completes the work,
keeps what was done, and ends exactly where an uninterrupted run ends.

Each case runs the real command in its own process group, kills the whole group (workers too)
as soon as the first unit of work is on disk, reruns it, and compares with a run that was never
interrupted: collection (the ``smoke`` preset: four real demonstrations in the smallest world where
they succeed), training (a tiny model, checkpointing every 0.2 s) and a closed-loop study.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

import toolsense  # noqa: F401
from tiny_model import tiny_trained_model
from toolsense.atomic import finished_files
from toolsense.data.episodes import list_episodes, read_episode
from toolsense.model import save_model

CLI = [sys.executable, "-c", "from toolsense.cli import main; main()"]
TRAIN = [sys.executable, "-c", """
import sys, dataclasses, torch
torch.set_num_threads(1)
from toolsense.experiments.datasets import load_sequences
from toolsense.model.presets import preset
from toolsense.model.training import train_model
config = preset("tiny")
config = dataclasses.replace(config, train=dataclasses.replace(config.train, mtrnn_epochs=2500, checkpoint_every_s=0.2))
cae = config.model.cae
train_model(load_sequences(sys.argv[1], cae.image_height, cae.image_width, config.model.motor_source), config, sys.argv[2])
"""]


def _run(command: list[str], timeout: float = 300) -> None:
    result = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, result.stdout + result.stderr


def _kill_when(command: list[str], ready, timeout: float = 120) -> None:
    """Start ``command``; SIGKILL its whole process group once ``ready()`` holds."""
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + timeout
    try:
        while not ready():
            assert process.poll() is None, "the command finished before it could be interrupted"
            assert time.monotonic() < deadline, "the command never reached the point to interrupt it at"
            time.sleep(0.02)
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()


def _complete(folder: Path) -> list[Path]:
    return list_episodes(folder) if folder.exists() else []


@pytest.fixture(scope="module")
def smoke_data(tmp_path_factory) -> tuple[Path, Path]:
    """(interrupted-then-resumed, uninterrupted) collections of the smoke preset."""
    root = tmp_path_factory.mktemp("collect")
    resumed, reference = root / "resumed", root / "reference"
    command = [*CLI, "collect", "--preset", "smoke", "--workers", "1", "--out"]
    _kill_when([*command, str(resumed)], lambda: len(_complete(resumed)) >= 1)
    assert 1 <= len(_complete(resumed)) < 4
    _run([*command, str(resumed)])
    _run([*command, str(reference)])
    return resumed, reference


def test_collection_resumes_to_the_same_episodes(smoke_data):
    resumed, reference = smoke_data
    names = [p.name for p in _complete(reference)]
    assert len(names) == 4 and [p.name for p in _complete(resumed)] == names
    assert not list(resumed.glob(".*part*")), "a half-written file was left behind under a temporary name"
    for name in names:
        a, b = read_episode(resumed / name), read_episode(reference / name)
        assert a.meta == b.meta
        for key in a.obs:
            np.testing.assert_array_equal(a.obs[key], b.obs[key], err_msg=f"{name}: {key}")
        np.testing.assert_array_equal(a.command, b.command)
    manifest = json.loads((resumed / "collect.json").read_text())
    assert sorted(manifest["complete"]) == sorted(p.removesuffix(".h5") for p in names)


def test_training_resumes_to_the_same_weights(smoke_data, tmp_path):
    data, _ = smoke_data
    resumed, reference = tmp_path / "resumed", tmp_path / "reference"
    state = resumed / "training_state"
    _kill_when([*TRAIN, str(data), str(resumed)], lambda: any(p.name.startswith("mtrnn") for p in state.glob("*")))
    assert not (resumed / "weights.safetensors").exists(), "training finished before it was interrupted"
    _run([*TRAIN, str(data), str(resumed)])
    _run([*TRAIN, str(data), str(reference)])
    from toolsense.model import load_model

    a, b = load_model(resumed), load_model(reference)
    assert torch.equal(a.mtrnn.weight, b.mtrnn.weight)
    assert torch.equal(a.initial_slow_states(), b.initial_slow_states())
    for (name, x), y in zip(a.cae.state_dict().items(), b.cae.state_dict().values()):
        assert torch.equal(x, y), name


def test_a_study_resumes_to_byte_identical_records(tmp_path):
    model, _ = tiny_trained_model(tmp_path / "tiny")
    model_dir = save_model(model, tmp_path / "model")
    resumed, reference = tmp_path / "resumed", tmp_path / "reference"
    command = [*CLI, "evaluate", "--model", str(model_dir), "--trials", "rice", "--seeds", "2", "--conditions", "mean",
               "--preset", "tiny", "--workers", "1", "--out"]
    def records(study: Path) -> list[str]:  # final names only: a killed writer may leave its temporary file
        return [p.name for p in finished_files(study / "mean", "*.json")]

    _kill_when([*command, str(resumed)], lambda: len(records(resumed)) >= 1)
    assert len(records(resumed)) < 4
    _run([*command, str(resumed)])
    _run([*command, str(reference)])
    names = records(reference)
    assert len(names) == 4 and records(resumed) == names
    for name in names:
        assert (resumed / "mean" / name).read_bytes() == (reference / "mean" / name).read_bytes(), name
    # whatever the kill interrupted stays a hidden temporary file, never under a record's name
    assert all(p.name.startswith(".") and ".part" in p.name
               for p in (resumed / "mean").iterdir() if p.name not in names)
