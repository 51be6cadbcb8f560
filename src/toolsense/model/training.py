"""Training: the CAE on (subsampled) frames, then the MTRNN by BPTT with per-sequence Cs(0).

`train_model` runs both stages and writes the model directory (see `checkpoint`). Each stage
saves a resumable state to ``OUT/training_state/`` every ``checkpoint_every_s`` seconds and at
its end (weights, optimiser state, epoch, loss curve; written atomically); calling
`train_model` again with the same data and configuration continues from there and gives the
same result as an uninterrupted run on the same device. Randomness comes only from generators
seeded by ``train.seed``: initial weights and the CAE's per-epoch frame order.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from ..errors import ToolsenseError
from .cae import CAE, encode_frames, images_to_tensor, reconstruction_loss
from .checkpoint import (MODEL_JSON, ModelFormatError, atomic_save_tensors,
                                        load_model, read_tensors, save_model)
from .config import ModelConfig, MTRNNConfig, RunConfig, TrainConfig
from .mtrnn import MTRNN
from .normalize import IONormalizer
from .sequences import SequenceArrays, SequenceFormatError
from .trained import (ContinuedFrom, TrainedModel, TrainingCurves, io_matrix,

                                     latent_codes_for, resolve_device)

STATE_DIR = "training_state"
STATE_FORMAT = "toolsense-training-state"
STATE_VERSION = 1


@dataclass(frozen=True)
class ProgressEvent:
    """Sent after each epoch of a stage (``cae``, ``encode``, ``mtrnn``); loss per data value."""

    stage: str
    completed: int
    total: int
    loss: float | None = None
    note: str | None = None  # a line to print once (stage "threads": the CPU threads a stage chose)


ProgressCallback = Callable[[ProgressEvent], None]


class TrainingStateError(ToolsenseError, ValueError):
    """A saved training state belongs to other data or another configuration."""


def train_model(sequences: Sequence[SequenceArrays], config: RunConfig, out_dir: Path | str,
                progress: ProgressCallback | None = None,
                start_from: TrainedModel | None = None) -> TrainedModel:
    """Train CAE and MTRNN on ``sequences``, write the model to ``out_dir``, and return it.

    All sequences must have the same length (the paper: 434 steps). Resumes from
    ``out_dir/training_state`` when present; returns the finished model directly when
    ``out_dir`` already holds one trained on the same data with the same configuration.
    ``start_from``: a finished model of the same architecture on the same data to continue
    training (e.g. at a lower learning rate): its CAE is kept as it is, and its MTRNN weights and
    Cs(0) table are where ``config.train.mtrnn_epochs`` more epochs start; the new model's
    curves hold those epochs only.
    """
    _check_sequences(sequences, config)
    out_dir = Path(out_dir)
    fingerprint = data_fingerprint(sequences)
    continued_from = None
    if start_from is not None:
        _check_start(start_from, config, fingerprint)
        continued_from = ContinuedFrom(start_from.source, _start_digest(start_from))
    state_dir = out_dir / STATE_DIR
    state_dir.mkdir(parents=True, exist_ok=True)
    device = resolve_device(config.train.device)
    report = progress or (lambda event: None)

    if (out_dir / MODEL_JSON).is_file():
        finished = load_model(out_dir, device=device)
        if finished.config == config and finished.data_fingerprint == fingerprint:
            return finished
        raise TrainingStateError(f"{out_dir / MODEL_JSON}: holds a model trained on other data "
                                 "or with another configuration; choose another output folder")

    cae = None
    cae_curve = _Curve()
    features: list[np.ndarray | None] = [None] * len(sequences)
    if config.model.modalities.image:
        if start_from is not None:
            cae = start_from.cae.to(device).eval()
        else:
            cae, cae_curve = _train_cae(sequences, config, device, state_dir / "cae.safetensors",
                                        fingerprint, report)
        features = _encode_sequences(cae, sequences, report)

    normalizer = IONormalizer.fit(config.model.io_layout, [s.blocks() for s in sequences], config.model.scaled_bound)
    targets = torch.as_tensor(np.stack([io_matrix(config.model, normalizer, sequence, feats)
                                        for sequence, feats in zip(sequences, features)]),
                              device=device)
    fed = None  # the inputs, where some sequence was fed other values than it is asked for
    if any(sequence.motor_input is not None for sequence in sequences):
        fed = torch.as_tensor(np.stack([io_matrix(config.model, normalizer, sequence.fed(), feats)
                                        for sequence, feats in zip(sequences, features)]), device=device)
    mtrnn, slow_table, mtrnn_curve = _train_mtrnn(targets, focus_step_weights(sequences, config.train),
                                                  config, device, state_dir / "mtrnn.safetensors",
                                                  fingerprint, report, start_from, continued_from, fed)
    model = TrainedModel(
        config=config, cae=cae, mtrnn=mtrnn, normalizer=normalizer,
        latent_codes=latent_codes_for(sequences, slow_table), data_fingerprint=fingerprint,
        continued_from=continued_from,
        curves=TrainingCurves(cae_loss=tuple(cae_curve.loss),
                              cae_loss_per_value=tuple(cae_curve.per_value),
                              mtrnn_loss=tuple(mtrnn_curve.loss),
                              mtrnn_loss_per_value=tuple(mtrnn_curve.per_value)))
    save_model(model, out_dir)
    return model


def _check_start(start_from: TrainedModel, config: RunConfig, fingerprint: str) -> None:
    where = f"{Path(start_from.source) / MODEL_JSON}" if start_from.source else "start model"
    if start_from.data_fingerprint != fingerprint:
        raise TrainingStateError(f"{where}: field 'training_data.fingerprint': it was trained on other data")
    if _without_feedback_rates(start_from.config.model) != _without_feedback_rates(config.model):
        raise TrainingStateError(f"{where}: field 'config.model': its architecture, modalities or "
                                 "motor source differ from this run's")


def _without_feedback_rates(model: ModelConfig) -> ModelConfig:
    """The model configuration less Eq. 4's feedback rates, which a continued training may change:
    they say how the network is run, not what it is."""
    defaults = MTRNNConfig()
    return replace(model, mtrnn=replace(model.mtrnn, feedback_rate_train=defaults.feedback_rate_train,
                                        feedback_rate_perception=defaults.feedback_rate_perception,
                                        feedback_rate_generation=defaults.feedback_rate_generation))


def _start_digest(start_from: TrainedModel) -> str:
    """Ties a continued model, and its resumable state, to the model it continues."""
    digest = hashlib.blake2b(digest_size=16)
    for tensor in (start_from.mtrnn.weight, start_from.mtrnn.bias, start_from.initial_slow_states()):
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


def data_fingerprint(sequences: Sequence[SequenceArrays]) -> str:
    """A hash of every array and label, to tie a model and its training states to their data."""
    digest = hashlib.blake2b(digest_size=16)
    for sequence in sequences:
        digest.update(json.dumps([sequence.name, sequence.ingredient, float(sequence.amount),
                                  list(sequence.image.shape)]).encode())
        for array in (sequence.image, sequence.joints, sequence.grip, sequence.force,
                      sequence.tactile):
            digest.update(np.ascontiguousarray(array).data)
        if sequence.motor_input is not None:
            digest.update(b"motor_input")
            digest.update(np.ascontiguousarray(sequence.motor_input).data)
    return digest.hexdigest()


@contextlib.contextmanager
def rich_progress() -> Iterator[ProgressCallback]:
    """A `ProgressCallback` that draws one rich progress bar per stage, for the CLI."""
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                               TimeElapsedColumn, TimeRemainingColumn)

    with Progress(TextColumn("{task.description:<6}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[loss]}"), TimeElapsedColumn(), TimeRemainingColumn()
                  ) as bars:
        tasks: dict[str, int] = {}

        def callback(event: ProgressEvent) -> None:
            if event.note is not None:
                bars.console.print(event.note)
                return
            if event.stage not in tasks:
                tasks[event.stage] = bars.add_task(event.stage, total=event.total, loss="")
            loss = "" if event.loss is None else f"loss {event.loss:.3g}"
            bars.update(tasks[event.stage], completed=event.completed, loss=loss)

        yield callback


def _check_sequences(sequences: Sequence[SequenceArrays], config: RunConfig) -> None:
    if not sequences:
        raise SequenceFormatError("sequences: none given")
    for index, sequence in enumerate(sequences):
        sequence.validate(config.model.cae, f"sequence {index} ({sequence.name or 'unnamed'})")
    lengths = {sequence.length for sequence in sequences}
    if len(lengths) != 1:
        raise SequenceFormatError(f"sequences: all must have the same length, got lengths "
                                  f"{sorted(lengths)}")


@dataclass
class _Curve:
    """A stage's loss per epoch, summed (Eq. 1 / Eq. 5) and per data value."""

    loss: list[float] = field(default_factory=list)
    per_value: list[float] = field(default_factory=list)

    def append(self, loss: float, values: int) -> None:
        self.loss.append(loss)
        self.per_value.append(loss / values)

    def tensors(self) -> dict[str, Tensor]:
        return {"curve.loss": torch.tensor(self.loss, dtype=torch.float64),
                "curve.per_value": torch.tensor(self.per_value, dtype=torch.float64)}

    @classmethod
    def from_tensors(cls, tensors: dict[str, Tensor]) -> _Curve:
        return cls(loss=tensors["curve.loss"].tolist(),
                   per_value=tensors["curve.per_value"].tolist())


