"""How hard and how far the demonstrations press their tools into the pot: the numbers the loop's
guards are set from (`LoopSettings.ladle_wall_reach`, ``force_limit``).

(run by hand: python benchmarks/demo_contact.py --data runs/data)

For every episode's motion part: how far past the pot's wall its commands put the working end of
the tool it took (the ladle cup's outline below the rim, the turner blade's centre line; m past
the wall radius, negative: inside it), and the largest wrist force it felt (N). Prints one row per
ingredient (its episodes' values) and the largest per tool.
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import numpy as np

import toolsense  # noqa: F401
from toolsense.control.motor_space import deepest_past_the_wall
from toolsense.data.episodes import list_episodes, read_episode
from toolsense.world.kinematics import ArmIK
from toolsense.world.layout import KitchenLayout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    args = parser.parse_args()
    ik = ArmIK(KitchenLayout())
    reach: dict[str, list[float]] = defaultdict(list)
    force: dict[str, list[float]] = defaultdict(list)
    tools: dict[str, str] = {}
    for path in list_episodes(args.data):
        episode = read_episode(path, images=False)
        tool = episode.meta.demonstrator.get("tool")
        if tool not in ("ladle", "turner"):
            continue
        stir = episode.meta.stir_steps
        name = episode.meta.ingredient
        tools[name] = tool
        reach[name].append(deepest_past_the_wall(ik, episode.command[stir:], tool))
        force[name].append(float(np.linalg.norm(episode.obs["force"][stir:, :3], axis=1).max()))
    print("ingredient      tool    past the wall (mm)            largest force (N)")
    for name in sorted(reach):
        print(f"{name:15s} {tools[name]:7s} {' '.join(f'{1000 * r:5.1f}' for r in reach[name]):30s}"
              f" {' '.join(f'{f:5.1f}' for f in force[name])}")
    for tool in ("ladle", "turner"):
        names = [name for name in reach if tools[name] == tool]
        if names:
            print(f"{tool}: commanded at most {1000 * max(max(reach[n]) for n in names):.1f} mm past the wall, "
                  f"felt at most {max(max(force[n]) for n in names):.1f} N")


if __name__ == "__main__":
    main()
