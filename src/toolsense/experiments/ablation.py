"""Experiment 2, the contribution of each modality: one model per input set, each run on the
trained ingredients (paper, Sec. VI-B: image+force+tactile reached 71.7 % full success, more than
double every other set; force+tactile never picked up or poured).

For each input set, a model is trained on the same demonstrations (``ablation/<set>/model``) and
studied with ``toolsense evaluate``'s machinery (``ablation/<set>/eval``), both resumable. Every set
trains with one recipe, the configuration of a preset or of a finished model (``--recipe``), with
only its modalities replaced, so that the sets differ in their inputs alone. Each set trains its
own image encoder: sharing the image set's would save one training per set with images, but the
training state is tied to the whole configuration, modalities included.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from ..model.checkpoint import MODEL_JSON, load_model
from ..model.config import EXPERIMENT_2_INPUT_SETS, Modalities, RunConfig
from ..model.training import TrainingStateError, data_fingerprint, train_model
from .datasets import load_sequences
from .evaluate import EvaluateSettings, TrialSpec, check_study, evaluate, study_identity

# The paper's input sets (motor and grip always enter), in the CLI's spelling.
INPUT_SETS = tuple(",".join(modalities.names) for modalities in EXPERIMENT_2_INPUT_SETS)


def set_folder(name: str) -> str:
    return name.replace(",", "+")


def recipe_of(model_dir: Path) -> tuple[RunConfig, str]:
    """(configuration, input set) of a finished model: the ablation's recipe (``ablation`` checks
    that the model was trained on its data)."""
    config = load_model(model_dir, device="cpu").config
    return config, ",".join(config.model.modalities.names)


def ablation(data: Path, out: Path, specs: list[TrialSpec], *, recipe: RunConfig,
             input_sets: tuple[str, ...] = INPUT_SETS, workers: int = 2,
             settings: EvaluateSettings = EvaluateSettings(), trained: dict[str, Path] | None = None,
             studies: dict[str, Path] | None = None,
             progress: Callable[[str], None] = lambda line: None) -> dict[str, Path]:
    """Train and study every input set; returns input set -> its study folder.

    Each set trains with ``recipe``, its modalities replaced. ``trained`` maps input sets to models
    already trained on ``data`` with that recipe (the main model of a study: image+force+tactile),
    which are studied instead of retrained; one trained on other demonstrations is refused before
    anything trains, since its set would then differ from the others in more than its inputs.
    ``studies`` maps input sets to study folders to use instead of ``<set>/eval`` (the main study's,
    whose ``fast`` trials on ``specs`` are then not run again).
    """
    cae = recipe.model.cae
    sequences = load_sequences(data, cae.image_height, cae.image_width, recipe.model.motor_source,
                               recipe.model.motor_space)
    given = {name: Path(folder) for name, folder in (trained or {}).items() if name in input_sets}
    fingerprint = data_fingerprint(sequences)
    for folder in given.values():
        if load_model(folder, device="cpu").data_fingerprint != fingerprint:
            raise TrainingStateError(f"{folder / MODEL_JSON}: field 'training_data.fingerprint': "
                                     f"it was trained on other data than {data}")
    for name, study in (studies or {}).items():  # a given study resumed under other settings: refused now
        if name in given:
            check_study(Path(study), study_identity(given[name], ("fast",), settings, None))
    found: dict[str, Path] = {}
    for name in input_sets:
        folder = out / set_folder(name)
        model_dir = given.get(name)
        if model_dir is None:
            model_dir = folder / "model"
            train_model(sequences, recipe.with_modalities(Modalities.parse(name)), model_dir)
        study = (studies or {}).get(name, folder / "eval")
        evaluate(model_dir, study, specs, ("fast",), workers=workers, settings=settings)
        progress(f"{name}: trained and studied")
        found[name] = study
    return found
