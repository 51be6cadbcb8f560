"""Record the active perception part alone: the fixed stirring motion and what it senses."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..world.kitchen import Kitchen
from ..world.truth import KitchenTruth
from .episodes import MODALITIES


@dataclass
class StirRecord:
    """Per-step arrays of one stirring part (``steps`` x modality shape) and its ground truth."""

    ingredient: str
    amount: float
    seed: int
    arrays: dict[str, np.ndarray]
    in_pot_before: int
    in_pot_after: int


def record_stirring(kitchen: Kitchen, seed: int, steps: int | None = None) -> StirRecord:
    """Reset with ``seed``, stir for ``steps`` (default: the config's stir_steps), keep every sample."""
    kitchen.reset(seed)
    truth = KitchenTruth(kitchen)
    before = truth.ground_truth().location_counts["pot"]
    observations = [observation.as_dict() for observation in kitchen.stir(steps)]
    after = truth.ground_truth().location_counts["pot"]
    return StirRecord(kitchen.ingredient.name, kitchen.amount, seed,
                      {key: np.stack([row[key] for row in observations]) for key in MODALITIES}, before, after)
