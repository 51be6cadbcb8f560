"""Several models trained alike driving the robot as one policy.

The same recipe on the same demonstrations trained at three seeds serves 17, 23 and 16 of the 60
trained-pair trials (docs/model.md): which seed a study picked decides as much as the recipe.
Averaging the members' commands is the usual cure for that variance in behaviour cloning. Each
member stays the paper's model: it searches its own Cs(0) over the shared stirring (Eq. 8) and
generates its own motion (Eq. 4), every member seeing the same live data, that of the averaged
motion the robot makes.

Members that recognised ingredients calling for different tools would average a reach for the
ladle and one for the turner into a reach for neither, so the members first vote: each for the
tool its recognised pair (the training sequence whose Cs(0) lies nearest the one it found) calls
for; only the majority drive, ties going to the earlier member. The command sent is the drivers'
mean for the arm's joint targets and the grip strength, and their median for the gripper's
opening (each member's gripper latch, `LoopSettings.close_below`, decides its own opening first).
"""

from __future__ import annotations

from collections import Counter
import numpy as np

from ..model.trained import LatentCode, TrainedModel
from ..world.config import WorldConfig
from ..world.ingredients import default_catalogue
from ..world.kitchen import Kitchen, Observation
from .closed_loop import ClosedLoop, LoopError, LoopSettings, MotionGenerator, TrialRecord


def recognised_tool(code: LatentCode) -> str:
    """The tool a recognised training pair calls for (its ingredient's, `Ingredient.best_tool`); an
    ingredient not in the shipped catalogue votes by its own name."""
    catalogue = default_catalogue()
    return catalogue[code.ingredient].best_tool if code.ingredient in catalogue else code.ingredient


def majority(votes: list[str]) -> str:
    """The vote cast most often; a tie goes to the one cast first."""
    counts = Counter(votes)
    best = max(counts.values())
    return next(vote for vote in votes if counts[vote] == best)


class EnsembleGenerator:
    """The driving members' `MotionGenerator`\\ s as one: ``command`` and ``observe`` as theirs."""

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
    member, a vote on the tool, the majority's averaged motion, one judge."""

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
        votes = [recognised_tool(code) for code in codes]
        tool = majority(votes)
        drivers = [index for index, vote in enumerate(votes) if vote == tool]
        generators, frames = [], {}
        for index in drivers:
            member, (observed, search) = self.members[index], perceived[index]
            frames[index] = member.line_up(kitchen, seed, codes[index]).to_dict()
            generators.append(MotionGenerator(member, search.slow_state, observed, kitchen.config.stir_steps))
        lead = self.members[drivers[0]]
        motion = lead.generate_motion(kitchen, EnsembleGenerator(generators), keep_arrays)
        observed, search = perceived[drivers[0]]
        record = lead.record(kitchen, seed, search, observed, stirring, motion)
        record.search_seconds = float(sum(search.seconds for _, search in perceived))
        record.ensemble = [{"model": self.names[index], "slow_state": [float(v) for v in search.slow_state],
                            "search_loss": float(search.loss),
                            "recognised": {"name": codes[index].name, "ingredient": codes[index].ingredient,
                                           "amount": codes[index].amount},
                            "tool": votes[index], "drove": index in frames, "slide_frame": frames.get(index)}
                           for index, (_, search) in enumerate(perceived)]
        return record
