"""Active perception: search the initial slow-context state Cs(0) that explains what was sensed.

Eq. 8 of the paper: with the weights frozen and the network run fully closed-loop (feedback rate
1.0), minimise the prediction error of the sensor dimensions (image features, tactile, force)
over the active perception steps with respect to Cs(0) alone. Two modes:

- ``paper``: plain gradient descent from Cs(0) = 0 for a fixed number of iterations (10,000 in the
  paper), by the paper's Eq. 7 with its learning rate eta = 0.0001 (``paper_learning_rate``, a
  setting; the paper states eta with Eq. 6 and explores Cs(0) "by Eq. 7");
- ``fast``: score every training sequence's learned Cs(0) in one batched forward pass, refine
  the best few together — with L-BFGS (strong-Wolfe line search; ``fast_optimizer``) until the
  loss changes by less than ``fast_tolerance`` of itself, or with Adam until the best loss stops
  improving for ``fast_patience`` iterations. Ten numbers and a smooth loss suit a quasi-Newton
  method: on two training episodes' stirring L-BFGS settled in 0.38 s where Adam took 1.3 s
  (``benchmarks/perception_speed.py``);
- ``nearest``: no refinement, Cs(0) = the learned code that explains the observations best (the
  ``fast`` search's first candidate as it is): a demonstrated motion, played as it was learned,
  where a refined code between the learned ones plays a blend of them;
- ``random``: no search either, Cs(0) = the learned Cs(0) of one training sequence drawn uniformly
  by the caller's generator — the baseline *without* active perception that still plays a real
  demonstrated motion, so it takes the right tool about as often as chance;
- ``mean``: Cs(0) = the mean of the training latents: a point between the learned codes that may
  stand for no demonstrated motion at all (what an averaged latent does, not a chance baseline).

Eq. 8 sums the squared error over every sensor dimension, so a modality weighs by its number of
dimensions: with 15 image features, 4 tactile and 6 force values the camera has 15 of the 25, and
an ingredient that looks like a trained one can be taken for it even when it feels different. ``sensor_balance = "per_modality"`` (ours, a setting; ``"sum"`` is the paper's)
divides each modality's error by its number of dimensions, so each present modality weighs the
same; the weights are scaled to sum to the number of sensor dimensions, keeping the loss's scale.

Both return the Cs(0) found, the loss curve, and the loss of every training latent (how familiar
the ingredient looks: a low minimum means it resembles a trained one).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from ..errors import ToolsenseError
from ..model.trained import TrainedModel

MODES = ("paper", "fast", "nearest", "random", "mean")
FAST_OPTIMIZERS = ("lbfgs", "adam")
FAST_STARTS = ("learned", "zero", "random")
SENSOR_BALANCES = ("sum", "per_modality")


class SearchError(ToolsenseError, ValueError):
    """Invalid search settings or observations."""


@dataclass(frozen=True)
class SearchSettings:
    mode: str = "fast"
    paper_iterations: int = 10_000
    # Eq. 7's eta. At 1e-3 (the default before) the first step from 0, against a gradient 600-1700
    # long there on the keypoint model, leapt past every learned code and the descent stalled at 4-8
    # times fast's loss; at 1e-4 it reaches fast's loss (benchmarks/latent_landscape.py, docs/closed_loop.md)
    paper_learning_rate: float = 1e-4
    fast_candidates: int = 4
    # where ``fast`` starts: "learned", the best-explaining training codes (a nearest-training prior);
    # "zero", Cs(0) = 0 as the paper's search; "random", ``random_starts`` points drawn uniformly in
    # the box the learned codes span, refined together in one batch (the caller's generator draws)
    fast_start: str = "learned"
    random_starts: int = 16
    fast_optimizer: str = "lbfgs"
    fast_learning_rate: float = 0.05  # Adam's step (L-BFGS takes its own along its line search)
    fast_max_iterations: int = 400  # loss evaluations at most (either optimiser)
    fast_patience: int = 25  # Adam: stop after this many iterations without a relative gain ...
    fast_tolerance: float = 1e-4  # ... larger than this; L-BFGS: stop on a loss change below this share
    sensor_balance: str = "sum"  # how the modalities weigh in Eq. 8 (see the module's docstring)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise SearchError(f"search settings: field 'mode': expected one of {MODES}, got {self.mode!r}")
        if self.fast_optimizer not in FAST_OPTIMIZERS:
            raise SearchError(f"search settings: field 'fast_optimizer': expected one of {FAST_OPTIMIZERS}, "
                              f"got {self.fast_optimizer!r}")
        if self.fast_start not in FAST_STARTS:
            raise SearchError(f"search settings: field 'fast_start': expected one of {FAST_STARTS}, "
                              f"got {self.fast_start!r}")
        if self.sensor_balance not in SENSOR_BALANCES:
            raise SearchError(f"search settings: field 'sensor_balance': expected one of {SENSOR_BALANCES}, "
                              f"got {self.sensor_balance!r}")
        for name in ("paper_iterations", "fast_candidates", "random_starts", "fast_max_iterations", "fast_patience"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise SearchError(f"search settings: field {name!r}: expected a positive integer, got {value!r}")
        for name in ("paper_learning_rate", "fast_learning_rate", "fast_tolerance"):
            if not getattr(self, name) > 0:
                raise SearchError(f"search settings: field {name!r}: must be positive")


@dataclass
class SearchResult:
    slow_state: np.ndarray  # (slow,) the Cs(0) found
    loss: float
    loss_curve: list[float]
    training_losses: np.ndarray  # (num_training_sequences,) Eq. 8 loss of each learned Cs(0)
    iterations: int
    seconds: float
    mode: str
    trajectory: list[np.ndarray] = field(default_factory=list)  # Cs(0) every few iterations (Fig. 7)
    drawn_training: int | None = None  # ``random``: the training sequence whose Cs(0) was drawn

    @property
    def nearest_training(self) -> int:
        """Index of the training sequence whose learned Cs(0) explains the observations best."""
        return int(np.argmin(self.training_losses))


def _fast_starts(table: torch.Tensor, training_losses: np.ndarray, settings: SearchSettings,
                 rng: np.random.Generator | None) -> torch.Tensor:
    """The ``fast`` search's starting points, (candidates, slow), by ``settings.fast_start``."""
    if settings.fast_start == "learned":
        best = np.argsort(training_losses)[: settings.fast_candidates]
        return table[torch.as_tensor(best, device=table.device)].detach().clone()
    if settings.fast_start == "zero":
        return torch.zeros(1, table.shape[1], dtype=table.dtype, device=table.device)
    if rng is None:
        raise SearchError("search settings: fast_start 'random' needs a generator (rng) to draw with")
    low, high = (table.min(dim=0).values.detach().cpu().numpy(), table.max(dim=0).values.detach().cpu().numpy())
    points = rng.uniform(low, high, size=(settings.random_starts, table.shape[1]))
    return torch.as_tensor(points, dtype=table.dtype, device=table.device)


