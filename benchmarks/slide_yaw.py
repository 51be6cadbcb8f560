"""Block trials of studies served by the direction of their slide: toward +y, or facing away.

Run by hand:  python benchmarks/slide_yaw.py runs/MODEL/eval_trained_wall runs/demo_trained [more study folders]

A slide-frame model's trial records the slide its loop lined up (`slide_frame.yaw_deg`), a
demonstrator trial the slide it chose (`choices.yaw_deg`). The slide frame turns the generated
slide about the pot's centre by that yaw, fading in as the turner comes over the pot
(`toolsense.control.motor_space.frame_weight`), so a slide facing away from +y swings the hand
around the pot as it enters; the demonstrations mostly slide toward +y. Prints, per study and
condition, the block trials served with the slide within ``--away`` degrees of +y and beyond,
the worlds of each group, and the failures of the facing-away trials.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def slide_yaw(record: dict) -> float | None:
    """The yaw (deg) of the slide a block trial lined up or chose; None: no slide recorded."""
    frame = record.get("slide_frame") or {}
    if "yaw_deg" in frame and frame.get("blocks_seen") != 0:
        return float(frame["yaw_deg"])
    choices = record.get("choices") or {}
    if choices.get("tool") == "turner" and choices.get("yaw_deg") is not None:
        return float(choices["yaw_deg"])
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("studies", nargs="+", type=Path)
    parser.add_argument("--away", type=float, default=60.0, help="deg from +y beyond which a slide faces away")
    args = parser.parse_args()
    for study in args.studies:
        for condition in sorted(path for path in study.iterdir() if path.is_dir()):
            records = [json.loads(path.read_text()) for path in sorted(condition.glob("*.json"))]
            blocks = [r for r in records if r.get("status") == "valid" and r["stages"]["unit"] == "blocks"]
            groups: dict[str, list[dict]] = {"toward": [], "away": [], "none": []}
            for record in blocks:
                yaw = slide_yaw(record)
                groups["none" if yaw is None else "away" if abs(yaw) > args.away else "toward"].append(record)
            cells = ", ".join(f"{name} {sum(bool(r['stages']['success']) for r in group)}/{len(group)}"
                              for name, group in groups.items() if group)
            print(f"{study}/{condition.name}: block trials served, slide {cells}")
            for record in groups["away"]:
                failure = record["stages"].get("failure") or "served"
                print(f"    {record['ingredient']} {record['amount']:g} seed {record['seed']}: "
                      f"yaw {slide_yaw(record):.0f} deg, {failure}")


if __name__ == "__main__":
    main()
