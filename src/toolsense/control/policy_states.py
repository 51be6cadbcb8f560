"""Demonstrations in the states a learned policy visits (DAgger: Ross, Gordon and Bagnell, AISTATS 2011).

A network trained on clean demonstrations never sees the states its own errors lead to, so in
the closed loop its errors compound. Recovery demonstrations (`toolsense.control.tracking`,
DART) perturb the demonstrator with an invented joint error; DAgger instead lets the policy
itself drive, and asks the demonstrator what it would have commanded in each state visited.

Here one episode is recorded as follows: the fixed stirring, as always; the policy searches its
Cs(0) on what it sensed, exactly as in a closed-loop trial; the demonstrator plans the motion
part for this world (it knows where the ingredient lies); then at every step the policy's
arm command and the plan's are mixed, ``policy_share`` of the policy's (DAgger's 1 - beta) and
the rest the plan's, and the mixture is sent. The gripper (opening and grip strength) follows
the plan: a tool let go ends what an episode can teach, and the arm's path in the pot is what
the network gets wrong (docs/model.md). The episode's command (the training target) is the
plan's, the command sent is recorded as ``executed`` (what the network is fed in training, as
its motor input at generation is the command it sent): from wherever the mixture took the arm,
the target is the demonstrator's next point, so what the network learns is to come back onto
the demonstrated path from the states its own motion reaches, with the sensors as they read
there. The plan is the one made at the motion's start, so an episode whose state the policy
spoiled (a block pushed off, a tool lost) teaches nothing true: the collection keeps only
episodes the judge passes, as it does for every demonstration.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..world.kitchen import Kitchen, Observation
from .closed_loop import ClosedLoop, MotionGenerator
from .demonstrator import Demonstrator
from .tracking import ARM


def check_policy_share(share: float) -> float:
    """``share``, if it is a share of the arm command the policy can have: within (0, 1] (1: the
    policy alone drives, DAgger's beta = 0)."""
    if not (isinstance(share, (int, float)) and 0.0 < share <= 1.0):
        raise ValueError(f"policy_share: must be within (0, 1], got {share!r}")
    return float(share)


class PolicyStatesExecution:
    """One motion part: the plan's command as the target, the policy-plan mixture sent."""

    def __init__(self, kitchen: Kitchen, plan: np.ndarray, generator: MotionGenerator, policy_share: float) -> None:
        self.kitchen = kitchen
        self.plan = np.asarray(plan, dtype=float)
        self.generator = generator
        self.policy_share = policy_share

    def __len__(self) -> int:
        return len(self.plan)

    def __call__(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        """(the demonstrator's command, the command sent) for ``step``."""
        target = self.plan[step]
        sent = target.copy()
        policy = self.generator.command(self.kitchen.command[:7])
        sent[ARM] = self.policy_share * policy[ARM] + (1.0 - self.policy_share) * target[ARM]
        return target, sent

    def observe(self, observation: Observation, command: np.ndarray) -> None:
        self.generator.observe(observation, command)


class PolicyStatesPlanner:
    """A ``MotionPlanner`` (`toolsense.data.recording`) whose motion the policy co-drives.

    ``rng`` draws the demonstrator's natural variation; ``seed`` is the trial's (the policy's
    ``random`` search baseline draws from it, as in a study).
    """

    def __init__(self, loop: ClosedLoop, rng: np.random.Generator, seed: int, policy_share: float,
                 model_name: str) -> None:
        self.loop = loop
        self.demonstrator = Demonstrator(rng)
        self.seed = seed
        self.policy_share = check_policy_share(policy_share)
        self.model_name = model_name
        self._stirring: list[Observation] = []
        self._commands: list[np.ndarray] = []

    def watch_stirring(self, observation: Observation, command: np.ndarray) -> None:
        self._stirring.append(observation)
        self._commands.append(command)

    def __call__(self, kitchen: Kitchen) -> tuple[PolicyStatesExecution, dict[str, Any]]:
        if len(self._stirring) != kitchen.config.stir_steps:
            raise ValueError(f"the policy saw {len(self._stirring)} stirring steps, expected "
                             f"{kitchen.config.stir_steps}: record the episode with record_episode")
        loop = self.loop
        loop.check_world(kitchen.config)
        loop.prepare(kitchen)
        observed, search = loop.perceive(kitchen, self.seed, self._stirring, self._commands)
        loop.line_up(kitchen, self.seed, loop.model.latent_codes[search.nearest_training])
        plan, choices = self.demonstrator.plan(kitchen)  # after the search: the kitchen is as it was
        generator = MotionGenerator(loop, search.slow_state, observed, kitchen.config.stir_steps)
        description = choices.to_dict()
        description["policy_states"] = {"model": self.model_name, "policy_share": self.policy_share,
                                        "search_mode": search.mode, "search_loss": float(search.loss),
                                        "nearest_training": loop.model.latent_codes[search.nearest_training].name}
        return PolicyStatesExecution(kitchen, plan, generator, self.policy_share), description


__all__ = ["PolicyStatesExecution", "PolicyStatesPlanner", "check_policy_share"]
