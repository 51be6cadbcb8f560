"""Experiment 1 of the paper: the closed loop on ingredients the model was never trained on.

The paper puts each of its nine untrained ingredients in front of the robot five times, at the
larger amount (600 ml or one block), and asks whether active perception still picks the right
tool and a way to use it. Here that is one study (``evaluate``) beside two baselines on the same
trials, the mean latent (no active perception) and the scripted demonstrator (the ceiling), then
the PCA of the Cs(0) the search found among the training latents, and a report. A user's own
ingredient file takes the place of the catalogue's untrained ingredients.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from ..model import load_model
from ..world import Catalogue, load_catalogue
from .evaluate import EvaluateSettings, TrialSpec, default_trials, evaluate, trial_specs
from .latent import write_latent_experiment
from .report import write_report

GENERALIZATION_CONDITIONS = ("fast", "random", "mean", "demonstrator")
SEARCH_CONDITIONS = ("fast", "paper")


def generalization_trials(seeds: int, ingredients_file: str | None = None) -> list[TrialSpec]:
    """The catalogue's untrained ingredients, or every ingredient of ``ingredients_file``, each at
    its largest amount (600 ml or 1 block for the catalogue's, as in the paper), seeds 0..seeds-1."""
    if ingredients_file is None:
        return default_trials("untrained", seeds)
    own: Catalogue = load_catalogue(ingredients_file)
    return trial_specs(own.names(), {i.name: [max(i.amounts)] for i in own}, list(range(seeds)))


def generalization(model_dir: str | Path, out: str | Path, *, seeds: int, world_preset: str = "quick",
                   conditions: tuple[str, ...] = GENERALIZATION_CONDITIONS, ingredients_file: str | None = None,
                   workers: int = 2, progress: Callable[[str], None] | None = None) -> Path:
    """Run (or finish) the study in ``out``, its latent PCA in ``out/latent``; returns ``out/report.md``."""
    out = Path(out)
    specs = generalization_trials(seeds, ingredients_file)
    evaluate(model_dir, out, specs, conditions, workers=workers, settings=EvaluateSettings(world_preset=world_preset),
             ingredients_file=ingredients_file, progress=progress)
    searched = [c for c in conditions if c in SEARCH_CONDITIONS]
    latent_dir = None
    if searched:  # the found Cs(0) of the first condition that searched for one
        latent_dir = out / "latent"
        write_latent_experiment(load_model(model_dir), latent_dir, out, searched[0], ingredients_file)
    names = ", ".join(sorted({spec.ingredient for spec in specs}))
    source = f"from `{ingredients_file}`" if ingredients_file else "the catalogue's untrained ones"
    header = [f"Generalisation (the paper's experiment 1): model `{Path(model_dir)}`, world `{world_preset}`, "
              f"{seeds} seed(s) per ingredient; ingredients ({source}): {names}, each at its largest amount. "
              f"Conditions: {', '.join(conditions)}."]
    return write_report(out, {"untrained ingredients": out}, latent_dir, header)


__all__ = ["GENERALIZATION_CONDITIONS", "generalization", "generalization_trials"]
