"""Record a full episode: the fixed stirring, the unrecorded gap, a motion part, the judge's verdict.

The motion part comes from a ``MotionPlanner``: any callable that, given the kitchen right after
the gap (spatula gone, state observable through ground truth), returns the motion-part actions
and a JSON-able description of its choices. The scripted demonstrator is one; a user's own
teleoperation replay or policy can be another. Instead of the actions it may return a
``MotionExecution``, which gives each step's command from the kitchen as it is then: what the
demonstrator means to do (recorded as the episode's command) and what is sent (recorded as
``executed`` where the two differ: a demonstration perturbed on purpose, and its recovery).
The description goes into the episode once the motion part has run, so an execution may add to
it what only the motion shows (the demonstrator counts the slides it tried again).

A planner that needs what the robot sensed while stirring (a learned policy searching its latent
state) may have a ``watch_stirring(observation, command)`` method, and an execution that needs
each motion step's observation an ``observe(observation, command)`` method; ``record_episode``
calls them with every observation and the command in force when it was taken.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any, Callable, Protocol

import numpy as np

from ..world.judge import JudgeSettings, StageRecord, TrialMonitor
from ..world.kitchen import Kitchen
from ..world.truth import KitchenTruth
from .episodes import MODALITIES, Episode, EpisodeMeta



class MotionExecution(Protocol):
    """A motion part commanded step by step from the live kitchen."""

    def __len__(self) -> int: ...

    def __call__(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        """(the demonstrator's command, the command sent) for ``step``."""
        ...


def _hook(owner: object, name: str) -> Callable[[Any, np.ndarray], None]:
    """``owner``'s optional observation hook (see the module's docstring), or one that does nothing."""
    hook = getattr(owner, name, None)
    return hook if callable(hook) else (lambda observation, command: None)


MotionPlanner = Callable[[Kitchen], tuple["np.ndarray | MotionExecution", dict[str, Any]]]


def record_episode(kitchen: Kitchen, seed: int, planner: MotionPlanner, *, repetition: int = 0, preset: str = "",
                   judge: JudgeSettings = JudgeSettings()) -> tuple[Episode, StageRecord]:
    """Run one trial with ``seed`` and keep every step; the verdict goes into the metadata."""
    config = kitchen.config
    kitchen.reset(seed)
    state_reset = kitchen.full_state()
    rows: dict[str, list[np.ndarray]] = {key: [] for key in MODALITIES}
    commands: list[np.ndarray] = []
    executed: list[np.ndarray] = []
    qpos: list[np.ndarray] = []

    def keep(observation, demonstrated: np.ndarray | None = None) -> None:
        for key, value in observation.as_dict().items():
            rows[key].append(value)
        executed.append(kitchen.command)
        commands.append(kitchen.command if demonstrated is None else kitchen.clip_action(demonstrated))
        qpos.append(kitchen.data.qpos.astype(np.float32))

    watch_stirring = _hook(planner, "watch_stirring")

    def keep_stirring(observation) -> None:
        keep(observation)
        watch_stirring(observation, kitchen.command)

    kitchen.stir(on_step=keep_stirring)
    kitchen.remove_spatula()
    state_motion = kitchen.full_state()
    command_motion = kitchen.command
    motion, choices = planner(kitchen)
    if isinstance(motion, np.ndarray) or not callable(motion):
        actions = np.asarray(motion, dtype=float)
        if actions.shape != (config.motion_steps, 8):
            raise ValueError(f"motion planner returned actions of shape {actions.shape}, expected ({config.motion_steps}, 8)")
        motion = _replay(actions)
    if len(motion) != config.motion_steps:
        raise ValueError(f"motion planner returned {len(motion)} steps, expected {config.motion_steps}")
    monitor = TrialMonitor(KitchenTruth(kitchen), judge)
    observe = _hook(motion, "observe")
    for step in range(config.motion_steps):
        demonstrated, sent = motion(step)
        observation = kitchen.step(sent)
        # a command sent as demonstrated is recorded as the kitchen took it (speed-limited)
        keep(observation, None if np.array_equal(demonstrated, sent) else demonstrated)
        monitor.observe()
        observe(observation, kitchen.command)
    record = monitor.verdict()
    meta = trial_meta(kitchen, seed=seed, repetition=repetition, preset=preset, demonstrator=choices,
                      stages=record.to_dict())
    obs = {key: np.stack(value) for key, value in rows.items()}
    command, sent = np.stack(commands), np.stack(executed)
    episode = Episode(meta, obs, command, np.stack(qpos), state_reset, state_motion, command_motion,
                      None if np.array_equal(command, sent) else sent)
    return episode, record


def trial_meta(kitchen: Kitchen, *, seed: int, repetition: int, preset: str, demonstrator: dict[str, Any],
               stages: dict[str, Any]) -> EpisodeMeta:
    """An episode's description from the kitchen it ran in, its seed and what the judge said
    (``stages``: ``StageRecord.to_dict()``); ``demonstrator`` says what chose the motion."""
    ingredient, config = kitchen.ingredient, kitchen.config
    return EpisodeMeta(
        ingredient=ingredient.name, kind=ingredient.kind.value, amount=kitchen.amount,
        unit=ingredient.kind.amount_unit, seed=int(seed), repetition=int(repetition),
        stir_steps=config.stir_steps, motion_steps=config.motion_steps, preset=preset,
        success=bool(stages["success"]),
        ingredient_entry=json.loads(json.dumps(dataclasses.asdict(ingredient), default=str)),  # plain JSON
        world_config=config.to_dict(), demonstrator=demonstrator, stages=stages,
    )


def _replay(actions: np.ndarray) -> MotionExecution:
    """A plan executed as it is: each step's command sent unchanged."""

    class Replay:
        def __len__(self) -> int:
            return len(actions)

        def __call__(self, step: int) -> tuple[np.ndarray, np.ndarray]:
            return actions[step], actions[step]

    return Replay()
