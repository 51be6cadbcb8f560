"""Eq. 8 latent search: recover a known Cs(0) from the sequence it generates."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from synthetic_sequences import generated_from
from toolsense.perception import SearchError, SearchSettings, search_latent, sensor_weights


@pytest.mark.parametrize("mode,optimizer", [("fast", "lbfgs"), ("fast", "adam"), ("paper", "lbfgs")])
def test_search_recovers_a_known_initial_slow_state(trained, mode, optimizer):
    model, sequences = trained
    table = model.initial_slow_states()
    truth = 0.75 * table[0] + 0.25 * table[2]  # near family 0, not any training latent
    observed = generated_from(model, truth, sequences[0], steps=20)
    settings = SearchSettings(mode=mode, fast_optimizer=optimizer, paper_iterations=3000, paper_learning_rate=0.05)
    result = search_latent(model, observed, settings)
    between = float(torch.linalg.norm(table[0] - table[1]))
    error = float(np.linalg.norm(result.slow_state - truth.numpy()))
    print(f"{mode}: loss {result.loss_curve[0]:.2e} -> {result.loss:.2e} after {result.iterations} iterations, "
          f"Cs(0) error {error:.3f} (families {between:.3f} apart), nearest training {result.nearest_training}")
    # measured (pytest -s): fast with L-BFGS 3e-5 -> 2e-8 in 12 evaluations, error 0.000; paper
    # (3000 plain steps from 0) 3.2 -> 6e-3, error 0.04 with families 0.70 apart on one machine,
    # 2.06 -> 0.30, error 0.33 with the tiny model another CPU trained (float rounding differs, and
    # so does the model): plain descent from 0 gets nearer the point and may stop in a basin short
    # of it, still within the right family
    if mode == "fast":
        assert result.loss < 1e-3 and error < 0.1 * between
    else:
        assert result.loss < 0.2 * result.loss_curve[0] and error < between
    assert result.nearest_training in (0, 2, 4, 6)  # a family-0 sequence explains it best
    assert result.loss == pytest.approx(min(result.loss_curve))


def test_bad_settings_and_observations_are_refused(trained):
    model, _ = trained
    with pytest.raises(SearchError, match="'mode'"):
        SearchSettings(mode="guess")
    with pytest.raises(SearchError, match="'fast_start'"):
        SearchSettings(fast_start="anywhere")
    with pytest.raises(SearchError, match="'fast_optimizer'"):
        SearchSettings(fast_optimizer="newton")
    with pytest.raises(SearchError, match="'sensor_balance'"):
        SearchSettings(sensor_balance="loudest")
    with pytest.raises(SearchError, match="observations"):
        search_latent(model, np.zeros((5, 3)))
    with pytest.raises(SearchError, match="NaN"):
        search_latent(model, np.full((5, model.config.model.io_size), np.nan))


def test_mean_mode_ignores_what_was_sensed(trained):
    """The no-perception baseline: the same Cs(0) whatever the observations, the training mean."""
    model, sequences = trained
    table = model.initial_slow_states()
    first = search_latent(model, generated_from(model, table[0], sequences[0], steps=20), SearchSettings(mode="mean"))
    other = search_latent(model, generated_from(model, table[1], sequences[1], steps=20), SearchSettings(mode="mean"))
    np.testing.assert_allclose(first.slow_state, table.mean(dim=0).numpy(), atol=1e-6)
    np.testing.assert_array_equal(first.slow_state, other.slow_state)
    assert first.iterations == 0 and first.loss > 0


def test_nearest_mode_plays_the_best_explaining_learned_code_unrefined(trained):
    model, sequences = trained
    table = model.initial_slow_states()
    truth = 0.75 * table[2] + 0.25 * table[0]  # between two codes: ``fast`` would refine toward it
    result = search_latent(model, generated_from(model, truth, sequences[2], steps=20), SearchSettings(mode="nearest"))
    assert result.iterations == 0 and result.mode == "nearest"
    np.testing.assert_array_equal(result.slow_state, table[result.nearest_training].numpy())
    assert result.loss == pytest.approx(float(result.training_losses.min()), rel=1e-3)
    assert result.nearest_training in (0, 2, 4, 6)


def test_random_mode_plays_a_training_sequences_own_code_drawn_by_the_generator(trained):
    """The chance baseline: a learned Cs(0), whichever the generator draws, whatever was sensed."""
    model, sequences = trained
    table = model.initial_slow_states()
    observed = generated_from(model, table[0], sequences[0], steps=20)
    settings = SearchSettings(mode="random")
    draws = [search_latent(model, observed, settings, rng=np.random.default_rng(seed)) for seed in range(40)]
    for result in draws:
        np.testing.assert_array_equal(result.slow_state, table[result.drawn_training].numpy())
        assert result.iterations == 0 and result.mode == "random"
    # uniform over the sequences: with 40 draws from the 8 every one comes up (chance of a miss < 0.5 %)
    assert {result.drawn_training for result in draws} == set(range(len(table)))
    again = search_latent(model, observed, settings, rng=np.random.default_rng(7))
    assert again.drawn_training == draws[7].drawn_training  # the same generator draws the same code
    with pytest.raises(SearchError, match="'random' needs a generator"):
        search_latent(model, observed, settings)


@pytest.mark.parametrize("start", ["zero", "random"])
def test_fast_search_from_zero_or_random_points_finds_the_family_without_the_learned_codes(trained, start):
    model, sequences = trained
    table = model.initial_slow_states()
    truth = 0.75 * table[0] + 0.25 * table[2]
    observed = generated_from(model, truth, sequences[0], steps=20)
    settings = SearchSettings(mode="fast", fast_start=start, random_starts=8)
    result = search_latent(model, observed, settings, rng=np.random.default_rng(3))
    # no learned code among the starting points: the first evaluation is not a training code's loss
    assert result.loss_curve[0] not in set(result.training_losses.tolist())
    assert result.loss < 0.2 * result.loss_curve[0] and result.nearest_training in (0, 2, 4, 6)
    again = search_latent(model, observed, settings, rng=np.random.default_rng(3))
    np.testing.assert_array_equal(result.slow_state, again.slow_state)  # the same draw, the same search
    if start == "random":
        with pytest.raises(SearchError, match="fast_start 'random' needs a generator"):
            search_latent(model, observed, settings)


def test_per_modality_balance_weighs_each_modality_the_same(trained):
    """Eq. 8 summed by modality: each modality's weights add up to the same share, and the loss of
    a candidate is the per-modality mean errors' sum, scaled to the number of sensor dimensions."""
    model, sequences = trained
    config = model.config.model
    assert sensor_weights(model, "sum") is None
    weights = np.array(sensor_weights(model, "per_modality"))
    indices = config.sensor_indices
    blocks = config.sensor_blocks
    assert len(blocks) >= 2 and weights.sum() == pytest.approx(len(indices))
    shares = [weights[[indices.index(i) for i in range(b.start, b.stop)]].sum() for b in blocks]
    np.testing.assert_allclose(shares, len(indices) / len(blocks))

    table = model.initial_slow_states()
    observed = generated_from(model, 0.5 * (table[0] + table[1]), sequences[0], steps=20)
    predictions = model.rollout(table[:1], observed, feedback_rate=1.0).predictions[0].detach().numpy()
    squared = (predictions - observed[1:]) ** 2  # predictions[t] is that of T(t + 1)
    expected = sum(len(indices) / len(blocks) * squared[:, b.start:b.stop].sum() / (b.stop - b.start) for b in blocks)
    balanced = float(model.perception_losses(table[:1], observed, tuple(weights))[0])
    assert balanced == pytest.approx(float(expected), rel=1e-5)
    assert float(model.perception_losses(table[:1], observed)[0]) == pytest.approx(
        float(squared[:, list(indices)].sum()), rel=1e-5)
