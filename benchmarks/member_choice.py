"""Could the loop pick, per trial, the one model of several that will serve? Read from their studies.

Run by hand:  python benchmarks/member_choice.py --member STUDY[,STUDY...] --member ... [--condition fast]

Each ``--member`` is one model's studies of the same worlds (several folders are merged by trial,
a later one replacing an earlier one's record: a study of the blocks run again with a guard, say).
For the trials every member recorded, prints what each member serves alone and what a per-trial
choice serves: the member whose Cs(0) search ended lowest (each model's own Eq. 8 loss on the same
stirring), the lowest among the members whose motion took the majority's first tool, and an
oracle that knows which member served. What an ensemble would need to be worth more than its
best member (``toolsense evaluate --ensemble``; docs/model.md, "Three training seeds as one policy").
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path


def member_records(folders: str, condition: str) -> dict[str, dict]:
    records: dict[str, dict] = {}
    for folder in folders.split(","):
        for path in sorted((Path(folder) / condition).glob("*.json")):
            record = json.loads(path.read_text())
            if record.get("status") == "valid":
                records[path.name] = record
    return records


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--member", action="append", required=True, help="one model's study folders, comma-separated")
    parser.add_argument("--condition", default="fast")
    args = parser.parse_args()
    members = [member_records(folders, args.condition) for folders in args.member]
    trials = sorted(set.intersection(*(set(records) for records in members)))
    served = Counter()
    for trial in trials:
        records = [records[trial] for records in members]
        success = [bool(record["stages"]["success"]) for record in records]
        loss = [float(record["search_loss"]) for record in records]
        for index, ok in enumerate(success):
            served[f"member {index} alone"] += ok
        served["lowest search loss"] += success[min(range(len(records)), key=loss.__getitem__)]
        tools = [record["first_tool"] for record in records]
        counts = Counter(tool for tool in tools if tool)
        top = max(counts.values(), default=0)
        majority = next((tool for tool in tools if tool and counts[tool] == top), None)
        agreeing = [index for index, tool in enumerate(tools) if tool == majority] or list(range(len(records)))
        served["lowest search loss of the majority's first tool"] += success[min(agreeing, key=loss.__getitem__)]
        served["oracle (any member served)"] += any(success)
    print(f"{len(trials)} trials recorded by all {len(members)} members ({args.condition}):")
    for rule, count in served.items():
        print(f"  {rule:<50} {count:3d} / {len(trials)}")


if __name__ == "__main__":
    main()
