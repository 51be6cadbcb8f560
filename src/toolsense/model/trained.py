"""A trained model as the rest of the system uses it: CAE, MTRNN, scaling and learned Cs(0)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

from .cae import CAE, encode_frames
from .config import ModelConfig, RunConfig
from .mtrnn import MTRNN, Rollout
from .normalize import IONormalizer, assemble_io, split_io
from .sequences import SequenceArrays


def resolve_device(name: str) -> torch.device:
    """``auto`` is CUDA when a GPU is present, else CPU; any other name is taken as given."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


@dataclass(frozen=True)
class LatentCode:
    """The learned Cs(0) of one training sequence and what that sequence was."""

    index: int
    name: str
    ingredient: str
    amount: float
    initial_slow_state: tuple[float, ...]


@dataclass(frozen=True)
class TrainingCurves:
    """Loss per epoch: the summed Eq. 1 / Eq. 5 loss and the same per data value."""

    cae_loss: tuple[float, ...] = ()
    cae_loss_per_value: tuple[float, ...] = ()
    mtrnn_loss: tuple[float, ...] = ()
    mtrnn_loss_per_value: tuple[float, ...] = ()


@dataclass(frozen=True)
class ContinuedFrom:
    """Which finished model a continued training started from."""

    model: str | None
    mtrnn_digest: str


@dataclass(eq=False)
class TrainedModel:
    """Everything needed to perceive and act: built by `train_model` or `load_model`.

    ``cae`` is None when the image modality is off (the model then never sees images).
    ``latent_codes[i]`` is the Cs(0) learned for training sequence i.
    """

    config: RunConfig
    cae: CAE | None
    mtrnn: MTRNN
    normalizer: IONormalizer
    latent_codes: tuple[LatentCode, ...]
    data_fingerprint: str
    curves: TrainingCurves = field(default_factory=TrainingCurves)
    # Provenance of a continued training (``train_model(start_from=...)``): the start model's
    # folder (None if it was never saved) and a digest of its MTRNN weights and Cs(0) table.
    continued_from: ContinuedFrom | None = None
    # The folder this model was read from (not saved): names it in messages.
    source: str | None = None

    @property
    def device(self) -> torch.device:
        return self.mtrnn.weight.device

    def encode_images(self, images: np.ndarray, batch_size: int = 256) -> np.ndarray:
        """CAE features (N, 15) float32 of uint8 images (N, H, W, 3)."""
        if self.cae is None:
            raise ValueError("encode_images: this model was trained without the image modality")
        return encode_frames(self.cae.encoder, images, batch_size)

    def io_matrix(self, sequence: SequenceArrays, image_features: np.ndarray | None = None
                  ) -> np.ndarray:
        """The MTRNN's (T, io) input/target matrix of a sequence: features and scaled data.

        Pass ``image_features`` when they are already computed, to skip the CAE.
        """
        sequence.validate(self.config.model.cae)
        if self.config.model.modalities.image and image_features is None:
            image_features = self.encode_images(sequence.image)
        return io_matrix(self.config.model, self.normalizer, sequence, image_features)

    def split_io(self, io_values: np.ndarray | Tensor) -> dict[str, np.ndarray]:
        """Model IO values (..., io) back to per-modality arrays in data units."""
        if isinstance(io_values, Tensor):
            io_values = io_values.detach().cpu().numpy()
        return split_io(self.config.model.io_layout, self.normalizer, io_values)

    def initial_slow_states(self) -> Tensor:
        """The learned Cs(0) table (num_sequences, slow) on the model's device."""
        table = np.array([code.initial_slow_state for code in self.latent_codes],
                         dtype=np.float32).reshape(len(self.latent_codes), -1)
        return torch.as_tensor(table, device=self.device)

    def rollout(self, initial_slow_state: Tensor, observations: np.ndarray | Tensor,
                feedback_rate: float, steps: int | None = None) -> Rollout:
        """`MTRNN.rollout` on IO matrices (B, L, io) or one (L, io)."""
        observed = torch.as_tensor(observations, dtype=torch.float32, device=self.device)
        if observed.dim() == 2:
            observed = observed.unsqueeze(0)
        return self.mtrnn.rollout(initial_slow_state.to(self.device, torch.float32), observed,
                                  feedback_rate, steps)

    def perception_losses(self, candidate_slow_states: Tensor, observations: np.ndarray | Tensor,
                          sensor_weights: tuple[float, ...] | None = None) -> Tensor:
        """Eq. 8 for K candidates (K, slow) over IO observations T(0) .. T(t_ap), (L, io).

        ``sensor_weights``: one per index of ``config.model.sensor_indices`` (default 1 each)."""
        observed = torch.as_tensor(observations, dtype=torch.float32, device=self.device)
        return self.mtrnn.perception_losses(candidate_slow_states, observed,
                                            self.config.model.sensor_indices, sensor_weights=sensor_weights)


def io_matrix(config: ModelConfig, normalizer: IONormalizer, sequence: SequenceArrays,
              image_features: np.ndarray | None) -> np.ndarray:
    """The (T, io) matrix of a sequence in the layout of ``config`` from its CAE features."""
    blocks = sequence.blocks()
    if config.modalities.image:
        if image_features is None:
            raise ValueError("io_matrix: the image modality needs the CAE features")
        blocks["image"] = image_features
    return assemble_io(config.io_layout, normalizer, blocks)


def latent_codes_for(sequences: Sequence[SequenceArrays], table: Tensor) -> tuple[LatentCode, ...]:
    """Label each row of a learned Cs(0) table with its training sequence."""
    rows = table.detach().cpu().to(torch.float32).numpy()
    return tuple(LatentCode(index=i, name=seq.name, ingredient=seq.ingredient,
                            amount=float(seq.amount),
                            initial_slow_state=tuple(float(v) for v in rows[i]))
                 for i, seq in enumerate(sequences))
