"""How well the head camera finds the blocks in the pot after the stirring, against the simulator's poses.

(run by hand: python benchmarks/block_finder.py --seeds 5)

For each block ingredient and amount, and each seed: the world reset, stirred and the spatula
taken away, as at the start of a closed-loop trial's motion part; then `find_blocks` on the
camera's frame against the empty pot's. Prints per world the blocks there and seen, each seen
block's distance to the nearest true one (mm) and the difference of their long sides' directions
(deg), and whether the slide lined up from the camera starts where the slide lined up from the
true poses does (the distance between their start points, mm, and their directions, deg); then
the medians and the worst. Also the beds (grains, liquids) at their amounts, where nothing
should be seen.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import toolsense  # noqa: F401
from toolsense.control.block_finder import CameraGeometry, empty_pot_view, find_blocks, slide_for_seen
from toolsense.control.demonstrator import block_slide
from toolsense.world import Kitchen, default_catalogue, world_preset
from toolsense.world.geometry import yaw_of

BLOCKS = (("bacon", 1), ("bacon", 2), ("bread", 1), ("bread", 2), ("corn", 1), ("corn", 2),
          ("croissant", 1), ("tofu", 1), ("plain bread", 1))
BEDS = (("rice", 300), ("sesame", 300), ("dog food", 600), ("coffee beans", 600), ("milk", 600))


def _after_stirring(name: str, amount: float, seed: int, world, catalogue) -> Kitchen:
    """The world as a closed-loop trial's motion part finds it: reset, stirred, the spatula gone."""
    kitchen = Kitchen(catalogue[name], amount, world)
    kitchen.reset(seed)
    kitchen.stir()
    kitchen.remove_spatula()
    return kitchen


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--preset", default="quick")
    args = parser.parse_args()
    world, catalogue = world_preset(args.preset), default_catalogue()
    errors, yaw_errors, start_errors, turns = [], [], [], []
    counted = 0
    for name, amount in BLOCKS:
        for seed in range(args.seeds):
            kitchen = _after_stirring(name, amount, seed, world, catalogue)
            seen = find_blocks(kitchen.render(), empty_pot_view(kitchen), CameraGeometry.of(kitchen), kitchen.layout)
            truth = kitchen.ingredient_positions()
            yaws = [yaw_of(kitchen.data.xquat[kitchen.model.body(f"ingredient_{i}").id]) for i in range(len(truth))]
            counted += len(seen) == len(truth)
            cells = []
            for block in seen:
                distance = np.linalg.norm(truth[:, :2] - block.position[:2], axis=1)
                nearest = int(distance.argmin())
                errors.append(1000 * distance[nearest])
                yaw_errors.append(abs(math.degrees(math.remainder(block.yaw - yaws[nearest], math.pi))))
                cells.append(f"{errors[-1]:.1f} mm {yaw_errors[-1]:.0f} deg")
            slide = ""
            if seen:
                true_slide = block_slide(kitchen, np.random.default_rng(0))
                camera_slide = slide_for_seen(kitchen.layout, seen, np.random.default_rng(0))
                start_errors.append(1000 * float(np.linalg.norm(camera_slide[1] - true_slide[1])))
                turns.append(abs(math.degrees(math.remainder(camera_slide[3] - true_slide[3], 2 * math.pi))))
                slide = f" | slide start {start_errors[-1]:.1f} mm, direction {turns[-1]:.0f} deg from the true poses'"
            print(f"{name} {amount} seed {seed}: {len(truth)} there, {len(seen)} seen: {'; '.join(cells)}{slide}", flush=True)
            kitchen.close()
    print(f"\nblocks counted right in {counted} of {len(BLOCKS) * args.seeds} worlds; position median "
          f"{np.median(errors):.1f} mm (worst {max(errors):.1f}), long side median {np.median(yaw_errors):.0f} deg "
          f"(worst {max(yaw_errors):.0f}); slide start median {np.median(start_errors):.1f} mm "
          f"(worst {max(start_errors):.1f}), the same direction (within 20 deg) in "
          f"{sum(t <= 20 for t in turns)} of {len(turns)}")
    false = 0
    for name, amount in BEDS:
        for seed in range(args.seeds):
            kitchen = _after_stirring(name, amount, seed, world, catalogue)
            false += bool(find_blocks(kitchen.render(), empty_pot_view(kitchen), CameraGeometry.of(kitchen), kitchen.layout))
            kitchen.close()
    print(f"beds where a block was seen: {false} of {len(BEDS) * args.seeds}")


if __name__ == "__main__":
    main()
