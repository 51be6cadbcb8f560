"""Several models trained alike driving the robot as one policy.

The same recipe on the same demonstrations trained at three seeds serves 17, 23 and 16 of the 60
trained-pair trials (docs/model.md): which seed a study picked decides as much as the recipe.
Averaging the members' commands is the usual cure for that variance in behaviour cloning. Each
member stays the paper's model: it searches its own Cs(0) over the shared stirring (Eq. 8) and
generates its own motion (Eq. 4), every member seeing the same live data, that of the averaged
motion the robot makes.

Members heading for different tools would average a reach for the ladle and one for the turner
into a reach for neither, so the members first vote, each for the tool its motion would close on
(`predicted_grasp`: its network run on its own predictions from where it enters the motion part,
until its gripper would close, and the rack place its hand is then at); only the majority drive,
ties going to the earlier member, and a member that foresees no grasp votes for none. The tool a member's recognised pair calls for is not that vote:
the second slide-frame seed recognised sesame at 300 ml in trials where its motion took the
turner. The command sent is the drivers' mean for the arm's joint targets and the grip strength,
and their median for the gripper's opening (each member's gripper latch,
`LoopSettings.close_below`, decides its own opening first).
"""

from __future__ import annotations

import copy
from collections import Counter

import numpy as np
import torch

from ..model.trained import LatentCode, TrainedModel
from ..world.config import WorldConfig
from ..world.ingredients import default_catalogue
from ..world.kinematics import ArmIK, IKError
from ..world.kitchen import Kitchen, Observation
from .closed_loop import ClosedLoop, LoopError, LoopSettings, MotionGenerator, TrialRecord
from .motor_space import tool_in_hand

# How far ahead a member's grasp is foreseen (motion steps): the demonstrations close on a tool
# about 30 steps into the motion part.
GRASP_HORIZON = 80
# The opening (m) below which a gripper counts as closing when a member's loop has no latch.
CLOSING_BELOW = 0.02


def recognised_tool(code: LatentCode) -> str:
    """The tool a recognised training pair calls for (its ingredient's, `Ingredient.best_tool`); an
    ingredient not in the shipped catalogue: its own name."""
    catalogue = default_catalogue()
    return catalogue[code.ingredient].best_tool if code.ingredient in catalogue else code.ingredient


def predicted_grasp(member: ClosedLoop, generator: MotionGenerator, previous: np.ndarray, ik: ArmIK) -> str | None:
    """The tool ``member``'s motion would close on (None: none within `GRASP_HORIZON` steps, or away
    from the rack): its network run from ``generator``'s state on its own predictions (feedback
    rate 1), its commands made by a copy of its loop (its gripper latch stays as it is), from the
    command in force ``previous``; the hand's place when the gripper, once open, closes again, by
    `tool_in_hand` (the motion part starts with the hand closed: the stirring's spatula was in it)."""
    probe = copy.copy(member)
    internal, prediction = generator.internal, generator.prediction
    previous = np.asarray(previous, dtype=float)[:7]
    closing = member.settings.close_below if member.settings.close_below is not None else CLOSING_BELOW
    opened = False
    with torch.no_grad():
        for _ in range(GRASP_HORIZON):
            try:
                action = probe.action_from(prediction, previous)
            except IKError:
                return None
            opened = opened or action[6] > member.settings.open_above
            if opened and action[6] < closing:
                return tool_in_hand(ik.layout, ik.forward(previous[:6]).position)
            previous = action[:7]
            internal = member.model.mtrnn.step(internal, prediction)
            prediction = member.model.mtrnn.prediction(internal)
    return None


def majority(votes: list[str | None]) -> str | None:
    """The tool foreseen most often (a tie: the one foreseen first); None, no grasp foreseen, only
    if no member foresees one: a member that would grasp nothing must not outvote one that would."""
    counts = Counter(vote for vote in votes if vote is not None)
    if not counts:
        return None
    best = max(counts.values())
    return next(vote for vote in votes if counts[vote] == best)


class EnsembleGenerator:
    """The driving members' motion generators as one, with a `MotionGenerator`'s ``command`` and ``observe``."""

    def __init__(self, generators: list[MotionGenerator]) -> None:
        self.generators = generators

    def command(self, previous: np.ndarray) -> np.ndarray:
        """The next robot command (8,): the members' mean, their median opening (index 6)."""
        actions = np.stack([generator.command(previous) for generator in self.generators])
        action = actions.mean(axis=0)
        action[6] = float(np.median(actions[:, 6]))
        return action

    def observe(self, observation: Observation, command: np.ndarray) -> None:
        for generator in self.generators:
            generator.observe(observation, command)


class EnsembleLoop:
    """`ClosedLoop`'s trial with several models (the module's docstring): one stirring, a search per
    member, a vote on the tool each would grasp, the majority's averaged motion, one judge."""

    def __init__(self, models: list[TrainedModel], settings: LoopSettings = LoopSettings(),
                 names: list[str] | None = None) -> None:
        if len(models) < 2:
            raise LoopError(f"ensemble: needs at least 2 models, got {len(models)}")
        if settings.regression is not None:
            raise LoopError("loop settings: field 'regression': a search during the motion is not "
                            "available for an ensemble")
        self.members = [ClosedLoop(model, settings) for model in models]
        self.names = names if names is not None else [f"member {i}" for i in range(len(models))]
        self.settings = settings
        self._ik: ArmIK | None = None  # the arm of the kitchen last run, for `predicted_grasp`

    def check_world(self, config: WorldConfig) -> None:
        for member in self.members:
            member.check_world(config)

    def run(self, kitchen: Kitchen, seed: int, keep_arrays: bool = False) -> TrialRecord:
        """One trial: the stirring once, each member's Cs(0), the vote, the majority's motion."""
        self.check_world(kitchen.config)
        stirring, commands = self.members[0].stir(kitchen, seed)
        for member in self.members[1:]:
            member.prepare(kitchen)
        perceived = [member.perceive(kitchen, seed, stirring, commands) for member in self.members]
        kitchen.remove_spatula()  # the gap
        codes = [member.model.latent_codes[search.nearest_training]
                 for member, (_, search) in zip(self.members, perceived)]
        if self._ik is None or self._ik.layout != kitchen.layout:
            self._ik = ArmIK(kitchen.layout)
        frames, generators, votes = [], [], []
        for member, code, (observed, search) in zip(self.members, codes, perceived):
            frames.append(member.line_up(kitchen, seed, code).to_dict())
            generators.append(MotionGenerator(member, search.slow_state, observed, kitchen.config.stir_steps))
            votes.append(predicted_grasp(member, generators[-1], kitchen.command, self._ik))
        tool = majority(votes)
        drivers = [index for index, vote in enumerate(votes) if vote == tool]
        lead = self.members[drivers[0]]
        motion = lead.generate_motion(kitchen, EnsembleGenerator([generators[i] for i in drivers]), keep_arrays)
        observed, search = perceived[drivers[0]]
        record = lead.record(kitchen, seed, search, observed, stirring, motion)
        record.search_seconds = float(sum(search.seconds for _, search in perceived))
        record.ensemble = [{"model": self.names[index], "slow_state": [float(v) for v in search.slow_state],
                            "search_loss": float(search.loss),
                            "recognised": {"name": codes[index].name, "ingredient": codes[index].ingredient,
                                           "amount": codes[index].amount},
                            "recognised_tool": recognised_tool(codes[index]), "grasp": votes[index],
                            "drove": index in drivers, "slide_frame": frames[index] if index in drivers else None}
                           for index, (_, search) in enumerate(perceived)]
        return record
