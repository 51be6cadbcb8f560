"""Error regression: search Cs(0) again while the motion runs, over everything sensed so far.

The paper searches Cs(0) once, over the stirring (Eq. 8), and generates the whole motion from it:
what the robot senses afterwards enters the network only through the generation feedback rate,
at 5-20 % of the input. The error regression scheme of the MTRNN's own lineage (Tani's group:
Ito and Tani 2004; Murata et al. 2017; Ahmadi and Tani's PV-RNN, 2019) instead keeps inferring
the latent while acting: the prediction error of what is sensed now moves the latent, and the
network's next prediction, the next command, comes from the latent that explains the world best.

Here, every ``every`` motion steps, Eq. 8's error is minimised again with respect to Cs(0), with
the weights frozen, now over the stirring *and* the motion so far, the network run at the feedback
rate the motion is generated with (so the run replays the inputs it was really given), starting
from the Cs(0) in force, for ``iterations`` loss evaluations of L-BFGS. The caller then re-runs
the network from the new Cs(0) over its past inputs and goes on from there. The stirring stays in
the error, which holds the ingredient (and the tool) the first search found; the motion's part
can move the rest of the code toward the demonstration whose motion fits where things are.
Choices of ours, each a setting: the window of the error (default: everything since step 0), the
modalities (default: Eq. 8's sensors; optionally the motor values too), and a bound on how far
Cs(0) may move per regression (default none).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from ..model.trained import TrainedModel
from .latent_search import SearchError


@dataclass(frozen=True)
class RegressionSettings:
    every: int = 10  # motion steps between two regressions
    iterations: int = 20  # loss evaluations per regression (L-BFGS with a strong-Wolfe line search)
    first_step: int = 10  # the first regression follows this many sensed motion steps
    window: int | None = None  # only the last ``window`` predictions enter the error; None: all of them
    feedback_rate: float | None = None  # the rate the error's run mixes live data at; None: the generation rate
    with_motor: bool = False  # the motor values in the error as well as Eq. 8's sensors
    max_change: float | None = None  # the longest Cs(0) step (Euclidean) one regression may take; None: any

    def __post_init__(self) -> None:
        for name in ("every", "iterations"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise SearchError(f"regression settings: field {name!r}: expected a positive integer, got {value!r}")
        if not isinstance(self.first_step, int) or self.first_step < 1:
            raise SearchError(f"regression settings: field 'first_step': expected a positive integer, got {self.first_step!r}")
        if self.window is not None and (not isinstance(self.window, int) or self.window < 1):
            raise SearchError(f"regression settings: field 'window': expected a positive integer or None, got {self.window!r}")
        if self.feedback_rate is not None and not 0.0 <= self.feedback_rate <= 1.0:
            raise SearchError(f"regression settings: field 'feedback_rate': must be within [0, 1], got {self.feedback_rate!r}")
        if not isinstance(self.with_motor, bool):
            raise SearchError(f"regression settings: field 'with_motor': expected true or false, got {self.with_motor!r}")
        if self.max_change is not None and not self.max_change > 0:
            raise SearchError(f"regression settings: field 'max_change': must be positive, got {self.max_change!r}")

    @classmethod
    def from_fields(cls, fields: dict) -> "RegressionSettings":
        """Settings from plain values (JSON); unknown fields refused."""
        if not isinstance(fields, dict):
            raise SearchError("regression settings: expected a JSON object of fields")
        unknown = set(fields) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise SearchError(f"regression settings: unknown field(s) {', '.join(sorted(unknown))}")
        return cls(**fields)

    def due(self, sensed_steps: int) -> bool:
        """Whether a regression runs once ``sensed_steps`` motion steps have been sensed."""
        return sensed_steps >= self.first_step and (sensed_steps - self.first_step) % self.every == 0


@dataclass(frozen=True)
class RegressionResult:
    slow_state: np.ndarray  # (slow,) the Cs(0) now in force
    loss_before: float
    loss_after: float
    evaluations: int


def error_dimensions(model: TrainedModel, with_motor: bool) -> tuple[int, ...]:
    """The IO indices the regression's error compares: Eq. 8's sensors, and the motor values if asked."""
    indices = set(model.config.model.sensor_indices)
    if with_motor:
        indices.update(i for block in model.config.model.io_layout if block.name == "motor"
                       for i in range(block.start, block.stop))
    return tuple(sorted(indices))


def regress_latent(model: TrainedModel, history: np.ndarray | torch.Tensor, slow_state: np.ndarray,
                   feedback_rate: float, settings: RegressionSettings = RegressionSettings()) -> RegressionResult:
    """One regression: the Cs(0) near ``slow_state`` that best predicts ``history``.

    ``history`` (L, io): the IO inputs the network has taken, in order (the stirring rows, then the
    live rows of the motion); prediction t is compared with row t + 1, as in training.
    """
    rows = torch.as_tensor(history, dtype=torch.float32, device=model.device)
    if rows.ndim != 2 or rows.shape[1] != model.config.model.io_size or rows.shape[0] < 2:
        raise SearchError(f"history: expected (steps >= 2, {model.config.model.io_size}), got {tuple(rows.shape)}")
    dimensions = error_dimensions(model, settings.with_motor)
    step_weights = None
    if settings.window is not None and settings.window < rows.shape[0] - 1:
        step_weights = torch.zeros(1, rows.shape[0], dtype=torch.float32, device=model.device)
        step_weights[0, rows.shape[0] - settings.window:] = 1.0
    start = torch.as_tensor(np.asarray(slow_state, dtype=np.float32)[None], device=model.device)
    candidate = start.clone().requires_grad_(True)

    def loss() -> torch.Tensor:  # Eq. 8 at the given rate: weights frozen, only ``dimensions`` compared
        return model.mtrnn.perception_losses(candidate, rows, dimensions, feedback_rate,
                                             step_weights=step_weights)[0]

    with torch.no_grad():
        before = float(loss())
    evaluations = 0
    lbfgs = torch.optim.LBFGS([candidate], lr=1.0, max_iter=settings.iterations, max_eval=settings.iterations,
                              history_size=10, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        nonlocal evaluations
        lbfgs.zero_grad()
        value = loss()
        value.backward()
        evaluations += 1
        return value

    lbfgs.step(closure)
    with torch.no_grad():
        found = candidate.detach()
        if settings.max_change is not None:
            step = found - start
            length = float(step.norm())
            if length > settings.max_change:
                found = start + step * (settings.max_change / length)
        candidate.copy_(found)
        after = float(loss())
    if not after < before:  # never trade the code in force for a worse one
        return RegressionResult(np.asarray(slow_state, dtype=np.float32).copy(), before, before, evaluations)
    return RegressionResult(found[0].cpu().numpy().copy(), before, after, evaluations)
