"""The four-stage judge: tool selection, tool grasping, picking up, pouring — from ground truth.

The paper scores every trial at four stages. Here they are decided from the simulator's state,
which the robot never sees, by watching the motion part step by step:

- **tool selection**: the first tool both fingers hold (for at least ``debounce_steps`` steps) is
  the right one for the ingredient (ladle for granular and liquid, turner for blocks);
- **tool grasping**: that tool left its rack place and is still in the hand at the end;
- **picking up**: when the tool's working end first rises out of the pot, it carries at least the
  success amount (more than ``min_transfer_ml`` ml, or at least ``min_transfer_blocks`` blocks);
- **pouring**: at the end the bowl holds at least that amount, the tool was not dropped, and no
  more than the spill tolerance lies outside pot and bowl.

Stages are cumulative, as in the paper's success curves: a stage counts only if every earlier
one succeeded; the record says why the first failing stage failed.

The paper's success criterion is "more than 1 block or 50 ml"; with 1-block trials "more than 1"
cannot be met, so we read it as *at least* one block (a setting).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

from .ingredients import Kind
from .kitchen import Kitchen
from .scene import TOOLS

STAGES = ("tool_selection", "tool_grasping", "picking_up", "pouring")


@dataclass(frozen=True)
class JudgeSettings:
    min_transfer_ml: float = 50.0
    min_transfer_blocks: int = 1
    spill_tolerance_ml: float = 30.0
    spill_tolerance_blocks: int = 0
    debounce_steps: int = 3  # a tool counts as grasped after this many consecutive held steps
    exit_clearance: float = 0.02  # the working end has left the pot this far above its rim (m)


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
    picked_amount: float
    bowl_amount: float
    spilled_amount: float
    held_at_end: str | None
    failure: str = ""
    stage_steps: dict[str, int | None] = field(default_factory=dict)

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

    def __init__(self, kitchen: Kitchen, settings: JudgeSettings = JudgeSettings()) -> None:
        self.kitchen = kitchen
        self.settings = settings
        self.step = 0
        self._held_run: dict[str, int] = {tool: 0 for tool in TOOLS}
        self.first_tool: str | None = None
        self.first_tool_step: int | None = None
        self.left_rack = False
        self._inside_pot = False
        self.picked_amount: float | None = None
        self.picked_step: int | None = None
        self.held: str | None = None  # the tool in the hand at the step last observed

    def observe(self) -> None:
        self.step += 1
        kitchen = self.kitchen
        held = self.held = kitchen.held_tool()
        for tool in TOOLS:
            self._held_run[tool] = self._held_run[tool] + 1 if held == tool else 0
        if self.first_tool is None and held in ("ladle", "turner") and self._held_run[held] >= self.settings.debounce_steps:
            self.first_tool, self.first_tool_step = held, self.step
        if self.first_tool is None:
            return
        truth = kitchen.ground_truth()
        if not truth.tool_on_rack[self.first_tool]:
            self.left_rack = True
        if self.picked_amount is not None:
            return
        lay = kitchen.layout
        end = kitchen.tool_working_point(self.first_tool)
        rim = lay.pot_bottom_z + lay.pot_height
        if lay.inside_pot(end, above_rim=0.0)[0]:
            self._inside_pot = True
        elif self._inside_pot and end[2] > rim + self.settings.exit_clearance:
            self.picked_amount = truth.amount(self.first_tool)
            self.picked_step = self.step

    def _enough(self, amount: float) -> bool:
        if self.kitchen.ingredient.kind is Kind.BLOCK:
            return amount >= self.settings.min_transfer_blocks - 1e-9
        return amount > self.settings.min_transfer_ml

    def verdict(self) -> StageRecord:
        kitchen = self.kitchen
        truth = kitchen.ground_truth()
        right = kitchen.ingredient.best_tool
        bowl = truth.amount("bowl")
        spilled = truth.amount("spilled")
        picked = self.picked_amount if self.picked_amount is not None else 0.0
        blocks = kitchen.ingredient.kind is Kind.BLOCK
        tolerance = self.settings.spill_tolerance_blocks if blocks else self.settings.spill_tolerance_ml

        failure = ""
        selection = self.first_tool == right
        if not selection:
            failure = "tool_selection: " + (f"took the {self.first_tool}, needed the {right}" if self.first_tool else "no tool was grasped")
        grasping = selection and self.left_rack and truth.held_tool == right
        if selection and not grasping:
            failure = "tool_grasping: " + ("never lifted off the rack" if not self.left_rack else f"dropped (holding {truth.held_tool} at the end)")
        picking = grasping and self._enough(picked)
        if grasping and not picking:
            failure = "picking_up: " + ("the tool never left the pot with a load" if self.picked_amount is None
                                        else f"{picked:g} {truth.unit} on the tool when it left the pot")
        pouring = picking and self._enough(bowl) and spilled <= tolerance + 1e-9
        if picking and not pouring:
            failure = "pouring: " + (f"{bowl:g} {truth.unit} in the bowl" if not self._enough(bowl)
                                     else f"spilled {spilled:g} {truth.unit} (tolerance {tolerance:g})")
        return StageRecord(
            ingredient=kitchen.ingredient.name, amount=kitchen.amount, unit=truth.unit, right_tool=right,
            first_tool=self.first_tool, tool_selection=selection, tool_grasping=grasping, picking_up=picking,
            pouring=pouring, picked_amount=float(picked), bowl_amount=float(bowl), spilled_amount=float(spilled),
            held_at_end=truth.held_tool, failure=failure,
            stage_steps={"grasped": self.first_tool_step, "left_pot": self.picked_step},
        )