def _seed(config: RunConfig, *purpose: int) -> int:
    """A seed for one purpose (stage, epoch), derived from ``train.seed`` only."""
    return int(np.random.SeedSequence([config.train.seed, *purpose]).generate_state(1)[0])


def _optimizer(name: str, parameters: list[Tensor], learning_rate: float,
               momentum: float = 0.0) -> torch.optim.Optimizer:
    if name == "adam":
        return torch.optim.Adam(parameters, lr=learning_rate)
    return torch.optim.SGD(parameters, lr=learning_rate, momentum=momentum)


class _StageState:
    """A stage's resumable state file: module tensors, optimiser state, epoch and curve."""

    def __init__(self, path: Path, stage: str, config: RunConfig, fingerprint: str,
                 start: str | None = None):
        self.path = path
        self.stage = stage
        self.identity = {"format": STATE_FORMAT, "version": STATE_VERSION, "stage": stage,
                         "config": config.to_dict(), "fingerprint": fingerprint,
                         "start": start}  # states written before "start" existed read as None: from scratch
        self.last_save = time.monotonic()
        self.interval = config.train.checkpoint_every_s

    def load(self, optimizer: torch.optim.Optimizer) -> tuple[int, dict[str, Tensor], _Curve]:
        """(completed epochs, module tensors, curve); (0, {}, empty) when there is no state."""
        if not self.path.is_file():
            return 0, {}, _Curve()
        try:
            tensors, metadata = read_tensors(self.path)
        except ModelFormatError as error:
            raise TrainingStateError(f"{error}; delete it to start this stage afresh") from None
        info = json.loads(metadata.get("state", "{}"))
        saved = {key: info.get(key) for key in self.identity}
        if saved != self.identity:
            differing = next(key for key in self.identity if saved[key] != self.identity[key])
            raise TrainingStateError(f"{self.path}: field '{differing}' differs from this run (other "
                                     "data or configuration); use another output folder or "
                                     "delete the file")
        state = {int(index): {name[len(f"optimizer.{index}."):]: value
                              for name, value in tensors.items()
                              if name.startswith(f"optimizer.{index}.")}
                 for index in info["optimizer_indices"]}
        optimizer.load_state_dict({"state": state, "param_groups": info["param_groups"]})
        modules = {name: value for name, value in tensors.items()
                   if not name.startswith(("optimizer.", "curve."))}
        return int(info["epoch"]), modules, _Curve.from_tensors(tensors)

    def save_if_due(self, epoch: int, final: bool, modules: dict[str, Tensor],
                    optimizer: torch.optim.Optimizer, curve: _Curve) -> None:
        if not final and time.monotonic() - self.last_save < self.interval:
            return
        optimizer_state = optimizer.state_dict()
        tensors = dict(modules)
        for index, values in optimizer_state["state"].items():
            tensors.update({f"optimizer.{index}.{name}": value for name, value in values.items()
                            if isinstance(value, Tensor)})
        tensors.update(curve.tensors())
        info = dict(self.identity, epoch=epoch, param_groups=optimizer_state["param_groups"],
                    optimizer_indices=sorted(optimizer_state["state"]))
        atomic_save_tensors(self.path, tensors, {"state": json.dumps(info)})
        self.last_save = time.monotonic()


