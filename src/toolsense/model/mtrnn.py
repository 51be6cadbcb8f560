"""Multiple-timescale RNN (Table II, Eqs. 2-8) with a hand-written BPTT.

Units are ordered IO, fast context (Cf), slow context (Cs) and are fully connected: every unit i
receives every input x_j(t) through one weight matrix ``W`` (N x N) and a bias ``b``.

Time convention. A sequence holds data T(0), ..., T(L-1). Step t (t = 0 .. L-2) takes the input
x(t) and produces y(t) = tanh(u(t)), whose IO part predicts T(t+1), so the loss of Eq. 5 is
E = sum_t sum_{i in IO} (y_i(t-1) - T_i(t))^2 over the L-1 predictions.

Initial state. Before step 0 the internal state is: IO 0, fast context 0, slow context
**Cs(0)**; that is, Cs(0) is the slow context's *internal* value u, and its output tanh(Cs(0))
is what the first step receives. The first IO input is the first datum T(0) in full, whatever
the feedback rate, because no prediction of it exists yet (the paper: in closed loop "the output
is predicted just by Cs(0) and x(0)").

The fast path (`sequence_losses`) is a ``torch.autograd.Function``: the forward pass stores the
outputs of every step, the backward pass runs the recurrence backwards once and forms the weight
gradient as one matrix product over all steps and sequences. `sequence_losses_eager` is the
plain step-by-step autograd version it is tested against.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from .config import MTRNNConfig


class MTRNN(nn.Module):
    """The recurrent network: weights, biases and per-unit time constants (no Cs(0) table).

    The learnable Cs(0) of each training sequence lives beside the network (see training), since
    during active perception Cs(0) is searched with the weights frozen (Eq. 8).
    """

    def __init__(self, io_size: int, config: MTRNNConfig, *, generator: torch.Generator | None,
                 dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu"):
        """Weights uniform in +-1/sqrt(N) drawn from ``generator``; ``None`` leaves them zero,
        for a network whose weights are loaded next. Biases start at zero."""
        super().__init__()
        self.io_size = io_size
        self.fast_size = config.fast_size
        self.slow_size = config.slow_size
        self.config = config
        size = self.unit_count
        bound = 1.0 / size ** 0.5
        weight = torch.zeros(size, size, dtype=dtype) if generator is None else (
            torch.rand(size, size, generator=generator, dtype=dtype) * (2 * bound) - bound)
        self.weight = nn.Parameter(weight.to(device))
        self.bias = nn.Parameter(torch.zeros(size, dtype=dtype, device=device))
        taus = torch.cat([torch.full((io_size,), config.io_tau, dtype=dtype),
                          torch.full((config.fast_size,), config.fast_tau, dtype=dtype),
                          torch.full((config.slow_size,), config.slow_tau, dtype=dtype)])
        self.register_buffer("time_constants", taus.to(device), persistent=False)
        self._scratch = _ScratchPool()

    @property
    def unit_count(self) -> int:
        return self.io_size + self.fast_size + self.slow_size

    @property
    def slow_slice(self) -> slice:
        return slice(self.io_size + self.fast_size, self.unit_count)

    def initial_state(self, initial_slow_state: Tensor) -> Tensor:
        """Internal state u before the first step: IO 0, fast context 0, slow context Cs(0)."""
        batch = initial_slow_state.shape[0]
        state = initial_slow_state.new_zeros(batch, self.unit_count)
        state[:, self.slow_slice] = initial_slow_state
        return state

    def step(self, internal: Tensor, io_input: Tensor) -> Tensor:
        """One step of Eq. 2 for all layers: the new internal state u(t) from u(t-1) and x_IO(t).

        The context part of x(t) is the layer's own previous output tanh(u(t-1)) (Eq. 4, second
        case); ``io_input`` is the IO part, mixed by the caller with `mix_feedback`.
        """
        context_output = torch.tanh(internal[:, self.io_size:])
        inputs = torch.cat([io_input, context_output], dim=1)
        leak = 1.0 / self.time_constants
        return (1.0 - leak) * internal + leak * (inputs @ self.weight.T + self.bias)

    def prediction(self, internal: Tensor) -> Tensor:
        """The IO output y_IO(t) = tanh(u_IO(t)) (Eq. 3): the prediction of the next datum."""
        return torch.tanh(internal[..., :self.io_size])

    def rollout(self, initial_slow_state: Tensor, observations: Tensor, feedback_rate: float,
                steps: int | None = None) -> Rollout:
        """Run the network from Cs(0) over a sequence, without gradients.

        ``observations`` (B, L_obs, io) supplies T(0) and, when the feedback rate is below 1, the
        live data mixed into the IO input (Eq. 4); ``steps`` defaults to L_obs - 1. With a
        feedback rate of 1 (closed loop) only T(0) is read and ``steps`` may exceed L_obs - 1.
        """
        steps = observations.shape[1] - 1 if steps is None else steps
        needed = 1 if feedback_rate == 1.0 else steps
        if observations.shape[1] < needed:
            raise ValueError(f"rollout: {steps} steps at feedback rate {feedback_rate} need "
                             f"{needed} observations, got {observations.shape[1]}")
        padded = observations[:, :needed]
        if padded.shape[1] < steps + 1:
            filler = padded[:, -1:].expand(-1, steps + 1 - padded.shape[1], -1)
            padded = torch.cat([padded, filler], dim=1)
        with torch.no_grad():
            scaled, squashed = _forward_states(self.weight, self.bias, self.time_constants,
                                               initial_slow_state, padded, feedback_rate)
        internal = 0.5 * scaled[1:].permute(2, 0, 1)
        predictions = 2.0 * squashed[1:, :self.io_size].permute(2, 0, 1) - 1.0
        return Rollout(internal=internal, predictions=predictions)

    def sequence_losses(self, initial_slow_state: Tensor, targets: Tensor, feedback_rate: float,
                        io_weights: Tensor | None = None, step_weights: Tensor | None = None,
                        inputs: Tensor | None = None) -> Tensor:
        """Eq. 5 per sequence, (B,), with the hand-written BPTT as its backward pass.

        ``io_weights`` (io,) scales each IO dimension's squared error (1 for all by default;
        a 0/1 mask of the sensor dimensions gives Eq. 8). ``step_weights`` (B, L) scales the
        error of predicting datum t of each sequence (index 0, never predicted, is unused).
        ``inputs`` (B, L, io): the data fed into the IO layer by Eq. 4 when it is not ``targets``
        (noisy inputs with clean targets); the error is always taken against ``targets``.
        """
        return sequence_losses(self.weight, self.bias, self.time_constants, initial_slow_state,
                               targets, feedback_rate, io_weights, step_weights, inputs=inputs,
                               scratch=self._scratch)

    def perception_losses(self, candidate_slow_states: Tensor, observations: Tensor,
                          sensor_indices: tuple[int, ...] | Tensor,
                          feedback_rate: float | None = None,
                          sensor_weights: tuple[float, ...] | None = None,
                          step_weights: Tensor | None = None) -> Tensor:
        """Eq. 8 for K candidate Cs(0) at once: (K,) losses, differentiable w.r.t. the candidates.

        ``observations`` (L, io) or (K, L, io) are T(0) .. T(t_ap) of the active perception part
        (pass the first t_ap + 1 frames); only the sensor dimensions enter the error, the feedback
        rate defaults to the perception rate (1.0, closed loop), and the weights are frozen (no
        gradient flows to them, so the backward pass skips the weight-gradient product).
        ``sensor_weights`` scales each listed dimension's squared error (default 1: Eq. 8 as published);
        ``step_weights`` (1 or K, L) that of predicting each datum (default 1: every step counts).
        """
        rate = self.config.feedback_rate_perception if feedback_rate is None else feedback_rate
        count = candidate_slow_states.shape[0]
        if observations.dim() == 2:
            observations = observations.unsqueeze(0)
        observations = observations.expand(count, -1, -1)
        mask = torch.zeros(self.io_size, dtype=observations.dtype, device=observations.device)
        mask[torch.as_tensor(sensor_indices, dtype=torch.long, device=mask.device)] = (
            1.0 if sensor_weights is None else torch.as_tensor(sensor_weights, dtype=mask.dtype, device=mask.device))
        if step_weights is not None:
            step_weights = step_weights.expand(count, -1)
        return sequence_losses(self.weight.detach(), self.bias.detach(), self.time_constants,
                               candidate_slow_states, observations, rate, mask, step_weights,
                               scratch=self._scratch)


@dataclass(frozen=True)
class Rollout:
    """A run of the network: internal states u(t) (B, S, N) and IO predictions y_IO(t) (B, S, io).

    ``predictions[:, t]`` is the network's prediction of datum T(t+1).
    """

    internal: Tensor
    predictions: Tensor


def mix_feedback(prediction: Tensor, observation: Tensor, feedback_rate: float) -> Tensor:
    """Eq. 4, IO case: x(t+1) = alpha * y(t) + (1 - alpha) * T(t+1); alpha = own-prediction share."""
    return feedback_rate * prediction + (1.0 - feedback_rate) * observation


def sequence_losses(weight: Tensor, bias: Tensor, time_constants: Tensor,
                    initial_slow_state: Tensor, targets: Tensor, feedback_rate: float,
                    io_weights: Tensor | None = None, step_weights: Tensor | None = None, *,
                    inputs: Tensor | None = None, scratch: _ScratchPool | None = None) -> Tensor:
    """Eq. 5 per sequence (B,) as a function of the parameters; backward is the hand-written BPTT.

    ``targets`` (B, L, io) are data, not differentiated. Gradients flow to ``weight``, ``bias``
    and ``initial_slow_state`` (B, slow), each only when it requires them. ``io_weights`` (io,)
    and ``step_weights`` (B, L) scale the squared errors as in `MTRNN.sequence_losses`;
    ``inputs`` (B, L, io), default ``targets``, are the data that Eq. 4 mixes into the IO input.
    """
    weights = _error_weights(io_weights, step_weights, targets)
    if inputs is None:
        inputs = targets
    elif inputs.shape != targets.shape:
        raise ValueError(f"inputs: expected shape {tuple(targets.shape)}, got {tuple(inputs.shape)}")
    return _SequenceLoss.apply(weight, bias, initial_slow_state, targets, inputs, time_constants,
                               float(feedback_rate), weights, scratch or _ScratchPool())


def sequence_losses_eager(model: MTRNN, initial_slow_state: Tensor, targets: Tensor,
                          feedback_rate: float, io_weights: Tensor | None = None,
                          step_weights: Tensor | None = None, inputs: Tensor | None = None) -> Tensor:
    """Eq. 5 per sequence by a plain Python loop over `MTRNN.step` under autograd (reference)."""
    batch, length, io = targets.shape
    inputs = targets if inputs is None else inputs
    weights = _error_weights(io_weights, step_weights, targets).expand(length - 1, io, batch)
    internal = model.initial_state(initial_slow_state)
    io_input = inputs[:, 0]
    losses = targets.new_zeros(targets.shape[0])
    for t in range(targets.shape[1] - 1):
        internal = model.step(internal, io_input)
        prediction = model.prediction(internal)
        losses = losses + ((prediction - targets[:, t + 1]) ** 2 * weights[t].T).sum(dim=1)
        io_input = mix_feedback(prediction, inputs[:, t + 1], feedback_rate)
    return losses


def _error_weights(io_weights: Tensor | None, step_weights: Tensor | None, targets: Tensor) -> Tensor:
    """The weight of each squared error, broadcastable to (L - 1, io, B): the residual's layout."""
    batch, length, io = targets.shape
    weights = targets.new_ones(io) if io_weights is None else io_weights.to(dtype=targets.dtype,
                                                                           device=targets.device)
    if weights.shape != (io,):
        raise ValueError(f"io_weights: expected shape ({io},), got {tuple(weights.shape)}")
    weights = weights[None, :, None]
    if step_weights is None:
        return weights
    if step_weights.shape != (batch, length):
        raise ValueError(f"step_weights: expected shape ({batch}, {length}), got {tuple(step_weights.shape)}")
    steps = step_weights.to(dtype=targets.dtype, device=targets.device).T[1:, None, :]
    return weights * steps


