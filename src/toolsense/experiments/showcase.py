"""A few trials looked at closely: the latent search (Fig. 7), the generated motion (Fig. 8), videos.

The studies count successes; these figures show how the model gets there. For one untrained
ingredient (the paper's: 600 ml of milk) the latent search is run both ways on the same stirring
data — ``paper`` (plain descent from 0) and ``fast`` — and the loss and each of the 10 Cs(0) values
are drawn over the iterations, with the learned Cs(0) of a few training groups marked beside them
(the paper marks rice 600 ml, bread 1 block and sesame 600 ml). Then the commands the network
sent in the motion part — joint angles, gripper opening, grip strength — for that untrained
ingredient are drawn as solid lines beside those for a trained one (dotted; the paper's rice),
in data units (rad, cm, N) rather than the paper's [-0.9, 0.9] so the grip can be read in newtons.
Each shown trial also gets a video (camera beside the sensor traces) and its trial record.

Trials use the studies' seed 0 and active perception (fast), so each repeats a trial of the
studies exactly (determinism) and its record matches the one under ``eval_*/fast/``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..atomic import atomic_path
from ..control.closed_loop import ClosedLoop, TrialRecord, write_trial_video
from ..model import load_model
from ..model.trained import TrainedModel
from ..perception import SearchSettings, search_latent
from ..world import Kitchen, default_catalogue, world_preset
from .evaluate import TrialSpec

Pair = tuple[str, float]  # (ingredient, amount)


@dataclass(frozen=True)
class ShowcaseSettings:
    untrained: Pair = ("milk", 600.0)  # Fig. 7's search and Fig. 8's solid lines
    trained: Pair = ("rice", 600.0)  # Fig. 8's dotted lines
    videos: tuple[Pair, ...] = (("milk", 600.0), ("plain bread", 1.0), ("rice", 600.0))
    references: tuple[Pair, ...] = (("rice", 600.0), ("bread", 1.0), ("sesame", 600.0))  # marked in Fig. 7
    seed: int = 0
    paper_iterations: int = 10_000  # the paper's search length (Sec. VI-A)
    world_preset: str = "quick"


def _stem(pair: Pair, seed: int) -> str:
    """The study's name for this trial, so a shown trial's files match its record under ``eval_*``."""
    return TrialSpec(pair[0], pair[1], seed).stem


def search_figure(model: TrainedModel, record: TrialRecord, settings: ShowcaseSettings, path: Path) -> dict[str, Any]:
    """Fig. 7: Eq. 8 loss and Cs(0) over the iterations of both searches on one trial's stirring data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    observed = record.arrays["perception_io"]
    every = max(1, settings.paper_iterations // 250)
    paper = search_latent(model, observed, SearchSettings(mode="paper", paper_iterations=settings.paper_iterations),
                          record_every=every)
    fast = search_latent(model, observed, SearchSettings(mode="fast"), record_every=1)
    figure, (loss_axis, state_axis) = plt.subplots(1, 2, figsize=(11, 4.2))
    loss_axis.loglog(np.arange(1, len(paper.loss_curve) + 1), paper.loss_curve, label=f"paper: descent from 0 ({paper.seconds:.1f} s)")
    loss_axis.loglog(np.arange(1, len(fast.loss_curve) + 1), fast.loss_curve, label=f"fast: from training Cs(0) ({fast.seconds:.2f} s)")
    loss_axis.set_xlabel("iteration")
    loss_axis.set_ylabel("Eq. 8 loss (image, force, tactile)")
    loss_axis.grid(alpha=0.3, which="both")
    loss_axis.legend(fontsize=8)
    trajectory = np.stack(paper.trajectory)
    steps = np.arange(len(trajectory)) * every + 1
    colours = plt.get_cmap("tab10")(np.arange(trajectory.shape[1]) % 10)
    for index in range(trajectory.shape[1]):
        state_axis.plot(steps, trajectory[:, index], color=colours[index], linewidth=0.9)
    end = steps[-1] * 1.04
    markers = ("o", "s", "^", "D", "v")
    references = {}
    for marker, pair in zip(markers, settings.references):
        codes = [c for c in model.latent_codes if c.ingredient == pair[0] and abs(c.amount - pair[1]) < 1e-9]
        if not codes:
            continue
        mean = np.mean([c.initial_slow_state for c in codes], axis=0)
        references[f"{pair[0]} {pair[1]:g}"] = [round(float(v), 6) for v in mean]
        state_axis.scatter(np.full(len(mean), end), mean, c=colours, marker=marker, s=22, edgecolors="k",
                           linewidths=0.4, label=f"learned Cs(0): {pair[0]} {pair[1]:g} (mean of {len(codes)})")
    state_axis.set_xlabel("iteration (paper search)")
    state_axis.set_ylabel("Cs(0), each of its values")
    state_axis.grid(alpha=0.3)
    if references:
        state_axis.legend(fontsize=7)
    name = f"{record.ingredient} {record.amount:g} {record.unit}"
    figure.suptitle(f"Latent search for {name} (untrained), seed {record.seed}", fontsize=10)
    figure.tight_layout()
    with atomic_path(path) as tmp:
        figure.savefig(tmp, dpi=120, format="png")
    plt.close(figure)
    return {
        "trial": name, "seed": record.seed,
        "paper": {"iterations": paper.iterations, "final_loss": paper.loss, "seconds": round(paper.seconds, 3),
                  "slow_state": [round(float(v), 6) for v in paper.slow_state]},
        "fast": {"iterations": fast.iterations, "final_loss": fast.loss, "seconds": round(fast.seconds, 3),
                 "slow_state": [round(float(v), 6) for v in fast.slow_state]},
        "references": references,
    }


def trajectory_figure(solid: TrialRecord, dotted: TrialRecord, path: Path, control_hz: float) -> Path:
    """Fig. 8: the motion part's commands for two trials, one solid and one dotted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
    colours = plt.get_cmap("tab10")(np.arange(6))
    for record, style in ((solid, "-"), (dotted, ":")):
        command = record.arrays["command"]
        time = np.arange(len(command)) / control_hz
        label = f"{record.ingredient} {record.amount:g} {record.unit} ({record.first_tool or 'no tool'}, " \
                f"{'served' if record.success else 'not served'})"
        for joint in range(6):
            axes[0].plot(time, command[:, joint], style, color=colours[joint], linewidth=1.0,
                         label=label if joint == 0 else None)
        axes[1].plot(time, 100 * command[:, 6], style, color="k", linewidth=1.0, label=label)
        axes[2].plot(time, command[:, 7], style, color="tab:red", linewidth=1.0, label=label)
    axes[0].set_ylabel("arm joints (rad)")
    axes[1].set_ylabel("gripper opening (cm)")
    axes[2].set_ylabel("grip strength (N)")
    axes[2].set_xlabel("time in the motion part (s)")
    for axis in axes:
        axis.grid(alpha=0.3)
    axes[0].legend(fontsize=8, title="solid / dotted", title_fontsize=8)
    figure.suptitle("Generated motion: joint angles, gripper and grip strength sent at 10 Hz", fontsize=10)
    figure.tight_layout()
    with atomic_path(path) as tmp:
        figure.savefig(tmp, dpi=120, format="png")
    plt.close(figure)
    return path


def write_showcase(model_dir: str | Path, out: str | Path, settings: ShowcaseSettings = ShowcaseSettings(),
                   ingredients_file: str | None = None) -> Path:
    """Figures, videos and records of the shown trials under ``out``; ``out/showcase.json`` lists them.

    Skipped when ``showcase.json`` says it was made with the same settings and every file it
    names is there.
    """
    out = Path(out)
    index_path = out / "showcase.json"
    wanted = json.loads(json.dumps(asdict(settings)))  # as it reads back from the file
    try:
        index = json.loads(index_path.read_text())
        if index.get("settings") == wanted and all((out / name).is_file() for name in index["files"]):
            return index_path
    except (OSError, ValueError, KeyError, TypeError):
        pass
    model = load_model(model_dir)
    catalogue = default_catalogue(ingredients_file)
    world = world_preset(settings.world_preset)
    loop = ClosedLoop(model)
    records: dict[Pair, TrialRecord] = {}
    files: list[str] = []
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as in the studies' workers: the same trials, bit for bit
    try:
        for pair in dict.fromkeys((settings.untrained, settings.trained, *settings.videos)):
            kitchen = Kitchen(catalogue[pair[0]], pair[1], world)
            try:
                records[pair] = loop.run(kitchen, settings.seed, keep_arrays=True)
            finally:
                kitchen.close()
        search = search_figure(model, records[settings.untrained], settings, out / "latent_search.png")
    finally:
        torch.set_num_threads(threads)
    for pair, record in records.items():
        stem = _stem(pair, settings.seed)
        with atomic_path(out / "trials" / f"{stem}.json") as tmp:
            tmp.write_text(json.dumps(record.to_dict(), indent=2))
        files.append(f"trials/{stem}.json")
        if pair in settings.videos:
            write_trial_video(record, out / "videos" / f"{stem}.mp4", world.stir_steps, world.control_hz)
            files.append(f"videos/{stem}.mp4")
    trajectory_figure(records[settings.untrained], records[settings.trained], out / "trajectories.png",
                      world.control_hz)
    files += ["latent_search.png", "trajectories.png"]
    index = {"settings": wanted, "files": files, "search": search,
             "trials": {_stem(pair, settings.seed): {"first_tool": r.first_tool, "success": r.success,
                                                     "failure": r.stages["failure"]} for pair, r in records.items()}}
    with atomic_path(index_path) as tmp:
        tmp.write_text(json.dumps(index, indent=2))
    return index_path
