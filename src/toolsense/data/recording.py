"""Record a full episode: the fixed stirring, the unrecorded gap, a motion part, the judge's verdict.

The motion part comes from a ``MotionPlanner``: any callable that, given the kitchen right after
the gap (spatula gone, state observable through ground truth), returns the motion-part actions
and a JSON-able description of its choices. The scripted demonstrator is one; a user's own
teleoperation replay or policy can be another.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any, Callable

import numpy as np

from ..world.judge import JudgeSettings, StageRecord, TrialMonitor
from ..world.kitchen import Kitchen
from .episodes import MODALITIES, Episode, EpisodeMeta

MotionPlanner = Callable[[Kitchen], tuple[np.ndarray, dict[str, Any]]]


def record_episode(kitchen: Kitchen, seed: int, planner: MotionPlanner, *, repetition: int = 0, preset: str = "",
                   judge: JudgeSettings = JudgeSettings()) -> tuple[Episode, StageRecord]:
    """Run one trial with ``seed`` and keep every step; the verdict goes into the metadata."""
    config = kitchen.config
    kitchen.reset(seed)
    state_reset = kitchen.full_state()
    rows: dict[str, list[np.ndarray]] = {key: [] for key in MODALITIES}
    commands: list[np.ndarray] = []
    qpos: list[np.ndarray] = []

    def keep(observation) -> None:
        for key, value in observation.as_dict().items():
            rows[key].append(value)
        commands.append(kitchen.command)
        qpos.append(kitchen.data.qpos.astype(np.float32))

    kitchen.stir(on_step=keep)
    kitchen.remove_spatula()
    state_motion = kitchen.full_state()
    command_motion = kitchen.command
    actions, choices = planner(kitchen)
    actions = np.asarray(actions, dtype=float)
    if actions.shape != (config.motion_steps, 8):
        raise ValueError(f"motion planner returned actions of shape {actions.shape}, expected ({config.motion_steps}, 8)")
    monitor = TrialMonitor(kitchen, judge)
    for action in actions:
        keep(kitchen.step(action))
        monitor.observe()
    record = monitor.verdict()
    ingredient = kitchen.ingredient
    entry = json.loads(json.dumps(dataclasses.asdict(ingredient), default=str))  # plain JSON types
    meta = EpisodeMeta(
        ingredient=ingredient.name, kind=ingredient.kind.value, amount=kitchen.amount,
        unit=ingredient.kind.amount_unit, seed=int(seed), repetition=int(repetition),
        stir_steps=config.stir_steps, motion_steps=config.motion_steps, preset=preset,
        success=record.success, ingredient_entry=entry, world_config=config.to_dict(),
        demonstrator=choices, stages=record.to_dict(),
    )
    obs = {key: np.stack(value) for key, value in rows.items()}
    episode = Episode(meta, obs, np.stack(commands), np.stack(qpos), state_reset, state_motion, command_motion)
    return episode, record
