"""The simulated kitchen at run time: reset, 10 Hz control steps, sensors, camera, ground truth.

One ``Kitchen`` holds one compiled model for one ingredient and amount (the body count is fixed
at compile time); ``reset(seed)`` places the ingredient anew, so many trials share one model.
Sensor timing follows the paper: force/torque and touch are sampled at 40 Hz and the 4 samples of
each 100 ms control step averaged; joints and camera are read once per control step.
"""

from __future__ import annotations

import dataclasses
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Callable, Iterator

import mujoco
import numpy as np

from ..errors import ToolsenseError
from .config import WorldConfig
from .geometry import mat_to_quat
from .ingredients import Ingredient, check_amount
from .layout import ARM_JOINTS, FINGER_JOINTS, TOOLS, KitchenLayout
from .motions import StirSettings, stir_joint_targets
from .scene import FINGER_MAX_TRAVEL, build_spec
from .tools import HANDLE_RADIUS, rest_pose, tilt_of, working_point


class WorldUnstableError(ToolsenseError, RuntimeError):
    """The simulation produced NaN, an exploding body or a solver failure; results are invalid."""


ACTION_SIZE = 8  # 6 arm joint targets (rad), gripper opening (m), grip strength (N)
TOUCH_SENSORS = ("touch_left_upper", "touch_left_lower", "touch_right_upper", "touch_right_lower")


@dataclass
class Observation:
    """What the robot senses at one 10 Hz step (the paper's modalities)."""

    image: np.ndarray  # (H, W, 3) uint8, head camera
    joints: np.ndarray  # (7,) 6 arm angles (rad) + gripper opening (m)
    grip: np.ndarray  # (1,) grip strength in force (N), as commanded
    force: np.ndarray  # (6,) wrist force (N) and torque (N m), mean of 4 samples at 40 Hz
    tactile: np.ndarray  # (4,) touch points on the finger pads (N), mean of 4 samples

    def as_dict(self) -> dict[str, np.ndarray]:
        return {"image": self.image, "joints": self.joints, "grip": self.grip, "force": self.force, "tactile": self.tactile}



@dataclass
class StepTimings:
    """Wall-clock seconds spent per part of ``Kitchen.step`` since the last reset (for benchmarks)."""

    physics: float = 0.0
    sensors: float = 0.0
    render: float = 0.0
    steps: int = 0


