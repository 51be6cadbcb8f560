"""World settings: physics, sensing and rendering, with named presets.

The defaults are chosen so that a full 434-step episode with a 600 ml particle bed simulates at
least in real time on one CPU core (``benchmarks/world_speed.py`` measures it): PGS solver with
elliptic friction cones, a capped iteration count, a 5 ms step and coarse-grained particles (see
``ingredients``). Why PGS: once the held spatula touches the grain bed, the grip contacts join
one island with hundreds of grain contacts, and CG capped at 20-50 iterations leaves the grip
forces unconverged, so the handle chatters out of the fingers; PGS at 20 iterations holds it and
costs about 2 ms per step at 120-170 particles (Newton is ~50x slower on particle beds). ``paper`` keeps the same physics with finer
particles and the paper's image size; ``tiny`` is for tests.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from ..errors import ToolsenseError
from ..messages import finite_number, shown

MAX_IMAGE_SIDE = 4096
"""Largest camera image side (pixels) the offscreen renderer is asked for."""
_POSITIVE_NUMBERS = ("timestep", "solver_tolerance", "impratio", "control_hz", "sensor_hz",
                     "particle_radius_scale", "max_grip_force", "max_body_speed", "max_joint_speed",
                     "arm_stiffness")
_POSITIVE_INTEGERS = ("solver_iterations", "image_width", "image_height", "stir_steps", "motion_steps")


class WorldConfigError(ToolsenseError, ValueError):
    """An invalid world setting; the message names the field."""


@dataclass(frozen=True)
class WorldConfig:
    """Everything about the simulated kitchen that is a choice rather than a fact.

    Rates follow the paper: control, camera and joints at 10 Hz; force and tactile sampled at
    40 Hz and averaged over 4 samples. ``timestep`` must divide the 40 Hz period.
    """

    timestep: float = 0.005
    solver: str = "PGS"
    solver_iterations: int = 20
    solver_tolerance: float = 1e-6
    # Friction-only post-pass after the main solver: without it soft friction lets a held handle
    # creep: the ladle spun 18 deg about its handle in 2 s at 40 N with a 120 g load (2 deg with
    # it), and turned in the hand while pouring; costs ~10 % at 120 particles.
    noslip_iterations: int = 10
    # Friction-to-normal impedance ratio: high values make friction nearly hard. With 3 a ladle
    # held at 40 N rolled ~40 deg about its handle in 2 s; with 30 (and the noslip pass) it holds
    # within ~3 deg at 20-40 N, swings at 10 N and drops at 5 N under a 120 g load.
    impratio: float = 30.0
    control_hz: float = 10.0
    sensor_hz: float = 40.0
    image_width: int = 128
    image_height: int = 96
    render: bool = True
    # Coarse-graining of particle ingredients: sphere radius multiplier and packing fraction.
    particle_radius_scale: float = 1.0
    packing_fraction: float = 0.6
    # Settling time after the ingredient is dropped into the pot, before the episode starts.
    settle_seconds: float = 0.6
    # The paper's episode: 142 stirring steps + 292 motion steps at 10 Hz.
    stir_steps: int = 142
    motion_steps: int = 292
    # The largest grip strength the gripper can exert (N per finger).
    max_grip_force: float = 40.0
    # Speed above which a body counts as exploding (m/s); a real kitchen never gets near it.
    max_body_speed: float = 8.0
    # The arm's joint targets move at most this fast (rad/s), as an arm's servos limit it: a target
    # across the joint range in one 100 ms step (a random action) would otherwise fling the arm, and
    # what it holds, at 10-20 m/s. Recorded demonstrations reach 3.77 rad/s at most (``toolsense
    # dataset info`` prints it), so it never binds there.
    max_joint_speed: float = 5.0
    # A compliant wrist, as kitchen and finishing robots carry to press a tool onto a surface
    # without precise heights: the gripper rides on a spring along the hand's axis (N/m; 0 = a
    # rigid wrist, no such joint). Preloaded by ``wrist_preload`` N against its stop, it gives
    # only when a tool is pushed up along its handle harder than that, by at most ``wrist_travel``.
    wrist_spring: float = 0.0
    wrist_preload: float = 5.0
    wrist_travel: float = 0.02
    # A flexible turner: its blade bends at the neck with this stiffness (N m/rad; 0 = rigid), as
    # a spring-steel one does. Measured, it gets under fewer blocks than the rigid blade
    # (docs/demonstrations.md); the compliant wrist likewise, for the ladle.
    turner_flex: float = 0.0
    # The arm's servo stiffness, as a multiple of the position gains in ``layout.NEXTAGE_ARM``
    # (damping with its square root, so the damping ratio stays). Below 1 the arm is compliant:
    # a tool aimed below a surface presses on it with a force that grows with the depth instead
    # of jamming against it. Measured at 0.2, the ladle serves fewer, not more (docs/demonstrations.md).
    arm_stiffness: float = 1.0

    def __post_init__(self) -> None:
        """Refuse a setting the simulator cannot run with, naming the field."""

        def fail(name: str, problem: str) -> WorldConfigError:
            return WorldConfigError(f"world config: field {name!r}: {problem}, got {shown(getattr(self, name))}")

        for name in _POSITIVE_NUMBERS:
            value = finite_number(getattr(self, name))
            if value is None or value <= 0:
                raise fail(name, "expected a positive number")
        for name in _POSITIVE_INTEGERS:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
                raise fail(name, "expected a positive integer")
        for name in ("image_width", "image_height"):
            if getattr(self, name) > MAX_IMAGE_SIDE:
                raise fail(name, f"expected at most {MAX_IMAGE_SIDE} pixels")
        packing = finite_number(self.packing_fraction)
        if packing is None or not 0.3 <= packing <= 0.74:
            raise fail("packing_fraction", "expected a number in [0.3, 0.74]")
        if not isinstance(self.noslip_iterations, int) or isinstance(self.noslip_iterations, bool) \
                or self.noslip_iterations < 0:
            raise fail("noslip_iterations", "expected an integer >= 0")
        if not isinstance(self.solver, str) or self.solver not in ("PGS", "CG", "Newton"):
            raise fail("solver", "expected PGS, CG or Newton")
        for name in ("wrist_spring", "wrist_preload", "wrist_travel", "turner_flex"):
            value = finite_number(getattr(self, name))
            if value is None or value < 0:
                raise fail(name, "expected a number >= 0")
        if self.wrist_spring > 0 and self.wrist_travel <= 0:
            raise fail("wrist_travel", "expected a positive travel for a compliant wrist")
        settle = finite_number(self.settle_seconds)
        if settle is None or settle < 0:
            raise fail("settle_seconds", "expected a number >= 0")
        if not isinstance(self.render, bool):
            raise fail("render", "expected true or false")
        ratio = self.sensor_hz / self.control_hz
        if not math.isfinite(ratio) or ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise fail("sensor_hz", f"must be a whole multiple of control_hz ({self.control_hz!r})")
        steps = 1.0 / (self.sensor_hz * self.timestep) if self.sensor_hz * self.timestep > 0 else math.inf
        if not math.isfinite(steps) or round(steps) < 1 or abs(steps - round(steps)) > 1e-6:
            raise fail("timestep", f"does not divide the {1 / self.sensor_hz:g} s sensor period")

    @property
    def physics_steps_per_sample(self) -> int:
        return int(round(1.0 / (self.sensor_hz * self.timestep)))

    @property
    def samples_per_control(self) -> int:
        return int(round(self.sensor_hz / self.control_hz))

    @property
    def episode_steps(self) -> int:
        return self.stir_steps + self.motion_steps

    def replace(self, **changes: Any) -> "WorldConfig":
        """This config with some fields changed (an override); an unknown name is refused by name."""
        _refuse_unknown(changes, "world config")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: Any, where: str = "world config") -> "WorldConfig":
        """Build from a JSON object (e.g. an episode's ``world_config``); errors start with ``where``."""
        if not isinstance(values, dict):
            raise WorldConfigError(f"{where}: expected an object of world settings, got {shown(values)}")
        _refuse_unknown(values, where)
        try:
            return cls(**values)
        except WorldConfigError as error:
            raise WorldConfigError(f"{where}: {error}") from None


def _refuse_unknown(values: dict[Any, Any], where: str) -> None:
    known = {f.name for f in dataclasses.fields(WorldConfig)}
    unknown = sorted(shown(name) for name in values if name not in known)
    if unknown:
        raise WorldConfigError(f"{where}: unknown field {unknown[0]}")


WORLD_PRESETS: dict[str, WorldConfig] = {
    # Tests: shorter episodes, coarser particles, small images; same physics model.
    "tiny": WorldConfig(image_width=64, image_height=48, particle_radius_scale=1.3, settle_seconds=0.4,
                        stir_steps=30, motion_steps=40),
    # End-to-end tests: tiny's sizes with a full-length motion part, the shortest world in which a
    # demonstration can succeed.
    "smoke": WorldConfig(image_width=64, image_height=48, particle_radius_scale=1.3, settle_seconds=0.4,
                         stir_steps=30, motion_steps=292),
    "quick": WorldConfig(),
    # Paper sizes; finer particles cost about 2x (run it on a bigger machine or be patient).
    "paper": WorldConfig(particle_radius_scale=0.8),
}


def world_preset(name: str) -> WorldConfig:
    if not isinstance(name, str) or name not in WORLD_PRESETS:
        raise WorldConfigError(f"unknown world preset {shown(name)}; known: {', '.join(WORLD_PRESETS)}")
    return WORLD_PRESETS[name]
