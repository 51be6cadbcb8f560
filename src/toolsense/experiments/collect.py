"""Collect the training demonstrations: trained ingredients x amounts x repetitions.

The paper recorded 6 ingredients x 2 amounts x 4 repetitions = 48 teleoperated sequences. Here the
scripted demonstrator performs them; each trial is judged, only successful ones are kept, and a
failed trial is retried with the next seed (the count is recorded). Work is spread over worker
processes, one (ingredient, amount) group per task so each worker compiles its kitchen once.
Re-running the same command skips episodes whose file already exists and loads cleanly; a
half-written file never has the final name, so an interrupted run resumes where it stopped.
"""

from __future__ import annotations

import functools
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..atomic import atomic_path, finished_files
from ..control.scripted import SlideSettings
from ..control.tracking import BLIND, TrackingSettings
from ..data.episodes import DatasetError, episode_name, read_episode, write_episode
from ..data.recording import MotionPlanner, record_episode
from ..world import Kitchen, default_catalogue, world_preset
from ..world.kinematics import IKError
from ..world.kitchen import WorldUnstableError
from .pool import Backend, run_groups


@dataclass(frozen=True)
class CollectSettings:
    world_preset: str = "quick"
    repetitions: int = 4
    max_attempts: int = 5
    base_seed: int = 0
    ingredients: tuple[str, ...] = ()  # empty: the catalogue's trained ingredients
    amounts: tuple[float, ...] = ()  # empty: each ingredient's own amounts
    # Recovery demonstrations (DART): every command the demonstrator sends is perturbed by a smooth
    # joint error of this size (rad; 0: none), and it corrects what it sees of it with ``tracking``.
    joint_error: float = 0.0
    tracking: TrackingSettings = BLIND
    # Demonstrations in the states a learned policy visits (DAgger; `toolsense.control.policy_states`):
    # the model folder of the policy that co-drives ("": none) and the share of its command in
    # what is sent.
    policy: str = ""
    policy_share: float = 0.5
    # How the demonstrator's turner slides under a block (its direction's range and costs).
    slide: SlideSettings = SlideSettings()
    # Plans the demonstrator may rehearse (simulated ahead under the judge) before it acts on the
    # first that serves (`Demonstrator.plan`); 1: it acts on its first plan, as the paper's data.
    rehearsals: int = 1
    # Newtons the demonstrator grips harder than its rule (`Demonstrator`'s ``grip_margin``; the weak
    # grip stays weak); 0: the rule's grip, as the paper-preset data so far were recorded.
    grip_margin: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.joint_error) and 0.0 <= self.joint_error <= 0.1):
            raise ValueError(f"joint_error: must be within [0, 0.1] rad, got {self.joint_error!r}")
        if not (isinstance(self.rehearsals, int) and 1 <= self.rehearsals <= 64):
            raise ValueError(f"rehearsals: must be a whole number within [1, 64], got {self.rehearsals!r}")
        if not (np.isfinite(self.grip_margin) and 0.0 <= self.grip_margin <= 40.0):
            raise ValueError(f"grip_margin: must be within [0, 40] N, got {self.grip_margin!r}")
        if self.policy:
            from ..control.policy_states import check_policy_share  # torch: only where a policy drives

            check_policy_share(self.policy_share)
        if self.policy and self.rehearsals > 1:
            raise ValueError("rehearsals: the states a policy visits are recorded as the policy reaches them, "
                             "not rehearsed; choose one")
        if self.policy and self.grip_margin > 0:
            raise ValueError("grip_margin: the states a policy visits are recorded with the demonstrator's own "
                             "grip; choose one")
        if self.policy and (self.joint_error > 0 or self.tracking.active):
            raise ValueError("policy: the states a policy visits and a perturbed demonstrator are two variants "
                             "of the collection; choose one")

COLLECT_PRESETS = {
    "tiny": CollectSettings(world_preset="tiny", repetitions=1, ingredients=("rice", "bread"), amounts=()),
    # four real demonstrations in the smallest world where they can succeed (interruption tests)
    "smoke": CollectSettings(world_preset="smoke", repetitions=2, max_attempts=6, ingredients=("bread", "tofu"), amounts=(1.0,)),
    # the demonstrator fails some trials, so full-size collections retry longer (measured: one
    # 600 ml dog-food episode needed 16 trials)
    "quick": CollectSettings(world_preset="quick", max_attempts=30),
    "paper": CollectSettings(world_preset="paper", max_attempts=30),
}


