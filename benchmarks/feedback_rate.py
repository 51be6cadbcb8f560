"""Closed-loop success against the generation feedback rate, on the demonstrations' own worlds.

Run by hand:  python benchmarks/feedback_rate.py --model runs/model --data runs/data
              [--repetitions 0,1] [--rates 0.8,0.95,1.0] [--out runs/feedback_rate] [--workers 2]

The trials are the recorded demonstrations' (ingredient, amount, seed) — the worlds the model was
trained on, not the seeds a study reports — so choosing a rate here does not tune to a study.
Each rate is a ``toolsense evaluate`` study (fast search) with the generation and entry feedback
rates set to it, written under OUT/rate_<rate>/ and resumable; prints the stage counts per rate.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import toolsense  # noqa: F401
from toolsense.data.episodes import list_episodes, read_episode
from toolsense.experiments.evaluate import EvaluateSettings, TrialSpec, evaluate
from toolsense.world.judge import STAGES


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True)
    parser.add_argument("--data", required=True)
    parser.add_argument("--repetitions", default="0,1", help="which repetitions' seeds (comma-separated)")
    parser.add_argument("--rates", default="0.8,0.95,1.0")
    parser.add_argument("--out", default="runs/feedback_rate")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    repetitions = {int(r) for r in args.repetitions.split(",") if r}
    specs = []
    for path in list_episodes(args.data):
        meta = read_episode(path, images=False).meta
        if meta.repetition in repetitions:
            specs.append(TrialSpec(meta.ingredient, float(meta.amount), int(meta.seed)))
    print(f"{len(specs)} trials: the seeds of repetitions {sorted(repetitions)} of {args.data}")
    print(f"{'rate':>5} " + " ".join(f"{s:>15}" for s in (*STAGES, "success")))
    for rate in (float(r) for r in args.rates.split(",") if r):
        settings = EvaluateSettings(generation_feedback_rate=rate, entry_feedback_rate=rate)
        summary = evaluate(args.model, Path(args.out) / f"rate_{rate:g}", specs, ("fast",), workers=args.workers,
                           settings=settings)
        result = summary["conditions"]["fast"]
        print(f"{rate:5g} " + " ".join(f"{result['stages'][s]['successes']:>9}/{result['valid']:<5}"
                                       for s in (*STAGES, "success")))


if __name__ == "__main__":
    main()
