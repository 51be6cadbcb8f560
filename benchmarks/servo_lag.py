"""How far the simulated arm trails its joint targets in recorded demonstrations, at the grip point.

Run by hand:  python benchmarks/servo_lag.py --data runs/data

For every episode's motion part: the grip point of the commanded joint targets and of the measured
joint angles at the same step (forward kinematics), their distance, and the height by which the
measured one stays above the commanded one. Prints per episode and over all episodes. This is why
``ModelConfig.motor_source`` defaults to ``command``: a network that learns the measured angles and
sends them as targets trails the demonstration by this much again.
"""

from __future__ import annotations

import argparse

import numpy as np

import toolsense  # noqa: F401
from toolsense.data.episodes import list_episodes, read_episode
from toolsense.world.kinematics import ArmIK
from toolsense.world.layout import KitchenLayout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    args = parser.parse_args()
    ik = ArmIK(KitchenLayout())
    distances, heights = [], []
    print(f"{'episode':>22} {'median mm':>9} {'p90 mm':>7} {'max mm':>7} {'height median mm':>17}")
    for path in list_episodes(args.data):
        episode = read_episode(path, images=False)
        start = episode.meta.stir_steps
        measured, commanded = episode.obs["joints"][start:, :6], episode.command[start:, :6]
        points = [(ik.forward(m).position, ik.forward(c).position) for m, c in zip(measured, commanded)]
        distance = np.array([np.linalg.norm(m - c) for m, c in points])
        height = np.array([m[2] - c[2] for m, c in points])
        distances.append(distance)
        heights.append(height)
        print(f"{path.stem:>22} {1000 * np.median(distance):9.1f} {1000 * np.percentile(distance, 90):7.1f} "
              f"{1000 * distance.max():7.1f} {1000 * np.median(height):17.1f}")
    every = np.concatenate(distances)
    print(f"all {len(distances)} episodes: median {1000 * np.median(every):.1f} mm, p90 "
          f"{1000 * np.percentile(every, 90):.1f} mm, max {1000 * every.max():.1f} mm; per-episode medians "
          f"{1000 * min(map(np.median, distances)):.1f}-{1000 * max(map(np.median, distances)):.1f} mm")


if __name__ == "__main__":
    main()
