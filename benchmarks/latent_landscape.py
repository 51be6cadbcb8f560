"""Why the paper's search from Cs(0) = 0 gets stuck on what the model has not seen, and what finds the basin.

Run by hand:  python benchmarks/latent_landscape.py --model runs/model [--ingredients milk,tofu --seeds 1]

For each trial (an ingredient at its largest amount, the catalogue's untrained ones by default,
stirred in the kitchen at that seed as a study's trial is), the stirring's IO rows under the model
are searched by Eq. 8 in every way the studies can, and the loss surface between Cs(0) = 0 and the
best Cs(0) found is looked at along the straight line between them:

- ``fast``: L-BFGS from the 4 learned codes that explain the stirring best (the studies' default);
- ``fast 0`` and ``fast rnd``: the same L-BFGS from Cs(0) = 0, and from 16 random points in the
  box the learned codes span, batched (no learned code among the starts);
- ``paper lr``: plain gradient descent from 0 for 10,000 iterations at each step size given
  (``--rates``; the paper does not state its own);
- at Cs(0) = 0: the loss and the norm of its gradient; along the line from 0 to the best code
  found: the highest loss relative to the loss at 0 (a ridge when above 1, a slope when not)
  and where the loss first falls below twice the best (how far the basin reaches toward 0).

One thread, as in the studies' workers. Prints one row per trial.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from toolsense.control.closed_loop import ClosedLoop
from toolsense.model import load_model
from toolsense.perception import SearchSettings, search_latent
from toolsense.world import Kitchen, default_catalogue, world_preset


def stirring_rows(loop: ClosedLoop, kitchen: Kitchen, seed: int) -> np.ndarray:
    """The IO rows of the stirring part, as ``ClosedLoop.run`` computes them before its search."""
    kitchen.reset(seed)
    loop.use_layout(kitchen.layout)
    commands: list[np.ndarray] = []
    stirring = kitchen.stir(on_step=lambda _: commands.append(kitchen.command))
    return loop.io_rows(stirring, commands)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True)
    parser.add_argument("--ingredients", default="", help="comma-separated names (default: the untrained ones)")
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--rates", default="0.001,0.01,0.05", help="the paper search's step sizes to try")
    parser.add_argument("--preset", default="quick")
    args = parser.parse_args()
    torch.set_num_threads(1)
    model = load_model(args.model)
    catalogue = default_catalogue()
    names = [n.strip() for n in args.ingredients.split(",") if n.strip()] or [
        i.name for i in catalogue if not i.trained]
    rates = [float(r) for r in args.rates.split(",")]
    world = world_preset(args.preset).replace(render=model.config.model.modalities.image)
    loop = ClosedLoop(model)
    table = model.initial_slow_states()
    spread = float(torch.linalg.norm(table - table.mean(dim=0), dim=1).mean())
    header = (f"{'trial':>22} {'fast':>8} {'fast 0':>8} {'fast rnd':>8} "
              + " ".join(f"{'paper ' + format(r, 'g'):>11}" for r in rates)
              + f" {'loss at 0':>9} {'|grad| 0':>9} {'ridge':>6} {'basin':>6} {'|Cs*|/spread':>12}")
    print(header)
    for name in names:
        ingredient = catalogue[name]
        kitchen = Kitchen(ingredient, max(ingredient.amounts), world)
        for seed in range(args.seeds):
            observed = stirring_rows(loop, kitchen, seed)
            rng = np.random.default_rng(seed)
            fast = search_latent(model, observed, SearchSettings(mode="fast"))
            zero = search_latent(model, observed, SearchSettings(mode="fast", fast_start="zero"))
            spread_start = search_latent(model, observed, SearchSettings(mode="fast", fast_start="random"), rng=rng)
            papers = [search_latent(model, observed, SearchSettings(mode="paper", paper_learning_rate=rate))
                      for rate in rates]
            best = min([fast, zero, spread_start, *papers], key=lambda result: result.loss)
            target = torch.as_tensor(observed, dtype=torch.float32, device=model.device)
            origin = torch.zeros(1, table.shape[1], device=model.device, requires_grad=True)
            at_zero = model.perception_losses(origin, target)[0]
            at_zero.backward()
            gradient = float(torch.linalg.norm(origin.grad))
            line = torch.linspace(0.0, 1.0, 41, device=model.device)[:, None] * torch.as_tensor(
                best.slow_state, dtype=torch.float32, device=model.device)[None]
            with torch.no_grad():
                profile = model.perception_losses(line, target).cpu().numpy()
            ridge = float(profile.max() / profile[0])
            inside = np.flatnonzero(profile < 2.0 * best.loss)
            basin = float(inside[0] / (len(profile) - 1)) if len(inside) else float("nan")
            size = float(np.linalg.norm(best.slow_state)) / spread
            print(f"{name + ' ' + format(max(ingredient.amounts), 'g') + ' s' + str(seed):>22} {fast.loss:8.3g} "
                  f"{zero.loss:8.3g} {spread_start.loss:8.3g} "
                  + " ".join(f"{result.loss:11.3g}" for result in papers)
                  + f" {float(at_zero.detach()):9.3g} {gradient:9.3g} {ridge:6.2f} {basin:6.2f} {size:12.2f}", flush=True)
        kitchen.close()
    print("ridge: highest loss on the line from 0 to the best Cs(0) found, over the loss at 0; basin: the share of "
          "that line, from 0, before the loss falls below twice the best; |Cs*|/spread: the best code's distance "
          "from 0 over the learned codes' mean distance from their centre")


if __name__ == "__main__":
    main()
