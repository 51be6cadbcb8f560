"""Configuration of the CAE + MTRNN model and of its training, with presets.

Every configuration is a frozen dataclass that validates itself on construction and round-trips
through JSON, so a model directory records exactly what produced it. Validation errors are one
line and name the offending field (``ConfigError``).

Sizes follow the paper (Saito et al., RA-L 2021): Table I for the CAE, Table II for the MTRNN.
The MTRNN's IO size is not a setting: it follows from the modalities (motor 7 and grip 1 always,
plus 15 image features, 6 force and 4 tactile dimensions when enabled), 33 for the full set.
"""

from __future__ import annotations

import dataclasses
import json
import typing
from dataclasses import dataclass, field
from typing import Any, Literal

from ..errors import ToolsenseError
from ..messages import finite_number, shown, shown_name

MOTOR_SIZE = 7
"""6 arm joint angles + 1 gripper angle."""
GRIP_SIZE = 1
FORCE_SIZE = 6
TACTILE_SIZE = 4

IMAGE_ENCODERS: tuple[str, ...] = ("cae", "keypoints")
IO_BLOCK_NAMES: tuple[str, ...] = ("image", "motor", "tactile", "force", "grip")
"""The IO layer's blocks in Table II's order (disabled modalities are left out of a model's)."""
MOTOR_SOURCES: tuple[str, ...] = ("command", "observed")
MOTOR_SPACES: tuple[str, ...] = ("joints", "grip_pose", "slide_frame", "task_frame")
OptimizerName = Literal["sgd", "adam"]


class ConfigError(ToolsenseError, ValueError):
    """A configuration value is invalid; the message names the field."""


def _fail(path: str, message: str, value: Any) -> typing.NoReturn:
    raise ConfigError(f"config field '{path}': {message}, got {shown(value)}")


