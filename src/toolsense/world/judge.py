"""The four-stage judge: tool selection, tool grasping, picking up, pouring — from ground truth.

The paper scores every trial at four stages. Here they are decided from the simulator's state,
which the robot never sees, by watching the motion part step by step:

- **tool selection**: the first tool both fingers hold (for at least ``debounce_steps`` steps) is
  the right one for the ingredient (ladle for granular and liquid, turner for blocks);
- **tool grasping**: that tool left its rack place, and from its first grasp to the end of the
  motion part it was never out of the hand for ``debounce_steps`` steps in a row: a tool dropped
  at any moment fails, even if it is grasped again later (the paper: success is a transfer
  "without dropping the tool");
- **picking up**: the tool's working end rises out of the pot carrying at least the success
  amount (more than ``min_transfer_ml`` ml, or at least ``min_transfer_blocks`` blocks). Every
  exit from the pot counts, so a second, successful scoop after an empty first one picks the
  ingredient up (the paper's stage is the picking up of the ingredient, not the first try);
  ``picked_amount`` is the largest load that left the pot, or what the bowl gained over the
  motion part if that is more: grains that ride out on the cup's outside, beyond what the in-cup
  count sees as the tool leaves the pot, drop into the bowl on the way, and only the tool can
  have carried them there;
- **pouring**: at the end the bowl holds at least that amount and no more than the spill
  tolerance lies outside pot and bowl.

Stages are cumulative, as in the paper's success curves: a stage counts only if every earlier
one succeeded; the record says why the first failing stage failed.

The paper's success criterion is "more than 1 block or 50 ml ... without dropping the tool or
spilling the ingredient". With 1-block trials "more than 1" cannot be met, so we read it as *at
least* one block (``min_transfer_blocks``): a two-block trial succeeds with one block in the bowl
and none spilled, the other still in the pot or on the blade. "Without spilling" is a tolerance
(``spill_tolerance_ml``, 30 ml; ``spill_tolerance_blocks``, 0): particles that bounce off a rim
or the tool's edge land outside pot and bowl a few millilitres each (one particle of a quick-world
bed is 3.6-7 ml), so a strict zero would fail a clean serve for one grain that rolled off the bowl's
rim; a spilled block is never tolerated.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

from .ingredients import Kind
from .layout import TOOLS
from .truth import KitchenTruth

STAGES = ("tool_selection", "tool_grasping", "picking_up", "pouring")


@dataclass(frozen=True)
class JudgeSettings:
    min_transfer_ml: float = 50.0
    min_transfer_blocks: int = 1
    spill_tolerance_ml: float = 30.0
    spill_tolerance_blocks: int = 0
    debounce_steps: int = 3  # a tool counts as grasped after this many consecutive held steps
    exit_clearance: float = 0.02  # the working end has left the pot this far above its rim (m)

    def enough(self, amount: float, blocks: bool) -> bool:
        """Whether ``amount`` (blocks, or ml) is the success amount: more than 50 ml, at least 1 block."""
        if blocks:
            return amount >= self.min_transfer_blocks - 1e-9
        return amount > self.min_transfer_ml

    def spill_tolerance(self, blocks: bool) -> float:
        """How much may land outside pot and bowl (blocks, or ml)."""
        return self.spill_tolerance_blocks if blocks else self.spill_tolerance_ml


@dataclass
class StageRecord:
    """One trial's verdicts, the amounts measured, and why the first failing stage failed."""

    ingredient: str
    amount: float
    unit: str
    right_tool: str
    first_tool: str | None
    tool_selection: bool
    tool_grasping: bool
    picking_up: bool
    pouring: bool
    picked_amount: float  # the largest load the grasped tool carried out of the pot
    bowl_amount: float
    spilled_amount: float
    held_at_end: str | None
    failure: str = ""
    stage_steps: dict[str, int | None] = field(default_factory=dict)
    pot_exits: int = 0  # times the grasped tool's working end rose out of the pot

    @property
    def success(self) -> bool:
        return self.pouring

    def stages(self) -> dict[str, bool]:
        return {stage: getattr(self, stage) for stage in STAGES}

    def to_dict(self) -> dict:
        out = asdict(self)
        out["success"] = self.success
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)


