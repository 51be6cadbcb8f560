"""Closed-loop trials of a trained model, many at once: the measurement behind every experiment.

A study is a list of trials (ingredient, amount, seed) run under one or more *conditions*: the
latent search that sets Cs(0) — ``fast`` or ``paper`` (active perception), ``random`` (the baseline
without it: a training sequence's Cs(0) drawn at random, seeded by the trial, so the motion is a
demonstrated one and the tool right by chance) or ``mean`` (the mean training latent, whatever was
sensed: what an averaged latent does) — or ``demonstrator``: the scripted
demonstrator on the same trials, the ceiling (it knows the ingredient; the model is not used).
Every trial writes its record as JSON under ``OUT/<condition>/`` (atomically), so re-running the
same command skips finished trials and an interrupted study resumes where it stopped. Records
hold no wall-clock times, so the same command with the same seeds writes byte-identical records;
times go to the summary.

A study folder keeps what its records rest on in ``OUT/study.json``: the settings (world, search
balance, feedback rates, line-up, guards, retries), the model's weights (a digest) and the
ingredient file's. A run into a folder written under other ones is refused before a trial runs,
naming the field, so that resuming can never mix records of two studies in one summary.

Unstable physics (NaN, a body shot off, solver warnings) makes a trial *invalid*, not failed: it
is retried with the next derived seed up to ``invalid_retries`` times (the seeds tried are in the
record), and a trial that never ran cleanly is counted apart from successes and failures.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from ..atomic import atomic_path, read_json
from ..control.scripted import SlideSettings
from ..errors import ToolsenseError
from ..world import Catalogue, default_catalogue, world_preset
from ..world.judge import STAGES
from .pool import Backend, run_groups

if TYPE_CHECKING:
    from ..perception import SearchSettings
    from ..perception.error_regression import RegressionSettings

STUDY_JSON = "study.json"

CONDITIONS = ("fast", "fast_from_zero", "fast_from_random", "paper", "nearest", "random", "mean", "demonstrator")


def search_settings(condition: str, sensor_balance: str = "sum") -> SearchSettings:
    """The latent search a model condition runs: ``fast_from_zero`` and ``fast_from_random`` are the
    ``fast`` search started where the paper's starts, or from random points, not the learned codes."""
    from ..perception import SearchSettings  # torch: only where trials run

    mode, _, start = condition.partition("_from_")
    return SearchSettings(mode=mode, fast_start=start or "learned", sensor_balance=sensor_balance)


@dataclass(frozen=True)
class TrialSpec:
    ingredient: str
    amount: float
    seed: int

    @property
    def stem(self) -> str:
        return f"{self.ingredient.replace(' ', '_')}_{self.amount:g}_seed{self.seed}"


@dataclass(frozen=True)
class EvaluateSettings:
    world_preset: str = "quick"
    invalid_retries: int = 2
    seed_stride: int = 1000  # an invalid trial's retry k runs with seed + k * seed_stride
    generation_feedback_rate: float | None = None  # None: the model's (``LoopSettings``)
    entry_feedback_rate: float | None = None
    sensor_balance: str = "sum"  # Eq. 8's weighting of the modalities (``SearchSettings.sensor_balance``)
    regression: RegressionSettings | None = None  # Cs(0) searched again during the motion (``LoopSettings``)
    line_up: str = "camera"  # a slide-frame model's slide lined up from the camera or the simulator (``LoopSettings``)
    line_up_slide: SlideSettings = SlideSettings()  # the slides it chooses among (``LoopSettings``)
    wall_margin: float | None = None  # m: a held turner's blade kept inside the pot's wall (``LoopSettings``)
    ladle_wall_reach: float | None = None  # m: how far past the wall a held ladle's cup may go (``LoopSettings``)
    force_limit: float | None = None  # N: the arm eases off beyond it (``LoopSettings``)
    # more model folders that drive beside the study's model as one policy (`toolsense.control.ensemble`);
    # (): the study's model alone
    ensemble: tuple[str, ...] = ()
    frame_weight: str = "command"  # what weighs a slide frame's pose as it becomes a command (``LoopSettings``)


class StudyMismatchError(ToolsenseError, ValueError):
    """A study folder resumed with other settings, another model or another ingredient file."""