def _train_cae(sequences: Sequence[SequenceArrays], config: RunConfig, device: torch.device,
               state_path: Path, fingerprint: str, report: ProgressCallback
               ) -> tuple[CAE, _Curve]:
    """Eq. 1 by mini-batch descent on every ``cae_frame_stride``-th frame of every sequence."""
    train = config.train
    cae = CAE(config.model.cae, generator=torch.Generator().manual_seed(_seed(config, 1)))
    cae = cae.to(device)
    low_precision = train.cae_precision == "bfloat16"
    if low_precision:  # the frames arrive channels-last (images_to_tensor): the weights follow them
        cae = cae.to(memory_format=torch.channels_last)
    optimizer = _optimizer(train.cae_optimizer, list(cae.parameters()), train.cae_learning_rate,
                           train.cae_momentum)
    state = _StageState(state_path, "cae", config, fingerprint)
    start, saved, curve = state.load(optimizer)
    if saved:
        cae.load_state_dict(saved)
    frames = torch.as_tensor(np.concatenate([s.image[::train.cae_frame_stride]
                                             for s in sequences])).to(device)
    values_per_epoch = frames.numel()
    for epoch in range(start, train.cae_epochs):
        order = torch.randperm(len(frames), generator=torch.Generator().manual_seed(
            _seed(config, 1, epoch))).to(device)
        total = torch.zeros((), dtype=torch.float64, device=device)
        cae.train()
        for first in range(0, len(frames), train.cae_batch_size):
            batch = images_to_tensor(frames[order[first:first + train.cae_batch_size]],
                                     config.model.cae, device)
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=low_precision):
                reconstruction = cae(batch)
            loss = reconstruction_loss(reconstruction.float(), batch)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            total += loss.detach()
        curve.append(float(total), values_per_epoch)
        state.save_if_due(epoch + 1, epoch + 1 == train.cae_epochs, cae.state_dict(), optimizer,
                          curve)
        report(ProgressEvent("cae", epoch + 1, train.cae_epochs, curve.per_value[-1]))
    return cae.eval(), curve


