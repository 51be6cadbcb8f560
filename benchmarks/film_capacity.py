"""How much a true liquid could fill the ladle's cup in one dip, from the pot's geometry alone.

Run by hand:  python benchmarks/film_capacity.py [--amounts 150,300,450,600] [--samples 400000]

A liquid levels: dipped into a film of depth h, the cup fills through the part of its rim that
dips below the film's surface, and only up to that surface, whatever path it takes; turned up, it
keeps what it holds. So for each amount, the film's depth in the pot (amount / the bottom's
area), and the most the cup's interior holds below that depth over every tilt of the cup from
upright to on its side at which its rim dips below the surface, with its lowest point on the
pot's bottom: an upper bound for one scoop of a real liquid (the film's fall as the cup draws
from it is ignored). The geometry is the kitchen's
(``world/tools.py``: the cup a frustum of ``LADLE_CUP_RADIUS``, ``LADLE_CUP_DEPTH`` and
``LADLE_FLARE``; ``KitchenLayout.pot_radius``). The simulated liquids are frictionless parcels
that a sweep can heap against the wall, so they may beat this bound; the judge's bar is more
than 50 ml.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from toolsense.world.layout import KitchenLayout
from toolsense.world.tools import LADLE_CUP_DEPTH, LADLE_CUP_RADIUS, LADLE_FLARE

RIM_RADIUS = LADLE_CUP_RADIUS + LADLE_CUP_DEPTH * math.tan(LADLE_FLARE)  # the flared walls' top


def cup_interior(samples: int, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """Points uniform in the cup's interior (cup frame: bottom at z = 0, opening along +z) and its volume (m^3)."""
    box = rng.uniform([-RIM_RADIUS, -RIM_RADIUS, 0.0], [RIM_RADIUS, RIM_RADIUS, LADLE_CUP_DEPTH], size=(samples, 3))
    inside = np.hypot(box[:, 0], box[:, 1]) < LADLE_CUP_RADIUS + box[:, 2] * math.tan(LADLE_FLARE)
    volume = (2 * RIM_RADIUS) ** 2 * LADLE_CUP_DEPTH * inside.mean()
    return box[inside], float(volume)


def cup_outline(points: int = 360) -> np.ndarray:
    """The bottom's and the rim's circles (cup frame): the lowest point of a tilted cup is on one of them."""
    angle = np.linspace(0.0, 2 * math.pi, points, endpoint=False)
    bottom = np.stack([LADLE_CUP_RADIUS * np.cos(angle), LADLE_CUP_RADIUS * np.sin(angle), np.zeros_like(angle)], 1)
    rim = np.stack([RIM_RADIUS * np.cos(angle), RIM_RADIUS * np.sin(angle), np.full_like(angle, LADLE_CUP_DEPTH)], 1)
    return np.concatenate([bottom, rim])


def held_below(points: np.ndarray, volume: float, depth: float, tilt: float) -> float:
    """ml that flows in below ``depth`` with the cup tilted ``tilt`` rad from upright, resting on its
    lowest point: the interior below the surface, if the rim dips below it, else nothing."""
    rotation = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(tilt), -math.sin(tilt)], [0.0, math.sin(tilt), math.cos(tilt)]])
    outline = cup_outline() @ rotation.T
    lowest = float(outline[:, 2].min())
    rim = outline[len(outline) // 2:, 2] - lowest  # the second half of the outline is the rim
    if rim.min() >= depth:
        return 0.0
    heights = (points @ rotation.T)[:, 2] - lowest
    return 1e6 * volume * float(np.mean(heights < depth))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--amounts", default="150,300,450,600", help="ml in the pot")
    parser.add_argument("--samples", type=int, default=400_000)
    args = parser.parse_args()
    points, volume = cup_interior(args.samples, np.random.default_rng(0))
    area = math.pi * KitchenLayout().pot_radius ** 2
    tilts = np.radians(np.arange(0.0, 90.1, 2.5))
    print(f"cup: {1e6 * volume:.0f} ml; pot bottom: {1e4 * area:.0f} cm^2")
    for amount in [float(a) for a in args.amounts.split(",") if a]:
        depth = amount * 1e-6 / area
        held = [held_below(points, volume, depth, tilt) for tilt in tilts]
        best = int(np.argmax(held))
        print(f"{amount:5.0f} ml: film {1000 * depth:5.1f} mm deep; the cup holds at most {held[best]:5.1f} ml "
              f"below it (tilted {math.degrees(tilts[best]):.0f} deg from upright)")


if __name__ == "__main__":
    main()
