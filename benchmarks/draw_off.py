"""Can the turner draw a block off the pot's wall? (run by hand: python benchmarks/draw_off.py)

A block the stirring leaves pressed against the wall gets only half onto the blade of any slide
(docs/demonstrations.md). A cook would first draw it off the wall. This probe tries the way that
needs no friction from above (pressing on a block's top cannot drag it here: the block's own
friction governs both its contact with the blade and with the bottom, so the bottom, loaded by the
press and the block's weight, always holds harder): after the stirring, the turner is taken from
the rack, its blade turned ``--blade-deg`` from level about its width (90: the blade upright,
its face toward the pot's centre, the handle leaning over the pot), lowered at ``--radius`` from the centre on the line through the block's middle
(behind the block), moved ``--push`` toward the centre a few mm above the bottom and lifted.
Prints where the block's middle was and is, and how low the blade's centre came; a pose out of
the arm's reach is said so. ``--then-slide`` goes on with the demonstrator's own slide, aimed where
the block lies now, and the rest of its motion, under the judge (the draw-off's 8 s come on top
of the episode's 292 steps here: whether the motion serves at all, not yet whether it fits).

    python benchmarks/draw_off.py --ingredient corn --amount 1 --seeds 0,1
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import toolsense  # noqa: F401
from toolsense.control.demonstrator import Demonstrator, slide_direction
from toolsense.control.scripted import Segment, pick_from_rack, plan, pose_with_lowest_at
from toolsense.world import Kitchen, default_catalogue, world_preset
from toolsense.world.judge import TrialMonitor
from toolsense.world.kinematics import ArmIK, IKError
from toolsense.world.truth import KitchenTruth
from toolsense.world.tools import LEVEL_TILT, lowest_below_working_point

GRIP_N = 34.0  # about what the demonstrator grips a turner with for a 70 g block
CLEARANCE = 0.003  # m: the blade's lowest point this far above the bottom while it pushes


def probe(name: str, amount: float, seed: int, radius: float, push: float, blade_deg: float, preset: str,
          then_slide: bool = False) -> str:
    kitchen = Kitchen(default_catalogue()[name], amount, world_preset(preset).replace(render=False))
    try:
        kitchen.perception_part(seed)
        layout, hz = kitchen.layout, kitchen.config.control_hz
        centre = np.array(layout.pot_center)
        ik = ArmIK(layout)
        rack = plan(ik, kitchen.arm_angles, kitchen.command[6], kitchen.command[7],
                    pick_from_rack(layout, "turner", GRIP_N), hz)
        monitor = TrialMonitor(KitchenTruth(kitchen))
        for action in rack:
            kitchen.step(action)
            monitor.observe()
        block = kitchen.ingredient_positions()[0]
        outward = (block[:2] - centre) / np.linalg.norm(block[:2] - centre)
        yaw = math.atan2(-outward[0], outward[1])  # slide_direction(yaw) == outward: the blade faces the centre
        assert np.allclose(slide_direction(yaw), outward)
        bottom = layout.pot_bottom_z
        tilt = LEVEL_TILT["turner"] + math.radians(blade_deg)
        behind, nearer = centre + outward * radius, centre + outward * (radius - push)
        segments = [Segment(2.5, pose_with_lowest_at("turner", *behind, bottom + 0.06, tilt, yaw), 0.0, GRIP_N),
                    Segment(2.0, pose_with_lowest_at("turner", *behind, bottom + CLEARANCE, tilt, yaw), 0.0, GRIP_N),
                    Segment(2.0, pose_with_lowest_at("turner", *nearer, bottom + CLEARANCE, tilt, yaw), 0.0, GRIP_N),
                    Segment(1.5, pose_with_lowest_at("turner", *nearer, bottom + 0.06, tilt, yaw), 0.0, GRIP_N)]
        try:
            motion = plan(ik, rack[-1][:6], rack[-1][6], rack[-1][7], segments, hz)
        except IKError as error:
            return f"{name} {amount:g} seed {seed}: out of the arm's reach ({error})"
        lowest = math.inf
        for action in motion:
            kitchen.step(action)
            monitor.observe()
            lowest = min(lowest, float(kitchen.tool_working_point("turner")[2]))
        after = kitchen.ingredient_positions()[0]
        verdict = ""
        if then_slide:
            demonstrator = Demonstrator(np.random.default_rng(seed + 1000))
            choices = demonstrator._aim_slide(kitchen, demonstrator.choose(kitchen), rank=0)
            rest = plan(ik, motion[-1][:6], motion[-1][6], motion[-1][7], demonstrator.segments(kitchen, choices), hz)
            for action in rest:
                kitchen.step(action)
                monitor.observe()
            record = monitor.verdict()
            verdict = (f"; then the slide ({len(rack) + len(motion) + len(rest)} steps in all): "
                       f"{'served' if record.success else record.failure}")
        return (f"{name} {amount:g} seed {seed}: block middle {1000 * np.linalg.norm(block[:2] - centre):.1f} -> "
                f"{1000 * np.linalg.norm(after[:2] - centre):.1f} mm from the centre (pot radius "
                f"{1000 * layout.pot_radius:.0f} mm); the blade's centre came down to {1000 * (lowest - bottom):.1f} mm "
                f"above the bottom (aimed at {1000 * (CLEARANCE - lowest_below_working_point('turner', tilt, yaw)):.1f})"
                + verdict)
    finally:
        kitchen.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ingredient", default="corn")
    parser.add_argument("--amount", type=float, default=1.0)
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--radius", type=float, default=0.076,
                        help="m from the pot's centre where the blade comes down (0.076: the 6 cm blade's corners "
                             "3 mm from the 8.5 cm wall)")
    parser.add_argument("--push", type=float, default=0.03, help="m the blade moves toward the centre")
    parser.add_argument("--blade-deg", type=float, default=90.0,
                        help="the blade's angle from level (90: upright; -90: upright the other way round)")
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--then-slide", action="store_true", help="go on with the demonstrator's slide, judged")
    args = parser.parse_args()
    for seed in (int(s) for s in args.seeds.split(",") if s):
        print(probe(args.ingredient, args.amount, seed, args.radius, args.push, args.blade_deg, args.preset,
                    args.then_slide), flush=True)


if __name__ == "__main__":
    main()
