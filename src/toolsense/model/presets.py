"""The named configurations: ``paper`` (the paper's values), ``quick`` (a 2-core CPU), ``tiny`` (tests).

Every value that the paper gives is the paper's in ``paper``; where the paper is silent the choice
is stated here and measured in docs/model.md.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

from ..messages import shown
from .config import (IMAGE_ENCODERS, CAEConfig, ConfigError, Modalities, ModelConfig, MTRNNConfig,
                     RunConfig, TrainConfig)

PresetName = Literal["tiny", "quick", "paper"]
PRESET_NAMES: tuple[str, ...] = ("tiny", "quick", "paper")


def preset(name: str, modalities: Modalities | None = None) -> RunConfig:
    """The named preset; why each value is what it is, with the measurements: docs/model.md.

    - ``paper``: Table I and II sizes, plain gradient descent (lr 1e-4) on the MTRNN (Eqs. 6-7),
      SGD on the CAE for 1000 epochs (Sec. IV-A); the CAE's learning rate and batch size and the
      MTRNN's epoch count are not in the paper and are our choices. CUDA when present.
    - ``quick``: 2-core CPU in tens of minutes: the same MTRNN; a quarter-width CAE on every 10th
      frame; Adam with the MTRNN's gradient norm clipped, 20,000 epochs; generation with 5 % live
      data (feedback rate 0.95).
    - ``tiny``: tiny images and networks, so that the tests train a model in seconds.
    """
    chosen = modalities or Modalities()
    if name == "paper":
        run = RunConfig(
            model=ModelConfig(cae=CAEConfig(), mtrnn=MTRNNConfig(), modalities=chosen),
            train=TrainConfig(cae_optimizer="sgd", cae_learning_rate=1e-6, cae_epochs=1000,
                              cae_batch_size=32, cae_frame_stride=1, mtrnn_optimizer="sgd",
                              mtrnn_learning_rate=1e-4, mtrnn_epochs=100_000,
                              checkpoint_every_s=120.0))
    elif name == "quick":
        run = RunConfig(
            model=ModelConfig(cae=CAEConfig(channels=(8, 16, 32, 64, 128)),
                              mtrnn=MTRNNConfig(feedback_rate_generation=0.95), modalities=chosen),
            train=TrainConfig(cae_optimizer="adam", cae_learning_rate=1e-3, cae_epochs=40,
                              cae_batch_size=32, cae_frame_stride=10, mtrnn_optimizer="adam",
                              mtrnn_learning_rate=1e-3, mtrnn_gradient_clip=0.01,
                              mtrnn_epochs=20_000, checkpoint_every_s=30.0))
    elif name == "tiny":
        run = RunConfig(
            model=ModelConfig(cae=CAEConfig(image_height=12, image_width=16, channels=(4, 8),
                                            hidden_size=16, feature_size=3),
                              mtrnn=MTRNNConfig(fast_size=12, slow_size=3, slow_tau=10.0),
                              modalities=chosen),
            train=TrainConfig(device="cpu", cae_optimizer="adam", cae_learning_rate=3e-3,
                              cae_epochs=3, cae_batch_size=16, cae_frame_stride=2,
                              mtrnn_optimizer="adam", mtrnn_learning_rate=1e-2,
                              mtrnn_gradient_clip=0.01, mtrnn_epochs=300,
                              checkpoint_every_s=1.0))
    else:
        raise ConfigError(f"config field 'preset': must be one of {', '.join(PRESET_NAMES)}, "
                          f"got {shown(name)}")
    return run


def with_image_encoder(run: RunConfig, encoder: str) -> RunConfig:
    """``run`` with its image encoder swapped: ``cae`` leaves it as it is; ``keypoints`` puts the
    spatial-attention autoencoder in the CAE's place, sized for the preset's images.

    The keypoint encoder keeps the CAE's feature count (15 at Table I's size: 5 points, 5 global
    features), so the MTRNN and its IO layer are the same size. Its attention map is a quarter of
    the image each way (two strided convolutions: 24 x 32 at 128 x 96), fine enough to place a
    block to 4 pixels before the softmax interpolates between cells.
    """
    if encoder not in IMAGE_ENCODERS:
        raise ConfigError(f"config field 'cae.encoder': must be one of {', '.join(IMAGE_ENCODERS)}, "
                          f"got {shown(encoder)}")
    if encoder == "cae":
        return run
    cae = run.model.cae
    small = cae.image_height < 32
    keypoint_cae = dataclasses.replace(
        cae, encoder="keypoints", channels=(4, 8) if small else (16, 32),
        hidden_size=8 if small else 64, keypoints=max(1, cae.feature_size // 3),
        feature_size=cae.feature_size)
    return dataclasses.replace(run, model=dataclasses.replace(run.model, cae=keypoint_cae))
