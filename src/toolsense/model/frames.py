"""Camera frames as network input: uint8 images to tensors, and the features of an image encoder."""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

from .config import CAEConfig


def images_to_tensor(images: np.ndarray | Tensor, config: CAEConfig,
                     device: torch.device | str = "cpu") -> Tensor:
    """uint8 (N, H, W, 3) -> float (N, 3, H, W) times ``pixel_scale`` (channels-last memory)."""
    tensor = torch.as_tensor(images)
    expected = (config.image_height, config.image_width, 3)
    if tensor.dtype != torch.uint8 or tensor.dim() != 4 or tuple(tensor.shape[1:]) != expected:
        raise ValueError(f"images: expected uint8 (N, {expected[0]}, {expected[1]}, 3), got "
                         f"{tensor.dtype} {tuple(tensor.shape)}")
    return tensor.to(device).permute(0, 3, 1, 2).float().mul_(config.pixel_scale)


class FrameFeatures:
    """What every image encoder offers besides its forward pass: features of uint8 frames."""

    config: CAEConfig

    def features(self, images: np.ndarray | Tensor) -> Tensor:
        """Features of uint8 images (N, H, W, 3), on this encoder's device; no gradient kept."""
        device = next(self.parameters()).device  # type: ignore[attr-defined]
        with torch.no_grad():
            return self(images_to_tensor(images, self.config, device))  # type: ignore[operator]


def strided_conv(config: CAEConfig, transposed: bool, in_channels: int, out_channels: int,
                 device: torch.device | str) -> nn.Module:
    """One of the encoders' strided convolutions (or the decoders' mirrored one), uninitialised."""
    layer_type = nn.ConvTranspose2d if transposed else nn.Conv2d
    return nn.utils.skip_init(layer_type, in_channels, out_channels, config.kernel_size,
                              stride=config.stride, padding=config.padding, device=device)
