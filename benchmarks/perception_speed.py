"""Latent search speed: the paper's search against the fast one, on the same stirring data.

Run by hand:  python benchmarks/perception_speed.py --model runs/model --data runs/data [--episodes 4]
                                                  [--untrained 9]

For each of the first N episodes of a dataset, takes the IO matrix of its stirring part under the
model, runs the ``paper`` search (plain gradient descent from Cs(0) = 0, 10,000 iterations) and the
``fast`` search, and prints time and final loss of each, their ratio, and whether fast is within
1 % of paper's loss. There ``fast`` starts next to the answer (the episode's own code is among the
learned ones); ``--untrained M`` adds the stirring of the first M untrained ingredients, stirred in
the kitchen at seed 0 at their largest amount as a study's trial is, where it does not. Also times
one motion-generation step (CAE encode + MTRNN step + de-normalise) at batch 1 (with ``--data``).
One thread, the regime of the control loop.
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
from toolsense.world import Kitchen, default_catalogue, world_preset
from toolsense.world.layout import KitchenLayout
from toolsense.data.episodes import list_episodes, read_episode
from latent_landscape import stirring_rows


def compare(name: str, model, observed: np.ndarray) -> tuple[float, bool]:
    """Print one row (paper against fast on ``observed``); the speed-up and whether fast is within 1 %."""
    paper = search_latent(model, observed, SearchSettings(mode="paper"))
    fast = search_latent(model, observed, SearchSettings(mode="fast"))
    ok = fast.loss <= paper.loss * 1.01
    print(f"{name:>24} {paper.seconds:8.2f} {paper.loss:11.5g} {fast.seconds:7.3f} {fast.loss:10.5g} "
          f"{paper.seconds / fast.seconds:7.1f}x  {'yes' if ok else 'NO'}", flush=True)
    return paper.seconds / fast.seconds, ok


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True)
    parser.add_argument("--data", default="", help="dataset whose first episodes' stirring is searched")
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--untrained", type=int, default=0, help="also the first M untrained ingredients' stirring")
    parser.add_argument("--preset", default="quick", help="world preset the untrained ingredients are stirred in")
    args = parser.parse_args()
    if not args.data and not args.untrained:
        parser.error("give --data, --untrained or both")
    torch.set_num_threads(1)
    model = load_model(args.model)
    cae = model.config.model.cae
    print(f"{'episode':>24} {'paper s':>8} {'paper loss':>11} {'fast s':>7} {'fast loss':>10} {'speed-up':>8}  within 1 %")
    rows: list[tuple[float, bool]] = []
    if args.data:
        sequences = load_sequences(args.data, cae.image_height, cae.image_width, model.config.model.motor_source,
                                   model.config.model.motor_space)[: args.episodes]
        stir_steps = read_episode(list_episodes(args.data)[0], images=False).meta.stir_steps
        rows += [compare(sequence.name, model, model.io_matrix(sequence)[:stir_steps]) for sequence in sequences]
    loop = ClosedLoop(model)
    if args.untrained:
        catalogue = default_catalogue()
        world = world_preset(args.preset).replace(render=model.config.model.modalities.image)
        for ingredient in [i for i in catalogue if not i.trained][: args.untrained]:
            kitchen = Kitchen(ingredient, max(ingredient.amounts), world)
            rows.append(compare(f"{ingredient.name} {max(ingredient.amounts):g} s0", model,
                                stirring_rows(loop, kitchen, 0)))
            kitchen.close()
    ratios = [ratio for ratio, _ in rows]
    print(f"speed-up: median {statistics.median(ratios):.1f}x, least {min(ratios):.1f}x; fast within 1 % of paper "
          f"in {sum(ok for _, ok in rows)} of {len(rows)}")
    if not args.data:
        return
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