def _encode_sequences(cae: CAE, sequences: Sequence[SequenceArrays],
                      report: ProgressCallback) -> list[np.ndarray | None]:
    features: list[np.ndarray | None] = []
    for index, sequence in enumerate(sequences):
        features.append(encode_frames(cae.encoder, sequence.image))
        report(ProgressEvent("encode", index + 1, len(sequences)))
    return features


def annealed_learning_rate(train: TrainConfig, epoch: int) -> float:
    """The MTRNN's learning rate at ``epoch`` (0-based): constant, or a half cosine to the final rate."""
    if train.mtrnn_final_learning_rate is None or train.mtrnn_epochs == 1:
        return train.mtrnn_learning_rate
    progress = epoch / (train.mtrnn_epochs - 1)
    final = train.mtrnn_final_learning_rate
    return final + 0.5 * (train.mtrnn_learning_rate - final) * (1.0 + math.cos(math.pi * progress))


def motor_loss_weights(config: ModelConfig, motor_weight: float) -> Tensor:
    """Per-IO-dimension weights of Eq. 5's squared error: ``motor_weight`` on motor and grip, 1 on
    the sensor dimensions (those of Eq. 8)."""
    weights = torch.full((config.io_size,), float(motor_weight))
    weights[list(config.sensor_indices)] = 1.0
    return weights


