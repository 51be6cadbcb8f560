"""MTRNN: Eqs. 2-4 by hand, the hand-written BPTT against autograd and finite differences."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from toolsense.model.config import MTRNNConfig
from toolsense.model.mtrnn import MTRNN, mix_feedback, sequence_losses, sequence_losses_eager

IO, FAST, SLOW = 5, 7, 3
CONFIG = MTRNNConfig(fast_size=FAST, slow_size=SLOW, io_tau=2.0, fast_tau=5.0, slow_tau=70.0)


def make_model(seed: int = 0, dtype: torch.dtype = torch.float64, scale: float = 3.0) -> MTRNN:
    """A small MTRNN with weights large enough that every unit is well inside tanh's bend."""
    generator = torch.Generator().manual_seed(seed)
    model = MTRNN(IO, CONFIG, generator=generator, dtype=dtype)
    with torch.no_grad():
        model.weight.mul_(scale)
        model.bias.copy_(0.3 * torch.randn(model.unit_count, generator=generator, dtype=dtype))
    return model


def make_data(batch: int, length: int, seed: int = 1, dtype: torch.dtype = torch.float64):
    generator = torch.Generator().manual_seed(seed)
    targets = torch.rand(batch, length, IO, generator=generator, dtype=dtype) * 1.8 - 0.9
    initial_slow = torch.randn(batch, SLOW, generator=generator, dtype=dtype)
    return targets, initial_slow


