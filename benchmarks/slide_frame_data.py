"""The demonstrations' turner slides seen from their own frames: one slide? and back unchanged?

(run by hand: python benchmarks/slide_frame_data.py --data runs/data)

For every turner episode of a dataset: its frame (`demonstrated_slide_frame`: the recorded start,
yaw and length), the blade centre's slide in the frame (the first and last motion steps with the
blade within 5 mm of the pot's bottom, mm from the pot's centre: the reference slide starts at 0, 0
and ends at 0, 70), and the largest distance between each recorded command's grip point and the
one the framed command gives back through `joint_targets` (every 2nd motion step).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

import toolsense  # noqa: F401
from toolsense.control.motor_space import joint_targets, motor_values
from toolsense.data.episodes import list_episodes, read_episode
from toolsense.experiments.datasets import demonstrated_slide_frame
from toolsense.world.kinematics import ArmIK, held_tool_point, pose_from_vector
from toolsense.world.layout import KitchenLayout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("runs/data"))
    args = parser.parse_args()
    ik = ArmIK(KitchenLayout())
    origin = np.r_[ik.layout.pot_center, ik.layout.pot_bottom_z]
    worst = []
    for path in list_episodes(args.data):
        episode = read_episode(path, images=False)
        demonstrator = episode.meta.demonstrator
        if demonstrator.get("tool") != "turner":
            continue
        frame = demonstrated_slide_frame(ik.layout, demonstrator)
        stir = episode.meta.stir_steps
        framed = motor_values(ik, episode.command[stir:, :7], "slide_frame", frame, episode.command[stir - 1, :7])
        blade = np.array([held_tool_point(pose_from_vector(row[:6]), "turner") for row in framed]) - origin
        low = np.flatnonzero(blade[:, 2] < 0.005)
        back = [np.linalg.norm(ik.forward(joint_targets(ik, framed[t], "slide_frame", episode.command[stir + t - 1, :7],
                                                        frame)[:6]).position - ik.forward(episode.command[stir + t, :6]).position)
                for t in range(0, len(framed), 2)]
        worst.append(1000 * max(back))
        print(f"{path.stem:<16} yaw {math.degrees(frame.yaw):7.1f} deg  stretch {frame.stretch:4.2f}  slide in the frame "
              f"{np.round(1000 * blade[low[0], :2]).astype(int)} -> {np.round(1000 * blade[low[-1], :2]).astype(int)} mm"
              f"  back through the frame: {worst[-1]:.2f} mm at most")
    print(f"\n{len(worst)} turner episodes; the commands back through the frame within {max(worst):.2f} mm")


if __name__ == "__main__":
    main()