def _file_digest(path: str | Path | None) -> str | None:
    """sha256 of a file's bytes (None for no file): what a study's model or ingredients were."""
    if path is None:
        return None
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def study_identity(model_dir: str | Path, conditions: tuple[str, ...], settings: EvaluateSettings,
                   ingredients_file: str | None) -> dict[str, Any]:
    """What a study's records rest on (``OUT/study.json``): its settings as JSON, the model's weights
    (when a model condition runs) and the ingredient file, each as a digest."""
    from ..model.checkpoint import WEIGHTS

    identity: dict[str, Any] = {"settings": json.loads(json.dumps(dataclasses.asdict(settings))),
                                "ingredients_file": _file_digest(ingredients_file)}
    if any(condition != "demonstrator" for condition in conditions):
        identity["model_weights"] = _file_digest(Path(model_dir) / WEIGHTS)
        if settings.ensemble:
            identity["ensemble_weights"] = [_file_digest(Path(folder) / WEIGHTS) for folder in settings.ensemble]
    return identity


def check_study(out: Path, identity: dict[str, Any]) -> None:
    """Refuse to run into ``out`` if its ``study.json`` says its records rest on other settings,
    weights or ingredients than ``identity``; otherwise record ``identity`` there (a folder from
    before the manifest existed takes the current run's). A setting added since a manifest was
    written counts as its default there."""
    path = out / STUDY_JSON
    earlier = read_json(path)
    if path.exists() and not isinstance(earlier, dict):
        raise StudyMismatchError(f"{path}: not a study manifest (unreadable JSON); move it away to resume")
    merged = dict(identity)
    if isinstance(earlier, dict):
        defaults = json.loads(json.dumps(dataclasses.asdict(EvaluateSettings())))
        before = {**defaults, **(earlier.get("settings") or {})}
        for field, value in identity["settings"].items():
            if before.get(field) != value:
                raise StudyMismatchError(f"{path}: field 'settings.{field}': the study was run with "
                                         f"{before.get(field)!r}, this run asks for {value!r}; use another --out")
        for field, what in (("ingredients_file", "ingredient file"), ("model_weights", "model weights"),
                            ("ensemble_weights", "ensemble members' weights")):
            if field in earlier and field in identity and earlier[field] != identity[field]:
                raise StudyMismatchError(f"{path}: field '{field}': the study was run with other {what}; "
                                         "use another --out")
        merged = {**earlier, **identity}
        if merged == earlier:
            return
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(merged, indent=2, sort_keys=True))


def trial_specs(catalogue_names: list[str], amounts: dict[str, list[float]], seeds: list[int]) -> list[TrialSpec]:
    return [TrialSpec(name, float(amount), seed) for name in catalogue_names for amount in amounts[name] for seed in seeds]


def record_path(out: Path, condition: str, spec: TrialSpec) -> Path:
    return out / condition / f"{spec.stem}.json"


def _read_record(path: Path) -> dict[str, Any] | None:
    """A finished trial's record, or None if absent or unreadable (then it is run again)."""
    record = read_json(path)
    return record if isinstance(record, dict) and "status" in record else None