def input_noise_scale(config: ModelConfig, train: TrainConfig) -> Tensor:
    """(io,) standard deviation of the training input noise per IO dimension: ``mtrnn_input_noise``
    on the blocks of ``mtrnn_input_noise_blocks`` that the model has, 0 elsewhere."""
    scale = torch.zeros(config.io_size)
    for block in config.io_layout:
        if block.name in train.mtrnn_input_noise_blocks:
            scale[block.start:block.stop] = train.mtrnn_input_noise
    return scale


def noisy_inputs(clean: Tensor, noise_scale: Tensor, seed: int) -> Tensor | None:
    """The IO data fed to the network in one epoch: ``clean`` (the targets, or what a recovery
    demonstration was fed) plus Gaussian noise of ``noise_scale`` (io,) per dimension, drawn from
    ``seed`` alone (so a resumed run matches); None when there is no noise (``clean`` is fed)."""
    if not bool((noise_scale > 0).any()):
        return None
    generator = torch.Generator().manual_seed(seed)
    noise = torch.randn(clean.shape, generator=generator, dtype=clean.dtype)
    return clean + noise.to(clean.device) * noise_scale.to(dtype=clean.dtype)


def focus_step_weights(sequences: Sequence[SequenceArrays], train: TrainConfig) -> Tensor | None:
    """(B, L) weights of Eq. 5's errors by step: ``mtrnn_focus_weight`` at each sequence's focus
    steps, 1 elsewhere; None when the weight is 1 (every step alike, as published)."""
    if train.mtrnn_focus_weight == 1.0:
        return None
    unmarked = [s.name or str(i) for i, s in enumerate(sequences) if s.focus is None or not s.focus.any()]
    if unmarked:
        raise SequenceFormatError(f"sequence {unmarked[0]}.focus: train.mtrnn_focus_weight is "
                                  f"{train.mtrnn_focus_weight:g} but no step is marked as focus")
    focus = torch.as_tensor(np.stack([s.focus for s in sequences]))
    return 1.0 + (train.mtrnn_focus_weight - 1.0) * focus.to(torch.float32)


def _train_mtrnn(targets: Tensor, step_weights: Tensor | None, config: RunConfig, device: torch.device,
                 state_path: Path, fingerprint: str, report: ProgressCallback,
                 start_from: TrainedModel | None = None,
                 continued_from: ContinuedFrom | None = None,
                 fed: Tensor | None = None) -> tuple[MTRNN, Tensor, _Curve]:
    """Eq. 5 over all whole sequences at once, one update of weights and Cs(0) per epoch.

    ``fed`` (B, L, io): what the network is fed where it is not ``targets`` (recovery demonstrations).
    """
    train, mtrnn_config = config.train, config.model.mtrnn
    mtrnn = MTRNN(config.model.io_size, mtrnn_config,
                  generator=torch.Generator().manual_seed(_seed(config, 2)), device=device)
    slow_table = torch.zeros(len(targets), mtrnn_config.slow_size, device=device,
                             requires_grad=True)  # Cs(0) starts at 0 (Sec. IV-B)
    if start_from is not None:
        with torch.no_grad():
            mtrnn.weight.copy_(start_from.mtrnn.weight)
            mtrnn.bias.copy_(start_from.mtrnn.bias)
            slow_table.copy_(start_from.initial_slow_states())
    optimizer = _optimizer(train.mtrnn_optimizer, [mtrnn.weight, mtrnn.bias, slow_table],
                           train.mtrnn_learning_rate)
    start_digest = None if continued_from is None else continued_from.mtrnn_digest  # None: from scratch
    state = _StageState(state_path, "mtrnn", config, fingerprint, start_digest)
    start, saved, curve = state.load(optimizer)
    if saved:
        with torch.no_grad():
            mtrnn.weight.copy_(saved["mtrnn.weight"])
            mtrnn.bias.copy_(saved["mtrnn.bias"])
            slow_table.copy_(saved["latent.initial_slow_states"])
    values_per_epoch = targets.shape[0] * (targets.shape[1] - 1) * targets.shape[2]
    io_weights = motor_loss_weights(config.model, train.mtrnn_motor_weight).to(device)
    if step_weights is not None:
        step_weights = step_weights.to(device=device, dtype=targets.dtype)
    noise_scale = input_noise_scale(config.model, train).to(device)

    def gradient() -> None:  # one epoch's loss and gradient without the update: what the choice times
        mtrnn.sequence_losses(slow_table, targets, mtrnn_config.feedback_rate_train, io_weights, step_weights,
                              fed).sum().backward()

    with _fastest_threads(gradient, device, report, "mtrnn", start, train.mtrnn_epochs):
        _mtrnn_epochs(mtrnn, slow_table, optimizer, state, curve, targets, fed, step_weights, io_weights,
                      noise_scale, values_per_epoch, start, config, report)
    return mtrnn, slow_table.detach(), curve