def _positive_int(path: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        _fail(path, "must be a positive integer", value)


def _number(path: str, value: Any, low: float | None = None, high: float | None = None,
            low_open: bool = False) -> None:
    if finite_number(value) is None:
        _fail(path, "must be a finite number", value)
    if low is not None and (value <= low if low_open else value < low):
        _fail(path, f"must be {'>' if low_open else '>='} {low}", value)
    if high is not None and value > high:
        _fail(path, f"must be <= {high}", value)


@dataclass(frozen=True)
class CAEConfig:
    """Convolutional autoencoder (Table I): convs with ``channels`` -> FC hidden -> features -> mirror.

    Images enter as uint8 in [0, 255] and are multiplied by ``pixel_scale`` (default 1/255, so the
    network sees and reconstructs [0, 1]); the paper feeds raw images and does not state a scale.

    ``encoder``: ``cae``, Table I's autoencoder; ``keypoints``, a spatial-attention autoencoder
    (`toolsense.model.keypoints`) whose first ``2 * keypoints`` features are the (x, y) positions
    of ``keypoints`` spatial-softmax points (at ``keypoint_temperature``) on the map after the
    ``channels`` convolutions, the rest global features; its decoder paints each point as a
    Gaussian of std ``keypoint_sigma`` (in image widths and heights).
    """

    image_height: int = 96
    image_width: int = 128
    channels: tuple[int, ...] = (32, 64, 128, 256, 512)
    kernel_size: int = 4
    stride: int = 2
    padding: int = 1
    hidden_size: int = 254
    feature_size: int = 15
    pixel_scale: float = 1.0 / 255.0
    encoder: str = "cae"
    keypoints: int = 5
    keypoint_temperature: float = 1.0
    keypoint_sigma: float = 0.05

    def __post_init__(self) -> None:
        for name in ("image_height", "image_width", "kernel_size", "stride", "hidden_size",
                     "feature_size"):
            _positive_int(f"cae.{name}", getattr(self, name))
        if isinstance(self.padding, bool) or not isinstance(self.padding, int) or self.padding < 0:
            _fail("cae.padding", "must be a non-negative integer", self.padding)
        if not isinstance(self.channels, tuple) or not self.channels:
            _fail("cae.channels", "must be a non-empty list of positive integers", self.channels)
        for width in self.channels:
            _positive_int("cae.channels", width)
        _number("cae.pixel_scale", self.pixel_scale, 0.0, low_open=True)
        if self.encoder not in IMAGE_ENCODERS:
            _fail("cae.encoder", f"must be one of {', '.join(IMAGE_ENCODERS)}", self.encoder)
        _positive_int("cae.keypoints", self.keypoints)
        _number("cae.keypoint_temperature", self.keypoint_temperature, 0.0, low_open=True)
        _number("cae.keypoint_sigma", self.keypoint_sigma, 0.0, low_open=True)
        if self.encoder == "keypoints" and self.feature_size <= 2 * self.keypoints:
            _fail("cae.feature_size", f"must exceed twice cae.keypoints ({self.keypoints}): the "
                  "rest are the global features", self.feature_size)
        _, height, width = self.bottleneck_shape
        for name, size, encoded in (("image_height", self.image_height, height),
                                    ("image_width", self.image_width, width)):
            if encoded < 1 or self._decoded_size(encoded) != size:
                _fail(f"cae.{name}", f"must survive {len(self.channels)} convolutions and their "
                      f"mirrored deconvolutions (e.g. a multiple of "
                      f"{self.stride ** len(self.channels)})", size)

    def _conv_out(self, size: int) -> int:
        return (size + 2 * self.padding - self.kernel_size) // self.stride + 1

    def _decoded_size(self, size: int) -> int:
        for _ in self.channels:
            size = (size - 1) * self.stride - 2 * self.padding + self.kernel_size
        return size

    @property
    def global_feature_size(self) -> int:
        """The keypoint encoder's global features (after the 2 K point coordinates)."""
        return self.feature_size - 2 * self.keypoints

    @property
    def bottleneck_shape(self) -> tuple[int, int, int]:
        """(channels, height, width) after the last convolution; (512, 3, 4) for Table I."""
        height, width = self.image_height, self.image_width
        for _ in self.channels:
            height, width = self._conv_out(height), self._conv_out(width)
        return self.channels[-1], height, width


@dataclass(frozen=True)
class MTRNNConfig:
    """MTRNN layers and time constants (Table II) and the feedback rates of Eq. 4.

    The paper's Table II labels both context rows "Cf"; the 10-node, tau-70 row is the slow
    context Cs. A feedback rate alpha is the share of the network's own prediction in the IO
    input: 0.9 in training, 1.0 (closed loop) in active perception, 0.8 in motion generation.
    """

    fast_size: int = 100
    slow_size: int = 10
    io_tau: float = 2.0
    fast_tau: float = 5.0
    slow_tau: float = 70.0
    feedback_rate_train: float = 0.9
    feedback_rate_perception: float = 1.0
    feedback_rate_generation: float = 0.8

    def __post_init__(self) -> None:
        _positive_int("mtrnn.fast_size", self.fast_size)
        _positive_int("mtrnn.slow_size", self.slow_size)
        for name in ("io_tau", "fast_tau", "slow_tau"):
            _number(f"mtrnn.{name}", getattr(self, name), 1.0)
        for name in ("feedback_rate_train", "feedback_rate_perception", "feedback_rate_generation"):
            _number(f"mtrnn.{name}", getattr(self, name), 0.0, 1.0)


def parse_names(text: str) -> tuple[str, ...]:
    """``"image,force"`` or ``"image+force"`` (the CLI's spellings of a list of names) as names."""
    return tuple(part.strip() for part in text.replace("+", ",").split(",") if part.strip())


@dataclass(frozen=True)
class IOBlock:
    """One modality's slice of the MTRNN IO vector."""

    name: str
    start: int
    stop: int

    @property
    def size(self) -> int:
        return self.stop - self.start


@dataclass(frozen=True)
class Modalities:
    """Which sensor modalities enter the MTRNN IO layer; motor (7) and grip (1) always do.

    The IO vector is ordered as in Table II: image features, motor, tactile, force, grip (disabled
    blocks are left out). Image features, tactile and force are the "sensor" dimensions of Eq. 8.
    """

    image: bool = True
    force: bool = True
    tactile: bool = True

    def __post_init__(self) -> None:
        for name in ("image", "force", "tactile"):
            if not isinstance(getattr(self, name), bool):
                _fail(f"modalities.{name}", "must be true or false", getattr(self, name))
        if not (self.image or self.force or self.tactile):
            _fail("modalities", "at least one of image, force, tactile must be enabled "
                  "(active perception needs a sensor)", self.label)

    @classmethod
    def parse(cls, text: str) -> Modalities:
        """Parse ``"image,force,tactile"`` or ``"image+force"`` (the CLI's spelling)."""
        names = parse_names(text)
        unknown = sorted(set(names) - {"image", "force", "tactile"})
        if unknown:
            _fail("modalities", "names must be among image, force, tactile", ",".join(unknown))
        return cls(image="image" in names, force="force" in names, tactile="tactile" in names)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n in ("image", "force", "tactile") if getattr(self, n))

    @property
    def label(self) -> str:
        """``image+force+tactile`` etc., the paper's naming of experiment 2's input sets."""
        return "+".join(n for n in ("image", "force", "tactile") if getattr(self, n))

    def io_layout(self, feature_size: int) -> tuple[IOBlock, ...]:
        sizes = [("image", feature_size if self.image else 0), ("motor", MOTOR_SIZE),
                 ("tactile", TACTILE_SIZE if self.tactile else 0),
                 ("force", FORCE_SIZE if self.force else 0), ("grip", GRIP_SIZE)]
        blocks, start = [], 0
        for name, size in sizes:
            if size:
                blocks.append(IOBlock(name, start, start + size))
                start += size
        return tuple(blocks)

    def io_size(self, feature_size: int) -> int:
        return self.io_layout(feature_size)[-1].stop

    def sensor_blocks(self, feature_size: int) -> tuple[IOBlock, ...]:
        """The IO blocks of image features, tactile and force: what Eq. 8's loss compares."""
        return tuple(block for block in self.io_layout(feature_size) if block.name in ("image", "tactile", "force"))

    def sensor_indices(self, feature_size: int) -> tuple[int, ...]:
        """IO indices of the sensor blocks: the dimensions of Eq. 8's loss."""
        return tuple(i for block in self.sensor_blocks(feature_size) for i in range(block.start, block.stop))