@dataclass(frozen=True)
class EpisodeSpec:
    ingredient: str
    amount: float
    repetition: int
    group: int  # index of the (ingredient, amount) pair, for seeding

    @property
    def name(self) -> str:
        return episode_name(self.ingredient, self.amount, self.repetition)


def trial_seed(base_seed: int, spec: EpisodeSpec, attempt: int) -> int:
    """A seed per (pair, repetition, attempt), independent of worker order."""
    sequence = np.random.SeedSequence([base_seed, spec.group, spec.repetition, attempt])
    return int(sequence.generate_state(1)[0] & 0x7FFFFFFF)


def plan_specs(settings: CollectSettings, ingredients_file: str | None = None) -> list[EpisodeSpec]:
    catalogue = default_catalogue(ingredients_file)
    names = settings.ingredients or tuple(ing.name for ing in catalogue.trained())
    specs = []
    group = 0
    for name in names:
        ingredient = catalogue[name]
        for amount in settings.amounts or ingredient.amounts:
            for repetition in range(settings.repetitions):
                specs.append(EpisodeSpec(name, float(amount), repetition, group))
            group += 1
    return specs


def default_planner_factory(kitchen: Kitchen, rng: np.random.Generator, joint_error: float = 0.0,
                            tracking: TrackingSettings = BLIND, slide: SlideSettings = SlideSettings(),
                            rehearsals: int = 1, grip_margin: float = 0.0) -> MotionPlanner:
    from ..control.demonstrator import demonstrator_planner

    return demonstrator_planner(rng, joint_error=joint_error, tracking=tracking, slide=slide, rehearsals=rehearsals,
                                grip_margin=grip_margin)


PlannerFactory = Callable[[Kitchen, np.random.Generator], MotionPlanner]


class PolicyStatesFactory:
    """Makes each trial's `PolicyStatesPlanner`; the policy is loaded once per worker group (the
    factory travels to the worker unloaded)."""

    def __init__(self, model: str, policy_share: float) -> None:
        self.model = model
        self.policy_share = policy_share
        self._loop: Any = None

    def __getstate__(self) -> dict[str, Any]:
        return {"model": self.model, "policy_share": self.policy_share, "_loop": None}

    def __call__(self, kitchen: Kitchen, rng: np.random.Generator) -> MotionPlanner:
        import torch

        from ..control.closed_loop import ClosedLoop
        from ..control.policy_states import PolicyStatesPlanner
        from ..model import load_model

        if self._loop is None:
            torch.set_num_threads(1)  # as a study's workers run the policy
            self._loop = ClosedLoop(load_model(self.model))
        # seed 0 for the search's own draws: only its random modes use them, and the studies' fast search does not
        return PolicyStatesPlanner(self._loop, rng, 0, self.policy_share, self.model)


def _collect_group(specs: list[EpisodeSpec], settings: CollectSettings, out: str, ingredients_file: str | None,
                   planner_factory: PlannerFactory) -> list[dict[str, Any]]:
    """Worker: record the episodes of one (ingredient, amount) pair, retrying failures."""
    catalogue = default_catalogue(ingredients_file)
    config = world_preset(settings.world_preset)
    kitchen = Kitchen(catalogue[specs[0].ingredient], specs[0].amount, config)
    results = []
    for spec in specs:
        failures: list[str] = []
        invalid = 0
        for attempt in range(settings.max_attempts):
            seed = trial_seed(settings.base_seed, spec, attempt)
            rng = np.random.default_rng(seed)
            try:
                episode, record = record_episode(kitchen, seed, planner_factory(kitchen, rng),
                                                 repetition=spec.repetition, preset=settings.world_preset)
            except WorldUnstableError as error:  # invalid, not a demonstration that failed: counted apart
                failures.append(f"seed {seed}: unstable: {error}")
                invalid += 1
                continue
            except IKError as error:  # the planner found no reachable motion for this trial's state
                failures.append(f"seed {seed}: no plan: {error}")
                continue
            if record.success:
                episode.meta.attempts = attempt + 1
                episode.meta.demonstrator["failed_attempts"] = failures
                write_episode(Path(out) / f"{spec.name}.h5", episode)
                results.append({"name": spec.name, "seed": seed, "attempts": attempt + 1, "kept": True,
                                "invalid": invalid, "failures": failures, "stages": record.to_dict()})
                break
            failures.append(f"seed {seed}: {record.failure}")
        else:
            results.append({"name": spec.name, "seed": None, "attempts": settings.max_attempts, "kept": False,
                            "invalid": invalid, "failures": failures})
    kitchen.close()
    return results


def _is_complete(path: Path) -> bool:
    if not path.exists():
        return False
    try:
        read_episode(path, images=False)
    except DatasetError:
        return False
    return True


