"""Does a trained model's motion follow the world it is in? Its commands against the demonstrator's plan.

Run by hand:  python benchmarks/policy_vs_demonstrator.py --model runs/quick/model
              [--cases "bacon:1,bacon:2,rice:300"] [--seeds 3]

For each case and seed: one closed-loop trial of the model (the default loop settings, as in
``toolsense evaluate``) and, in a second kitchen reset with the same seed, the plan the scripted
demonstrator makes for that world (its natural variation seeded as in a study's demonstrator
condition). Both sets of joint targets go through forward kinematics to the held tool's working
point (cup or blade centre). In the window where the demonstrator's working point is inside the
pot (within its radius, below the rim plus 2 cm) it prints how far the model's working point is
from the plan's, step by step (median and maximum); the delay of the model's path behind the
plan's that fits best (``lag``, steps at 10 Hz) and the median distance then; the mean offset
along x, y and z; and per case how far each trial's path lies from the mean path over its seeds,
for the model and for the demonstrator: a demonstrator that adapts to where the ingredient lies
spreads its paths, a model that plays one motion per ingredient does not.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("LP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

import toolsense  # noqa: E402,F401
from toolsense.control.closed_loop import ClosedLoop  # noqa: E402
from toolsense.control.demonstrator import Demonstrator  # noqa: E402
from toolsense.model import load_model  # noqa: E402
from toolsense.world import Kitchen, default_catalogue, world_preset  # noqa: E402


def best_lag(ours: np.ndarray, theirs: np.ndarray, window: slice, most: int = 15) -> tuple[int, float]:
    """(steps, median mm): the delay of the model's path behind the plan's that fits the window best."""
    best = (0, float("inf"))
    for lag in range(-most, most + 1):
        steps = np.arange(window.start, window.stop)
        steps = steps[(steps + lag >= 0) & (steps + lag < len(ours))]
        median = float(np.median(1000 * np.linalg.norm(ours[steps + lag] - theirs[steps], axis=1)))
        if median < best[1]:
            best = (lag, median)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True)
    parser.add_argument("--cases", default="bacon:1,bacon:2,bread:1,corn:1,rice:300,sesame:300",
                        help="comma-separated ingredient:amount")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--world-preset", default="quick")
    args = parser.parse_args()
    torch.set_num_threads(1)
    model = load_model(args.model)
    loop = ClosedLoop(model)
    catalogue = default_catalogue()
    world = world_preset(args.world_preset)
    print(f"{'case':>16} {'seed':>4} {'result':>40} {'window':>9} {'off median mm':>13} {'off max mm':>10} "
          f"{'lag':>4} {'lagged mm':>9} {'mean offset x, y, z mm':>17}")
    for case in [c for c in args.cases.split(",") if c]:
        name, amount_text = case.rsplit(":", 1)
        ingredient, amount = catalogue[name], float(amount_text)
        tool = ingredient.best_tool
        kitchen = Kitchen(ingredient, amount, world)
        planner = Kitchen(ingredient, amount, world.replace(render=False))
        model_paths, demo_paths = [], []
        for seed in range(args.seeds):
            record = loop.run(kitchen, seed, keep_arrays=True)
            planner.perception_part(seed)
            demonstrator = Demonstrator(np.random.default_rng(seed))
            plan, _ = demonstrator.plan(planner)
            ik = demonstrator.ik(planner)
            ours = ik.working_points(record.arrays["command"], tool)
            theirs = ik.working_points(plan, tool)
            inside = np.flatnonzero(planner.layout.inside_pot(theirs))
            window = slice(int(inside[0]), int(inside[-1]) + 1)
            distance = 1000 * np.linalg.norm(ours[window] - theirs[window], axis=1)
            lag, lagged = best_lag(ours, theirs, window)
            bias = 1000 * (ours[window] - theirs[window]).mean(axis=0)
            result = "served" if record.success else record.stages["failure"][:40]
            print(f"{case:>16} {seed:>4} {result:>40} {window.start:>4}-{window.stop - 1:<4} "
                  f"{np.median(distance):13.0f} {distance.max():10.0f} {lag:+4d} {lagged:9.0f} "
                  f"{bias[0]:+5.0f} {bias[1]:+5.0f} {bias[2]:+5.0f}", flush=True)
            model_paths.append(ours[window])
            demo_paths.append(theirs[window])
        kitchen.close()
        planner.close()
        length = min(len(p) for p in model_paths + demo_paths)
        spreads = []
        for paths in (model_paths, demo_paths):
            stacked = np.stack([p[:length] for p in paths])
            spreads.append(1000 * np.linalg.norm(stacked - stacked.mean(axis=0), axis=2).mean())
        print(f"{case:>16} spread of the paths in the pot over the seeds (mean mm from their mean): "
              f"model {spreads[0]:.0f}, demonstrator {spreads[1]:.0f}")


if __name__ == "__main__":
    main()
