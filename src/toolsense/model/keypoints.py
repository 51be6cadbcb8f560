"""A spatial-attention image autoencoder: features that say *where* things are.

The CAE of Table I squeezes a frame into 15 global features, which say what the scene looks like
but hardly where a block lies or where the held tool is. This encoder, after deep spatial
autoencoders (Finn et al., ICRA 2016) and SARNN (Ichiwara et al., ICRA 2022), ends in a spatial
softmax: each of ``keypoints`` channels of a convolutional feature map becomes a distribution over
the map, and its expected position (x, y), in [0, 1] of the image's width and height, is a
feature. The remaining ``feature_size - 2 * keypoints`` features are global (a pooled summary
through a sigmoid, as the CAE's centre layer), so the colour and texture that tell ingredients
apart are not lost. The decoder paints a Gaussian heat map at each keypoint, adds the global
features and two coordinate channels (so it can draw the static kitchen wherever it stands), and
deconvolves back to the image; the loss is Eq. 1, as for the CAE.

Layout of the feature vector: x_1, y_1, ..., x_K, y_K, then the global features; every value lies
in [0, 1], so the MTRNN's IO scaling treats them like the CAE's.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from .config import CAEConfig
from .frames import FrameFeatures, strided_conv


def _cell_centres(height: int, width: int, like: Tensor) -> tuple[Tensor, Tensor]:
    """x and y of a map's cell centres in [0, 1]: (j + 0.5) / w and (i + 0.5) / h."""
    xs = (torch.arange(width, dtype=like.dtype, device=like.device) + 0.5) / width
    ys = (torch.arange(height, dtype=like.dtype, device=like.device) + 0.5) / height
    return xs, ys


def spatial_softmax_points(logits: Tensor, temperature: float = 1.0) -> Tensor:
    """Expected (x, y) positions (N, K, 2), in [0, 1], of the softmax of logits (N, K, h, w).

    Positions are those of the cell centres, (j + 0.5) / w and (i + 0.5) / h, so a distribution
    peaked on one cell returns that cell's centre.
    """
    batch, count, height, width = logits.shape
    weights = torch.softmax(logits.reshape(batch, count, height * width) / temperature, dim=-1)
    weights = weights.reshape(batch, count, height, width)
    xs, ys = _cell_centres(height, width, logits)
    x = (weights.sum(dim=2) * xs).sum(dim=-1)
    y = (weights.sum(dim=3) * ys).sum(dim=-1)
    return torch.stack([x, y], dim=-1)


def gaussian_heatmaps(points: Tensor, height: int, width: int, sigma: float) -> Tensor:
    """Heat maps (N, K, h, w) with a Gaussian of std ``sigma`` (in [0, 1] units) at each point."""
    xs, ys = _cell_centres(height, width, points)
    dx = (xs[None, None, None, :] - points[..., 0, None, None]) ** 2
    dy = (ys[None, None, :, None] - points[..., 1, None, None]) ** 2
    return torch.exp(-(dx + dy) / (2.0 * sigma ** 2))


def _coordinates(height: int, width: int, like: Tensor) -> Tensor:
    ys = torch.linspace(-1.0, 1.0, height, dtype=like.dtype, device=like.device)
    xs = torch.linspace(-1.0, 1.0, width, dtype=like.dtype, device=like.device)
    grid_y, grid_x = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([grid_x, grid_y])


class KeypointEncoder(FrameFeatures, nn.Module):
    """Image (N, 3, H, W) in [0, 1] -> features (N, F): K keypoints (x, y) then global features."""

    def __init__(self, config: CAEConfig, device: torch.device | str = "cpu"):
        super().__init__()
        self.config = config
        channels = (3, *config.channels)
        layers: list[nn.Module] = []
        for in_channels, out_channels in zip(channels[:-1], channels[1:]):
            layers += [strided_conv(config, False, in_channels, out_channels, device), nn.ReLU()]
        last = config.channels[-1]
        layers += [nn.utils.skip_init(nn.Conv2d, last, last, 3, padding=1, device=device), nn.ReLU()]
        self.trunk = nn.Sequential(*layers)
        self.attention = nn.utils.skip_init(nn.Conv2d, last, config.keypoints, 1, device=device)
        self.global_head = nn.Sequential(
            nn.AdaptiveAvgPool2d(1), nn.Flatten(),
            nn.utils.skip_init(nn.Linear, last, config.hidden_size, device=device), nn.ReLU(),
            nn.utils.skip_init(nn.Linear, config.hidden_size, config.global_feature_size, device=device),
            nn.Sigmoid())
        self.global_head[4].is_centre = True

    def forward(self, images: Tensor) -> Tensor:
        maps = self.trunk(images)
        points = spatial_softmax_points(self.attention(maps), self.config.keypoint_temperature)
        return torch.cat([points.flatten(1), self.global_head(maps)], dim=1)


class KeypointDecoder(nn.Module):
    """Features (N, F) -> reconstruction (N, 3, H, W): heat maps, global features and coordinates
    on the attention map, then transposed convolutions mirroring the encoder's."""

    def __init__(self, config: CAEConfig, device: torch.device | str = "cpu"):
        super().__init__()
        self.config = config
        last = config.channels[-1]
        _, self.map_height, self.map_width = config.bottleneck_shape
        self.global_in = nn.Sequential(
            nn.utils.skip_init(nn.Linear, config.global_feature_size, last, device=device), nn.ReLU())
        layers: list[nn.Module] = [
            nn.utils.skip_init(nn.Conv2d, config.keypoints + last + 2, last, 3, padding=1, device=device),
            nn.ReLU()]
        channels = (3, *config.channels)[::-1]
        for index, (in_channels, out_channels) in enumerate(zip(channels[:-1], channels[1:])):
            layers.append(strided_conv(config, True, in_channels, out_channels, device))
            layers.append(nn.ReLU() if index < len(channels) - 2 else nn.Sigmoid())
        self.body = nn.Sequential(*layers)

    def forward(self, features: Tensor) -> Tensor:
        count = self.config.keypoints
        points = features[:, :2 * count].reshape(-1, count, 2)
        heat = gaussian_heatmaps(points, self.map_height, self.map_width, self.config.keypoint_sigma)
        summary = self.global_in(features[:, 2 * count:])[:, :, None, None]
        summary = summary.expand(-1, -1, self.map_height, self.map_width)
        grid = _coordinates(self.map_height, self.map_width, features).expand(len(features), -1, -1, -1)
        return self.body(torch.cat([heat, summary, grid], dim=1))