def _run_group(model_dir: str, condition: str, specs: list[TrialSpec], settings: EvaluateSettings, out: str,
               ingredients_file: str | None, figures: bool = False) -> list[dict[str, Any]]:
    """Worker: one (condition, ingredient, amount) group; loads the model and builds the kitchen once.

    ``figures``: each valid trial also gets its picture (``trial_figure``) beside its record; the
    camera then renders for every condition, which changes no record (tested)."""
    import torch

    from ..control.closed_loop import ClosedLoop, LoopSettings
    from ..control.demonstrator import demonstration_trial
    from ..model import load_model
    from ..world import Kitchen
    from ..world.kitchen import WorldUnstableError
    from .trial_figure import ObservationKeeper, trial_figure

    torch.set_num_threads(1)
    ingredient = default_catalogue(ingredients_file)[specs[0].ingredient]
    world = world_preset(settings.world_preset)
    if condition == "demonstrator":
        kitchen = Kitchen(ingredient, specs[0].amount, world.replace(render=figures))

        def run(seed: int) -> tuple[dict[str, Any], dict[str, Any]]:
            keeper = ObservationKeeper(kitchen) if figures else None
            record, choices = demonstration_trial(kitchen, seed, on_step=keeper)
            return ({"ingredient": record.ingredient, "amount": record.amount, "unit": record.unit, "seed": seed,
                     "first_tool": record.first_tool, "stages": record.to_dict(),
                     "choices": choices.to_dict() if choices is not None else None},
                    keeper.arrays() if keeper is not None else {})
    else:
        models = [load_model(folder) for folder in (model_dir, *settings.ensemble)]
        loop_settings = LoopSettings(search=search_settings(condition, settings.sensor_balance),
                                     generation_feedback_rate=settings.generation_feedback_rate,
                                     entry_feedback_rate=settings.entry_feedback_rate,
                                     regression=settings.regression, line_up=settings.line_up,
                                     line_up_slide=settings.line_up_slide, wall_margin=settings.wall_margin,
                                     ladle_wall_reach=settings.ladle_wall_reach, force_limit=settings.force_limit,
                                     frame_weight=settings.frame_weight)
        if settings.ensemble:
            from ..control.ensemble import EnsembleLoop

            loop: Any = EnsembleLoop(models, loop_settings, names=[str(model_dir), *settings.ensemble])
        else:
            loop = ClosedLoop(models[0], loop_settings)
        images = any(model.config.model.modalities.image for model in models)
        kitchen = Kitchen(ingredient, specs[0].amount, world.replace(render=figures or images))

        def run(seed: int) -> tuple[dict[str, Any], dict[str, Any]]:
            trial = loop.run(kitchen, seed, keep_arrays=figures)
            return trial.to_dict(), trial.arrays

    results = []
    for spec in specs:
        invalid: list[dict[str, Any]] = []
        document: dict[str, Any] | None = None
        timing: dict[str, float] = {}
        arrays: dict[str, Any] = {}
        for retry in range(settings.invalid_retries + 1):
            seed = spec.seed + retry * settings.seed_stride
            try:
                record, arrays = run(seed)
            except WorldUnstableError as error:
                invalid.append({"seed": seed, "reason": str(error)})
                continue
            timing = {key: record.pop(key) for key in ("search_seconds", "step_ms") if key in record}
            document = {"status": "valid", "condition": condition, "requested_seed": spec.seed, **record,
                        "kind": ingredient.kind.value, "invalid_attempts": invalid}
            break
        if document is None:
            document = {"status": "invalid", "condition": condition, "ingredient": spec.ingredient,
                        "amount": spec.amount, "requested_seed": spec.seed, "invalid_attempts": invalid}
        with atomic_path(record_path(Path(out), condition, spec)) as tmp:
            tmp.write_text(json.dumps(document, indent=2, sort_keys=True))
        if figures and document["status"] == "valid":
            trial_figure(document, arrays, record_path(Path(out), condition, spec).with_suffix(".png"),
                         world.stir_steps, world.control_hz)
        results.append({"document": document, "timing": timing})
    kitchen.close()
    return results


def evaluate(model_dir: str | Path, out: str | Path, specs: list[TrialSpec], conditions: tuple[str, ...] = ("fast",),
             *, workers: int = 2, settings: EvaluateSettings = EvaluateSettings(), ingredients_file: str | None = None,
             progress: Callable[[str], None] | None = None, backend: Backend = Backend(),
             figures: bool = False) -> dict[str, Any]:
    """Run every (condition, trial) not yet recorded under ``out``; return and write the summary.

    ``figures``: every valid trial run now also gets its picture, ``OUT/<condition>/<stem>.png``
    (`toolsense.experiments.trial_figure`); trials recorded by an earlier run get none.

    ``backend``: where the groups of trials run (``toolsense.experiments.pool``): ``workers`` local
    processes, or a Ray cluster; the records are the same either way."""
    out = Path(out)
    for condition in conditions:
        if condition not in CONDITIONS:
            raise ValueError(f"unknown condition {condition!r}; known: {', '.join(CONDITIONS)}")
    model_facts = None
    if any(condition != "demonstrator" for condition in conditions):  # refuse a misfit here, not in every worker
        from ..control.closed_loop import ClosedLoop
        from ..model import load_model

        model = load_model(model_dir)
        for member in (model, *(load_model(folder) for folder in settings.ensemble)):
            ClosedLoop(member).check_world(world_preset(settings.world_preset))
        model_facts = _model_facts(model, model_dir)
        if settings.ensemble:
            model_facts["ensemble"] = [str(model_dir), *settings.ensemble]
    check_study(out, study_identity(model_dir, conditions, settings, ingredients_file))
    groups: dict[tuple[str, str, float], list[TrialSpec]] = {}
    for condition in conditions:
        for spec in specs:
            if _read_record(record_path(out, condition, spec)) is None:
                groups.setdefault((condition, spec.ingredient, spec.amount), []).append(spec)
    timings: list[dict[str, float]] = []
    arguments = [(str(model_dir), condition, group, settings, str(out), ingredients_file, figures)
                 for (condition, _, _), group in groups.items()]
    for results in run_groups(_run_group, arguments, workers=workers, backend=backend):
        for result in results:
            timings.append(result["timing"])
            if progress is not None:
                document = result["document"]
                progress(f"{document['condition']} {document['ingredient']} {document['amount']:g} "
                         f"seed {document['requested_seed']}: {_outcome(document)}")
    summary = summarise(out, specs, conditions)
    if model_facts is None:  # a demonstrator-only run keeps what an earlier run said of the model
        model_facts = _earlier_model_facts(out / "summary.json")
    if model_facts is not None:
        summary["model"] = model_facts
    if timings:
        valid = [t for t in timings if t]
        summary["timing_this_run"] = {
            "trials": len(valid),
            "mean_search_seconds": sum(t["search_seconds"] for t in valid) / max(len(valid), 1),
            "mean_step_ms": sum(t["step_ms"] for t in valid) / max(len(valid), 1),
        }
    with atomic_path(out / "summary.json") as tmp:
        tmp.write_text(json.dumps(summary, indent=2))
    return summary


