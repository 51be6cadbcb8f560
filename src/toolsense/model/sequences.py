"""One recorded sequence as plain arrays: what the model trains on and is checked against."""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass

import numpy as np

from ..errors import ToolsenseError
from .config import FORCE_SIZE, GRIP_SIZE, MOTOR_SIZE, TACTILE_SIZE, CAEConfig


class SequenceFormatError(ToolsenseError, ValueError):
    """A sequence's arrays do not have the shapes, types or values the model needs."""


@dataclass(frozen=True, eq=False)
class SequenceArrays:
    """A 10 Hz sensorimotor sequence (T steps) and what it was recorded with.

    ``image`` is uint8 (T, H, W, 3) RGB; ``joints`` (T, 7) holds the motor values: 6 for the arm
    (its joint angles, or the grip pose: ``ModelConfig.motor_space``) and the gripper opening;
    ``grip`` (T, 1) the grip-strength command; ``force`` (T, 6) the wrist force/torque;
    ``tactile`` (T, 4) the gripper's touch points. ``ingredient`` and ``amount`` label the
    learned Cs(0) of this sequence; ``name`` identifies the episode. ``focus`` (T,) bool,
    optional, marks the steps where the task needs the motion most precisely (in the
    kitchen: the demonstration's tool at work in the pot); ``TrainConfig.mtrnn_focus_weight``
    weighs their errors. It is a training weight derived from the data, not data: the model's
    data fingerprint leaves it out. ``motor_input`` (T, 7), optional, holds the motor values the
    robot was actually sent where they differ from ``joints`` (a recovery demonstration's
    perturbed commands, ``joints`` then being the demonstrator's corrections): the network is fed
    these and asked for ``joints``.
    """

    image: np.ndarray
    joints: np.ndarray
    grip: np.ndarray
    force: np.ndarray
    tactile: np.ndarray
    ingredient: str
    amount: float
    name: str = ""
    focus: np.ndarray | None = None
    motor_input: np.ndarray | None = None

    @property
    def length(self) -> int:
        return int(self.joints.shape[0])

    def blocks(self) -> dict[str, np.ndarray]:
        """The non-image modalities by IO block name."""
        return {"motor": self.joints, "grip": self.grip, "force": self.force,
                "tactile": self.tactile}

    def fed(self) -> "SequenceArrays":
        """The sequence as the network is fed it in training: ``motor_input`` as its motor values."""
        return self if self.motor_input is None else dataclasses.replace(self, joints=self.motor_input, motor_input=None)

    def validate(self, cae: CAEConfig, where: str = "sequence") -> None:
        """Refuse wrong shapes, dtypes or non-finite values with a message naming the array."""
        length = self.length
        if length < 2:
            raise SequenceFormatError(f"{where}: needs at least 2 steps, has {length}")
        image_shape = (length, cae.image_height, cae.image_width, 3)
        if self.image.dtype != np.uint8 or self.image.shape != image_shape:
            raise SequenceFormatError(f"{where}.image: expected uint8 {image_shape}, got "
                                      f"{self.image.dtype} {self.image.shape}")
        for name, size in (("joints", MOTOR_SIZE), ("grip", GRIP_SIZE), ("force", FORCE_SIZE),
                           ("tactile", TACTILE_SIZE), ("motor_input", MOTOR_SIZE)):
            values = getattr(self, name)
            if values is None and name == "motor_input":
                continue
            if not np.issubdtype(values.dtype, np.floating) or values.shape != (length, size):
                raise SequenceFormatError(f"{where}.{name}: expected float ({length}, {size}), "
                                          f"got {values.dtype} {values.shape}")
            if not np.all(np.isfinite(values)):
                raise SequenceFormatError(f"{where}.{name}: contains NaN or infinity")
        if self.focus is not None and (self.focus.dtype != np.bool_ or self.focus.shape != (length,)):
            raise SequenceFormatError(f"{where}.focus: expected bool ({length},), got "
                                      f"{self.focus.dtype} {self.focus.shape}")
        if not isinstance(self.ingredient, str) or not self.ingredient:
            raise SequenceFormatError(f"{where}.ingredient: must be a non-empty string")
        if not isinstance(self.amount, numbers.Real) or not np.isfinite(self.amount):
            raise SequenceFormatError(f"{where}.amount: must be a finite number")
