"""The CAE + MTRNN model of Saito et al. (RA-L 2021): configuration, training, checkpoints.

Never imports MuJoCo: the model sees only arrays (`SequenceArrays`), so it trains and runs the
same on simulated or real robot data.
"""

from .cae import CAE, ImageDecoder, ImageEncoder, encode_frames
from .checkpoint import ModelFormatError, load_model, save_model
from .config import (EXPERIMENT_2_INPUT_SETS, CAEConfig, ConfigError, Modalities, ModelConfig,
                     MTRNNConfig, RunConfig, TrainConfig)
from .mtrnn import MTRNN, Rollout, mix_feedback, sequence_losses
from .normalize import IONormalizer, MinMaxScaler
from .presets import PRESET_NAMES, preset
from .sequences import SequenceArrays, SequenceFormatError
from .trained import LatentCode, TrainedModel, TrainingCurves, resolve_device
from .training import ProgressEvent, TrainingStateError, rich_progress, train_model

__all__ = [
    "CAE", "CAEConfig", "ConfigError", "EXPERIMENT_2_INPUT_SETS", "IONormalizer", "ImageDecoder",
    "ImageEncoder", "LatentCode", "MTRNN", "MTRNNConfig", "MinMaxScaler", "Modalities",
    "ModelConfig", "ModelFormatError", "PRESET_NAMES", "ProgressEvent", "Rollout", "RunConfig",
    "SequenceArrays", "SequenceFormatError", "TrainConfig", "TrainedModel", "TrainingCurves",
    "TrainingStateError", "encode_frames", "load_model", "mix_feedback", "preset",
    "resolve_device", "rich_progress", "save_model", "sequence_losses", "train_model",
]
