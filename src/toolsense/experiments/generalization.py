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

from ..atomic import atomic_path
from ..errors import ToolsenseError
from ..model import load_model
from ..world import Catalogue, default_catalogue, load_catalogue
from ..world.ingredients import catalogue_toml, random_ingredients
from .evaluate import EvaluateSettings, TrialSpec, default_trials, evaluate, trial_specs
from .latent import write_latent_experiment
from .report import write_report

GENERALIZATION_CONDITIONS = ("fast", "random", "mean", "demonstrator")
SEARCH_CONDITIONS = ("fast", "paper")
RANDOM_STUDY = "random_ingredients"  # the random ingredients' study, a folder inside the main one
RANDOM_INGREDIENTS_FILE = "ingredients.toml"


def generalization_trials(seeds: int, ingredients_file: str | None = None) -> list[TrialSpec]:
    """The catalogue's untrained ingredients, or every ingredient of ``ingredients_file``, each at
    its largest amount (600 ml or 1 block for the catalogue's, as in the paper), seeds 0..seeds-1."""
    if ingredients_file is None:
        return default_trials("untrained", seeds)
    own: Catalogue = load_catalogue(ingredients_file)
    return trial_specs(own.names(), {i.name: [max(i.amounts)] for i in own}, list(range(seeds)))


def random_ingredient_file(folder: str | Path, count: int, seed: int) -> Path:
    """``count`` ingredients drawn with ``seed`` within the shipped catalogue's ranges
    (`toolsense.world.ingredients.random_ingredients`), written down as ``folder/ingredients.toml``.

    The file is what the trials read, so a study can be resumed, re-judged or handed on; a rerun
    in the same folder finds the same draw, and a different draw there is refused.
    """
    path = Path(folder) / RANDOM_INGREDIENTS_FILE
    text = catalogue_toml(random_ingredients(default_catalogue(), count, seed))
    if path.exists():
        if path.read_text(encoding="utf-8") != text:
            raise ToolsenseError(f"{path}: field 'ingredient': drawn with other settings than {count} random "
                                 f"ingredients at seed {seed}; choose another output folder")
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def _study(model_dir: str | Path, out: Path, seeds: int, conditions: tuple[str, ...], ingredients_file: str | None,
           settings: EvaluateSettings, workers: int, progress: Callable[[str], None] | None) -> Path | None:
    """Run (or finish) one study in ``out`` and its latent PCA in ``out/latent``; returns that folder, if any."""
    evaluate(model_dir, out, generalization_trials(seeds, ingredients_file), conditions, workers=workers,
             settings=settings, ingredients_file=ingredients_file, progress=progress)
    searched = [c for c in conditions if c in SEARCH_CONDITIONS]
    if not searched:
        return None
    latent_dir = out / "latent"  # the found Cs(0) of the first condition that searched for one
    write_latent_experiment(load_model(model_dir), latent_dir, out, searched[0], ingredients_file)
    return latent_dir


def generalization(model_dir: str | Path, out: str | Path, *, seeds: int, world_preset: str = "quick",
                   conditions: tuple[str, ...] = GENERALIZATION_CONDITIONS, ingredients_file: str | None = None,
                   random_count: int = 0, random_seed: int = 0,
                   workers: int = 2, progress: Callable[[str], None] | None = None) -> Path:
    """Run (or finish) the study in ``out``, its latent PCA in ``out/latent``; returns ``out/report.md``.

    ``random_count`` > 0 also runs that many ingredients nobody wrote down (drawn with
    ``random_seed``, `random_ingredient_file`) under the same conditions in ``out/random_ingredients``,
    and the report sets both studies side by side: whether the figures hold off the catalogue.
    """
    out = Path(out)
    settings = EvaluateSettings(world_preset=world_preset)
    specs = generalization_trials(seeds, ingredients_file)
    random_dir = out / RANDOM_STUDY  # the draw is written down (or a different one refused) before any trial
    drawn = random_ingredient_file(random_dir, random_count, random_seed) if random_count > 0 else None
    latent_dir = _study(model_dir, out, seeds, conditions, ingredients_file, settings, workers, progress)
    names = ", ".join(sorted({spec.ingredient for spec in specs}))
    source = f"from `{ingredients_file}`" if ingredients_file else "the catalogue's untrained ones"
    header = [f"Generalisation (the paper's experiment 1): model `{Path(model_dir)}`, world `{world_preset}`, "
              f"{seeds} seed(s) per ingredient; ingredients ({source}): {names}, each at its largest amount. "
              f"Conditions: {', '.join(conditions)}."]
    studies = {"untrained ingredients": out}
    if drawn is not None:
        _study(model_dir, random_dir, seeds, conditions, str(drawn), settings, workers, progress)
        studies[f"random ingredients ({random_count}, seed {random_seed})"] = random_dir
        header.append(f"Random ingredients: {random_count} drawn with seed {random_seed} within the catalogue's "
                      f"ranges per kind, written down in `{drawn.relative_to(out)}`, at 600 ml or 1 block.")
    return write_report(out, studies, latent_dir, header, side_by_side=True)


__all__ = ["GENERALIZATION_CONDITIONS", "RANDOM_STUDY", "generalization", "generalization_trials",
           "random_ingredient_file"]
