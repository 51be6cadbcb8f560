"""How precisely a trained model reproduces its own training demonstrations, in the robot's space.

Run by hand:  python benchmarks/rollout_precision.py --model runs/model --data runs/data [--rate 0.8]

For each training sequence: the MTRNN is rolled out from that sequence's learned Cs(0) over its
recorded observations, mixed with the network's own predictions at the feedback rate (the
generation rate by default, as in the closed loop), and the predicted joint angles of the motion
part are turned into grip-point positions (forward kinematics) and compared with the recorded
ones. Prints median and maximum distance, the mean joint-angle error and the mean grip-strength
error per sequence, and over all; and over the steps where the demonstration's tool works in the
pot (the sequence's focus steps), the median distance of the tool's working point and its mean
height above the demonstration's (positive: the network's tool runs higher). Taking a tool off its rack fork needs a few millimetres; a
ladle's sweep through a 300 ml bed about a centimetre (``benchmarks/demo_success.py
--joint-error`` shows how the demonstrator's own plans fare with a given joint error).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

import toolsense  # noqa: F401
from toolsense.data.episodes import list_episodes, read_episode
from toolsense.experiments.datasets import load_sequences
from toolsense.model import load_model
from toolsense.world.kinematics import ArmIK, Pose, held_tool_point, pose_from_vector
from toolsense.world.layout import KitchenLayout


def grip_poses(ik: ArmIK, motor: np.ndarray, motor_space: str) -> list[Pose]:
    """The grip pose of each row of motor values (joint angles or pose vectors)."""
    if motor_space == "joints":
        return [ik.forward(row[:6]) for row in motor]
    return [pose_from_vector(row[:6]) for row in motor]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True)
    parser.add_argument("--data", required=True)
    parser.add_argument("--rate", type=float, default=None, help="feedback rate (default: the model's generation rate)")
    parser.add_argument("--stir-steps", type=int, default=142, help="where the motion part starts")
    args = parser.parse_args()
    torch.set_num_threads(2)
    model = load_model(args.model)
    rate = model.config.model.mtrnn.feedback_rate_generation if args.rate is None else args.rate
    cae = model.config.model.cae
    sequences = load_sequences(args.data, cae.image_height, cae.image_width, model.config.model.motor_source,
                               model.config.model.motor_space)
    tools = [read_episode(path, images=False).meta.demonstrator.get("tool") for path in list_episodes(args.data)]
    ik = ArmIK(KitchenLayout())
    space = model.config.model.motor_space
    table = model.initial_slow_states()
    medians, grips, joint_errors, heights = [], [], [], []
    motor_block = next(block for block in model.config.model.io_layout if block.name == "motor")
    scaled_in_pot: list[tuple[np.ndarray, np.ndarray]] = []  # (target, prediction) of the 6 arm values
    by_pair: dict[tuple[str, float], list[tuple[float, float]]] = {}
    print(f"feedback rate {rate}; grip-point error over the motion part (mm), joint-angle error (rad), "
          "grip-strength error (N)")
    for index, sequence in enumerate(sequences):
        io = model.io_matrix(sequence)
        with torch.no_grad():
            predicted = model.rollout(table[index:index + 1], io, feedback_rate=rate).predictions[0]
        ours, recorded = model.split_io(predicted), model.split_io(torch.as_tensor(io))
        # prediction t is of step t + 1; the model's and the recorded motor rows as grip poses
        poses_ours, poses_recorded = grip_poses(ik, ours["motor"], space), grip_poses(ik, recorded["motor"], space)
        start = args.stir_steps - 1
        errors = np.array([np.linalg.norm(a.position - b.position)
                           for a, b in zip(poses_ours[start:], poses_recorded[start + 1:])])
        grip = float(np.mean(np.abs(ours["grip"][start:, 0] - recorded["grip"][start + 1:, 0])))
        medians.append(np.median(errors))
        grips.append(grip)
        joints = ""
        if space == "joints":
            joint_errors.append(float(np.mean(np.abs(ours["motor"][start:, :6] - recorded["motor"][start + 1:, :6]))))
            joints = f"  joints {joint_errors[-1]:.4f}"
        in_pot = ""
        if sequence.focus is not None and sequence.focus.any():
            steps = np.flatnonzero(sequence.focus)  # datum t is predicted at row t - 1
            offsets = np.array([held_tool_point(poses_ours[k - 1], tools[index])
                                - held_tool_point(poses_recorded[k], tools[index]) for k in steps])
            heights.append(1000 * offsets[:, 2].mean())
            arm = slice(motor_block.start, motor_block.start + 6)
            scaled_in_pot.append((io[steps, arm], predicted[steps - 1, arm].cpu().numpy()))
            by_pair.setdefault((sequence.ingredient, sequence.amount), []).append(
                (1000 * np.median(np.linalg.norm(offsets, axis=1)), heights[-1]))
            in_pot = (f"  in pot ({len(steps)} steps): median {1000 * np.median(np.linalg.norm(offsets, axis=1)):5.1f}"
                      f"  height {heights[-1]:+5.1f}")
        print(f"{model.latent_codes[index].name:>20}: median {1000 * np.median(errors):5.1f}  "
              f"max {1000 * errors.max():5.1f}{joints}  grip {grip:4.1f}{in_pot}")
    for (ingredient, amount), values in by_pair.items():
        distances, pair_heights = zip(*values)
        print(f"{ingredient:>14} {amount:g}: tool in the pot, median distance {np.mean(distances):5.1f} mm, "
              f"height {np.mean(pair_heights):+5.1f} mm (mean of {len(values)})")
    if scaled_in_pot:
        # Where the demonstration holds an arm value near an end of the IO layer's range, the
        # network's output must saturate to reach it: how far short (toward the middle) it falls.
        bound = model.config.model.scaled_bound
        target, prediction = (np.concatenate(part) for part in zip(*scaled_in_pot))
        print(f"in the pot, scaled arm values (range +-{bound:g}): mean shortfall toward the middle where the "
              f"demonstration is within 0.1 of an end, against the mean error where it is within +-0.5")
        for joint in range(6):
            t, e = target[:, joint], prediction[:, joint] - target[:, joint]
            near_end, middle = np.abs(t) > bound - 0.1, np.abs(t) < 0.5
            end_text = (f"{-np.mean(e[near_end] * np.sign(t[near_end])):+.3f} over {near_end.sum()} steps"
                        if near_end.any() else "never there")
            middle_text = f"{np.mean(e[middle]):+.3f} over {middle.sum()}" if middle.any() else "-"
            print(f"  arm value {joint}: near an end {end_text}; middle {middle_text}")
    print(f"all {len(sequences)}: median of medians {1000 * np.median(medians):.1f} mm, "
          + (f"mean joint error {np.mean(joint_errors):.4f} rad, " if joint_errors else "")
          + f"mean grip error {np.mean(grips):.1f} N"
          + (f", tool height in the pot {np.mean(heights):+.1f} mm (mean)" if heights else ""))


if __name__ == "__main__":
    main()
