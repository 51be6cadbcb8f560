"""Record episodes of ``toolsense/Kitchen-v0`` as the project's HDF5 episodes.

A policy stepped through the Gymnasium environment (your own, or one trained elsewhere) then
leaves a dataset that ``toolsense dataset info``, ``dataset video``, ``dataset export`` and
``train`` read like the scripted demonstrator's: every observation the policy was given, the
command the arm took (speed-limited, as ``Kitchen.step`` applies it), the simulator's positions,
the full states that replay the trial, and the judge's stage record of the motion part.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from ..world.env import KitchenEnv
from .episodes import LOWDIM, MODALITIES, Episode, episode_name, write_episode
from .recording import trial_meta


@dataclass
class _Recording:
    """What one episode has left so far."""

    world_seed: int
    state_reset: np.ndarray
    obs: dict[str, list[np.ndarray]] = field(default_factory=lambda: {key: [] for key in MODALITIES})
    command: list[np.ndarray] = field(default_factory=list)
    qpos: list[np.ndarray] = field(default_factory=list)
    state_motion: np.ndarray | None = None
    command_motion: np.ndarray | None = None


class RecordEpisode(gym.Wrapper):
    """Write each complete episode of a wrapped ``KitchenEnv`` to ``folder`` as ``<ingredient>_<amount>_rep<k>.h5``.

    ``policy`` is a JSON object describing what chose the actions; it is kept as the episode's
    ``meta.demonstrator``. An episode ended early (a reset before its last step, or a time limit
    shorter than the world's episode) is not written: the format holds whole trials only. The
    last step's ``info["episode_file"]`` names the file written; ``written`` lists them all.
    """

    def __init__(self, env: gym.Env, folder: str | Path, *, policy: dict[str, Any] | None = None,
                 preset: str = "") -> None:
        super().__init__(env)
        if not isinstance(env.unwrapped, KitchenEnv):
            raise TypeError(f"RecordEpisode wraps toolsense/Kitchen-v0, got {type(env.unwrapped).__name__}")
        self.folder = Path(folder)
        self.policy = dict(policy) if policy is not None else {"policy": "gymnasium"}
        json.dumps(self.policy)  # a description that cannot be stored fails here, not after an episode
        self.preset = preset
        self.written: list[Path] = []
        self._recording: _Recording | None = None

    @property
    def _kitchen_env(self) -> KitchenEnv:
        env = self.env.unwrapped
        assert isinstance(env, KitchenEnv)
        return env

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        kitchen = self._kitchen_env.kitchen
        assert kitchen is not None
        self._recording = _Recording(world_seed=int(info["world_seed"]), state_reset=kitchen.full_state())
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        recording = self._recording
        if recording is None:
            return obs, reward, terminated, truncated, info
        env = self._kitchen_env
        kitchen = env.kitchen
        assert kitchen is not None
        for key in MODALITIES:
            recording.obs[key].append(np.array(obs[key], copy=True))
        recording.command.append(kitchen.command)
        recording.qpos.append(kitchen.data.qpos.astype(np.float32))
        if info["step"] == env.config.stir_steps:  # the environment has just taken the spatula away
            recording.state_motion = kitchen.full_state()
            recording.command_motion = kitchen.command
        if terminated or truncated:
            self._recording = None
            if info["step"] == env.config.episode_steps and "stages" in info:
                path = self._write(recording, info)
                self.written.append(path)
                info = {**info, "episode_file": str(path)}
        return obs, reward, terminated, truncated, info

    def _write(self, recording: _Recording, info: dict[str, Any]) -> Path:
        env = self._kitchen_env
        kitchen = env.kitchen
        assert kitchen is not None
        ingredient = kitchen.ingredient
        repetition = 0
        while (self.folder / f"{episode_name(ingredient.name, kitchen.amount, repetition)}.h5").exists():
            repetition += 1
        meta = trial_meta(kitchen, seed=recording.world_seed, repetition=repetition, preset=self.preset,
                          demonstrator=self.policy, stages=info["stages"])
        obs = {key: np.stack(values) for key, values in recording.obs.items()}
        for key in LOWDIM:
            obs[key] = obs[key].astype(np.float32)
        episode = Episode(meta, obs, np.stack(recording.command), np.stack(recording.qpos), recording.state_reset,
                          recording.state_motion, recording.command_motion)
        return write_episode(self.folder / f"{episode_name(ingredient.name, kitchen.amount, repetition)}.h5", episode)
