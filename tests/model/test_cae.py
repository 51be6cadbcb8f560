"""CAE: Table I layer by layer for the paper preset, the encoder alone, and Eq. 1."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from toolsense.model.cae import CAE, encode_frames, images_to_tensor, reconstruction_loss
from toolsense.model.config import CAEConfig
from toolsense.model.presets import preset

# Table I as (width, height, channels) -> torch's (channels, height, width); FC layers by size.
TABLE_I = [
    ("convolution", (64, 48, 32)), ("convolution", (32, 24, 64)),
    ("convolution", (16, 12, 128)), ("convolution", (8, 6, 256)),
    ("convolution", (4, 3, 512)), ("fully connected", 254), ("fully connected", 15),
    ("fully connected", 254), ("fully connected", 6144), ("deconvolution", (8, 6, 256)),
    ("deconvolution", (16, 12, 128)), ("deconvolution", (32, 24, 64)),
    ("deconvolution", (64, 48, 32)), ("deconvolution", (128, 96, 3)),
]
KINDS = {nn.Conv2d: "convolution", nn.Linear: "fully connected",
         nn.ConvTranspose2d: "deconvolution"}


def test_paper_cae_follows_table_i_layer_by_layer() -> None:
    config = preset("paper").model.cae
    cae = CAE(config, generator=torch.Generator().manual_seed(0))
    x = torch.rand(2, 3, 96, 128, generator=torch.Generator().manual_seed(1))
    assert x.shape[1:] == (3, 96, 128)  # Table I input (128, 96, 3)
    rows, activations = [], []
    for module in [*cae.encoder, *cae.decoder]:
        x = module(x)
        if type(module) in KINDS:
            shape = tuple(x.shape[1:])
            rows.append((KINDS[type(module)], shape[0] if len(shape) == 1 else
                         (shape[2], shape[1], shape[0])))
            if isinstance(module, (nn.Conv2d, nn.ConvTranspose2d)):
                assert module.kernel_size == (4, 4) and module.stride == (2, 2)
                assert module.padding == (1, 1)
        elif isinstance(module, (nn.ReLU, nn.Sigmoid)):
            activations.append((len(rows), type(module).__name__))
    assert rows == TABLE_I
    # ReLU after every layer but the 7th (the 15 features), which is a sigmoid.
    assert activations == [(i, "Sigmoid" if i == 7 else "ReLU") for i in range(1, 15)]
    assert rows[4][1] == (4, 3, 512) and 4 * 3 * 512 == 6144

    count = sum(p.numel() for p in cae.parameters())
    weights = [(3 * 32 + 32 * 64 + 64 * 128 + 128 * 256 + 256 * 512) * 16 * 2,
               (6144 * 254 + 254 * 15) * 2]
    biases = [32 + 64 + 128 + 256 + 512, 254 + 15, 254 + 6144, 256 + 128 + 64 + 32 + 3]
    print(f"Table I CAE parameters: {count:,}")
    assert count == sum(weights) + sum(biases) == 8_710_546


def test_encoder_alone_gives_features_in_the_unit_interval() -> None:
    config = CAEConfig(image_height=32, image_width=32, channels=(4, 8), hidden_size=16,
                       feature_size=5)
    cae = CAE(config, generator=torch.Generator().manual_seed(0))
    images = np.random.default_rng(0).integers(0, 256, size=(7, 32, 32, 3), dtype=np.uint8)
    features = encode_frames(cae.encoder, images, batch_size=3)
    assert features.shape == (7, 5) and features.dtype == np.float32
    assert np.all((features > 0) & (features < 1))
    np.testing.assert_allclose(features[2], cae.encoder.features(images[2:3])[0].numpy(),
                               rtol=1e-6)


def test_images_are_rescaled_by_the_pixel_scale_setting() -> None:
    config = CAEConfig(image_height=32, image_width=32, channels=(4,), pixel_scale=1 / 255)
    images = np.zeros((1, 32, 32, 3), dtype=np.uint8)
    images[0, 3, 5] = (255, 51, 0)
    tensor = images_to_tensor(images, config)
    assert tensor.shape == (1, 3, 32, 32)
    torch.testing.assert_close(tensor[0, :, 3, 5], torch.tensor([1.0, 0.2, 0.0]))
    with pytest.raises(ValueError, match="uint8"):
        images_to_tensor(images.astype(np.float32), config)
    with pytest.raises(ValueError, match="32, 32, 3"):
        images_to_tensor(np.zeros((1, 16, 32, 3), dtype=np.uint8), config)


def test_reconstruction_loss_is_half_the_sum_of_squared_errors() -> None:
    target = torch.tensor([[0.0, 1.0], [0.5, 0.25]])
    output = torch.tensor([[1.0, 1.0], [0.0, 0.25]])
    assert reconstruction_loss(output, target).item() == pytest.approx(0.5 * (1.0 + 0.25))


def test_equal_seeds_give_equal_weights_and_touch_no_global_generator() -> None:
    config = preset("tiny").model.cae
    before = torch.random.get_rng_state()
    first = CAE(config, generator=torch.Generator().manual_seed(3))
    second = CAE(config, generator=torch.Generator().manual_seed(3))
    assert torch.equal(torch.random.get_rng_state(), before)
    for a, b in zip(first.state_dict().values(), second.state_dict().values()):
        assert torch.equal(a, b)
    third = CAE(config, generator=torch.Generator().manual_seed(4))
    assert not torch.equal(first.encoder[0].weight, third.encoder[0].weight)
