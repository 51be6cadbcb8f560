"""Convolutional autoencoder of Table I: the image -> 15 features the MTRNN sees.

Encoder: ``len(channels)`` convolutions (kernel 4, stride 2, padding 1), flatten, FC to the
hidden size, FC to the features. Decoder: the mirror image, FCs then transposed convolutions.
ReLU follows every layer except the centre (feature) layer, whose sigmoid keeps the features
in (0, 1) for the MTRNN (Sec. IV-A); the reconstruction is therefore non-negative, like the
[0, 1] image it targets (uint8 times ``pixel_scale``, 1/255 by default). Loss: Eq. 1.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

from .config import CAEConfig
from .frames import FrameFeatures, images_to_tensor, strided_conv
from .keypoints import KeypointDecoder, KeypointEncoder

__all__ = ["CAE", "ImageDecoder", "ImageEncoder", "encode_frames", "images_to_tensor", "reconstruction_loss"]


def _initialise(layers: nn.Module, generator: torch.Generator) -> None:
    """He-uniform weights for the ReLU layers, Xavier for the sigmoid centre, zero biases.

    Every draw comes from ``generator``, so two models built with equal seeds are equal.
    """
    modules = [m for m in layers.modules() if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d,
                                                             nn.Linear))]
    for module in modules:
        weight = module.weight
        if isinstance(module, nn.ConvTranspose2d):
            # weight (in, out, k, k); each output pixel sums in * (k / stride)^2 terms.
            kernel, stride = module.kernel_size[0], module.stride[0]
            fan_in = weight.shape[0] * (kernel // stride) ** 2
        else:
            fan_in = weight[0].numel()
        if getattr(module, "is_centre", False):
            bound = (6.0 / (fan_in + weight.shape[0])) ** 0.5
        else:
            bound = (6.0 / fan_in) ** 0.5
        with torch.no_grad():
            weight.copy_(torch.rand(weight.shape, generator=generator) * (2 * bound) - bound)
            module.bias.zero_()


class ImageEncoder(FrameFeatures, nn.Sequential):
    """Table I layers 1-7: image (N, 3, H, W) in [0, 1] -> features (N, F) in (0, 1)."""

    def __init__(self, config: CAEConfig, device: torch.device | str = "cpu"):
        channels = (3, *config.channels)
        layers: list[nn.Module] = []
        for in_channels, out_channels in zip(channels[:-1], channels[1:]):
            layers += [strided_conv(config, False, in_channels, out_channels, device), nn.ReLU()]
        flat = int(np.prod(config.bottleneck_shape))
        centre = nn.utils.skip_init(nn.Linear, config.hidden_size, config.feature_size,
                                    device=device)
        centre.is_centre = True
        layers += [nn.Flatten(),
                   nn.utils.skip_init(nn.Linear, flat, config.hidden_size, device=device),
                   nn.ReLU(), centre, nn.Sigmoid()]
        super().__init__(*layers)
        self.config = config


class ImageDecoder(nn.Sequential):
    """Table I layers 8-14: features (N, F) -> reconstruction (N, 3, H, W)."""

    def __init__(self, config: CAEConfig, device: torch.device | str = "cpu"):
        flat = int(np.prod(config.bottleneck_shape))
        layers: list[nn.Module] = [
            nn.utils.skip_init(nn.Linear, config.feature_size, config.hidden_size, device=device),
            nn.ReLU(),
            nn.utils.skip_init(nn.Linear, config.hidden_size, flat, device=device), nn.ReLU(),
            nn.Unflatten(1, config.bottleneck_shape)]
        channels = (3, *config.channels)[::-1]
        for in_channels, out_channels in zip(channels[:-1], channels[1:]):
            layers += [strided_conv(config, True, in_channels, out_channels, device), nn.ReLU()]
        super().__init__(*layers)


class CAE(nn.Module):
    """Encoder and decoder together; train with `reconstruction_loss`.

    ``config.encoder`` chooses the pair: ``cae``, Table I's; ``keypoints``, the spatial-attention
    autoencoder of `toolsense.model.keypoints`. ``generator`` draws the initial weights; ``None``
    leaves them uninitialised, for a model whose weights are loaded next. ``device="meta"``
    builds the layers without memory, for their shapes alone.
    """

    def __init__(self, config: CAEConfig, *, generator: torch.Generator | None,
                 device: torch.device | str = "cpu"):
        super().__init__()
        self.config = config
        keypoints = config.encoder == "keypoints"
        self.encoder: ImageEncoder | KeypointEncoder = (KeypointEncoder if keypoints else ImageEncoder)(config, device)
        self.decoder: nn.Module = (KeypointDecoder if keypoints else ImageDecoder)(config, device)
        if generator is not None:
            _initialise(self, generator)

    def forward(self, images: Tensor) -> Tensor:
        return self.decoder(self.encoder(images))


def reconstruction_loss(reconstruction: Tensor, target: Tensor) -> Tensor:
    """Eq. 1: E = 0.5 * sum of squared errors over every pixel of every image."""
    return 0.5 * (reconstruction - target).square().sum()


def encode_frames(encoder: ImageEncoder | KeypointEncoder, images: np.ndarray, batch_size: int = 256) -> np.ndarray:
    """Features (N, F) float32 of many uint8 frames, in batches to bound memory."""
    parts = [encoder.features(images[start:start + batch_size]).cpu().numpy()
             for start in range(0, len(images), batch_size)]
    if not parts:
        return np.zeros((0, encoder.config.feature_size), dtype=np.float32)
    return np.concatenate(parts).astype(np.float32)
