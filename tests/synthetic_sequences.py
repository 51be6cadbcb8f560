"""Synthetic sensorimotor sequences shared by the model and perception tests."""

from __future__ import annotations

import numpy as np
import torch

from toolsense.model.config import CAEConfig
from toolsense.model.sequences import SequenceArrays


def synthetic_sequence(family: int, repetition: int, length: int, cae: CAEConfig) -> SequenceArrays:
    """Family 0 and 1 start identically, then differ in motion, force, touch and colour.

    Like the paper's ingredients, the family is not visible in the first datum, so only Cs(0)
    can tell the network which continuation to produce.
    """
    rng = np.random.default_rng(1000 * family + repetition)
    t = np.linspace(0.0, 1.0, length)[:, None]
    sign = 1.0 if family == 0 else -1.0
    ramp = np.clip((t - 0.2) / 0.3, 0.0, 1.0)
    joints = 0.6 * np.sin(np.pi * t * (1 + np.arange(7)) / 4) * np.where(
        np.arange(7) < 3, sign, 1.0) + 0.01 * rng.normal(size=(length, 7))
    grip = (0.3 + 0.5 * family) * ramp + 0.01 * rng.normal(size=(length, 1))
    force = sign * ramp * np.linspace(1.0, 2.0, 6) + 0.02 * rng.normal(size=(length, 6))
    tactile = ramp * (0.2 + 0.6 * family) * np.ones((length, 4)) + 0.01 * rng.normal(
        size=(length, 4))
    image = np.zeros((length, cae.image_height, cae.image_width, 3), dtype=np.uint8)
    colour = np.array([200, 60, 40]) if family == 0 else np.array([40, 80, 200])
    grey = np.array([120, 120, 120])
    for step in range(length):
        mix = ramp[step, 0]
        image[step] = (grey * (1 - mix) + colour * mix).astype(np.uint8)
        column = int((cae.image_width - 4) * t[step, 0])
        image[step, :, column:column + 4] = 255
    return SequenceArrays(image=image, joints=joints, grip=grip, force=force, tactile=tactile,
                          ingredient=("rice", "bacon")[family], amount=300.0 + 300 * repetition,
                          name=f"family{family}-{repetition}")


def two_families(cae: CAEConfig, per_family: int = 4, length: int = 40
                 ) -> list[SequenceArrays]:
    """``per_family`` sequences of each family, families alternating."""
    return [synthetic_sequence(family, repetition, length, cae)
            for repetition in range(per_family) for family in (0, 1)]


def generated_from(model, slow_state: torch.Tensor, first_datum_of, steps: int) -> np.ndarray:
    """The closed-loop (feedback 1.0) sequence the network produces from ``slow_state``."""
    io = model.io_matrix(first_datum_of)[:steps]
    predictions = model.rollout(slow_state[None], io, feedback_rate=1.0).predictions[0].detach().numpy()
    return np.concatenate([io[:1], predictions[: steps - 1]])
