"""The whole study in one call: collect -> train -> closed-loop studies -> shown trials -> latent PCA -> report.

Each step writes into its own folder of the run and is skipped (or resumed) when its output is
already complete, so an interrupted ``reproduce`` picks up where it stopped: collection skips
recorded episodes, training resumes from its checkpoint or returns the finished model, studies skip
recorded trials, and the latent analysis and the report are rebuilt from what is on disk.

The modality ablation (one more model per input set, four more trainings) is opt-in
(``with_ablation``): on a 2-core CPU it alone takes longer than the rest of the study.
"""

from __future__ import annotations

import json
import time
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

from ..atomic import atomic_path
from ..model import load_model
from ..model.presets import preset as model_preset
from ..model.training import ProgressCallback, train_model
from .ablation import INPUT_SETS, ablation
from .collect import COLLECT_PRESETS, collect, plan_specs
from .datasets import load_sequences
from .evaluate import EvaluateSettings, default_trials, evaluate
from .latent import write_latent_experiment
from .report import write_report
from .showcase import ShowcaseSettings, write_showcase


@dataclass(frozen=True)
class ReproducePreset:
    collect: str  # collect preset
    model: str  # model preset
    world: str  # world preset of the closed-loop trials (the one the data was recorded in)
    seeds: int  # per ingredient and amount, in each study
    trained: str  # trial set of the trained-ingredient study (see ``evaluate.default_trials``)
    untrained: str  # ... and of the generalisation study
    showcase: ShowcaseSettings  # the trials looked at closely (Figs. 7-8, videos)


REPRODUCE_PRESETS = {
    # seconds: four demonstrations, a tiny model, a handful of trials (tests)
    "smoke": ReproducePreset("smoke", "tiny", "smoke", 1, "bread,tofu", "milk",
                             ShowcaseSettings(untrained=("milk", 600.0), trained=("bread", 1.0), videos=(("milk", 600.0),),
                                              references=(("bread", 1.0), ("tofu", 1.0)), paper_iterations=200,
                                              world_preset="smoke")),
    # a 2-core laptop: the paper's 48 demonstrations, 2 seeds per pair
    "quick": ReproducePreset("quick", "quick", "quick", 2, "trained", "untrained", ShowcaseSettings()),
    # the paper's sizes: 5 trials per ingredient (Sec. VI)
    "paper": ReproducePreset("paper", "paper", "paper", 5, "trained", "untrained",
                             ShowcaseSettings(world_preset="paper")),
}


@contextmanager
def _unseen_step(name: str, total: int | None) -> Iterator[Callable[[str], None]]:
    yield lambda item: None


@dataclass(frozen=True)
class StepDisplay:
    """How a run shows its steps while they go, beside the line ``progress`` gets when one ends
    (the command line: a rich bar per step); the default shows nothing.

    ``step(name, total)`` is entered for the length of a step of ``total`` units (None: not
    counted) and yields the callback that ticks one unit off, with its name; ``training`` gets the
    training's events (see ``train_model``).
    """

    step: Callable[[str, int | None], AbstractContextManager[Callable[[str], None]]] = _unseen_step
    training: ProgressCallback | None = None


TIMINGS_JSON = "timings.json"


