"""How far a trained policy's arm commands lie from the demonstrator's plan for the same world, and
how often a motion co-driven by both still serves (the DAgger collection, `toolsense collect --policy`).

Run by hand:  python benchmarks/policy_states.py --model runs/m_kp10k
              [--trials "bacon:1,rice:300"] [--shares 0.1,0.25,0.5,1.0] [--seeds 4] [--world quick]

For every trial and policy share: the stirring, the policy's search, the demonstrator's plan, then
the motion with ``share`` of the policy's arm command and the rest the plan's sent (the gripper
follows the plan), judged; printed: served or the judge's failure, and the RMS over the motion of
the arm command sent minus the plan's (rad; at share 1 the policy's own distance from the plan).
Seeds are 0 .. N-1, the trials' own (not a study's).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

import toolsense  # noqa: F401
from toolsense.control.closed_loop import ClosedLoop
from toolsense.control.policy_states import PolicyStatesPlanner
from toolsense.data.recording import record_episode
from toolsense.model import load_model
from toolsense.world import Kitchen, default_catalogue, world_preset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True)
    parser.add_argument("--trials", default="bacon:1,rice:300", help="ingredient:amount, comma-separated")
    parser.add_argument("--shares", default="0.1,0.25,0.5,1.0")
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--world", default="quick")
    args = parser.parse_args()
    torch.set_num_threads(1)
    loop = ClosedLoop(load_model(args.model))
    catalogue, world = default_catalogue(), world_preset(args.world)
    shares = [float(s) for s in args.shares.split(",") if s]
    served = {share: 0 for share in shares}
    gaps: dict[float, list[float]] = {share: [] for share in shares}
    start = time.perf_counter()
    for trial in args.trials.split(","):
        name, amount = trial.rsplit(":", 1)
        kitchen = Kitchen(catalogue[name], float(amount), world)
        for share in shares:
            for seed in range(args.seeds):
                planner = PolicyStatesPlanner(loop, np.random.default_rng(seed), 0, share, args.model)
                episode, record = record_episode(kitchen, seed, planner)
                motion = slice(kitchen.config.stir_steps, None)
                gap = float(np.sqrt(np.mean((episode.executed[motion, :6] - episode.command[motion, :6]) ** 2)))
                served[share] += record.success
                gaps[share].append(gap)
                print(f"{name:>10} {amount:>5} share {share:4.2f} seed {seed}: "
                      f"{'served' if record.success else 'fail  '} arm gap {gap:.3f} rad  {record.failure}", flush=True)
        kitchen.close()
    total = len(args.trials.split(",")) * args.seeds
    print(f"\n{time.perf_counter() - start:.0f} s; per share: served of {total}, median arm gap (rad)")
    for share in shares:
        print(f"  share {share:4.2f}: served {served[share]:>3} / {total}   arm gap {np.median(gaps[share]):.3f}")


if __name__ == "__main__":
    main()
