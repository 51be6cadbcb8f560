"""Error regression: Cs(0) searched again over everything the network has been given so far."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from synthetic_sequences import generated_from
from toolsense.perception import SearchError
from toolsense.perception.error_regression import RegressionSettings, error_dimensions, regress_latent


def test_a_regression_moves_a_wrong_code_toward_the_one_that_made_the_history(trained):
    model, sequences = trained
    table = model.initial_slow_states()
    truth = 0.75 * table[0] + 0.25 * table[2]
    history = generated_from(model, truth, sequences[0], steps=20)
    wrong = (truth + 0.3 * (table[1] - table[0])).numpy()
    result = regress_latent(model, history, wrong, feedback_rate=1.0, settings=RegressionSettings(iterations=30))
    assert result.loss_after < 0.1 * result.loss_before
    assert np.linalg.norm(result.slow_state - truth.numpy()) < 0.5 * np.linalg.norm(wrong - truth.numpy())
    # started at the code that made the history, nothing better exists: the code stays
    exact = regress_latent(model, history, truth.numpy(), feedback_rate=1.0)
    assert exact.loss_before < 1e-6 and np.linalg.norm(exact.slow_state - truth.numpy()) < 1e-3


def test_the_step_bound_and_the_window_are_kept(trained):
    model, sequences = trained
    table = model.initial_slow_states()
    history = generated_from(model, table[0], sequences[0], steps=20)
    start = table[1].numpy()
    bounded = regress_latent(model, history, start, 1.0, RegressionSettings(max_change=0.05))
    assert np.linalg.norm(bounded.slow_state - start) == pytest.approx(0.05, rel=1e-4)
    assert bounded.loss_after < bounded.loss_before
    # a window of the last 3 predictions: the error is that of those steps alone, smaller than all 19
    windowed = regress_latent(model, history, start, 1.0, RegressionSettings(window=3, iterations=1))
    assert windowed.loss_before < bounded.loss_before


def test_the_error_compares_the_sensors_and_optionally_the_motor_values(trained):
    model, _ = trained
    sensors = error_dimensions(model, with_motor=False)
    assert sensors == model.config.model.sensor_indices
    motor = next(block for block in model.config.model.io_layout if block.name == "motor")
    assert set(error_dimensions(model, with_motor=True)) == set(sensors) | set(range(motor.start, motor.stop))


def test_the_schedule_and_bad_settings(trained):
    settings = RegressionSettings(every=5, first_step=3)
    assert [step for step in range(1, 20) if settings.due(step)] == [3, 8, 13, 18]
    assert RegressionSettings.from_fields({"every": 4}).every == 4
    for fields, name in (({"every": 0}, "every"), ({"iterations": 1.5}, "iterations"), ({"first_step": 0}, "first_step"),
                         ({"window": 0}, "window"), ({"feedback_rate": 1.2}, "feedback_rate"),
                         ({"max_change": 0}, "max_change"), ({"with_motor": 1}, "with_motor"), ({"often": 1}, "often")):
        with pytest.raises(SearchError, match=name):
            RegressionSettings.from_fields(fields)
    model, _ = trained
    with pytest.raises(SearchError, match="history"):
        regress_latent(model, np.zeros((1, model.config.model.io_size)), np.zeros(model.config.model.mtrnn.slow_size), 1.0)
