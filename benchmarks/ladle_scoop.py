"""How much the demonstrator's ladle brings up, and why: the scoop under varied settings.

Run by hand:  python benchmarks/ladle_scoop.py [--scoop '{"end": 0.04, "sweep_seconds": 4.0}']
              [--particle-scale 0.7] [--layout '{"pot_radius": 0.075}'] [--seeds 2] [--cases "rice:300,milk:300"]
              python benchmarks/ladle_scoop.py --trace rice:300:0 [--empty]

The first form runs whole demonstrator trials (stirring, gap, motion part, judged) on the hardest
grain and liquid cases, with the scoop's settings (``world.scripted.ScoopSettings``; ``dig_tilt``
in degrees), the parcels' size (``WorldConfig.particle_radius_scale``) and the kitchen's layout
(``KitchenLayout``, e.g. the pot's radius) overridden, and prints
the ml on the ladle when it left the pot against the judge's 50 ml bar. The second follows one
trial step by step through the scoop: the height of the cup's lowest point above the pot's
bottom, how far along the sweep it is, and how many parcels lie in the cup; ``--empty`` moves
every parcel out of the pot after the stirring, to see where the lip runs when nothing resists.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("LP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import toolsense  # noqa: E402,F401
from toolsense.control.demonstrator import Demonstrator, demonstration_trial  # noqa: E402
from toolsense.world import Kitchen, KitchenTruth, default_catalogue, world_preset  # noqa: E402
from toolsense.world.tools import working_end_outline  # noqa: E402
from overrides import layout_from, scoop_settings  # noqa: E402

HARDEST = "rice:300,dog food:300,milk:300,soy sauce:300,rice:600,coffee beans:600"


def kitchen_for(name: str, amount: float, scale: float, layout_text: str) -> Kitchen:
    return Kitchen(default_catalogue()[name], amount,
                   world_preset("quick").replace(render=False, particle_radius_scale=scale), layout_from(layout_text))


def stirred_kitchen(name: str, amount: float, seed: int, scale: float, layout_text: str) -> Kitchen:
    kitchen = kitchen_for(name, amount, scale, layout_text)
    kitchen.perception_part(seed)
    return kitchen


def _case(args: tuple) -> list[tuple]:
    name, amount, seeds, scoop_text, scale, layout_text = args
    kitchen = kitchen_for(name, amount, scale, layout_text)
    scoop = scoop_settings(scoop_text)
    rows = []
    for seed in seeds:
        record, _ = demonstration_trial(kitchen, seed, rng=np.random.default_rng(seed + 1000), scoop=scoop)
        rows.append((name, amount, seed, record.picked_amount, record.success, record.failure))
    kitchen.close()
    return rows


def trace(name: str, amount: float, seed: int, scoop_text: str, scale: float, layout_text: str,
          empty: bool) -> None:
    kitchen = stirred_kitchen(name, amount, seed, scale, layout_text)
    if empty:  # every parcel on the floor behind the robot, in a grid
        kitchen.set_ingredient_positions(np.array([[-0.8 + 0.05 * (i % 10), 0.8 + 0.05 * (i // 10), 0.02]
                                                   for i in range(kitchen.count)]))
    actions, _ = Demonstrator(np.random.default_rng(seed + 1000), scoop=scoop_settings(scoop_text)).plan(kitchen)
    outline = working_end_outline("ladle")
    truth = KitchenTruth(kitchen)
    centre_y = kitchen.layout.pot_center[1]
    print(f"{name} {amount:g} seed {seed}{' (pot emptied)' if empty else ''}, {kitchen.count} parcels")
    for step, action in enumerate(actions[:170]):
        kitchen.step(action)
        if step < 75 or step % 3:
            continue
        origin, rotation = kitchen.tool_pose("ladle")
        points = origin + outline @ rotation.T
        lowest = points[np.argmin(points[:, 2])]
        in_cup = truth.ground_truth().location_counts["ladle"]
        print(f"step {step:3d}: lowest point {1000 * (lowest[2] - kitchen.layout.pot_bottom_z):6.1f} mm above the "
              f"bottom, {1000 * (lowest[1] - centre_y):6.1f} mm along the sweep; {in_cup} parcels in the cup")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scoop", default="{}", help="ScoopSettings fields as JSON (dig_tilt, entry_tip in degrees)")
    parser.add_argument("--particle-scale", type=float, default=1.0)
    parser.add_argument("--layout", default="{}", help="KitchenLayout fields as JSON (e.g. pot_radius)")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--cases", default=HARDEST, help="comma-separated ingredient:amount")
    parser.add_argument("--trace", default="", help="ingredient:amount:seed to follow step by step")
    parser.add_argument("--empty", action="store_true", help="with --trace: empty the pot after stirring")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    scoop_settings(args.scoop)  # refuse a bad setting before any simulation
    layout_from(args.layout)
    if args.trace:
        name, amount, seed = args.trace.rsplit(":", 2)
        trace(name, float(amount), int(seed), args.scoop, args.particle_scale, args.layout, args.empty)
        return
    cases = [(c.rsplit(":", 1)[0], float(c.rsplit(":", 1)[1])) for c in args.cases.split(",") if c]
    start = time.perf_counter()
    jobs = [(name, amount, list(range(args.seeds)), args.scoop, args.particle_scale, args.layout)
            for name, amount in cases]
    with ProcessPoolExecutor(max_workers=max(1, min(args.workers, 2))) as pool:
        rows = [row for result in pool.map(_case, jobs) for row in result]
    for name, amount, seed, picked, success, failure in rows:
        print(f"{name:>13} {amount:>5g} seed {seed}: {picked:6.1f} ml on the ladle  {'served' if success else failure}")
    print(f"scoop {args.scoop}, layout {args.layout}, particle scale {args.particle_scale:g}: {sum(r[4] for r in rows)}/{len(rows)} served, "
          f"median {np.median([r[3] for r in rows]):.1f} ml picked up ({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