EXPERIMENT_2_INPUT_SETS: tuple[Modalities, ...] = (
    Modalities(image=True, force=True, tactile=True),
    Modalities(image=True, force=True, tactile=False),
    Modalities(image=True, force=False, tactile=True),
    Modalities(image=True, force=False, tactile=False),
    Modalities(image=False, force=True, tactile=True),
)
"""The five input sets compared in experiment 2, the proposed one first."""


@dataclass(frozen=True)
class ModelConfig:
    """Everything that fixes the model's shapes and what its motor dimensions mean (docs/model.md)."""

    cae: CAEConfig = field(default_factory=CAEConfig)  # the image encoder (Table I)
    mtrnn: MTRNNConfig = field(default_factory=MTRNNConfig)  # the recurrent network (Table II)
    modalities: Modalities = field(default_factory=Modalities)  # which sensors enter (experiment 2)
    # the 7 motor values: "command", the joint targets and opening sent (the servos lag them), or
    # "observed", the measured angles and opening (the paper's robot, whose stiff arm does not lag)
    motor_source: str = "command"
    # the arm's 6 values: "joints", the joint angles (as published), or "grip_pose", the grip
    # point's position (m) and rotation vector (rad) from the upright hand, joints then by IK, or
    # "slide_frame", that pose seen from the turner's slide while it works in the pot (the loop lines
    # the slide up with the block: toolsense.control.motor_space.SlideFrame), or "task_frame", the
    # slide frame and the ladle's scoop seen from the height the bed calls for (SlideFrame.rise)
    motor_space: str = "joints"
    # The training data's range of every motor, grip, force and tactile value maps to
    # [-scaled_bound, scaled_bound] (the paper: 0.9). The IO layer's outputs saturate toward +-1, so a
    # value the demonstrations hold at an end of its range (the elbow while the tool works on the
    # pot's bottom) is reached only with a saturated unit, and the network falls short of it;
    # a smaller bound leaves it steeper ground (docs/model.md).
    scaled_bound: float = 0.9

    def __post_init__(self) -> None:
        if not (isinstance(self.scaled_bound, float) and 0.0 < self.scaled_bound <= 0.9):
            _fail("model.scaled_bound", "must be a number in (0, 0.9]", self.scaled_bound)
        if self.motor_source not in MOTOR_SOURCES:
            _fail("model.motor_source", f"must be one of {', '.join(MOTOR_SOURCES)}", self.motor_source)
        if self.motor_space not in MOTOR_SPACES:
            _fail("model.motor_space", f"must be one of {', '.join(MOTOR_SPACES)}", self.motor_space)

    @property
    def io_layout(self) -> tuple[IOBlock, ...]:
        return self.modalities.io_layout(self.cae.feature_size)

    @property
    def io_size(self) -> int:
        return self.modalities.io_size(self.cae.feature_size)

    @property
    def sensor_blocks(self) -> tuple[IOBlock, ...]:
        return self.modalities.sensor_blocks(self.cae.feature_size)

    @property
    def sensor_indices(self) -> tuple[int, ...]:
        return self.modalities.sensor_indices(self.cae.feature_size)


