"""Latent search speed: the paper's search against the fast one, on the same stirring data.

Run by hand:  python benchmarks/perception_speed.py --model runs/model --data runs/data [--episodes 4]

For each of the first N episodes of a dataset, takes the IO matrix of its stirring part under the
model, runs the ``paper`` search (plain gradient descent from Cs(0) = 0, 10,000 iterations) and the
``fast`` search, and prints time and final loss of each, their ratio, and whether fast is within
1 % of paper's loss. Also times one motion-generation step (CAE encode + MTRNN step + de-normalise)
at batch 1. One thread, the regime of the control loop.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from toolsense.control.closed_loop import ClosedLoop
from toolsense.experiments.datasets import load_sequences
from toolsense.model import load_model
from toolsense.model.mtrnn import mix_feedback
from toolsense.perception import SearchSettings, search_latent
from toolsense.world.layout import KitchenLayout
from toolsense.data.episodes import list_episodes, read_episode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True)
    parser.add_argument("--data", required=True)
    parser.add_argument("--episodes", type=int, default=4)
    args = parser.parse_args()
    torch.set_num_threads(1)
    model = load_model(args.model)
    cae = model.config.model.cae
    sequences = load_sequences(args.data, cae.image_height, cae.image_width, model.config.model.motor_source,
                               model.config.model.motor_space)[: args.episodes]
    stir_steps = read_episode(list_episodes(args.data)[0], images=False).meta.stir_steps
    print(f"{'episode':>24} {'paper s':>8} {'paper loss':>11} {'fast s':>7} {'fast loss':>10} {'speed-up':>8}  within 1 %")
    for sequence in sequences:
        observed = model.io_matrix(sequence)[:stir_steps]
        paper = search_latent(model, observed, SearchSettings(mode="paper"))
        fast = search_latent(model, observed, SearchSettings(mode="fast"))
        ok = fast.loss <= paper.loss * 1.01
        print(f"{sequence.name:>24} {paper.seconds:8.2f} {paper.loss:11.5g} {fast.seconds:7.3f} {fast.loss:10.5g} "
              f"{paper.seconds / fast.seconds:7.1f}x  {'yes' if ok else 'NO'}")
    loop = ClosedLoop(model)
    mtrnn = model.mtrnn
    internal = mtrnn.initial_state(model.initial_slow_states()[:1])
    prediction = mtrnn.prediction(internal)
    times = []
    sequence = sequences[0]
    from toolsense.world.kitchen import Observation

    loop.use_layout(KitchenLayout())
    command = loop.action_from(prediction, np.zeros(6))
    for t in range(stir_steps, min(stir_steps + 200, sequence.length)):
        observation = Observation(sequence.image[t], command[:7], sequence.grip[t], sequence.force[t], sequence.tactile[t])
        tick = time.perf_counter()
        with torch.no_grad():
            live = torch.as_tensor(loop.io_rows([observation], [command]), dtype=torch.float32)
            internal = mtrnn.step(internal, mix_feedback(prediction, live, loop.generation_rate))
            prediction = mtrnn.prediction(internal)
            command = loop.action_from(prediction, command[:6])  # with a grip-pose model, inverse kinematics too
        times.append(time.perf_counter() - tick)
    print(f"motion-generation step at batch 1: median {1000 * statistics.median(times):.2f} ms, "
          f"p99 {1000 * float(np.percentile(times, 99)):.2f} ms over {len(times)} steps")


if __name__ == "__main__":
    main()