class Kitchen:
    """The kitchen with one ingredient at one amount. Deterministic for a given reset seed."""

    def __init__(self, ingredient: Ingredient, amount: float, config: WorldConfig = WorldConfig(),
                 layout: KitchenLayout = KitchenLayout(), stir: StirSettings = StirSettings()) -> None:
        check_amount(ingredient, amount)
        self.ingredient = ingredient
        self.amount = float(amount)
        self.config = config
        self.layout = layout
        self.count = ingredient.count_for(amount, config.packing_fraction, config.particle_radius_scale)
        self.model = build_spec(ingredient, self.count, config, layout).compile()
        self.data = mujoco.MjData(self.model)
        self._renderer: mujoco.Renderer | None = None
        self.stir_targets = stir_joint_targets(layout, config.stir_steps, config.control_hz, stir)
        self.home = self.stir_targets[0].copy()
        m = self.model
        self._arm_qpos = np.array([m.joint(n).qposadr[0] for n in ARM_JOINTS])
        self._finger_qpos = np.array([m.joint(n).qposadr[0] for n in FINGER_JOINTS])
        self._arm_act = np.array([m.actuator(f"{n}_servo").id for n in ARM_JOINTS])
        self._finger_act = np.array([m.actuator(f"{n}_servo").id for n in FINGER_JOINTS])
        self._force_adr = m.sensor("wrist_force").adr[0]
        self._torque_adr = m.sensor("wrist_torque").adr[0]
        self._touch_adr = np.array([m.sensor(n).adr[0] for n in TOUCH_SENSORS])
        self._tool_body = {t: m.body(t).id for t in TOOLS}
        self.rest_poses = {t: rest_pose(layout, t) for t in ("ladle", "turner")}  # fixed: the rack never moves
        self._tool_qpos = {t: m.joint(f"{t}_free").qposadr[0] for t in TOOLS}
        self._tool_dof = {t: m.joint(f"{t}_free").dofadr[0] for t in TOOLS}
        self._ingredient_body = np.array([m.body(f"ingredient_{i}").id for i in range(self.count)])
        self._ingredient_qpos = np.array([m.joint(f"ingredient_{i}_free").qposadr[0] for i in range(self.count)])
        self._free_dof = np.array([m.jnt_dofadr[j] for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE])
        self._command = np.zeros(ACTION_SIZE)
        self.steps = 0
        self.timings = StepTimings()
        # The spatula is held firmly: stirring a bed of grains twists it hard in the fingers.
        self.spatula_grip = config.max_grip_force

    # --- life cycle ------------------------------------------------------------------------

    def reset(self, seed: int) -> Observation:
        """Home pose, spatula in hand, ingredient dropped into the pot at a seeded position, settled."""
        rng = np.random.default_rng(seed)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self._arm_qpos] = self.home
        grip_force = 40.0
        self._command = np.concatenate([self.home, [0.0, grip_force]])
        self._apply_command(self._command)
        mujoco.mj_forward(m, d)
        self.place_tool_in_hand("spatula")
        for tool, (position, rotation) in self.rest_poses.items():
            self._set_free_pose(tool, position, mat_to_quat(rotation))
        self._place_ingredient(rng)
        # Tighten the grip gradually while everything settles: a sudden squeeze shoots a light tool out.
        gentle = self._command.copy()
        gentle[7] = 1.0
        settle = int(round(self.config.settle_seconds / m.opt.timestep))
        self._advance(settle // 2, gentle, self._command)
        self._advance(settle - settle // 2, self._command, self._command)
        self.steps = 0
        self.timings = StepTimings()
        return self.observe(self._sample_sensors(), render=self.config.render)

    def place_tool_in_hand(self, tool: str) -> None:
        """Put ``tool`` between the fingers at the grip point, its frame on the grip point's.

        Used at reset for the spatula (the robot starts holding it) and by tests that need a tool
        already held; the fingers then close on it and only friction holds it from there on.
        """
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        site = m.site("grip_point").id
        position = d.site_xpos[site].copy()
        rotation = d.site_xmat[site].reshape(3, 3)
        self._set_free_pose(tool, position, mat_to_quat(rotation))
        d.qpos[self._finger_qpos] = HANDLE_RADIUS - 0.0001
        mujoco.mj_forward(m, d)

    @property
    def arm_angles(self) -> np.ndarray:
        return self.data.qpos[self._arm_qpos].copy()

    @property
    def command(self) -> np.ndarray:
        """The last action sent (what the actuators are tracking now)."""
        return self._command.copy()

    def full_state(self) -> np.ndarray:
        """Everything MuJoCo needs to continue the simulation exactly from here (see ``restore``)."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, state, spec)
        return state

    def restore(self, state: np.ndarray, command: np.ndarray) -> None:
        """Continue from a recorded full MuJoCo state and the command then in force (replay)."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        if state.shape != (mujoco.mj_stateSize(self.model, spec),):
            raise ValueError(f"state of size {state.shape} does not fit this kitchen's model")
        mujoco.mj_setState(self.model, self.data, np.asarray(state, dtype=np.float64), spec)
        self._command = np.asarray(command, dtype=float).copy()
        self._apply_command(self._command)
        mujoco.mj_forward(self.model, self.data)

    @contextmanager
    def lookahead(self, actions: np.ndarray | Callable[[int], np.ndarray],
                  on_step: Callable[["Kitchen"], None] | None = None, steps: int | None = None) -> Iterator["Kitchen"]:
        """Inside the block, the kitchen as it will be after ``actions``; afterwards, as it was.

        For a planner that must aim at where things will lie when it gets there (a block still
        rolling after the stirring), or know where its plan will put the arm, as a person watching
        the pot would; ``on_step`` sees the kitchen after each action. ``actions`` may instead be
        a function of the step giving that step's action from the kitchen as it is then (a
        controller that corrects what it sees), run for ``steps`` steps. Nothing is rendered or
        sensed; the simulation after the block is exactly the one without it (same state, same
        command, same counters).
        """
        if callable(actions):
            if steps is None:
                raise ValueError("lookahead: a function of the step needs the number of steps to run")
            action_at, count = actions, steps
        else:
            rows = np.asarray(actions, dtype=float)
            action_at, count = rows.__getitem__, len(rows)
        state = self.full_state()
        command, counted, timings = self._command.copy(), self.steps, dataclasses.replace(self.timings)
        warnings = [(w.lastinfo, w.number) for w in self.data.warning]
        try:
            for step in range(count):
                self._move_to(np.asarray(action_at(step), dtype=float))
                if on_step is not None:
                    on_step(self)
            yield self
        finally:
            self.restore(state, command)
            self.steps, self.timings = counted, timings
            for warning, (lastinfo, number) in zip(self.data.warning, warnings):
                warning.lastinfo, warning.number = lastinfo, number

    def set_ingredient_positions(self, positions: np.ndarray) -> None:
        """Put ingredient bodies at ``positions`` (N, 3), at rest: for building test situations."""
        positions = np.asarray(positions, dtype=float)
        if positions.shape != (self.count, 3):
            raise ValueError(f"expected positions of shape ({self.count}, 3), got {positions.shape}")
        for index, position in enumerate(positions):
            adr = self._ingredient_qpos[index]
            self.data.qpos[adr:adr + 3] = position
            self.data.qpos[adr + 3:adr + 7] = [1, 0, 0, 0]
            dof = self.model.jnt_dofadr[self.model.body_jntadr[self._ingredient_body[index]]]
            self.data.qvel[dof:dof + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def stir_action(self, t: int) -> np.ndarray:
        """Action for step ``t`` (0-based) of the fixed stirring motion."""
        return np.concatenate([self.stir_targets[t + 1], [0.0, self.spatula_grip]])

    def stir(self, steps: int | None = None,
             on_step: Callable[[Observation], None] | None = None) -> list[Observation]:
        """The active perception part's motion after ``reset``: the fixed stirring for ``steps``
        (default: the config's ``stir_steps``); every step's observation, also handed to ``on_step``
        as it comes. The spatula stays in hand: ``remove_spatula`` is the gap that follows."""
        observations = []
        for t in range(self.config.stir_steps if steps is None else steps):
            observations.append(self.step(self.stir_action(t)))
            if on_step is not None:
                on_step(observations[-1])
        return observations

    def perception_part(self, seed: int) -> list[Observation]:
        """Reset with ``seed``, stir, and the gap: the kitchen as the motion part begins, and the
        stirring's observations (what a scripted planner or a benchmark starts from)."""
        self.reset(seed)
        observations = self.stir()
        self.remove_spatula()
        return observations

    def remove_spatula(self) -> None:
        """The gap between the two parts (not recorded): open the hand, take the spatula away."""
        command = self._command.copy()
        command[6] = FINGER_MAX_TRAVEL * 2
        self._advance(int(round(0.3 / self.model.opt.timestep)), self._command, command)
        self._command = command
        self._set_free_pose("spatula", np.array(self.layout.spatula_parking), np.array([1.0, 0, 0, 0]))
        mujoco.mj_forward(self.model, self.data)

    # --- stepping ----------------------------------------------------------------------------

    def step(self, action: np.ndarray) -> Observation:
        """One 100 ms control step: targets ramp linearly from the last command to this one."""
        action = np.asarray(action, dtype=float)
        if action.shape != (ACTION_SIZE,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be {ACTION_SIZE} finite numbers, got shape {action.shape}")
        samples = self._move_to(action)
        self.steps += 1
        return self.observe(samples, render=self.config.render)

    def _move_to(self, action: np.ndarray) -> np.ndarray:
        """Ramp from the last command to ``action`` (clipped to the ranges and to the joints' top
        speed) over one control step; the sensor samples."""
        target = self.clip_action(action)
        reach = self.config.max_joint_speed / self.config.control_hz
        change = target[:6] - self._command[:6]
        # only the joints over the limit are touched: a target within it is sent bit for bit (a
        # rounding change in the arm's path already changes where grains end up)
        target[:6] = np.where(np.abs(change) > reach, self._command[:6] + np.sign(change) * reach, target[:6])
        samples = self._advance_sampled(self._command, target)
        self._command = target
        return samples

    def clip_action(self, action: np.ndarray) -> np.ndarray:
        low = np.concatenate([self.model.actuator_ctrlrange[self._arm_act, 0], [0.0, 0.0]])
        high = np.concatenate([self.model.actuator_ctrlrange[self._arm_act, 1], [2 * FINGER_MAX_TRAVEL, self.config.max_grip_force]])
        return np.clip(action, low, high)

    def _apply_command(self, command: np.ndarray) -> None:
        d, m = self.data, self.model
        d.ctrl[self._arm_act] = command[:6]
        d.ctrl[self._finger_act] = command[6] / 2
        strength = float(command[7])
        # Fingers open along +q, so squeezing is a negative force: grip strength caps that side.
        m.actuator_forcerange[self._finger_act] = np.array([-strength, self.config.max_grip_force])

    def _advance(self, n_steps: int, start: np.ndarray, end: np.ndarray) -> None:
        for k in range(n_steps):
            self._apply_command(start + (end - start) * (k + 1) / max(n_steps, 1))
            mujoco.mj_step(self.model, self.data)
        self._check_stable()

    def _advance_sampled(self, start: np.ndarray, end: np.ndarray) -> np.ndarray:
        per_sample = self.config.physics_steps_per_sample
        n_samples = self.config.samples_per_control
        total = per_sample * n_samples
        samples = np.zeros((n_samples, 10))
        k = 0
        physics = sensors = 0.0
        for s in range(n_samples):
            tick = time.perf_counter()
            for _ in range(per_sample):
                k += 1
                self._apply_command(start + (end - start) * k / total)
                mujoco.mj_step(self.model, self.data)
            tock = time.perf_counter()
            samples[s] = self._read_contact_sensors()
            physics += tock - tick
            sensors += time.perf_counter() - tock
        tick = time.perf_counter()
        self._check_stable()
        self.timings.physics += physics
        self.timings.sensors += sensors + time.perf_counter() - tick
        self.timings.steps += 1
        return samples

    def _read_contact_sensors(self) -> np.ndarray:
        sd = self.data.sensordata
        return np.concatenate([sd[self._force_adr:self._force_adr + 3], sd[self._torque_adr:self._torque_adr + 3],
                               sd[self._touch_adr]])

    def _sample_sensors(self) -> np.ndarray:
        return self._read_contact_sensors()[None, :]

    def _check_stable(self) -> None:
        d = self.data
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            raise WorldUnstableError(f"simulation diverged (NaN) at t={d.time:.3f} s")
        for warning in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL):
            if d.warning[warning].number > 0:
                raise WorldUnstableError(f"solver warning {warning.name} at t={d.time:.3f} s")
        if len(self._free_dof):
            linear = np.stack([d.qvel[self._free_dof + i] for i in range(3)], axis=1)
            speed = np.linalg.norm(linear, axis=1)
            worst = int(np.argmax(speed))
            if speed[worst] > self.config.max_body_speed:
                raise WorldUnstableError(f"a body moves at {speed[worst]:.1f} m/s at t={d.time:.3f} s (limit {self.config.max_body_speed})")

    # --- sensing -----------------------------------------------------------------------------

    def observe(self, samples: np.ndarray, render: bool) -> Observation:
        mean = samples.mean(axis=0)
        d = self.data
        opening = float(np.sum(d.qpos[self._finger_qpos]))
        image = self.render() if render else np.zeros((self.config.image_height, self.config.image_width, 3), np.uint8)
        return Observation(
            image=image,
            joints=np.concatenate([d.qpos[self._arm_qpos], [opening]]).astype(np.float64),
            grip=np.array([self._command[7]]),
            force=mean[:6].astype(np.float64),
            tactile=mean[6:].astype(np.float64),
        )

    def render(self) -> np.ndarray:
        tick = time.perf_counter()
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.config.image_height, self.config.image_width)
        self._renderer.update_scene(self.data, camera="head_camera")
        image = self._renderer.render().copy()
        self.timings.render += time.perf_counter() - tick
        return image

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __del__(self) -> None:  # the OSMesa backend prints a traceback at exit otherwise
        try:
            self.close()
        except Exception:
            pass

    # --- state the motions and the judge read -------------------------------------------------

    def tool_pose(self, tool: str) -> tuple[np.ndarray, np.ndarray]:
        body = self._tool_body[tool]
        return self.data.xpos[body].copy(), self.data.xmat[body].reshape(3, 3).copy()

    def tool_working_point(self, tool: str) -> np.ndarray:
        """World position of the point of ``tool`` that does the work (cup or blade centre)."""
        origin, rotation = self.tool_pose(tool)
        return origin + rotation @ working_point(tool)

    def tool_tilt(self, tool: str) -> float:
        """The tool's tilt (rad) as ``tools.tool_rotation`` defines it: 0 with the handle upright,
        as while stirring; at ``tools.LEVEL_TILT[tool]`` its cup or blade is level; negative the
        other way (the demonstrator's ladle sweeps at -42 deg)."""
        return tilt_of(self.tool_pose(tool)[1])

    def ingredient_positions(self) -> np.ndarray:
        return self.data.xpos[self._ingredient_body].copy()


    # --- placement ---------------------------------------------------------------------------

    def _set_free_pose(self, tool_or_body: str, position: np.ndarray, quat: np.ndarray) -> None:
        adr = self._tool_qpos[tool_or_body]
        self.data.qpos[adr:adr + 3] = position
        self.data.qpos[adr + 3:adr + 7] = quat
        dof = self._tool_dof[tool_or_body]
        self.data.qvel[dof:dof + 6] = 0.0

    def _place_ingredient(self, rng: np.random.Generator) -> None:
        """Drop the ingredient into the pot: a jittered lattice for particles, seeded pose for blocks."""
        lay = self.layout
        cx, cy = lay.pot_center
        d = self.data
        if self.ingredient.kind.is_particles:
            radius = self.ingredient.particle_radius * self.config.particle_radius_scale
            spacing = 2.0 * radius * 1.06
            usable = lay.pot_radius - radius - 0.002
            grid = np.arange(-usable, usable + 1e-9, spacing)
            layer = [(x, y) for x in grid for y in grid if math.hypot(x, y) <= usable]
            rng.uniform(-0.5, 0.5, size=2)  # an unused draw, kept so every seed lays the bed out as it always has
            rng.shuffle(layer)
            for index in range(self.count):
                level, slot = divmod(index, len(layer))
                x, y = layer[slot]
                jitter = rng.uniform(-0.02, 0.02, size=2) * spacing
                pos = np.array([cx + x + jitter[0], cy + y + jitter[1],
                                lay.pot_bottom_z + radius + 0.002 + level * spacing])
                adr = self._ingredient_qpos[index]
                d.qpos[adr:adr + 3] = pos
                d.qpos[adr + 3:adr + 7] = [1, 0, 0, 0]
        else:
            # Blocks lie side by side across the pot (along y), the group's position and each
            # block's yaw seeded; stacked when they do not fit side by side.
            size_x, size_y, size_z = self.ingredient.block_size
            pitch = size_y + 0.02
            centre = np.array([cx + rng.uniform(-0.01, 0.01), cy + rng.uniform(-0.01, 0.01)])
            offsets = (np.arange(self.count) - (self.count - 1) / 2) * pitch
            fits = bool(np.all(np.hypot(size_x / 2 + 0.005, np.abs(offsets) + size_y / 2 + 0.005) < lay.pot_radius - 0.004))
            for index in range(self.count):
                yaw = rng.uniform(-0.35, 0.35)
                level = 0 if fits else index
                y = centre[1] + (offsets[index] if fits else 0.0)
                pos = np.array([centre[0], y, lay.pot_bottom_z + size_z / 2 + 0.003 + level * (size_z + 0.01)])
                adr = self._ingredient_qpos[index]
                d.qpos[adr:adr + 3] = pos
                d.qpos[adr + 3:adr + 7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        mujoco.mj_forward(self.model, d)