def sensor_weights(model: TrainedModel, balance: str) -> tuple[float, ...] | None:
    """Weights of ``model.config.model.sensor_indices`` in Eq. 8 (None: 1 each, the paper's sum)."""
    if balance == "sum":
        return None
    blocks = model.config.model.sensor_blocks
    total = sum(block.stop - block.start for block in blocks)
    by_index = {i: total / (len(blocks) * (block.stop - block.start)) for block in blocks
                for i in range(block.start, block.stop)}
    return tuple(by_index[i] for i in model.config.model.sensor_indices)


def search_latent(model: TrainedModel, observations: np.ndarray, settings: SearchSettings = SearchSettings(),
                  record_every: int = 50, rng: np.random.Generator | None = None) -> SearchResult:
    """Eq. 8 search over ``observations``: the IO matrix of the perception part, T(0) .. T(t_ap).

    ``rng`` draws the training sequence of the ``random`` baseline and the starting points of a
    ``fast`` search from random starts (required there, unused otherwise).
    """
    observed = np.asarray(observations, dtype=np.float32)
    io_size = model.config.model.io_size
    if observed.ndim != 2 or observed.shape[1] != io_size or observed.shape[0] < 2:
        raise SearchError(f"observations: expected (steps >= 2, {io_size}), got {observed.shape}")
    if not np.all(np.isfinite(observed)):
        raise SearchError("observations: contain NaN or inf")
    start = time.perf_counter()
    target = torch.as_tensor(observed, device=model.device)
    weights = sensor_weights(model, settings.sensor_balance)
    table = model.initial_slow_states()
    with torch.no_grad():
        training_losses = model.perception_losses(table, target, weights).cpu().numpy()
    slow = table.shape[1]
    if settings.mode in ("mean", "random", "nearest"):
        drawn = None
        if settings.mode == "nearest":
            best = int(np.argmin(training_losses))
            chosen = table[best:best + 1]
        elif settings.mode == "random":
            if rng is None:
                raise SearchError("search settings: mode 'random' needs a generator (rng) to draw with")
            drawn = int(rng.integers(table.shape[0]))
            chosen = table[drawn:drawn + 1]
        else:
            chosen = table.mean(dim=0, keepdim=True)
        with torch.no_grad():
            loss = float(model.perception_losses(chosen, target, weights)[0])
        return SearchResult(chosen[0].detach().cpu().numpy().copy(), loss, [loss], training_losses, 0,
                            time.perf_counter() - start, settings.mode, drawn_training=drawn)
    if settings.mode == "paper":
        candidates = torch.zeros(1, slow, device=model.device, requires_grad=True)
        iterations, patience = settings.paper_iterations, None
    else:
        candidates = _fast_starts(table, training_losses, settings, rng).requires_grad_(True)
        iterations, patience = settings.fast_max_iterations, settings.fast_patience
    curve: list[float] = []
    trajectory: list[np.ndarray] = []
    best_loss, best_state = np.inf, candidates[0].detach().cpu().numpy().copy()

    def track(losses: torch.Tensor) -> float:
        """Record one evaluation of the candidates' losses; returns the best of them."""
        nonlocal best_loss, best_state
        index = int(torch.argmin(losses))
        value = float(losses[index].detach())
        if value < best_loss:
            best_loss, best_state = value, candidates[index].detach().cpu().numpy().copy()
        if len(curve) % record_every == 0:
            trajectory.append(candidates[index].detach().cpu().numpy().copy())
        curve.append(value)
        return value

    if settings.mode == "fast" and settings.fast_optimizer == "lbfgs":
        if settings.fast_start == "learned":  # the scores already computed, as the tolerance has always used
            start_total = float(np.sort(training_losses)[: settings.fast_candidates].sum())
        else:
            with torch.no_grad():
                start_total = float(model.perception_losses(candidates, target, weights).sum())
        lbfgs = torch.optim.LBFGS([candidates], lr=1.0, max_iter=iterations, max_eval=iterations,
                                  tolerance_change=settings.fast_tolerance * start_total, history_size=10,
                                  line_search_fn="strong_wolfe")

        def closure() -> torch.Tensor:
            lbfgs.zero_grad()
            losses = model.perception_losses(candidates, target, weights)
            track(losses)
            total = losses.sum()
            total.backward()
            return total

        lbfgs.step(closure)
        # Far from any code (zero or random starts) the gradient is steep, the line search's first
        # steps tiny, and L-BFGS stops on its step test, which shares the loss-scaled tolerance, a
        # few evaluations in while the loss still falls fast: go on from there, with its history,
        # until a run gains less than ``fast_tolerance`` of the loss or the evaluations run out.
        while settings.fast_start != "learned" and len(curve) < iterations:
            before = best_loss
            lbfgs.param_groups[0]["max_iter"] = lbfgs.param_groups[0]["max_eval"] = iterations - len(curve)
            lbfgs.step(closure)
            if best_loss >= before * (1 - settings.fast_tolerance):
                break
    else:
        optimizer = (torch.optim.SGD([candidates], lr=settings.paper_learning_rate) if settings.mode == "paper"
                     else torch.optim.Adam([candidates], lr=settings.fast_learning_rate))
        since_gain = 0
        for _ in range(iterations):
            optimizer.zero_grad()
            losses = model.perception_losses(candidates, target, weights)
            previous_best = best_loss
            value = track(losses)
            since_gain = 0 if value < previous_best * (1 - settings.fast_tolerance) else since_gain + 1
            if patience is not None and since_gain >= patience:
                break
            losses.sum().backward()
            optimizer.step()
    # one loss evaluation per entry of the curve, whichever optimiser made them
    return SearchResult(best_state, best_loss, curve, training_losses, len(curve), time.perf_counter() - start,
                        settings.mode, trajectory)
