"""From recorded episodes to the model's training sequences."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..data.episodes import DatasetError, list_episodes, read_episode
from ..model.sequences import SequenceArrays


def fit_image_size(images: np.ndarray, height: int, width: int, where: str) -> np.ndarray:
    """Frames at the CAE's input size: unchanged, or block-averaged by a whole factor.

    The paper feeds the camera image to the CAE as it is (128 x 96); small presets record small
    frames, and a CAE narrower still can take them averaged down by an integer factor.
    """
    _, h, w, _ = images.shape
    if (h, w) == (height, width):
        return images
    if h % height or w % width or h // height != w // width:
        raise DatasetError(f"{where}: field 'obs/image': frames of {w}x{h} do not reduce to the model's {width}x{height}")
    factor = h // height
    reduced = images.reshape(images.shape[0], height, factor, width, factor, 3).mean(axis=(2, 4))
    return np.round(reduced).astype(np.uint8)


def load_sequences(folder: str | Path, image_height: int, image_width: int) -> list[SequenceArrays]:
    """Every valid episode in ``folder`` as a SequenceArrays; the first invalid file stops it."""
    paths = list_episodes(folder)
    if not paths:
        raise DatasetError(f"{folder}: no episodes (*.h5)")
    sequences = []
    for path in paths:
        episode = read_episode(path)
        obs = episode.obs
        sequences.append(SequenceArrays(
            image=fit_image_size(obs["image"], image_height, image_width, str(path)),
            joints=obs["joints"].astype(np.float32), grip=obs["grip"].astype(np.float32),
            force=obs["force"].astype(np.float32), tactile=obs["tactile"].astype(np.float32),
            ingredient=episode.meta.ingredient, amount=float(episode.meta.amount), name=path.stem,
        ))
    lengths = {s.length for s in sequences}
    if len(lengths) > 1:
        raise DatasetError(f"{folder}: episodes differ in length ({sorted(lengths)}); train on one preset's data")
    return sequences
