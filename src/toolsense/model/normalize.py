"""Per-dimension min/max scaling of the non-image modalities to [-0.9, 0.9], and IO assembly.

The MTRNN's tanh outputs live in (-1, 1); scaling every motor, grip, force and tactile dimension
to [-0.9, 0.9] with bounds from the training data (SPEC section 1) leaves head-room at both ends
(``ModelConfig.scaled_bound`` narrows the data's range further; the stored bounds are then wider
than the data's, so a model is run exactly as it was trained).
Image features come from the CAE's sigmoid in (0, 1) and enter unscaled. The bounds are saved
with the model, so live data at run time is scaled exactly as the training data was.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..messages import finite_number, shown
from .config import IOBlock

SCALED_LOW = -0.9
SCALED_HIGH = 0.9


@dataclass(frozen=True, eq=False)
class MinMaxScaler:
    """Affine map of each dimension from [lower, upper] to [-0.9, 0.9].

    A constant dimension (upper == lower) maps to 0 and back to its constant value, so it
    neither divides by zero nor carries information.
    """

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        if self.lower.shape != self.upper.shape or self.lower.ndim != 1:
            raise ValueError(f"scaler bounds: lower {self.lower.shape} and upper "
                             f"{self.upper.shape} must be equal-length vectors")
        if not (np.all(np.isfinite(self.lower)) and np.all(np.isfinite(self.upper))):
            raise ValueError("scaler bounds: must be finite")
        if np.any(self.upper < self.lower):
            raise ValueError("scaler bounds: upper must be >= lower in every dimension")

    @classmethod
    def fit(cls, data: np.ndarray, scaled_bound: float = SCALED_HIGH) -> MinMaxScaler:
        """Bounds over all rows of ``data`` (..., D), widened about their middle so that the data's
        range maps to [-scaled_bound, scaled_bound]."""
        flat = np.asarray(data, dtype=np.float64).reshape(-1, np.shape(data)[-1])
        lower, upper = flat.min(axis=0), flat.max(axis=0)
        if scaled_bound != SCALED_HIGH:
            middle, half = 0.5 * (upper + lower), 0.5 * (upper - lower) * SCALED_HIGH / scaled_bound
            lower, upper = middle - half, middle + half
        return cls(lower=lower, upper=upper)

    @property
    def size(self) -> int:
        return int(self.lower.shape[0])

    def _span(self) -> tuple[np.ndarray, np.ndarray]:
        span = self.upper - self.lower
        constant = span == 0
        return np.where(constant, 1.0, span), constant

    def transform(self, data: np.ndarray) -> np.ndarray:
        span, constant = self._span()
        unit = (np.asarray(data, dtype=np.float64) - self.lower) / span
        scaled = SCALED_LOW + unit * (SCALED_HIGH - SCALED_LOW)
        return np.where(constant, 0.0, scaled)

    def inverse(self, scaled: np.ndarray) -> np.ndarray:
        span, constant = self._span()
        unit = (np.asarray(scaled, dtype=np.float64) - SCALED_LOW) / (SCALED_HIGH - SCALED_LOW)
        return np.where(constant, self.lower, self.lower + unit * span)

    def to_dict(self) -> dict[str, list[float]]:
        return {"lower": self.lower.tolist(), "upper": self.upper.tolist()}

    @classmethod
    def from_dict(cls, data: Any, size: int, where: str) -> MinMaxScaler:
        """Rebuild from JSON, refusing anything but two finite vectors of ``size`` numbers."""
        if not isinstance(data, dict) or set(data) != {"lower", "upper"}:
            raise ValueError(f"{where}: must hold exactly 'lower' and 'upper'")
        bounds = []
        for key in ("lower", "upper"):
            values = data[key]
            if not isinstance(values, list) or len(values) != size or any(
                    finite_number(v) is None for v in values):
                raise ValueError(f"{where}.{key}: must be a list of {size} finite numbers")
            bounds.append(np.asarray(values, dtype=np.float64))
        try:
            return cls(lower=bounds[0], upper=bounds[1])
        except ValueError as error:
            raise ValueError(f"{where}: {error}") from None


@dataclass(frozen=True, eq=False)
class IONormalizer:
    """One scaler per non-image IO block (motor, grip and the enabled force/tactile)."""

    scalers: Mapping[str, MinMaxScaler]

    @classmethod
    def fit(cls, layout: Sequence[IOBlock], blocks: Sequence[Mapping[str, np.ndarray]],
            scaled_bound: float = SCALED_HIGH) -> IONormalizer:
        """Bounds per block over every sequence in ``blocks`` (one name -> (T, D) map each), the
        data's range mapped to [-scaled_bound, scaled_bound]."""
        scalers = {block.name: MinMaxScaler.fit(np.concatenate(
            [np.asarray(sequence[block.name]) for sequence in blocks], axis=0), scaled_bound)
            for block in layout if block.name != "image"}
        return cls(scalers=scalers)

    def to_dict(self) -> dict[str, dict[str, list[float]]]:
        return {name: scaler.to_dict() for name, scaler in self.scalers.items()}

    @classmethod
    def from_dict(cls, data: Any, layout: Sequence[IOBlock], where: str) -> IONormalizer:
        expected = {block.name: block.size for block in layout if block.name != "image"}
        if not isinstance(data, dict) or set(data) != set(expected):
            found = sorted(data, key=str) if isinstance(data, dict) else data
            raise ValueError(f"{where}: must have bounds for exactly {sorted(expected)}, "
                             f"got {shown(found)}")
        return cls(scalers={name: MinMaxScaler.from_dict(data[name], size, f"{where}.{name}")
                            for name, size in expected.items()})


def assemble_io(layout: Sequence[IOBlock], normalizer: IONormalizer,
                blocks: Mapping[str, np.ndarray]) -> np.ndarray:
    """Concatenate one sequence's modalities (T, D_block) into the IO matrix (T, io), float32.

    ``blocks["image"]`` holds CAE features, used as they are; every other block is scaled.
    """
    parts = []
    for block in layout:
        values = np.asarray(blocks[block.name], dtype=np.float64)
        if values.ndim != 2 or values.shape[1] != block.size:
            raise ValueError(f"IO block '{block.name}': expected (T, {block.size}), "
                             f"got {values.shape}")
        parts.append(values if block.name == "image" else
                     normalizer.scalers[block.name].transform(values))
    return np.concatenate(parts, axis=1).astype(np.float32)


def split_io(layout: Sequence[IOBlock], normalizer: IONormalizer,
             io_values: np.ndarray) -> dict[str, np.ndarray]:
    """Inverse of `assemble_io`: (..., io) model values to per-modality arrays in data units."""
    values = np.asarray(io_values, dtype=np.float64)
    return {block.name: values[..., block.start:block.stop] if block.name == "image" else
            normalizer.scalers[block.name].inverse(values[..., block.start:block.stop])
            for block in layout}