@dataclass
class CollectReport:
    kept: int = 0
    skipped: int = 0
    failed: list[str] = field(default_factory=list)
    retries: int = 0
    invalid: int = 0  # trials whose physics went unstable (retried like failures, counted apart)
    episodes: list[dict[str, Any]] = field(default_factory=list)


def collect(out: str | Path, settings: CollectSettings, *, workers: int = 2, ingredients_file: str | None = None,
            planner_factory: PlannerFactory | None = None,
            progress: Callable[[str], None] | None = None, backend: Backend = Backend()) -> CollectReport:
    """Record every planned episode into ``out`` (resumable); returns what was kept and retried.

    ``backend``: local processes (``workers``) or a Ray cluster (``toolsense.experiments.pool``).

    ``planner_factory`` (default: the scripted demonstrator, perturbed as ``settings`` say) makes
    each trial's ``MotionPlanner`` from the kitchen and the trial's generator.
    """
    if planner_factory is None and settings.policy:
        planner_factory = PolicyStatesFactory(settings.policy, settings.policy_share)
    elif planner_factory is None:
        planner_factory = functools.partial(default_planner_factory, joint_error=settings.joint_error,
                                            tracking=settings.tracking, slide=settings.slide,
                                            rehearsals=settings.rehearsals, grip_margin=settings.grip_margin)
    elif (settings.joint_error > 0 or settings.tracking.active or settings.policy or settings.rehearsals > 1
          or settings.grip_margin > 0):
        raise ValueError("joint_error, tracking, policy, rehearsals and grip_margin make the collection's own "
                         "planners; a planner factory of one's own perturbs, rehearses and grips its own motions")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _check_resumable(out, settings)
    specs = plan_specs(settings, ingredients_file)
    report = CollectReport()
    todo: dict[int, list[EpisodeSpec]] = {}
    for spec in specs:
        if _is_complete(out / f"{spec.name}.h5"):
            report.skipped += 1
        else:
            todo.setdefault(spec.group, []).append(spec)
    groups = list(todo.values())
    arguments = [(group, settings, str(out), ingredients_file, planner_factory) for group in groups]
    for results in run_groups(_collect_group, arguments, workers=workers, backend=backend):
        for result in results:
            report.episodes.append(result)
            report.retries += result["attempts"] - 1 if result["kept"] else result["attempts"]
            report.invalid += result["invalid"]
            if result["kept"]:
                report.kept += 1
            else:
                report.failed.append(result["name"])
            if progress is not None:
                progress(result["name"])
    _write_manifest(out, settings, specs, report)
    return report


# What makes an episode the one a folder means: a resumed or extended collection must match them
# (repetitions, attempts, ingredients and amounts may grow; the worlds and the perturbation may not).
_RESUME_FIELDS = ("world_preset", "base_seed", "joint_error", "tracking", "policy", "policy_share", "slide",
                  "rehearsals", "grip_margin")


def _check_resumable(out: Path, settings: CollectSettings) -> None:
    """Refuse to add episodes to a folder collected with other worlds, seeds or perturbation."""
    manifest_path = out / "collect.json"
    if not manifest_path.exists():
        return
    try:
        recorded = json.loads(manifest_path.read_text()).get("settings", {})
    except (OSError, ValueError, AttributeError):
        return  # an unreadable manifest is rewritten at the end; the episodes themselves are validated
    wanted = asdict(settings)
    for name in _RESUME_FIELDS:
        if name in recorded and json.loads(json.dumps(wanted[name])) != recorded[name]:
            raise DatasetError(f"{manifest_path}: field 'settings.{name}': this folder was collected with "
                               f"{recorded[name]!r}, not {wanted[name]!r}; collect into another folder")


def _write_manifest(out: Path, settings: CollectSettings, specs: list[EpisodeSpec], report: CollectReport) -> None:
    previous: dict[str, Any] = {}
    manifest_path = out / "collect.json"
    if manifest_path.exists():
        try:
            previous = {e["name"]: e for e in json.loads(manifest_path.read_text()).get("episodes", [])}
        except (ValueError, KeyError, TypeError):
            previous = {}
    for result in report.episodes:
        previous[result["name"]] = result
    manifest = {
        "settings": asdict(settings),
        "planned": [spec.name for spec in specs],
        "complete": [p.stem for p in finished_files(out, "*.h5")],
        "episodes": [previous[name] for name in sorted(previous)],
    }
    with atomic_path(manifest_path) as tmp:
        tmp.write_text(json.dumps(manifest, indent=2))
