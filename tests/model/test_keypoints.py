"""The spatial-attention image encoder: shapes, the spatial softmax, points that follow a square,
and a whole model with it that saves, reloads and is searched like the CAE's."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from toolsense.model.cae import CAE, reconstruction_loss
from toolsense.model.checkpoint import load_model
from toolsense.model.config import CAEConfig, ConfigError
from toolsense.model.presets import preset, with_image_encoder
from toolsense.model.frames import images_to_tensor
from toolsense.model.keypoints import gaussian_heatmaps, spatial_softmax_points
from toolsense.model.training import train_model
from toolsense.perception import SearchSettings, search_latent


def test_the_quick_keypoint_encoder_keeps_fifteen_features() -> None:
    config = with_image_encoder(preset("quick"), "keypoints").model.cae
    assert (config.encoder, config.keypoints, config.feature_size, config.global_feature_size) == (
        "keypoints", 5, 15, 5)
    assert config.bottleneck_shape[1:] == (24, 32)  # the attention map: a quarter each way
    cae = CAE(config, generator=torch.Generator().manual_seed(0))
    images = torch.rand(3, 3, 96, 128, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        features = cae.encoder(images)
    assert features.shape == (3, 15)
    assert float(features.min()) >= 0.0 and float(features.max()) <= 1.0
    assert cae(images).shape == images.shape
    assert with_image_encoder(preset("quick"), "cae") == preset("quick")
    with pytest.raises(ConfigError, match="cae.encoder"):
        with_image_encoder(preset("quick"), "vit")
    with pytest.raises(ConfigError, match="cae.feature_size"):
        CAEConfig(encoder="keypoints", keypoints=8, feature_size=15)


def test_spatial_softmax_returns_the_peak_and_heatmaps_put_it_back() -> None:
    logits = torch.full((1, 2, 6, 8), -50.0)
    logits[0, 0, 1, 6] = 50.0  # row 1, column 6
    logits[0, 1, 4, 0] = 50.0
    points = spatial_softmax_points(logits)
    torch.testing.assert_close(points[0], torch.tensor([[6.5 / 8, 1.5 / 6], [0.5 / 8, 4.5 / 6]]))
    heat = gaussian_heatmaps(points, 6, 8, sigma=0.05)
    assert heat.shape == (1, 2, 6, 8)
    assert divmod(int(heat[0, 0].argmax()), 8) == (1, 6) and divmod(int(heat[0, 1].argmax()), 8) == (4, 0)
    uniform = spatial_softmax_points(torch.zeros(1, 1, 6, 8))
    torch.testing.assert_close(uniform[0, 0], torch.tensor([0.5, 0.5]))


def _squares(rng: np.random.Generator, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Black 24 x 32 frames with a white 4 x 4 square anywhere; its centre in [0, 1] (x, y)."""
    images = np.zeros((count, 24, 32, 3), np.uint8)
    corners = rng.integers([2, 2], [18, 26], size=(count, 2))
    for image, (row, column) in zip(images, corners):
        image[row:row + 4, column:column + 4] = 255
    return images, np.stack([(corners[:, 1] + 2) / 32, (corners[:, 0] + 2) / 24], axis=1)


def test_a_keypoint_follows_a_moved_bright_square() -> None:
    torch.set_num_threads(1)
    config = CAEConfig(image_height=24, image_width=32, channels=(8, 16), hidden_size=8, feature_size=3,
                       encoder="keypoints", keypoints=1, keypoint_sigma=0.1)
    rng = np.random.default_rng(0)
    images, _ = _squares(rng, 48)
    cae = CAE(config, generator=torch.Generator().manual_seed(0))
    optimizer = torch.optim.Adam(cae.parameters(), lr=3e-3)
    batch = images_to_tensor(images, config)
    for _ in range(150):
        loss = reconstruction_loss(cae(batch), batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    unseen, centres = _squares(rng, 32)
    points = cae.encoder.features(unseen).numpy()[:, :2]
    for axis in (0, 1):  # the point may sit on the square or on the dark around it: it moves with it
        correlation = abs(np.corrcoef(points[:, axis], centres[:, axis])[0, 1])
        print(f"axis {axis}: |r| = {correlation:.3f}")
        assert correlation > 0.9


def test_a_keypoint_model_saves_reloads_predicts_and_is_searched(tmp_path, make_sequences) -> None:
    config = with_image_encoder(preset("tiny"), "keypoints")
    sequences = make_sequences(config.model.cae)
    model = train_model(sequences, config, tmp_path / "model")
    reloaded = load_model(tmp_path / "model")
    assert reloaded.config.model.cae.encoder == "keypoints"
    for a, b in zip(model.cae.state_dict().values(), reloaded.cae.state_dict().values()):
        assert torch.equal(a, b)
    io = model.io_matrix(sequences[0])
    assert np.array_equal(io, reloaded.io_matrix(sequences[0]))
    slow = model.initial_slow_states()[:1]
    first = model.rollout(slow, io, 0.8).predictions
    assert torch.equal(first, reloaded.rollout(slow, io, 0.8).predictions)
    result = search_latent(reloaded, io[:12], SearchSettings(mode="fast"))
    assert np.isfinite(result.loss) and result.slow_state.shape == (config.model.mtrnn.slow_size,)