@pytest.mark.parametrize("alpha", [0.0, 0.8, 1.0])
def test_one_step_matches_equations_2_to_4_by_hand(alpha: float) -> None:
    model = make_model()
    rng = np.random.default_rng(3)
    previous_internal = rng.normal(size=(2, model.unit_count))
    observation = rng.uniform(-0.9, 0.9, size=(2, IO))
    weight = model.weight.detach().numpy()
    bias = model.bias.detach().numpy()
    taus = [2.0] * IO + [5.0] * FAST + [70.0] * SLOW

    # Eq. 4: IO input mixes the previous prediction and the datum; context input is own output.
    previous_output = np.tanh(previous_internal)
    inputs = np.concatenate([alpha * previous_output[:, :IO] + (1 - alpha) * observation,
                             previous_output[:, IO:]], axis=1)
    expected = np.empty_like(previous_internal)
    for b in range(2):
        for i in range(model.unit_count):  # Eq. 2, unit by unit, every layer with its own tau
            weighted_sum = sum(weight[i, j] * inputs[b, j] for j in range(model.unit_count))
            expected[b, i] = ((1 - 1 / taus[i]) * previous_internal[b, i]
                              + (weighted_sum + bias[i]) / taus[i])

    previous = torch.from_numpy(previous_internal)
    io_input = mix_feedback(model.prediction(previous), torch.from_numpy(observation), alpha)
    internal = model.step(previous, io_input)
    np.testing.assert_allclose(internal.detach().numpy(), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(model.prediction(internal).detach().numpy(),
                               np.tanh(expected[:, :IO]), rtol=1e-12, atol=1e-12)  # Eq. 3
    for layer in (slice(0, IO), slice(IO, IO + FAST), slice(IO + FAST, None)):
        assert not np.allclose(expected[:, layer], previous_internal[:, layer])


def test_initial_state_holds_cs0_as_the_slow_internal_state() -> None:
    model = make_model()
    initial_slow = torch.tensor([[0.5, -0.25, 1.0]], dtype=torch.float64)
    state = model.initial_state(initial_slow)
    assert torch.equal(state[:, :IO + FAST], torch.zeros(1, IO + FAST, dtype=torch.float64))
    assert torch.equal(state[:, IO + FAST:], initial_slow)


@pytest.mark.parametrize("alpha", [0.0, 0.8, 0.9, 1.0])
def test_rollout_equals_a_loop_of_steps(alpha: float) -> None:
    model = make_model()
    targets, initial_slow = make_data(3, 12)
    rollout = model.rollout(initial_slow, targets, alpha)
    internal = model.initial_state(initial_slow)
    io_input = targets[:, 0]  # the first datum enters in full: nothing predicted it
    for t in range(11):
        internal = model.step(internal, io_input)
        torch.testing.assert_close(rollout.internal[:, t], internal, rtol=1e-12, atol=1e-12)
        torch.testing.assert_close(rollout.predictions[:, t], model.prediction(internal),
                                   rtol=1e-12, atol=1e-12)
        io_input = mix_feedback(model.prediction(internal), targets[:, t + 1], alpha)


def test_a_step_weight_scales_the_error_of_predicting_that_datum() -> None:
    model = make_model()
    targets, initial_slow = make_data(3, 12)
    io_weights = torch.tensor([1.0, 0.0, 2.0, 0.5, 1.0], dtype=torch.float64)
    predictions = model.rollout(initial_slow, targets, 0.8).predictions  # [:, t] predicts datum t + 1
    for step in (1, 6, 11):
        only = torch.zeros(3, 12, dtype=torch.float64)
        only[:, step] = torch.tensor([1.0, 3.0, 0.5], dtype=torch.float64)
        expected = ((predictions[:, step - 1] - targets[:, step]) ** 2 * io_weights).sum(dim=1) * only[:, step]
        torch.testing.assert_close(model.sequence_losses(initial_slow, targets, 0.8, io_weights, only), expected)
    whole = model.sequence_losses(initial_slow, targets, 0.8, io_weights)
    torch.testing.assert_close(model.sequence_losses(initial_slow, targets, 0.8, io_weights,
                                                     torch.ones(3, 12, dtype=torch.float64)), whole)
    with pytest.raises(ValueError, match="step_weights"):
        model.sequence_losses(initial_slow, targets, 0.8, io_weights, torch.ones(3, 11, dtype=torch.float64))


def test_closed_loop_rollout_needs_only_the_first_datum() -> None:
    model = make_model()
    targets, initial_slow = make_data(2, 9)
    full = model.rollout(initial_slow, targets, 1.0)
    first_only = model.rollout(initial_slow, targets[:, :1], 1.0, steps=8)
    torch.testing.assert_close(full.predictions, first_only.predictions, rtol=0, atol=0)
    with pytest.raises(ValueError, match="observations"):
        model.rollout(initial_slow, targets[:, :1], 0.8, steps=8)


@pytest.mark.parametrize("alpha", [0.0, 0.8, 0.9, 1.0])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("per_step", [False, True])
def test_hand_written_bptt_equals_autograd(alpha: float, dtype: torch.dtype, per_step: bool) -> None:
    model = make_model(dtype=dtype)
    targets, initial_slow = make_data(4, 30, dtype=dtype)
    initial_slow.requires_grad_(True)
    io_weights = torch.tensor([1.0, 0.0, 2.0, 0.5, 1.0], dtype=dtype)
    step_weights = (1.0 + 9.0 * (torch.arange(30) % 7 < 2).to(dtype)).expand(4, 30).clone() if per_step else None
    if per_step:
        step_weights[1] = 0.5
    upstream = torch.tensor([1.0, 0.5, 2.0, 0.0], dtype=dtype)  # per-sequence loss weights
    parameters = [model.weight, model.bias, initial_slow]

    fast = model.sequence_losses(initial_slow, targets, alpha, io_weights, step_weights)
    fast_grads = torch.autograd.grad((fast * upstream).sum(), parameters)
    eager = sequence_losses_eager(model, initial_slow, targets, alpha, io_weights, step_weights)
    eager_grads = torch.autograd.grad((eager * upstream).sum(), parameters)

    tolerance = dict(rtol=1e-10, atol=1e-10) if dtype == torch.float64 else dict(rtol=1e-4,
                                                                                  atol=1e-4)
    torch.testing.assert_close(fast, eager, **tolerance)
    for name, fast_grad, eager_grad in zip(("weight", "bias", "Cs(0)"), fast_grads, eager_grads):
        assert eager_grad.abs().max() > 1e-3, name
        torch.testing.assert_close(fast_grad, eager_grad, **tolerance, msg=name)


@pytest.mark.parametrize("alpha", [0.0, 0.9, 1.0])
def test_gradients_match_finite_differences(alpha: float) -> None:
    model = make_model()
    targets, initial_slow = make_data(2, 10)
    io_weights = torch.tensor([1.0, 1.0, 0.0, 1.0, 1.0], dtype=torch.float64)
    weight = model.weight.detach().clone().requires_grad_(True)
    bias = model.bias.detach().clone().requires_grad_(True)
    initial_slow.requires_grad_(True)

    def losses(weight, bias, initial_slow):
        return sequence_losses(weight, bias, model.time_constants, initial_slow, targets, alpha,
                               io_weights)

    assert torch.autograd.gradcheck(losses, (weight, bias, initial_slow), eps=1e-6, atol=1e-6,
                                    rtol=1e-5)


def test_perception_loss_is_eq8_and_differentiates_only_cs0() -> None:
    model = make_model()
    observations, _ = make_data(1, 15)
    observations = observations[0]
    sensor = (0, 2, 3)
    candidates = torch.randn(6, SLOW, dtype=torch.float64, generator=torch.Generator()
                             .manual_seed(5), requires_grad=True)
    losses = model.perception_losses(candidates, observations, sensor)
    (grad,) = torch.autograd.grad(losses.sum(), [candidates])

    mask = torch.zeros(IO, dtype=torch.float64)
    mask[list(sensor)] = 1.0
    reference_candidates = candidates.detach().clone().requires_grad_(True)
    reference = sequence_losses_eager(model, reference_candidates,
                                      observations.expand(6, -1, -1), 1.0, mask)
    (reference_grad,) = torch.autograd.grad(reference.sum(), [reference_candidates])
    torch.testing.assert_close(losses, reference, rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(grad, reference_grad, rtol=1e-10, atol=1e-10)
    assert model.weight.grad is None and model.bias.grad is None
    # Each candidate's loss depends on its own Cs(0) only.
    single = model.perception_losses(candidates[2:3].detach(), observations, sensor)
    torch.testing.assert_close(single[0], losses[2].detach(), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("alpha", [0.0, 0.5, 0.9])
def test_noisy_inputs_with_clean_targets_equal_autograd(alpha: float) -> None:
    """The inputs Eq. 4 mixes in may differ from the targets of Eq. 5 (noisy-input training)."""
    model = make_model()
    targets, initial_slow = make_data(3, 20)
    inputs = targets + 0.1 * torch.randn(targets.shape, generator=torch.Generator().manual_seed(9),
                                         dtype=targets.dtype)
    initial_slow.requires_grad_(True)
    parameters = [model.weight, model.bias, initial_slow]
    fast = model.sequence_losses(initial_slow, targets, alpha, inputs=inputs)
    eager = sequence_losses_eager(model, initial_slow, targets, alpha, inputs=inputs)
    torch.testing.assert_close(fast, eager, rtol=1e-10, atol=1e-10)
    for a, b in zip(torch.autograd.grad(fast.sum(), parameters), torch.autograd.grad(eager.sum(), parameters)):
        torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-10)
    # The error is taken against the clean targets: the network's own rollout on the noisy inputs.
    with torch.no_grad():
        predictions = model.rollout(initial_slow, inputs, alpha).predictions
    by_hand = ((predictions - targets[:, 1:]) ** 2).sum(dim=(1, 2))
    torch.testing.assert_close(fast.detach(), by_hand, rtol=1e-10, atol=1e-10)
    assert not torch.allclose(fast, model.sequence_losses(initial_slow, targets, alpha))
    with pytest.raises(ValueError, match="inputs"):
        model.sequence_losses(initial_slow, targets, alpha, inputs=inputs[:, :-1])


def test_in_closed_loop_only_the_first_input_matters() -> None:
    model = make_model()
    targets, initial_slow = make_data(2, 12)
    inputs = targets.clone()
    inputs[:, 1:] += 0.5
    torch.testing.assert_close(model.sequence_losses(initial_slow, targets, 1.0, inputs=inputs),
                               model.sequence_losses(initial_slow, targets, 1.0), rtol=0, atol=0)
