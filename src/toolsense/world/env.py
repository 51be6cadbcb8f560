"""Gymnasium environment ``toolsense/Kitchen-v0`` over the simulated kitchen.

One episode is the paper's task: ``stir_steps`` steps of active perception (the policy should
send ``stir_action(t)``, the world's fixed stirring motion), then the spatula is taken away
(the unrecorded gap, done by the environment itself), then ``motion_steps`` steps of motion
generation. The episode is truncated after both parts; success is judged from ``info``, not
from a reward (reward is always 0: the paper's task has stage verdicts, not a return). The
environment runs the four-stage judge over the motion part itself, so any policy stepped through
it gets the same verdicts as the project's own trials: the last step's ``info["stages"]`` is the
trial's stage record (``toolsense.world.judge.StageRecord.to_dict``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .config import WorldConfig, world_preset
from .ingredients import Catalogue, default_catalogue
from .judge import TrialMonitor
from .kitchen import ACTION_SIZE, Kitchen, Observation
from .layout import NEXTAGE_ARM, KitchenLayout
from .scene import FINGER_MAX_TRAVEL
from .truth import KitchenTruth


class KitchenEnv(gym.Env):
    """Observations: ``image`` (H, W, 3) uint8, ``joints`` (7), ``grip`` (1), ``force`` (6),
    ``tactile`` (4). Action (8): 6 arm joint targets (rad), gripper opening (m), grip strength (N).
    ``reset(options={"ingredient": name, "amount": ml_or_blocks})``.

    ``render_mode`` follows Gymnasium: None (the default) renders nothing beyond the observation's
    image; "rgb_array" makes ``render()`` return the head camera's last frame.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, preset: str = "quick", config: WorldConfig | None = None,
                 ingredients_file: str | Path | None = None, render_mode: str | None = None,
                 default_ingredient: str = "rice", default_amount: float = 600.0) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; known: None, "
                             f"{', '.join(map(repr, self.metadata['render_modes']))}")
        self.config = config if config is not None else world_preset(preset)
        if not self.config.render:
            self.config = self.config.replace(render=True)  # the observation includes the image
        self.catalogue: Catalogue = default_catalogue(ingredients_file)
        self.layout = KitchenLayout()
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.config.control_hz}  # frames come at the control rate
        self.default_ingredient = default_ingredient
        self.default_amount = default_amount
        self._kitchens: dict[tuple[str, float], Kitchen] = {}
        self.kitchen: Kitchen | None = None
        self._truth: KitchenTruth | None = None  # the judge's view of ``kitchen``, made once per reset
        self._last: Observation | None = None
        self._monitor: TrialMonitor | None = None
        self._world_seed = 0
        self._t = 0

        h, w = self.config.image_height, self.config.image_width
        arm_low = np.array([j[3][0] for j in NEXTAGE_ARM])
        arm_high = np.array([j[3][1] for j in NEXTAGE_ARM])
        big = np.float32(1e4)
        self.observation_space = spaces.Dict({
            "image": spaces.Box(0, 255, (h, w, 3), np.uint8),
            "joints": spaces.Box(np.r_[arm_low - 0.1, -0.01].astype(np.float32),
                                 np.r_[arm_high + 0.1, 2 * FINGER_MAX_TRAVEL + 0.01].astype(np.float32), dtype=np.float32),
            "grip": spaces.Box(0.0, np.float32(self.config.max_grip_force), (1,), np.float32),
            "force": spaces.Box(-big, big, (6,), np.float32),
            "tactile": spaces.Box(np.float32(0.0), big, (4,), np.float32),
        })
        self.action_space = spaces.Box(
            np.r_[arm_low, 0.0, 0.0].astype(np.float32),
            np.r_[arm_high, 2 * FINGER_MAX_TRAVEL, self.config.max_grip_force].astype(np.float32),
            dtype=np.float32,
        )
        assert self.action_space.shape == (ACTION_SIZE,)

    def _kitchen_for(self, ingredient: str, amount: float) -> Kitchen:
        key = (ingredient, float(amount))
        if key not in self._kitchens:
            for kitchen in self._kitchens.values():
                kitchen.close()
            self._kitchens = {key: Kitchen(self.catalogue[ingredient], amount, self.config, self.layout)}
        return self._kitchens[key]

    def _obs(self, observation: Observation) -> dict[str, np.ndarray]:
        out = {
            "image": observation.image,
            "joints": observation.joints.astype(np.float32),
            "grip": observation.grip.astype(np.float32),
            "force": observation.force.astype(np.float32),
            "tactile": np.maximum(observation.tactile, 0.0).astype(np.float32),
        }
        return out

    def _info(self) -> dict[str, Any]:
        assert self.kitchen is not None and self._truth is not None
        info = self._truth.ground_truth().as_dict()
        info["phase"] = "stir" if self._t < self.config.stir_steps else "motion"
        info["step"] = self._t
        info["ingredient"] = self.kitchen.ingredient.name
        info["amount"] = self.kitchen.amount
        info["right_tool"] = self.kitchen.ingredient.best_tool
        info["world_seed"] = self._world_seed  # Kitchen.reset(world_seed) starts this trial again
        return info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        ingredient = options.pop("ingredient", self.default_ingredient)
        amount = options.pop("amount", None)
        if options:
            raise ValueError(f"unknown reset option {sorted(options)[0]!r}; known: ingredient, amount")
        if amount is None:
            amount = self.default_amount if ingredient == self.default_ingredient else self.catalogue[ingredient].amounts[-1]
        self.kitchen = self._kitchen_for(ingredient, amount)
        self._truth = KitchenTruth(self.kitchen)
        # The world's own seed comes from the env's generator, so reset(seed=s) fixes the trial.
        self._world_seed = int(self.np_random.integers(0, 2**31 - 1))
        self._last = self.kitchen.reset(self._world_seed)
        self._monitor = None
        self._t = 0
        return self._obs(self._last), self._info()

    def stir_action(self, t: int) -> np.ndarray:
        """The fixed stirring motion's action for step ``t`` (0-based) of the perception part."""
        if self.kitchen is None:
            raise RuntimeError("call reset() first")
        return self.kitchen.stir_action(t).astype(np.float32)

    def step(self, action):
        if self.kitchen is None:
            raise RuntimeError("call reset() first")
        if self._t >= self.config.episode_steps:
            raise RuntimeError("the episode is over (truncated): call reset()")
        self._last = self.kitchen.step(np.asarray(action, dtype=np.float64))
        self._t += 1
        if self._monitor is not None:
            self._monitor.observe()
        if self._t == self.config.stir_steps:
            self.kitchen.remove_spatula()
            self._monitor = TrialMonitor(self._truth)  # judges the motion part, as every trial is
        truncated = self._t >= self.config.episode_steps
        info = self._info()
        if truncated and self._monitor is not None:
            info["stages"] = self._monitor.verdict().to_dict()
        return self._obs(self._last), 0.0, False, truncated, info

    def render(self) -> np.ndarray | None:
        """The head camera's last frame, (H, W, 3) uint8, in render mode "rgb_array"; None without one."""
        if self.render_mode is None or self._last is None:
            return None
        return self._last.image.copy()

    def close(self) -> None:
        for kitchen in self._kitchens.values():
            kitchen.close()
        self._kitchens = {}
        self.kitchen = None
        self._truth = None
