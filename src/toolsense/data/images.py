"""Camera frames at the size a model expects."""

from __future__ import annotations

import numpy as np

from ..errors import ToolsenseError


class ImageSizeError(ToolsenseError, ValueError):
    """Frames that cannot be brought to the model's input size."""


def fit_image_size(images: np.ndarray, height: int, width: int, where: str = "images") -> np.ndarray:
    """Frames (N, H, W, 3) at (height, width): unchanged, or block-averaged by a whole factor.

    The paper feeds the camera image to the CAE as it is (128 x 96); small presets record small
    frames, and a CAE narrower still can take them averaged down by an integer factor.
    """
    _, h, w, _ = images.shape
    if height < 1 or width < 1:
        raise ImageSizeError(f"{where}: the model's image size {width}x{height} is empty")
    if (h, w) == (height, width):
        return images
    if h % height or w % width or h // height != w // width:
        raise ImageSizeError(f"{where}: frames of {w}x{h} do not reduce to the model's {width}x{height}")
    factor = h // height
    reduced = images.reshape(images.shape[0], height, factor, width, factor, 3).mean(axis=(2, 4))
    return np.round(reduced).astype(np.uint8)
