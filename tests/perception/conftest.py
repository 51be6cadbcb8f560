"""The tiny model both perception test modules search with, trained once per module."""

from __future__ import annotations

import pytest
import torch

from synthetic_sequences import two_families
from toolsense.model.presets import preset
from toolsense.model.training import train_model


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    torch.set_num_threads(1)
    config = preset("tiny")
    sequences = two_families(config.model.cae)
    model = train_model(sequences, config, tmp_path_factory.mktemp("model"))
    return model, sequences