def _earlier_model_facts(path: Path) -> dict[str, Any] | None:
    earlier = read_json(path)
    facts = earlier.get("model") if isinstance(earlier, dict) else None
    return facts if isinstance(facts, dict) else None


def _model_facts(model: Any, model_dir: str | Path) -> dict[str, Any]:
    """What the model conditions of a study rest on: the model's inputs, recipe and data."""
    config = model.config
    return {"path": str(model_dir), "encoder": config.model.cae.encoder, "modalities": config.model.modalities.label,
            "motor_source": config.model.motor_source, "motor_space": config.model.motor_space,
            "mtrnn_epochs": config.train.mtrnn_epochs,
            "mtrnn_input_noise": config.train.mtrnn_input_noise,
            "mtrnn_input_noise_blocks": list(config.train.mtrnn_input_noise_blocks),
            "training_sequences": len(model.latent_codes)}


def _outcome(document: dict[str, Any]) -> str:
    if document["status"] == "invalid":
        return "invalid (unstable physics)"
    stages = document["stages"]
    return "success" if stages["success"] else f"failed: {stages['failure']}"


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate: honest at small counts and near 0 or 1."""
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def summarise(out: Path, specs: list[TrialSpec], conditions: tuple[str, ...]) -> dict[str, Any]:
    """Per condition: trials, invalid ones, and each stage's successes with Wilson intervals.

    Conditions recorded in ``out`` by earlier runs are summarised too, after the ones asked for:
    a study run again with one condition must not drop the others from its summary.
    """
    summary: dict[str, Any] = {"conditions": {}}
    catalogue = default_catalogue()
    on_disk = tuple(c for c in CONDITIONS if c not in conditions and (out / c).is_dir())
    for condition in (*conditions, *on_disk):
        documents = [d for d in (_read_record(record_path(out, condition, s)) for s in specs) if d is not None]
        if condition in on_disk and not documents:
            continue
        valid = [d for d in documents if d["status"] == "valid"]
        stages = {}
        for stage in (*STAGES, "success"):
            count = sum(bool(d["stages"][stage]) for d in valid)
            low, high = wilson_interval(count, len(valid))
            stages[stage] = {"successes": count, "rate": count / len(valid) if valid else 0.0, "wilson95": [low, high]}
        per_ingredient: dict[str, dict[str, Any]] = {}
        per_kind: dict[str, dict[str, Any]] = {}
        for d in valid:
            _tally(per_kind, _kind_of(d, catalogue), d)
            entry = _tally(per_ingredient, f"{d['ingredient']} {d['amount']:g}", d)
            if d.get("nearest_training"):  # what the search took the ingredient for: the pair of the nearest latent
                nearest = d["nearest_training"]
                taken_for = entry.setdefault("nearest_training", {})
                pair = f"{nearest['ingredient']} {nearest['amount']:g}"
                taken_for[pair] = taken_for.get(pair, 0) + 1
        served = [d for d in valid if d["stages"]["success"]]
        summary["conditions"][condition] = {
            "planned": len(specs), "recorded": len(documents), "valid": len(valid),
            "invalid": len(documents) - len(valid), "stages": stages, "per_ingredient": per_ingredient,
            "per_kind": dict(sorted(per_kind.items())),
            "seeds": sorted({d["requested_seed"] for d in documents}),
            # valid trials that needed another seed because the physics went unstable first
            "reseeded": sum(bool(d.get("invalid_attempts")) for d in valid),
            # what the judge's tolerances let through: a served trial that spilled a little, and a
            # two-block trial that served one block (the rule: at least one served, none spilled)
            "served_with_spill": sum(d["stages"].get("spilled_amount", 0.0) > 0 for d in served),
            "two_blocks_served_one": sum(d["stages"].get("unit") == "blocks" and d["stages"].get("amount") == 2
                                         and d["stages"].get("bowl_amount", 0.0) < 2 for d in served),
            "rests_on": {"slow_context": slow_context_source(condition),
                         "generation_feedback_rates": sorted({d["generation_feedback_rate"] for d in valid
                                                              if d.get("generation_feedback_rate") is not None}),
                         # the error regression's settings (JSON), one entry per distinct setting; [] : none
                         "regression": sorted({json.dumps(d["regression_settings"], sort_keys=True) for d in valid
                                               if d.get("regression_settings") is not None}),
                         # a slide-frame model's: where its slides were lined up from, and on how many trials
                         "line_up": dict(sorted(Counter(d["slide_frame"]["line_up"] for d in valid
                                                        if d.get("slide_frame") and not _identity_frame(d["slide_frame"])
                                                        ).items())),
                         # the guards on the commands (JSON), one entry per distinct setting; []: none
                         "guards": sorted({json.dumps(d["guards"], sort_keys=True) for d in valid
                                           if d.get("guards") is not None})},
        }
    return summary


def _identity_frame(frame: dict[str, Any]) -> bool:
    return (frame["offset_x"], frame["offset_y"], frame["yaw_deg"], frame["stretch"]) == (0.0, 0.0, 0.0, 1.0)


def slow_context_source(condition: str) -> str:
    """Where a condition's Cs(0) comes from, in words: what its row of a study rests on."""
    if condition == "demonstrator":
        return "none: the scripted demonstrator's plan, from ground truth"
    if condition in ("random", "mean", "nearest"):
        return {"random": "a training sequence's, drawn at random", "mean": "the mean of the training codes",
                "nearest": "the learned code that explains the stirring best, unrefined"}[condition]
    search = search_settings(condition)
    start = {"learned": "the learned codes that explain the stirring best", "zero": "Cs(0) = 0",
             "random": "random points in the codes' box"}[search.fast_start]
    return f"the {search.mode} search from " + ("Cs(0) = 0" if search.mode == "paper" else start)


