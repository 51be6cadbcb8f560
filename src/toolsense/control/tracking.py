"""Following a planned motion from where the arm actually is, and perturbing it on purpose.

A scripted plan executed blind fails as soon as the executed commands drift from it: a smooth
joint error of 0.025 rad leaves the turner's blade over a block instead of under it. A cook
watches the tool and corrects. `PlanFollower` does so in joint space: before each step it
compares the measured arm angles with those the unperturbed plan puts the arm at (found by
simulating the plan ahead, ``Kitchen.lookahead``, so the deflection of pressing onto the pot's
bottom is expected, not corrected) and corrects the plan's next command (arm joints only):

    deviation_k   = measured_k - expected_k
    disturbance_k = (deviation_k - sum_i h_i correction_{k-i}) / sum_i h_i
    correction_k+1 = - proportional * deviation_k
                     - rejection * (disturbance_k + trend * delay * (disturbance_k - disturbance_k-1))

where ``h`` is the servo's impulse response (how much of a command change shows in the arm
1, 2, ... steps later) and ``delay`` its mean lag: the disturbance is the offset on the commands
that the follower's own corrections do not explain. ``rejection`` 1 with ``trend`` 1 cancels a
slow drift almost entirely (the demonstrator that must serve whatever error it is given).
``proportional`` alone corrects a fraction of what it sees, so the arm stays visibly off the plan
and each command is a function of the deviation it answers. That is what a learner can learn a
recovery from (DART, Laskey et al. 2017): the demonstrations keep the follower's command as the
target and the executed one as what the robot did, and since the command depends only on the
observed deviation, the injected noise averages out of it while the correction stays.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..world.kitchen import Kitchen

ARM = slice(0, 6)


@dataclass(frozen=True)
class TrackingSettings:
    """Feedback gains of `PlanFollower` per 10 Hz step (all 0: the plan executed blind)."""

    proportional: float = 0.0  # fraction of the arm's deviation from its expected path sent against it
    rejection: float = 0.0  # fraction of the estimated disturbance cancelled
    trend: float = 0.0  # fraction of the disturbance's change over the servo's delay extrapolated
    # How far a joint has moved, after 1, 2, 3 and 4 steps, of a change to its command (each step
    # ramps the target over 100 ms and the position servo follows; measured in the quick world,
    # tests/control/test_tracking.py checks it): how much of a deviation the follower's own
    # earlier corrections explain.
    servo_response: tuple[float, ...] = (0.43, 0.86, 0.97, 0.99)

    def __post_init__(self) -> None:
        for name in ("proportional", "rejection", "trend"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and 0.0 <= value <= 1.0):
                raise ValueError(f"tracking.{name}: must be within [0, 1], got {value!r}")
        response = np.asarray(self.servo_response, dtype=float)
        if response.ndim != 1 or len(response) == 0 or not np.all(np.diff(response) >= 0) or response[0] <= 0:
            raise ValueError(f"tracking.servo_response: must rise from above 0, got {self.servo_response!r}")

    @property
    def active(self) -> bool:
        return self.proportional > 0.0 or self.rejection > 0.0

    @property
    def impulse_response(self) -> np.ndarray:
        """Share of a command change that shows in the arm 1, 2, ... steps later."""
        return np.diff(np.concatenate([[0.0], self.servo_response]))

    @property
    def delay(self) -> float:
        """Steps until the arm shows a command change, on average (to the measurement after it)."""
        impulse = self.impulse_response
        return 1.0 + float(np.arange(len(impulse)) @ impulse / impulse.sum())


BLIND = TrackingSettings()
ROBUST = TrackingSettings(rejection=1.0, trend=1.0)  # the demonstrator's own correction: drift rejected
RECOVERY = TrackingSettings(proportional=0.5)  # DART demonstrations: half the deviation corrected


def smooth_joint_error(size: float, steps: int, seed: int) -> np.ndarray:
    """(steps, 8) offsets of RMS about ``size`` rad on each arm joint, zero on the gripper.

    Two sinusoids per joint with seeded phases and 3-9 s periods: the slow drift a learned
    policy's commands show (``benchmarks/rollout_precision.py`` measures a model's).
    """
    rng = np.random.default_rng(seed + 77)
    t = np.arange(steps)[:, None]
    phase, period = rng.uniform(0.0, 2 * np.pi, (2, 6)), rng.uniform(30.0, 90.0, (2, 6))  # steps at 10 Hz
    waves = np.sin(2 * np.pi * t / period[0] + phase[0]) + np.sin(2 * np.pi * t / period[1] + phase[1])
    offsets = np.zeros((steps, 8))
    offsets[:, ARM] = size * waves  # each sinusoid has RMS 1/sqrt(2): the sum about 1
    return offsets


def expected_arm_path(kitchen: Kitchen, plan: np.ndarray) -> np.ndarray:
    """(steps, 6) measured arm angles after each step of ``plan`` executed from here, unperturbed."""
    path: list[np.ndarray] = []
    with kitchen.lookahead(plan, on_step=lambda k: path.append(k.arm_angles)):
        pass
    return np.array(path)


# Given the kitchen as it is, the motion step about to be commanded and the plan as it stands
# (every step's row), the rest of the plan from that step on, re-planned (rows of 8), or None to
# go on with the plan as it is.
Replanner = Callable[[Kitchen, int, np.ndarray], "np.ndarray | None"]


class PlanFollower:
    """Executes ``plan`` (steps, 8) step by step, corrected against the measured deviation.

    ``offsets`` (steps, 8), optional, are added to every command before it is sent: the
    perturbation the follower does not know about and has to see in the arm's angles.
    ``replanner``, optional, is asked before every step whether the rest of the plan should change;
    its answer replaces the plan from that step on (`replan`).
    """

    def __init__(self, kitchen: Kitchen, plan: np.ndarray, settings: TrackingSettings = BLIND,
                 offsets: np.ndarray | None = None, replanner: Replanner | None = None) -> None:
        self.kitchen = kitchen
        self.plan = np.asarray(plan, dtype=float)
        self.settings = settings
        self.offsets = np.zeros_like(self.plan) if offsets is None else np.asarray(offsets, dtype=float)
        if self.offsets.shape != self.plan.shape:
            raise ValueError(f"offsets of shape {self.offsets.shape} do not fit a plan of {self.plan.shape}")
        self.expected = expected_arm_path(kitchen, self.plan) if settings.active else None
        self._impulse, self._delay = settings.impulse_response, settings.delay
        # what the follower added to the plan's last commands, the latest first
        self._corrections = np.zeros((len(self._impulse), 6))
        self._disturbance = np.zeros(6)  # the last estimate of what moved the arm off its path
        self.replanner = replanner
        self.replanned_at: list[int] = []  # the steps from which the plan was replaced

    def __len__(self) -> int:
        return len(self.plan)

    def replan(self, step: int, rest: np.ndarray) -> None:
        """Replace the plan from ``step`` on with ``rest`` (padded by holding its last row, or cut).

        The arm's expected path from here is the new rest simulated ahead from the kitchen as it
        is: the follower has been cancelling the disturbance, so the arm stands about where the
        unperturbed plan would have it, and the disturbance estimate and the corrections already
        sent carry over (a fresh follower would take the whole drift for a sudden deviation).
        """
        rest = np.asarray(rest, dtype=float)
        left = len(self.plan) - step
        if len(rest) < left:
            rest = np.concatenate([rest, np.repeat(rest[-1:], left - len(rest), axis=0)])
        self.plan = np.concatenate([self.plan[:step], rest[:left]])
        if self.expected is not None:
            self.expected = np.concatenate([self.expected[:step], expected_arm_path(self.kitchen, self.plan[step:])])
        self.replanned_at.append(step)

    def __call__(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        """(the follower's command, the command sent) for ``step``, from the arm as it is now."""
        if self.replanner is not None:
            rest = self.replanner(self.kitchen, step, self.plan)
            if rest is not None:
                self.replan(step, rest)
        command = self.plan[step].copy()
        if self.expected is not None and step > 0:
            s = self.settings
            deviation = self.kitchen.arm_angles - self.expected[step - 1]
            # the part of the deviation the follower's own corrections do not explain, as the
            # constant offset on the commands that would cause it
            disturbance = (deviation - self._impulse @ self._corrections) / self._impulse.sum()
            change = disturbance - self._disturbance
            self._disturbance = disturbance
            correction = -s.proportional * deviation - s.rejection * (disturbance + s.trend * self._delay * change)
            self._corrections = np.concatenate([correction[None], self._corrections[:-1]])
            command[ARM] += correction
        return command, command + self.offsets[step]


__all__ = ["BLIND", "PlanFollower", "RECOVERY", "ROBUST", "Replanner", "TrackingSettings", "expected_arm_path",
           "smooth_joint_error"]
