"""Min/max scaling to [-0.9, 0.9] and the IO matrix built from it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from toolsense.model.config import Modalities
from toolsense.model.normalize import IONormalizer, MinMaxScaler, assemble_io, split_io


def test_training_bounds_map_to_plus_minus_0_9() -> None:
    data = np.array([[0.0, 10.0], [2.0, 30.0], [1.0, 20.0]])
    scaler = MinMaxScaler.fit(data)
    np.testing.assert_allclose(scaler.transform(data), [[-0.9, -0.9], [0.9, 0.9], [0.0, 0.0]],
                               atol=1e-12)


def test_a_smaller_scaled_bound_maps_the_data_inside_it_and_back() -> None:
    """``ModelConfig.scaled_bound``: the data's range to [-0.6, 0.6]; the bounds stored are wider
    than the data's, so the inverse needs nothing else; a constant dimension stays constant."""
    data = np.array([[0.0, 10.0, 4.0], [2.0, 30.0, 4.0], [1.0, 20.0, 4.0]])
    scaler = MinMaxScaler.fit(data, scaled_bound=0.6)
    np.testing.assert_allclose(scaler.transform(data), [[-0.6, -0.6, 0.0], [0.6, 0.6, 0.0], [0.0, 0.0, 0.0]],
                               atol=1e-12)
    np.testing.assert_allclose(scaler.inverse(np.array([[0.9, -0.9, 0.3]])), [[2.5, 5.0, 4.0]])
    rebuilt = MinMaxScaler.from_dict(scaler.to_dict(), 3, "bounds")
    np.testing.assert_allclose(rebuilt.transform(data), scaler.transform(data))


def test_constant_dimension_maps_to_zero_and_back_without_dividing_by_zero() -> None:
    data = np.array([[5.0, 1.0], [5.0, 3.0]])
    scaler = MinMaxScaler.fit(data)
    with np.errstate(all="raise"):
        scaled = scaler.transform(data)
        restored = scaler.inverse(scaled)
    assert np.all(scaled[:, 0] == 0.0)
    np.testing.assert_allclose(restored, data)


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, (6, 3), elements=st.floats(-1e3, 1e3)))
def test_inverse_undoes_transform(data: np.ndarray) -> None:
    scaler = MinMaxScaler.fit(data)
    scaled = scaler.transform(data)
    assert np.all((scaled >= -0.9 - 1e-9) & (scaled <= 0.9 + 1e-9))
    np.testing.assert_allclose(scaler.inverse(scaled), data, rtol=1e-9, atol=1e-9)


def test_bounds_round_trip_and_bad_bounds_are_refused() -> None:
    scaler = MinMaxScaler.fit(np.array([[0.0, 1.0], [1.0, 2.0]]))
    again = MinMaxScaler.from_dict(scaler.to_dict(), 2, "bounds")
    np.testing.assert_array_equal(again.lower, scaler.lower)
    with pytest.raises(ValueError, match="bounds.upper"):
        MinMaxScaler.from_dict({"lower": [0, 0], "upper": [1]}, 2, "bounds")
    with pytest.raises(ValueError, match="upper must be >= lower"):
        MinMaxScaler.from_dict({"lower": [0, 2], "upper": [1, 1]}, 2, "bounds")


def test_io_matrix_scales_all_but_image_features_and_splits_back() -> None:
    layout = Modalities(image=True, force=True, tactile=False).io_layout(3)
    rng = np.random.default_rng(0)
    blocks = {"image": rng.uniform(0, 1, (5, 3)), "motor": rng.normal(size=(5, 7)),
              "force": rng.normal(size=(5, 6)) * 20, "grip": rng.uniform(0, 5, (5, 1)),
              "tactile": rng.normal(size=(5, 4))}
    normalizer = IONormalizer.fit(layout, [blocks])
    assert set(normalizer.scalers) == {"motor", "force", "grip"}
    matrix = assemble_io(layout, normalizer, blocks)
    assert matrix.shape == (5, 3 + 7 + 6 + 1) and matrix.dtype == np.float32
    np.testing.assert_allclose(matrix[:, :3], blocks["image"], rtol=1e-6)
    assert matrix[:, 3:].min() == pytest.approx(-0.9) and matrix[:, 3:].max() == pytest.approx(0.9)
    restored = split_io(layout, normalizer, matrix)
    for name in ("image", "motor", "force", "grip"):
        np.testing.assert_allclose(restored[name], blocks[name], rtol=1e-5, atol=1e-5)
    assert "tactile" not in restored