def _tally(table: dict[str, dict[str, Any]], key: str, document: dict[str, Any]) -> dict[str, Any]:
    """Count one valid trial into ``table[key]`` (trials, right tool first, served); returns the entry."""
    entry = table.setdefault(key, {"trials": 0, "tool_selection": 0, "success": 0})
    entry["trials"] += 1
    entry["tool_selection"] += bool(document["stages"]["tool_selection"])
    entry["success"] += bool(document["stages"]["success"])
    return entry


def _kind_of(document: dict[str, Any], catalogue: Catalogue) -> str:
    """The ingredient's kind; for a record written before it was recorded, the catalogue's kind of
    that name, or for a name the catalogue does not hold, block or not by the record's unit."""
    if "kind" in document:
        return str(document["kind"])
    if document["ingredient"] in catalogue.names():
        return catalogue[document["ingredient"]].kind.value
    return "block" if document.get("unit") == "blocks" else "granular or liquid"


def default_trials(set_name: str, seeds: int, ingredients_file: str | None = None) -> list[TrialSpec]:
    """``trained``: every trained ingredient at both amounts (the paper's training pairs);
    ``untrained``: every untrained one at its largest amount (600 ml or 1 block, experiment 1);
    otherwise a comma-separated list of names, each at its listed amounts."""
    catalogue = default_catalogue(ingredients_file)
    if set_name == "trained":
        chosen = catalogue.trained()
        amounts = {i.name: list(i.amounts) for i in chosen}
    elif set_name == "untrained":
        chosen = catalogue.untrained()
        amounts = {i.name: [max(i.amounts)] for i in chosen}
    else:
        chosen = [catalogue[name.strip()] for name in set_name.split(",") if name.strip()]
        amounts = {i.name: list(i.amounts) for i in chosen}
    return trial_specs([i.name for i in chosen], amounts, list(range(seeds)))