class TrialMonitor:
    """Watches the motion part; call ``observe()`` after every step, then ``verdict()``."""

    def __init__(self, truth: KitchenTruth, settings: JudgeSettings = JudgeSettings()) -> None:
        self.truth = truth
        self.settings = settings
        self.step = 0
        self._held_run: dict[str, int] = {tool: 0 for tool in TOOLS}
        self._released_run = 0  # steps in a row the first tool grasped has been out of the hand
        self.first_tool: str | None = None
        self.first_tool_step: int | None = None
        self.left_rack = False
        self._inside_pot = False
        self.picked_amount: float | None = None  # the largest load that left the pot so far
        self.picked_step: int | None = None
        self.pot_exits = 0
        self.dropped_step: int | None = None  # first step of the first release of the grasped tool
        self.held: str | None = None  # the tool in the hand at the step last observed
        self._bowl_before: float | None = None  # the bowl's amount when the motion part began

    def observe(self) -> None:
        self.step += 1
        world = self.truth
        if self._bowl_before is None:
            self._bowl_before = world.ground_truth().amount("bowl")
        held = self.held = world.held_tool()
        for tool in TOOLS:
            self._held_run[tool] = self._held_run[tool] + 1 if held == tool else 0
        if self.first_tool is None and held in ("ladle", "turner") and self._held_run[held] >= self.settings.debounce_steps:
            self.first_tool, self.first_tool_step = held, self.step
        if self.first_tool is None:
            return
        released = self._released_run = self._released_run + 1 if held != self.first_tool else 0
        if self.dropped_step is None and released >= self.settings.debounce_steps:
            self.dropped_step = self.step - released + 1
        truth = world.ground_truth()
        if not truth.tool_on_rack[self.first_tool]:
            self.left_rack = True
        lay = world.layout
        end = world.tool_working_point(self.first_tool)
        rim = lay.pot_bottom_z + lay.pot_height
        if lay.inside_pot(end, above_rim=0.0)[0]:
            self._inside_pot = True
        elif self._inside_pot and end[2] > rim + self.settings.exit_clearance:
            self._inside_pot = False
            self.pot_exits += 1
            load = truth.amount(self.first_tool)
            if self.picked_amount is None or load > self.picked_amount:
                self.picked_amount, self.picked_step = load, self.step

    def _enough(self, amount: float) -> bool:
        return self.settings.enough(amount, self.truth.ingredient.kind is Kind.BLOCK)

    def verdict(self) -> StageRecord:
        world = self.truth
        truth = world.ground_truth()
        right = world.ingredient.best_tool
        bowl = truth.amount("bowl")
        spilled = truth.amount("spilled")
        picked = self.picked_amount if self.picked_amount is not None else 0.0
        if self.picked_amount is not None:
            picked = max(picked, bowl - (self._bowl_before or 0.0))
        blocks = world.ingredient.kind is Kind.BLOCK
        tolerance = self.settings.spill_tolerance(blocks)

        failure = ""
        selection = self.first_tool == right
        if not selection:
            failure = "tool_selection: " + (f"took the {self.first_tool}, needed the {right}" if self.first_tool else "no tool was grasped")
        grasping = selection and self.left_rack and self.dropped_step is None and truth.held_tool == right
        if selection and not grasping:
            if not self.left_rack:
                failure = "tool_grasping: never lifted off the rack"
            elif self.dropped_step is not None:
                failure = f"tool_grasping: dropped at motion step {self.dropped_step}" + (
                    ", grasped again later" if truth.held_tool == right else "")
            else:
                failure = f"tool_grasping: dropped (holding {truth.held_tool} at the end)"
        picking = grasping and self._enough(picked)
        if grasping and not picking:
            failure = "picking_up: " + ("the tool never left the pot with a load" if self.picked_amount is None
                                        else f"{picked:g} {truth.unit} on the tool when it left the pot")
        pouring = picking and self._enough(bowl) and spilled <= tolerance + 1e-9
        if picking and not pouring:
            failure = "pouring: " + (f"{bowl:g} {truth.unit} in the bowl" if not self._enough(bowl)
                                     else f"spilled {spilled:g} {truth.unit} (tolerance {tolerance:g})")
        return StageRecord(
            ingredient=world.ingredient.name, amount=world.amount, unit=truth.unit, right_tool=right,
            first_tool=self.first_tool, tool_selection=selection, tool_grasping=grasping, picking_up=picking,
            pouring=pouring, picked_amount=float(picked), bowl_amount=float(bowl), spilled_amount=float(spilled),
            held_at_end=truth.held_tool, failure=failure,
            stage_steps={"grasped": self.first_tool_step, "left_pot": self.picked_step, "dropped": self.dropped_step},
            pot_exits=self.pot_exits,
        )
