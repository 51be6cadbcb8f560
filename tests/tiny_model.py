"""A tiny model trained on tiny recorded episodes, for tests of everything that runs a model."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch

import toolsense  # noqa: F401
from toolsense.data.episodes import write_episode
from toolsense.data.recording import record_episode
from toolsense.experiments.datasets import load_sequences
from toolsense.model.presets import preset
from toolsense.model.trained import TrainedModel
from toolsense.model.training import train_model
from toolsense.world import Kitchen, WorldConfig, default_catalogue, world_preset


def still(kitchen: Kitchen):
    """A motion part that holds the arm where it is (the model learns the mechanics, not the task)."""
    return np.repeat(kitchen.command[None], kitchen.config.motion_steps, axis=0), {"policy": "still"}


def tiny_trained_model(folder: Path, motor_space: str = "joints") -> tuple[TrainedModel, WorldConfig]:
    torch.set_num_threads(1)
    world = world_preset("tiny").replace(stir_steps=10, motion_steps=6)
    catalogue = default_catalogue()
    data = folder / "data"
    for name, amount in (("rice", 300), ("bread", 1)):
        episode, _ = record_episode(Kitchen(catalogue[name], amount, world), seed=0, planner=still)
        write_episode(data / f"{name}_{amount}_rep0.h5", episode)
    config = preset("tiny")
    config = dataclasses.replace(config, model=dataclasses.replace(config.model, motor_space=motor_space))
    sequences = load_sequences(data, config.model.cae.image_height, config.model.cae.image_width,
                               config.model.motor_source, config.model.motor_space)
    return train_model(sequences, config, folder / "model"), world
