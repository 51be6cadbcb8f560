"""Does the code a study played come from the demonstration whose block lay where the trial's did?

(run by hand: python benchmarks/block_retrieval.py --study runs/m_kp10k/eval_trained_nearest/nearest)

For every block trial of a study folder (one condition's records), the stirring of the trial's
world and of the four demonstrations of its pair is run again (seeds from the collection's
``collect.json``) and the blocks' positions on the pot's bottom compared: the mean over the
trial's blocks of the distance to the nearest block of the demonstration. Prints per trial the
code played (the record's ``nearest_training``), its rank among the pair's four by that distance
(1: the closest; "other pair" when the code is another pair's), its distance and the closest, and
whether the trial served; then how often the code played was the closest. Positions only: the
blocks' yaw is not compared.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import toolsense  # noqa: F401
from toolsense.world import Kitchen, default_catalogue, world_preset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", type=Path, required=True, help="one condition's record folder (OUT/<condition>)")
    parser.add_argument("--data", type=Path, default=Path("runs/data"), help="the model's training data (collect.json)")
    parser.add_argument("--preset", default="quick", help="world preset")
    args = parser.parse_args()
    catalogue = default_catalogue()
    world = world_preset(args.preset).replace(render=False)
    episodes = {e["name"]: e for e in json.loads((args.data / "collect.json").read_text())["episodes"]}

    def blocks_after_stirring(name: str, amount: float, seed: int) -> np.ndarray:
        kitchen = Kitchen(catalogue[name], amount, world)
        kitchen.perception_part(seed)
        return kitchen.ingredient_positions()[:, :2].copy()

    demonstrations: dict[str, np.ndarray] = {}

    def demonstration(name: str) -> np.ndarray:
        if name not in demonstrations:
            stages = episodes[name]["stages"]
            demonstrations[name] = blocks_after_stirring(stages["ingredient"], stages["amount"], episodes[name]["seed"])
        return demonstrations[name]

    def distance(trial: np.ndarray, other: np.ndarray) -> float:
        return float(np.mean([np.min(np.linalg.norm(other - point, axis=1)) for point in trial]))

    ranks: list[int | None] = []
    for path in sorted(args.study.glob("*.json")):
        record = json.loads(path.read_text())
        if record.get("status") != "valid" or record["unit"] != "blocks":
            continue
        trial = blocks_after_stirring(record["ingredient"], record["amount"], record["seed"])
        played = record["nearest_training"]["name"]
        prefix = f"{record['ingredient'].replace(' ', '_')}_{record['amount']:g}_rep"
        distances = {name: distance(trial, demonstration(name)) for name in episodes if name.startswith(prefix)}
        order = sorted(distances, key=distances.get)
        rank = order.index(played) + 1 if played in distances else None
        ranks.append(rank)
        at = f"{1000 * distances[played]:5.1f} mm" if rank else "   other pair"
        print(f"{path.stem:24s} played {played:18s} rank {rank or '-'}  {at}  closest {1000 * min(distances.values()):5.1f} mm  "
              f"{'served' if record['stages']['success'] else 'failed'}")
    within = [rank for rank in ranks if rank is not None]
    print(f"{len(ranks)} block trials; the code played is its pair's closest-block demonstration in "
          f"{within.count(1)} of {len(within)} (chance: a quarter), another pair's in {ranks.count(None)}")


if __name__ == "__main__":
    main()
