"""From recorded episodes to the model's training sequences."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..control.motor_space import SlideFrame, motor_values, rise_of_press, slide_frame_of
from ..data.episodes import DatasetError, list_episodes, read_episode
from ..data.images import ImageSizeError, fit_image_size
from ..model.config import MOTOR_SOURCES, MOTOR_SPACES
from ..model.sequences import SequenceArrays
from ..world.kinematics import ArmIK
from ..world.layout import TOOLS, KitchenLayout


def load_sequences(folder: str | Path, image_height: int, image_width: int,
                   motor_source: str = "command", motor_space: str = "joints") -> list[SequenceArrays]:
    """Every valid episode in ``folder`` as a SequenceArrays; the first invalid file stops it.

    ``motor_source`` (``ModelConfig.motor_source``): the motor values are the recorded commands
    (6 joint targets and the gripper opening) or the measured joint angles and opening;
    ``motor_space`` (``ModelConfig.motor_space``): the 6 arm values as joint angles or as the grip
    pose they put the hand in (`toolsense.control.motor_space`), the motion part of a ``slide_frame``
    space in the frame of the demonstrator's slide (`demonstrated_slide_frame`), of a ``task_frame``
    space its scoop too, lowered by the rise the demonstrator gave it. Each sequence's ``focus`` marks
    the motion steps where the tool the episode's demonstrator took works in the pot
    (`work_in_pot`); episodes that do not name their tool get none. A recovery demonstration's
    perturbed commands (``Episode.executed``) become the sequence's ``motor_input`` when the motor
    values are the commands.
    """
    if motor_source not in MOTOR_SOURCES:
        raise ValueError(f"motor_source: expected one of {', '.join(MOTOR_SOURCES)}, got {motor_source!r}")
    if motor_space not in MOTOR_SPACES:
        raise ValueError(f"motor_space: expected one of {', '.join(MOTOR_SPACES)}, got {motor_space!r}")
    paths = list_episodes(folder)
    if not paths:
        raise DatasetError(f"{folder}: no episodes (*.h5)")
    sequences = []
    ik = ArmIK(KitchenLayout())
    for path in paths:
        episode = read_episode(path)
        obs = episode.obs
        try:
            image = fit_image_size(obs["image"], image_height, image_width, f"{path}: field 'obs/image'")
        except ImageSizeError as error:
            raise DatasetError(str(error)) from None
        tool = episode.meta.demonstrator.get("tool")
        focus = work_in_pot(ik, episode.command, tool, episode.meta.stir_steps) if tool in TOOLS else None
        motor = episode.command[:, :7] if motor_source == "command" else obs["joints"]
        # a recovery demonstration: the network is fed the perturbed commands sent, asked for the corrections
        fed = episode.executed[:, :7] if motor_source == "command" and episode.executed is not None else None
        frame = demonstrated_slide_frame(ik.layout, episode.meta.demonstrator, scoops=motor_space == "task_frame")
        stir = episode.meta.stir_steps

        def in_space(values: np.ndarray) -> np.ndarray:
            """The stirring as it is, the motion part in the slide frame of a ``slide_frame`` space."""
            return np.concatenate([motor_values(ik, values[:stir], motor_space),
                                   motor_values(ik, values[stir:], motor_space, frame, values[stir - 1])]).astype(np.float32)

        sequences.append(SequenceArrays(
            image=image,
            joints=in_space(motor),
            grip=obs["grip"].astype(np.float32),
            force=obs["force"].astype(np.float32), tactile=obs["tactile"].astype(np.float32),
            ingredient=episode.meta.ingredient, amount=float(episode.meta.amount), name=path.stem,
            focus=focus,
            motor_input=None if fed is None else in_space(fed),
        ))
    lengths = {s.length for s in sequences}
    if len(lengths) > 1:
        raise DatasetError(f"{folder}: episodes differ in length ({sorted(lengths)}); train on one preset's data")
    return sequences


def demonstrated_slide_frame(layout: KitchenLayout, demonstrator: dict, scoops: bool = False) -> SlideFrame:
    """The frame of the slide an episode's demonstrator made (its recorded choices): the turner
    on a block slides from ``approach_x``, ``approach_y`` to ``end_x``, ``end_y`` heading
    ``yaw_deg``; with ``scoops``, the ladle's scoop raised by how far above the shallow bed's its
    lip was aimed (``lip_press_mm``: `scoop_rise`); anything else, none."""
    if scoops and demonstrator.get("tool") == "ladle" and demonstrator.get("lip_press_mm") is not None:
        return SlideFrame(rise=rise_of_press(float(demonstrator["lip_press_mm"]) / 1000.0))
    if demonstrator.get("tool") != "turner" or demonstrator.get("target_body") is None:
        return SlideFrame()
    return slide_frame_of(layout, (float(demonstrator["approach_x"]), float(demonstrator["approach_y"])),
                          (float(demonstrator["end_x"]), float(demonstrator["end_y"])),
                          math.radians(float(demonstrator["yaw_deg"])))


def work_in_pot(ik: ArmIK, commands: np.ndarray, tool: str, stir_steps: int) -> np.ndarray:
    """(T,) bool: the motion steps (from ``stir_steps`` on) whose commanded joints put ``tool``'s
    working point in the pot, as if held the way the rack presents it: where a centimetre
    decides whether the tool gets under the ingredient (``TrainConfig.mtrnn_focus_weight``)."""
    focus = np.zeros(len(commands), dtype=bool)
    focus[stir_steps:] = ik.layout.inside_pot(ik.working_points(commands[stir_steps:], tool))
    return focus
