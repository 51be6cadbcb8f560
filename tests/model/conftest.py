"""Synthetic sequences for the model tests: two families that differ after a shared start."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

from synthetic_sequences import two_families
from toolsense.model.presets import preset
from toolsense.model.sequences import SequenceArrays
from toolsense.model.trained import TrainedModel
from toolsense.model.training import train_model


@pytest.fixture(scope="session", autouse=True)
def single_thread():
    """Tiny networks gain nothing from threads, and on a busy machine each parallel region can
    wait for a descheduled thread: run the model tests on one."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="session")
def make_sequences():
    """The `two_families` factory, for tests (fixtures, so no test imports this module)."""
    return two_families


@dataclass(frozen=True)
class TrainedTiny:
    sequences: list[SequenceArrays]
    model: TrainedModel
    directory: Path


@pytest.fixture(scope="session")
def tiny_trained(tmp_path_factory: pytest.TempPathFactory) -> TrainedTiny:
    """One tiny-preset model trained on the two families, shared by the tests that read it."""
    config = preset("tiny")
    sequences = two_families(config.model.cae)
    directory = tmp_path_factory.mktemp("tiny-model")
    return TrainedTiny(sequences, train_model(sequences, config, directory), directory)