class _ScratchPool:
    """Reuses the large scratch tensors of one call in the next.

    A fresh 12 MB tensor per call costs page faults that are a tenth of a training epoch; only
    tensors used and released within one forward or one backward pass are pooled, never a tensor
    saved for backward, so interleaved calls cannot see each other's data.
    """

    def __init__(self) -> None:
        self._free: list[Tensor] = []
        self._lock = threading.Lock()

    def take(self, shape: tuple[int, ...], like: Tensor) -> Tensor:
        """A contiguous tensor of this shape, like ``like`` in dtype and device; contents stale."""
        count = math.prod(shape)
        with self._lock:
            for index, buffer in enumerate(self._free):
                if buffer.numel() == count and buffer.dtype == like.dtype and \
                        buffer.device == like.device:
                    return self._free.pop(index).view(shape)
        return torch.empty(shape, dtype=like.dtype, device=like.device)

    def give(self, *buffers: Tensor) -> None:
        with self._lock:
            self._free = (self._free + list(buffers))[-6:]


def _forward_states(weight: Tensor, bias: Tensor, time_constants: Tensor, initial_slow: Tensor,
                    targets: Tensor, feedback_rate: float,
                    scaled: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """Run Eqs. 2-4 over targets (B, L, io) in the scaled form below; return (v, s).

    Speed: on CPU tanh costs about three sigmoids, so the loop runs on v = 2u and
    s = sigmoid(v), using y = tanh(u) = 2 s - 1. With d = 1 - 1/tau, k = 1/tau and
    M = (alpha on IO columns, 1 on context columns), Eq. 2 with the input of Eq. 4,
    u(t) = d u(t-1) + k (W (M y(t-1) + c(t)) + b) where c(t) = (1 - alpha) T(t) on IO, becomes
    v(t) = d v(t-1) + (4 k W M) s(t-1) + 2 k (W (c(t) - M) + b). The data term is one batched
    product beforehand, leaving one small product per step.

    Both results are (L, N, B): time, unit, sequence (units before sequences makes the per-step
    product faster on CPU). Index 0 is the state before the first step, with its IO slot of s set
    to (T(0) + 1) / 2, so that every step's IO input, the first included, is
    alpha (2 s_IO - 1) + (1 - alpha) T(t) (for t = 0 both terms are T(0)).
    ``scaled`` optionally supplies the (L, N, B) buffer for v.
    """
    io = targets.shape[-1]
    batch, length = targets.shape[0], targets.shape[1]
    size = weight.shape[0]
    leak = 1.0 / time_constants
    decay = (1.0 - leak)[:, None]
    data = targets.permute(1, 2, 0)
    scaled_weight = leak[:, None] * weight * _column_scale(size, io, feedback_rate, weight)
    recurrent = 4.0 * scaled_weight
    if scaled is None:
        scaled = torch.empty(length, size, batch, dtype=weight.dtype, device=weight.device)
    squashed = torch.empty_like(scaled)
    # scaled[1:] starts as the drive, so each step adds into it in place (no copy per step).
    drive = scaled[1:]
    constant_drive = (2.0 * (leak * bias - scaled_weight.sum(dim=1)))[None, :, None]
    if feedback_rate == 1.0:
        drive.copy_(constant_drive.expand_as(drive))
    else:
        data_weight = 2.0 * (1.0 - feedback_rate) * leak[:, None] * weight[:, :io]
        torch.baddbmm(constant_drive.expand_as(drive), data_weight.expand(length - 1, -1, -1),
                      data[:-1], out=drive)
    scaled[0].zero_()
    scaled[0, size - initial_slow.shape[1]:] = 2.0 * initial_slow.T
    torch.sigmoid(scaled[0], out=squashed[0])
    squashed[0, :io] = 0.5 * (data[0] + 1.0)
    scaled_steps, squashed_steps = scaled.unbind(0), squashed.unbind(0)
    for t in range(1, length):
        current = scaled_steps[t]
        current.addcmul_(scaled_steps[t - 1], decay)
        current.addmm_(recurrent, squashed_steps[t - 1])
        torch.sigmoid(current, out=squashed_steps[t])
    return scaled, squashed


def _unit_major(states: Tensor, scratch: _ScratchPool) -> Tensor:
    """(L, N, B) states as an (N, L*B) matrix, copied into a pooled buffer."""
    length, size, batch = states.shape
    buffer = scratch.take((size, length, batch), states)
    buffer.copy_(states.transpose(0, 1))
    return buffer.view(size, length * batch)


def _column_scale(size: int, io: int, feedback_rate: float, like: Tensor) -> Tensor:
    """M of Eq. 4 as a row: the feedback rate on IO input columns, 1 on context columns."""
    scale = torch.ones(1, size, dtype=like.dtype, device=like.device)
    scale[0, :io] = feedback_rate
    return scale


class _SequenceLoss(torch.autograd.Function):
    """Per-sequence Eq. 5 loss with a hand-written BPTT backward (gradients of Eqs. 6 and 7)."""

    @staticmethod
    def forward(ctx, weight: Tensor, bias: Tensor, initial_slow: Tensor, targets: Tensor,
                inputs: Tensor, time_constants: Tensor, feedback_rate: float, error_weights: Tensor,
                scratch: _ScratchPool) -> Tensor:
        targets, inputs = targets.detach(), inputs.detach()
        length, batch = targets.shape[1], targets.shape[0]
        scaled = scratch.take((length, weight.shape[0], batch), weight)
        _, squashed = _forward_states(weight.detach(), bias.detach(), time_constants,
                                      initial_slow.detach(), inputs, feedback_rate, scaled)
        scratch.give(scaled)
        io = targets.shape[-1]
        residual = 2.0 * squashed[1:, :io] - 1.0 - targets.permute(1, 2, 0)[1:]
        losses = (residual.square() * error_weights).sum(dim=(0, 1))
        ctx.save_for_backward(weight, time_constants, squashed, residual, error_weights, inputs)
        ctx.feedback_rate = feedback_rate
        ctx.slow_size = initial_slow.shape[1]
        ctx.scratch = scratch
        return losses

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad_losses: Tensor):  # type: ignore[override]
        """BPTT in u: du(t) = (g(t) + (k W M)^T du(t+1)) (1 - y(t)^2) + d du(t+1); Eqs. 6-7.

        With y = 2 s - 1, 1 - y^2 = 4 s (1 - s); the 4 is folded into g and k W M.
        """
        weight, time_constants, squashed, residual, error_weights, fed_data = ctx.saved_tensors
        alpha = ctx.feedback_rate
        length, size, batch = squashed.shape
        io = residual.shape[1]
        leak = 1.0 / time_constants
        decay = (1.0 - leak)[:, None]
        column_scale = _column_scale(size, io, alpha, weight)
        recurrent_t = (4.0 * leak[:, None] * weight * column_scale).T.contiguous()
        # grad_internal starts as (4x) the direct gradient dE/dy; index 0 (the state before the
        # first step) has none. Each step then adds the recurrent term into it in place.
        grad_internal = ctx.scratch.take(tuple(squashed.shape), squashed)
        grad_internal[0].zero_()
        grad_internal[1:, io:].zero_()
        torch.mul(residual, 8.0 * error_weights * grad_losses, out=grad_internal[1:, :io])
        slope = ctx.scratch.take(tuple(squashed.shape), squashed)
        torch.addcmul(squashed, squashed, squashed, value=-1.0, out=slope)
        grad_steps, slope_steps = grad_internal.unbind(0), slope.unbind(0)
        later = grad_steps[length - 1]
        later.mul_(slope_steps[length - 1])
        for t in range(length - 2, -1, -1):
            current = grad_steps[t]
            current.addmm_(recurrent_t, later)
            current.mul_(slope_steps[t])
            current.addcmul_(later, decay)
            later = current
        grad_weight = grad_bias = grad_slow = None
        needs_weight, needs_bias, needs_slow = ctx.needs_input_grad[:3]
        if needs_weight or needs_bias:
            # dE/dW = k * sum_t du(t) x(t)^T with x(t) = M (2 s(t-1) - 1) + c(t): one product
            # over all steps and sequences, plus column corrections (Eq. 6).
            steps_grad = _unit_major(grad_internal[1:], ctx.scratch)
            grad_sum = steps_grad.sum(dim=1)
            if needs_weight:
                inputs = _unit_major(squashed[:-1], ctx.scratch)
                total = steps_grad @ inputs.T
                ctx.scratch.give(inputs)
                total.mul_(2.0 * column_scale).sub_(grad_sum[:, None] * column_scale)
                if alpha != 1.0:
                    data = fed_data.permute(2, 1, 0)[:, :-1].reshape(io, -1)
                    total[:, :io].addmm_(steps_grad, data.T, alpha=1.0 - alpha)
                grad_weight = leak[:, None] * total
            if needs_bias:
                grad_bias = leak * grad_sum
            ctx.scratch.give(steps_grad)
        if needs_slow:
            # Cs(0) is the slow part of u before step 0; there s holds sigmoid(2 Cs(0)).
            grad_slow = grad_internal[0, size - ctx.slow_size:].T.clone()
        ctx.scratch.give(grad_internal, slope)
        return grad_weight, grad_bias, grad_slow, None, None, None, None, None, None