def _mtrnn_epochs(mtrnn: MTRNN, slow_table: Tensor, optimizer: torch.optim.Optimizer, state: _StageState,
                  curve: _Curve, targets: Tensor, fed: Tensor | None, step_weights: Tensor | None,
                  io_weights: Tensor, noise_scale: Tensor, values_per_epoch: int, start: int, config: RunConfig,
                  report: ProgressCallback) -> None:
    train, mtrnn_config = config.train, config.model.mtrnn
    for epoch in range(start, train.mtrnn_epochs):
        for group in optimizer.param_groups:  # a function of the epoch alone, so a resumed run matches
            group["lr"] = annealed_learning_rate(train, epoch)
        optimizer.zero_grad(set_to_none=True)
        noisy = noisy_inputs(targets if fed is None else fed, noise_scale, _seed(config, 3, epoch))
        inputs = fed if noisy is None else noisy  # None: the targets themselves are fed
        loss = mtrnn.sequence_losses(slow_table, targets, mtrnn_config.feedback_rate_train, io_weights,
                                     step_weights, inputs).sum()
        loss.backward()
        if train.mtrnn_gradient_clip > 0:
            torch.nn.utils.clip_grad_norm_([mtrnn.weight, mtrnn.bias, slow_table],
                                           train.mtrnn_gradient_clip * values_per_epoch)
        optimizer.step()
        curve.append(float(loss.detach()), values_per_epoch)
        modules = {"mtrnn.weight": mtrnn.weight, "mtrnn.bias": mtrnn.bias,
                   "latent.initial_slow_states": slow_table}
        state.save_if_due(epoch + 1, epoch + 1 == train.mtrnn_epochs, modules, optimizer, curve)
        report(ProgressEvent("mtrnn", epoch + 1, train.mtrnn_epochs, curve.per_value[-1]))


@contextlib.contextmanager
def _fastest_threads(gradient: Callable[[], None], device: torch.device, report: ProgressCallback, stage: str,
                     completed: int, total: int) -> Iterator[None]:
    """Run the stage at the CPU thread count (1 or all torch may use) that computes ``gradient``
    fastest now, and say which: with another process on the second core one thread can be many
    times faster than two, and which is faster alone depends on the machine. The count does not
    change the result: the recurrence's products split over rows, not over the sums
    (tests/model/test_training.py checks the gradients bit for bit)."""
    threads = torch.get_num_threads()
    if device.type != "cpu" or threads == 1 or completed >= total:
        yield
        return
    seconds: dict[int, float] = {1: math.inf, threads: math.inf}
    for _ in range(2):  # alternating rounds, the minimum of each: the machine's load drifts
        for count in seconds:
            torch.set_num_threads(count)
            tick = time.perf_counter()
            gradient()
            seconds[count] = min(seconds[count], time.perf_counter() - tick)
    chosen = min(seconds, key=seconds.__getitem__)
    other = next(count for count in seconds if count != chosen)
    report(ProgressEvent("threads", completed, total, None, note=(
        f"{stage}: {chosen} CPU thread{'s' if chosen > 1 else ''} ({1000 * seconds[chosen]:.0f} ms per "
        f"gradient, against {1000 * seconds[other]:.0f} at {other})")))
    torch.set_num_threads(chosen)
    try:
        yield
    finally:
        torch.set_num_threads(threads)
