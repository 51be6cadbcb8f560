"""Real-time factor of full 434-step episodes in the simulated kitchen, with rendering.

Run by hand:  python benchmarks/world_speed.py [--preset quick] [--repeats 2]

Each episode: reset (settle), the fixed 142-step stirring with the spatula, the unrecorded gap,
then 292 motion steps of the scripted demonstrator (take the right tool off the rack, scoop or
slide it under the ingredient, carry it over the bowl, tip it out, come home). Prints, per ingredient, the particle
or block count, wall time, the real-time factor (43.4 s of simulated time / wall time) and the
split of step time into physics, sensors (sampling, averaging, stability checks) and rendering.
Software rendering (llvmpipe) is pinned to one thread so the figure is for one core.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("LP_NUM_THREADS", "1")  # llvmpipe: one rendering thread = one core

import numpy as np  # noqa: E402

import toolsense  # noqa: E402,F401
from toolsense.world import Kitchen, KitchenTruth, default_catalogue, world_preset  # noqa: E402
from toolsense.control.demonstrator import Demonstrator  # noqa: E402

CASES = (("rice", 600.0), ("milk", 600.0), ("bread", 2.0))


def episode(kitchen: Kitchen, demonstrator: Demonstrator, seed: int) -> dict[str, float]:
    start = time.perf_counter()
    kitchen.reset(seed)
    reset_s = time.perf_counter() - start
    kitchen.stir()
    kitchen.remove_spatula()
    tick = time.perf_counter()
    actions, _ = demonstrator.plan(kitchen)
    planning_s = time.perf_counter() - tick
    for action in actions:
        kitchen.step(action)
    wall = time.perf_counter() - start
    timings = kitchen.timings
    simulated = kitchen.config.episode_steps / kitchen.config.control_hz
    return {"wall": wall, "rtf": simulated / wall, "reset": reset_s, "planning": planning_s,
            "physics": timings.physics, "sensors": timings.sensors, "render": timings.render,
            "bowl": KitchenTruth(kitchen).ground_truth().amount("bowl")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    config = world_preset(args.preset)
    catalogue = default_catalogue()
    print(f"preset {args.preset}: timestep {config.timestep * 1000:.1f} ms, solver {config.solver} x{config.solver_iterations}, "
          f"noslip {config.noslip_iterations}, image {config.image_width}x{config.image_height}, LP_NUM_THREADS={os.environ['LP_NUM_THREADS']}")
    print(f"{'ingredient':>12} {'bodies':>6} {'wall s':>7} {'RTF':>5} | {'physics':>7} {'sensors':>7} {'render':>7} {'reset':>6} {'plan':>5} (s)")
    for name, amount in CASES:
        kitchen = Kitchen(catalogue[name], amount, config)
        demonstrator = Demonstrator(np.random.default_rng(0))
        runs = [episode(kitchen, demonstrator, seed) for seed in range(args.repeats)]
        best = max(runs, key=lambda r: r["rtf"])
        all_rtf = ", ".join(f"{r['rtf']:.2f}" for r in runs)
        print(f"{name:>12} {kitchen.count:>6} {best['wall']:7.1f} {best['rtf']:5.2f} | {best['physics']:7.1f} "
              f"{best['sensors']:7.2f} {best['render']:7.2f} {best['reset']:6.2f} {best['planning']:5.2f}"
              f"   (RTF of each run: {all_rtf})")
        kitchen.close()


if __name__ == "__main__":
    main()