CAE_PRECISIONS = ("float32", "bfloat16")


@dataclass(frozen=True)
class TrainConfig:
    """How the CAE and then the MTRNN are trained; the settings beyond the paper are off by default.

    The MTRNN is trained full-batch (all sequences, whole length, one update per epoch: Eq. 6's n
    counts epochs) on Eq. 5's summed loss; the CAE in mini-batches on Eq. 1's. What each setting
    beyond the paper did in the closed loop is measured in docs/model.md.
    """

    seed: int = 0  # of every generator in training: the same seed trains the same model
    device: str = "auto"  # "auto" (CUDA when present), "cpu", "cuda" or "cuda:N"
    cae_optimizer: OptimizerName = "adam"
    cae_learning_rate: float = 1e-3
    cae_momentum: float = 0.0  # for "sgd"
    cae_epochs: int = 20
    cae_batch_size: int = 32
    cae_frame_stride: int = 1  # the CAE trains on every n-th frame of every sequence
    # "bfloat16": the CAE trains in channels-last memory under bfloat16 autocast (the weights, the
    # optimiser and the loss stay float32), about a quarter faster on a CPU with bf16 units
    # (benchmarks/train_speed.py); "float32": as published
    cae_precision: str = "float32"
    mtrnn_optimizer: OptimizerName = "adam"
    mtrnn_learning_rate: float = 1e-3
    # cap on the global gradient norm (weights, biases, Cs(0)) per data value B (L-1) io, so that it
    # does not depend on the data's size; stops Adam's loss spikes on 433-step BPTT; 0: off
    mtrnn_gradient_clip: float = 0.0
    mtrnn_epochs: int = 1000
    mtrnn_final_learning_rate: float | None = None  # anneal along a half cosine to this; None: constant
    mtrnn_motor_weight: float = 1.0  # weight of the motor and grip errors in Eq. 5 (1: as published)
    # weight of every error at the steps a sequence marks as its focus (``SequenceArrays.focus``:
    # in the kitchen, while the demonstration's tool works in the pot); 1: as published
    mtrnn_focus_weight: float = 1.0
    # std of Gaussian noise added afresh each epoch to the data Eq. 4 feeds in, on these IO blocks,
    # with Eq. 5's error against the clean data (the EIPL recipe), in the IO layer's normalised
    # units; the image block's falls on the CAE features, not the pixels; 0: none, as published
    mtrnn_input_noise: float = 0.0
    mtrnn_input_noise_blocks: tuple[str, ...] = ("image", "motor", "grip")
    checkpoint_every_s: float = 30.0  # wall time between resumable checkpoints (0: every epoch)

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            _fail("train.seed", "must be a non-negative integer", self.seed)
        if not isinstance(self.device, str) or not (
                self.device in ("auto", "cpu", "cuda") or (
                    self.device.startswith("cuda:") and self.device[5:].isdecimal())):
            _fail("train.device", "must be auto, cpu, cuda or cuda:N", self.device)
        if self.cae_precision not in CAE_PRECISIONS:
            _fail("train.cae_precision", f"must be {' or '.join(CAE_PRECISIONS)}", self.cae_precision)
        for name in ("cae_optimizer", "mtrnn_optimizer"):
            if getattr(self, name) not in ("sgd", "adam"):
                _fail(f"train.{name}", "must be sgd or adam", getattr(self, name))
        for name in ("cae_learning_rate", "mtrnn_learning_rate"):
            _number(f"train.{name}", getattr(self, name), 0.0, low_open=True)
        _number("train.cae_momentum", self.cae_momentum, 0.0, 1.0)
        _number("train.mtrnn_gradient_clip", self.mtrnn_gradient_clip, 0.0)
        if self.mtrnn_final_learning_rate is not None:
            _number("train.mtrnn_final_learning_rate", self.mtrnn_final_learning_rate, 0.0,
                    self.mtrnn_learning_rate)
        _number("train.mtrnn_motor_weight", self.mtrnn_motor_weight, 0.0, low_open=True)
        _number("train.mtrnn_focus_weight", self.mtrnn_focus_weight, 0.0, low_open=True)
        _number("train.mtrnn_input_noise", self.mtrnn_input_noise, 0.0)
        if not isinstance(self.mtrnn_input_noise_blocks, tuple) or not all(
                name in IO_BLOCK_NAMES for name in self.mtrnn_input_noise_blocks):
            _fail("train.mtrnn_input_noise_blocks", f"must be a list of IO blocks among "
                  f"{', '.join(IO_BLOCK_NAMES)}", self.mtrnn_input_noise_blocks)
        for name in ("cae_epochs", "cae_batch_size", "cae_frame_stride", "mtrnn_epochs"):
            _positive_int(f"train.{name}", getattr(self, name))
        _number("train.checkpoint_every_s", self.checkpoint_every_s, 0.0)


