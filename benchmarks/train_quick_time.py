"""Wall time of a full `quick` training (CAE + MTRNN) on 48 sequences x 434 steps.

Run by hand:  python benchmarks/train_quick_time.py [--threads 2]

The sequences are synthetic (smooth random sensor traces, images of moving coloured blobs) so
the timing does not wait for a dataset; sizes match the paper's training set: 48 sequences of
434 steps, 128 x 96 images, 7 + 1 + 6 + 4 sensor dimensions. Prints the time of each stage and
the total, which the quick preset must keep within 15 minutes on a 2-core CPU.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
import torch

from toolsense.model import SequenceArrays, preset, train_model


def synthetic_sequences(count: int = 48, steps: int = 434, seed: int = 0) -> list[SequenceArrays]:
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, steps)[:, None]
    ys, xs = np.mgrid[0:96, 0:128]
    sequences = []
    for index in range(count):
        def smooth(width: int) -> np.ndarray:
            phases = rng.uniform(0, 2 * np.pi, (1, width))
            freqs = rng.uniform(0.5, 4.0, (1, width))
            return np.sin(2 * np.pi * freqs * t + phases).astype(np.float32)

        centre = 40 + 30 * smooth(2)
        colour = rng.uniform(60, 250, 3)
        mask = ((xs[None] - 64 - centre[:, :1, None]) ** 2 + (ys[None] - centre[:, 1:, None]) ** 2) < 300
        image = np.full((steps, 96, 128, 3), 200, np.uint8)
        image[mask] = colour.astype(np.uint8)
        sequences.append(SequenceArrays(image=image, joints=smooth(7), grip=smooth(1), force=smooth(6),
                                        tactile=smooth(4), ingredient=f"family{index % 6}", amount=float(index % 2),
                                        name=f"seq{index}"))
    return sequences


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    sequences = synthetic_sequences()
    stages: dict[str, float] = {}
    last = {"stage": None, "time": time.perf_counter()}

    def progress(event) -> None:
        now = time.perf_counter()
        if event.stage != last["stage"]:
            if last["stage"] is not None:
                stages[last["stage"]] = now - last["time"]
            last["stage"], last["time"] = event.stage, now

    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        model = train_model(sequences, preset("quick"), out, progress=progress)
    total = time.perf_counter() - start
    if last["stage"] is not None:
        stages[last["stage"]] = time.perf_counter() - last["time"]
    for stage, seconds in stages.items():
        print(f"{stage:>8}: {seconds:7.1f} s")
    print(f"   total: {total:7.1f} s ({total / 60:.1f} min) with {args.threads} threads; "
          f"final MTRNN loss {model.curves.mtrnn_loss[-1]:.4g}")


if __name__ == "__main__":
    main()
