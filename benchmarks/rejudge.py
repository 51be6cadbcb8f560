"""Served trials of studies recorded before the judge counted the bowl's gain as picked up.

Run by hand:  python benchmarks/rejudge.py runs/m_kp10k/eval_trained [more study folders]

Since then the picking-up stage takes the larger of the largest load that left the pot and what
the bowl gained over the motion part (grains riding out on the cup's outside, `world/judge.py`).
A trial recorded before flips to served exactly when it held its tool, left the pot at least
once, put the success amount in the bowl within the spill tolerance, and failed only at picking
up: all of which its record keeps (the bowl is empty when the motion part begins). The heap over
the ladle's rim, counted since as well, can only move a failure from picking up to pouring.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from toolsense.world.judge import JudgeSettings


def flips(stages: dict, judge: JudgeSettings = JudgeSettings()) -> bool:
    """Whether the trial these stages describe is served by the judge that counts the bowl's gain."""
    blocks = stages["unit"] == "blocks"
    return (stages["tool_grasping"] and not stages["picking_up"] and stages["pot_exits"] > 0
            and judge.enough(stages["bowl_amount"], blocks)
            and stages["spilled_amount"] <= judge.spill_tolerance(blocks) + 1e-9)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("studies", nargs="+", type=Path)
    for study in parser.parse_args().studies:
        for condition in sorted(path for path in study.iterdir() if path.is_dir()):
            records = [json.loads(path.read_text()) for path in sorted(condition.glob("*.json"))]
            valid = [record for record in records if record.get("status") == "valid"]
            served = sum(bool(record["stages"]["success"]) for record in valid)
            flipped = [f"{r['ingredient']} {r['amount']:g} seed {r['seed']}" for r in valid if flips(r["stages"])]
            print(f"{condition}: served {served} of {len(valid)}, with the bowl's gain {served + len(flipped)}"
                  + (f" ({', '.join(flipped)})" if flipped else ""))


if __name__ == "__main__":
    main()
