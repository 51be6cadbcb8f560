"""A closed-loop trial's turner path in the pot beside the demonstrator's plan for the same world.

(run by hand: python benchmarks/slide_path.py --model runs/m_kp10k_slide_frame --ingredient bacon --amount 1 --seed 0;
``--tool ladle --ingredient rice --amount 600``: the ladle cup's centre instead of the blade's)

The trial runs as a study runs it (fast search, the model's feedback rate; ``--line-up`` for a
slide-frame model) with its commands kept; the demonstrator then plans the same world after the
same stirring. Prints every 6th motion step from the approach to the lift: the blade centre of
the turner the commands would hold (mm from the pot's centre and bottom), the model's and the
plan's, the gripper opening, the slide frame's weight (read from the command before, as the
loop weighs it) and the largest change of a joint's command in that step (the kitchen clips
each to its top speed, 0.5 rad per step); then the verdict, the frame, the lowest blade and the largest
horizontal distance between the two paths over the slide.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

import toolsense  # noqa: F401
from toolsense.control.closed_loop import ClosedLoop, LoopSettings
from toolsense.control.demonstrator import Demonstrator
from toolsense.control.motor_space import FRAMED_SPACES, deepest_past_the_wall, frame_weights
from toolsense.model import load_model
from toolsense.world import Kitchen, default_catalogue, world_preset
from toolsense.world.kinematics import ArmIK, held_tool_point


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True)
    parser.add_argument("--ingredient", required=True)
    parser.add_argument("--amount", type=float, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--line-up", default="camera")
    parser.add_argument("--wall-margin", type=float, default=None)
    parser.add_argument("--ladle-wall-reach", type=float, default=None)
    parser.add_argument("--force-limit", type=float, default=None)
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--tool", default="turner", choices=("turner", "ladle"))
    parser.add_argument("--steps", default="60:170", help="FROM:TO, the motion steps printed")
    parser.add_argument("--every", type=int, default=6, help="print every N-th of those steps")
    args = parser.parse_args()
    torch.set_num_threads(1)  # as a study's workers run: a trial's sums, and so its outcome, depend on it
    model = load_model(args.model)
    world, ingredient = world_preset(args.preset), default_catalogue()[args.ingredient]
    loop = ClosedLoop(model, LoopSettings(line_up=args.line_up, wall_margin=args.wall_margin,
                                          ladle_wall_reach=args.ladle_wall_reach, force_limit=args.force_limit))
    record = loop.run(Kitchen(ingredient, args.amount, world.replace(render=True)), args.seed, keep_arrays=True)
    planning = Kitchen(ingredient, args.amount, world.replace(render=False))
    planning.perception_part(args.seed)
    plan, _ = Demonstrator(np.random.default_rng(args.seed)).plan(planning)
    ik = ArmIK(planning.layout)
    origin = np.r_[planning.layout.pot_center, planning.layout.pot_bottom_z]
    ours = np.array([held_tool_point(ik.forward(row[:6]), args.tool) for row in record.arrays["command"]]) - origin
    theirs = np.array([held_tool_point(ik.forward(row[:6]), args.tool) for row in plan]) - origin
    commands = record.arrays["command"]
    # what the loop weighed each step's generated pose with: the command in force before it
    space = model.config.model.motor_space
    weights = [frame_weights(ik.layout, ik.forward(before[:6]), float(before[6]), space)[0] if space in FRAMED_SPACES
               else 0.0 for before in np.vstack([commands[:1], commands[:-1]])]
    first, last = (int(part) for part in args.steps.split(":"))
    print(f"step   model's {args.tool} (mm)    plan's {args.tool} (mm)   opening  frame weight  largest joint step (rad)")
    for step in range(max(first, 1), min(last, len(commands)), args.every):
        print(f"{step:4d}  {np.round(1000 * ours[step]).astype(int)!s:>20}  {np.round(1000 * theirs[step]).astype(int)!s:>20}"
              f"  {commands[step, 6]:.3f}    {weights[step]:.2f}          {np.abs(commands[step, :6] - commands[step - 1, :6]).max():.3f}")
    low = slice(60, 170)
    in_slide = np.flatnonzero(theirs[low, 2] < 0.005) + 60
    apart = np.linalg.norm(ours[in_slide, :2] - theirs[in_slide, :2], axis=1)
    print(f"\nverdict: {'served' if record.success else record.stages.get('failure')}; frame {record.slide_frame}")
    line = (f"lowest {args.tool} working point above the bottom: model {1000 * ours[low, 2].min():.1f} mm, plan "
            f"{1000 * theirs[low, 2].min():.1f} mm")
    if len(in_slide):
        line += (f"; over the plan's slide the paths lie a median {1000 * np.median(apart):.1f} mm apart "
                 f"(largest {1000 * apart.max():.1f})")
    print(line)
    force = np.linalg.norm(record.arrays["force"][-len(ours):, :3], axis=1)
    print(f"largest wrist force {force.max():.1f} N at motion step {int(force.argmax())}; the commands' "
          f"{args.tool} at most {1000 * deepest_past_the_wall(ik, record.arrays['command'], args.tool):.1f} mm past the "
          f"pot's wall, the plan's {1000 * deepest_past_the_wall(ik, plan, args.tool):.1f} (`wall_points`)")


if __name__ == "__main__":
    main()