class _StepTimes:
    """Wall seconds per step of the run that did each step's work, kept in ``timings.json``.

    A rerun that finds a step done leaves its time as it was (so the report stays the same); a
    step that did work (episodes recorded, a model trained, trials run) records its own. Steps
    that only redraw what they show (``worked`` False) keep their first time.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            loaded = json.loads(path.read_text())
        except (OSError, ValueError):
            loaded = {}
        valid = isinstance(loaded, dict) and all(isinstance(v, (int, float)) for v in loaded.values())
        self.seconds: dict[str, float] = {str(k): float(v) for k, v in loaded.items()} if valid else {}

    def record(self, step: str, seconds: float, worked: bool) -> None:
        if worked or step not in self.seconds:
            self.seconds[step] = round(seconds, 1)
            with atomic_path(self.path) as temporary:
                temporary.write_text(json.dumps(self.seconds, indent=2))

    def line(self) -> str:
        total = sum(self.seconds.values())
        steps = ", ".join(f"{step} {seconds:.0f} s" for step, seconds in self.seconds.items())
        return (f"Wall time per step, on the machine and in the run that did it (`{TIMINGS_JSON}`): {steps}; "
                f"{total / 60:.1f} min in all.")


def reproduce(run_dir: str | Path, preset_name: str, *, workers: int = 2, with_ablation: bool = False,
              progress: Callable[[str], None] = lambda line: None, display: StepDisplay = StepDisplay()) -> Path:
    """Run (or finish) the study of ``preset_name`` in ``run_dir``; returns the report's path."""
    if preset_name not in REPRODUCE_PRESETS:
        raise ValueError(f"unknown reproduce preset {preset_name!r}; known: {', '.join(REPRODUCE_PRESETS)}")
    chosen = REPRODUCE_PRESETS[preset_name]
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    data, model_dir = run_dir / "data", run_dir / "model"
    trained_study, untrained_study = run_dir / "eval_trained", run_dir / "eval_untrained"

    timings = _StepTimes(run_dir / TIMINGS_JSON)
    tick = time.perf_counter()
    with display.step("collect", len(plan_specs(COLLECT_PRESETS[chosen.collect]))) as advance:
        report = collect(data, COLLECT_PRESETS[chosen.collect], workers=workers, progress=advance)
    timings.record("collect", time.perf_counter() - tick, worked=report.kept + len(report.failed) > 0)
    progress(f"collect: {report.kept} recorded, {report.skipped} already there, {len(report.failed)} given up "
             f"({time.perf_counter() - tick:.0f} s)")

    tick = time.perf_counter()
    config = model_preset(chosen.model)
    cae = config.model.cae
    trained_before = (model_dir / "model.json").is_file()
    with display.step("train", None):
        sequences = load_sequences(data, cae.image_height, cae.image_width, config.model.motor_source,
                                   config.model.motor_space)
        train_model(sequences, config, model_dir, progress=display.training)
    timings.record("train", time.perf_counter() - tick, worked=not trained_before)
    progress(f"train: {len(sequences)} sequences ({time.perf_counter() - tick:.0f} s)")

    settings = EvaluateSettings(world_preset=chosen.world)
    # the scripted demonstrator on the same trials is the ceiling; a training sequence's Cs(0) drawn
    # at random, the chance baseline; the mean latent, what an averaged latent does
    for name, study, trials, conditions in (
            ("trained", trained_study, chosen.trained, ("fast", "random", "mean", "demonstrator")),
            ("untrained", untrained_study, chosen.untrained, ("fast", "random", "demonstrator"))):
        tick = time.perf_counter()
        specs = default_trials(trials, chosen.seeds)
        with display.step(f"study of {name} ingredients", len(specs) * len(conditions)) as advance:
            summary = evaluate(model_dir, study, specs, conditions, workers=workers, settings=settings,
                               progress=advance)
        timings.record(f"study of {name} ingredients", time.perf_counter() - tick,
                       worked="timing_this_run" in summary)
        progress(f"study of {name} ingredients ({time.perf_counter() - tick:.0f} s)")

    studies = None
    if with_ablation:
        tick = time.perf_counter()
        with display.step("modality ablation", len(INPUT_SETS)) as advance:
            studies = ablation(data, run_dir / "ablation", default_trials(chosen.trained, chosen.seeds),
                               recipe=config, workers=workers, settings=settings,
                               trained={"image,force,tactile": model_dir},
                               studies={"image,force,tactile": trained_study},
                               progress=lambda line: (progress(line), advance(line)))
        timings.record("modality ablation", time.perf_counter() - tick, worked=False)
        progress(f"modality ablation ({time.perf_counter() - tick:.0f} s)")

    tick = time.perf_counter()
    with display.step("shown trials", None):
        write_showcase(model_dir, run_dir / "showcase", chosen.showcase)
    timings.record("shown trials", time.perf_counter() - tick, worked=False)
    progress(f"shown trials: latent search, generated motion, videos ({time.perf_counter() - tick:.0f} s)")
    tick = time.perf_counter()
    with display.step("latent space", None):
        write_latent_experiment(load_model(model_dir), run_dir / "latent", untrained_study)
    timings.record("latent space", time.perf_counter() - tick, worked=False)
    progress(f"latent space: PCA of Cs(0) ({time.perf_counter() - tick:.0f} s)")
    header = [f"Preset `{preset_name}`: collect `{chosen.collect}`, model `{chosen.model}`, world `{chosen.world}`, "
              f"{chosen.seeds} seed(s) per ingredient and amount. Training set: {len(sequences)} demonstrations "
              f"in `data/` (`collect.json` lists seeds and retries); model in `model/`."]
    if not with_ablation:
        header.append("The modality ablation was not run (`--with-ablation`).")
    header.append(timings.line())
    with display.step("report", None):
        return write_report(run_dir, {"trained ingredients": trained_study, "untrained ingredients": untrained_study},
                            run_dir / "latent", header, ablation=studies, showcase_dir=run_dir / "showcase")