@dataclass(frozen=True)
class RunConfig:
    """A model configuration together with how to train it; what a preset names."""

    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict[str, Any]:
        return config_to_dict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, data: Any) -> RunConfig:
        return config_from_dict(cls, data)

    @classmethod
    def from_json(cls, text: str) -> RunConfig:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise ConfigError(f"config: not valid JSON ({error})") from None
        except RecursionError:
            raise ConfigError("config: not valid JSON (nested too deeply)") from None
        return cls.from_dict(data)

    def with_modalities(self, modalities: Modalities) -> RunConfig:
        return dataclasses.replace(self, model=dataclasses.replace(self.model,
                                                                   modalities=modalities))


def config_to_dict(config: Any) -> dict[str, Any]:
    """A JSON-ready dict of any config dataclass (tuples become lists)."""
    return json.loads(json.dumps(dataclasses.asdict(config)))


# Fields added after models were first saved; their defaults reproduce the earlier behaviour.
LATER_FIELDS = frozenset({"mtrnn_final_learning_rate", "mtrnn_motor_weight", "mtrnn_focus_weight", "motor_space",
                          "scaled_bound", "mtrnn_input_noise", "mtrnn_input_noise_blocks", "encoder", "keypoints",
                          "keypoint_temperature", "keypoint_sigma", "cae_precision"})


def config_from_dict(cls: type, data: Any, path: str = "") -> Any:
    """Build ``cls`` from a dict, refusing unknown or missing keys and wrong types by field name."""
    label = path or "config"
    if not isinstance(data, dict):
        _fail(label, "must be an object", data)
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted((key for key in data if key not in names), key=str)
    if unknown:
        _fail(f"{path + '.' if path else ''}{shown_name(unknown[0])}", "is not a known field",
              data[unknown[0]])
    values: dict[str, Any] = {}
    for name in names:
        key = f"{path + '.' if path else ''}{name}"
        if name not in data and name in LATER_FIELDS:
            continue  # a file written before the field existed: its default is how it was made
        if name not in data:
            raise ConfigError(f"config field '{key}': is missing")
        values[name] = _convert(hints[name], data[name], key)
    return cls(**values)


def _convert(hint: Any, value: Any, path: str) -> Any:
    """Turn a JSON value into the field's type; the dataclass's own checks judge its range."""
    if dataclasses.is_dataclass(hint):
        return config_from_dict(hint, value, path)
    if typing.get_origin(hint) is tuple:
        if not isinstance(value, list):
            _fail(path, "must be a list", value)
        return tuple(value)
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        number = finite_number(value)  # None for an int too big for a float: refused below
        return value if number is None else number
    if hint in (int, str, bool) and (not isinstance(value, hint) or
                                     (hint is int and isinstance(value, bool))):
        _fail(path, f"must be of type {hint.__name__}", value)
    return value
