"""The judge's ground truth: which tool the hand holds, and where every piece of the ingredient is.

The robot never reads this; the judge (``judge.py``), the Gymnasium ``info`` and the tests do. It
reads the kitchen's MuJoCo state through the ``Kitchen``'s public accessors and its compiled model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .ingredients import Ingredient, Kind
from .kitchen import Kitchen
from .layout import TOOLS, KitchenLayout
from .scene import ingredient_extent
from .tools import (
    LADLE_CUP_DEPTH, LADLE_CUP_RADIUS, TURNER_BLADE, TURNER_BLADE_START, ladle_cup_frame, turner_blade_axes,
)


@dataclass
class GroundTruth:
    """What a judge may know and the robot may not: tool states and where the ingredient is."""

    held_tool: str | None  # the tool both finger pads touch, if any
    tool_positions: dict[str, np.ndarray]
    tool_on_rack: dict[str, bool]
    ingredient_positions: np.ndarray  # (N, 3)
    location_counts: dict[str, int]  # bodies in pot / bowl / ladle / turner / spilled / elsewhere
    amount_per_body: float  # ml per particle, or 1 block
    unit: str

    def amount(self, location: str) -> float:
        return self.location_counts.get(location, 0) * self.amount_per_body

    def as_dict(self) -> dict:
        return {
            "held_tool": self.held_tool,
            "tool_positions": {k: v.tolist() for k, v in self.tool_positions.items()},
            "tool_on_rack": dict(self.tool_on_rack),
            "location_counts": dict(self.location_counts),
            "amount_per_body": self.amount_per_body,
            "unit": self.unit,
        }


# Rise per run of the steepest heap the ladle is taken to carry over its rim: 45 deg, above the
# angle of repose of the catalogue's grains (friction at most 0.9: atan 0.9 = 42 deg).
HEAP_SLOPE = 1.0

LOCATIONS = ("pot", "bowl", "ladle", "turner", "spatula", "spilled", "elsewhere")


class KitchenTruth:
    """What a judge may know of a ``Kitchen`` and the robot may not, read from its state."""

    def __init__(self, kitchen: Kitchen) -> None:
        self.kitchen = kitchen
        model = kitchen.model
        self.pad_geoms = (model.geom("pad_left").id, model.geom("pad_right").id)
        self.tool_of_geom = np.full(model.ngeom, -1)
        for index, tool in enumerate(TOOLS):
            self.tool_of_geom[model.geom_bodyid == model.body(tool).id] = index

    @property
    def layout(self) -> KitchenLayout:
        return self.kitchen.layout

    @property
    def ingredient(self) -> Ingredient:
        return self.kitchen.ingredient

    @property
    def amount(self) -> float:
        return self.kitchen.amount

    def tool_working_point(self, tool: str) -> np.ndarray:
        """World position of the point of ``tool`` that does the work (the judge watches it leave the pot)."""
        return self.kitchen.tool_working_point(tool)

    def held_tool(self) -> str | None:
        """The tool touched by both finger pads at once."""
        d = self.kitchen.data
        touching: list[set[int]] = [set(), set()]
        for c in d.contact[: d.ncon]:
            for pad_index, pad in enumerate(self.pad_geoms):
                other = c.geom2 if c.geom1 == pad else c.geom1 if c.geom2 == pad else -1
                if other >= 0 and self.tool_of_geom[other] >= 0:
                    touching[pad_index].add(int(self.tool_of_geom[other]))
        both = touching[0] & touching[1]
        return TOOLS[min(both)] if both else None

    def classify_ingredient(self) -> np.ndarray:
        """Location index (into ``LOCATIONS``) of every ingredient body, from geometry alone."""
        positions = self.kitchen.ingredient_positions()
        lay = self.kitchen.layout
        extent = ingredient_extent(self.kitchen.ingredient, self.kitchen.config)
        out = np.full(len(positions), LOCATIONS.index("elsewhere"))

        def in_cylinder(centre, radius, bottom, top):
            radial = np.hypot(positions[:, 0] - centre[0], positions[:, 1] - centre[1])
            return (radial < radius) & (positions[:, 2] > bottom) & (positions[:, 2] < top)

        pot = in_cylinder(lay.pot_center, lay.pot_radius, lay.pot_bottom_z - 0.01, lay.pot_bottom_z + lay.pot_height + 0.02)
        bowl = in_cylinder(lay.bowl_center, lay.bowl_radius + lay.bowl_height * 0.25, lay.table_height - 0.01,
                           lay.table_height + lay.bowl_height + 0.03)
        ladle = self._in_ladle_cup(positions, extent)
        turner = self._on_turner_blade(positions, extent)
        spilled = positions[:, 2] < lay.table_height + 2.5 * extent
        out[spilled] = LOCATIONS.index("spilled")
        out[pot] = LOCATIONS.index("pot")
        out[bowl] = LOCATIONS.index("bowl")
        out[turner] = LOCATIONS.index("turner")
        out[ladle] = LOCATIONS.index("ladle")
        return out

    def _in_ladle_cup(self, positions: np.ndarray, extent: float) -> np.ndarray:
        origin, rot = self.kitchen.tool_pose("ladle")
        local = (positions - origin) @ rot  # into the tool frame
        bottom, opening = ladle_cup_frame()
        rel = local - bottom
        height = rel @ opening
        radial = np.linalg.norm(rel - np.outer(height, opening), axis=1)
        # A heaped load rises over the rim as a cone (its slope is the grains' angle of repose, below
        # HEAP_SLOPE): its top rides with the cup and reaches the bowl, so it is the ladle's load too.
        over_rim = np.maximum(height - (LADLE_CUP_DEPTH + extent), 0.0)
        return (height > -0.005) & (radial < LADLE_CUP_RADIUS + 0.01 - over_rim / HEAP_SLOPE)

    def _on_turner_blade(self, positions: np.ndarray, extent: float) -> np.ndarray:
        origin, rot = self.kitchen.tool_pose("turner")
        local = (positions - origin) @ rot
        along, normal = turner_blade_axes()
        rel = local - TURNER_BLADE_START
        s = rel @ along
        height = rel @ normal
        return (s > -0.01) & (s < TURNER_BLADE[0] + 0.01) & (np.abs(rel[:, 0]) < TURNER_BLADE[1] / 2 + 0.01) & \
            (height > -0.005) & (height < 2 * extent + 0.02)

    def ground_truth(self) -> GroundTruth:
        """Held tool, tool places, and how many ingredient bodies are in each of ``LOCATIONS``."""
        locations = self.classify_ingredient()
        counts = {name: int(np.sum(locations == i)) for i, name in enumerate(LOCATIONS)}
        on_rack = {}
        positions = {}
        for tool in TOOLS:
            pos, _ = self.kitchen.tool_pose(tool)
            positions[tool] = pos
            rest = self.kitchen.rest_poses.get(tool)
            on_rack[tool] = rest is not None and bool(np.linalg.norm(pos - rest[0]) < 0.02)
        per_body = 1.0 if self.kitchen.ingredient.kind is Kind.BLOCK else self.kitchen.ingredient.parcel_volume_ml(
            self.kitchen.config.packing_fraction, self.kitchen.config.particle_radius_scale)
        return GroundTruth(self.held_tool(), positions, on_rack, self.kitchen.ingredient_positions(), counts, per_body,
                           self.kitchen.ingredient.kind.amount_unit)
