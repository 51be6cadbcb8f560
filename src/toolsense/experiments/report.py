"""The report of a study: success per stage with Wilson intervals, the latent PCA, the paper beside us.

Reads what the steps wrote (``summary.json`` of each ``toolsense evaluate`` folder, ``latent.json``)
and writes ``report.md`` and a stage-success figure (like the paper's Figs. 9-10) next to them.
Every number in the report comes from those files, so the report can be rebuilt at any time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..atomic import atomic_path, read_json
from ..world.judge import STAGES

CONDITION_NAMES = {
    "fast": "active perception (fast search)",
    "fast_from_zero": "active perception (fast search from Cs(0) = 0)",
    "fast_from_random": "active perception (fast search from random points)",
    "paper": "active perception (paper search)",
    "nearest": "active perception (the best-explaining learned code, unrefined)",
    "random": "no active perception (Cs(0) of a training sequence drawn at random)",
    "mean": "no active perception (Cs(0) = mean of the training latents, no demonstrated motion)",
    "demonstrator": "scripted demonstrator (the ceiling)",
}
# The paper's figures (Saito et al., RA-L 2021, Sec. VI), quoted for comparison.
PAPER = {
    "untrained tool selection": "every trial (45 of 45)",
    "trained full success (image+force+tactile)": "71.7 % (43 of 60)",
    "PCA": "PC2 (32.07 %) separates the tool; PC3 (8.57 %) orders grip strength and tilt",
}


def _stage_cells(result: dict[str, Any]) -> list[str]:
    """One condition's cells: successes/valid (rate, Wilson 95 % interval) for each stage and success."""
    cells = []
    for stage in (*STAGES, "success"):
        entry = result["stages"][stage]
        low, high = entry["wilson95"]
        cells.append(f"{entry['successes']}/{result['valid']} ({100 * entry['rate']:.0f} %, {100 * low:.0f}-{100 * high:.0f})")
    return cells


def _stage_rows(first_column: str, rows: list[tuple[str, dict[str, Any]]]) -> list[str]:
    """A table of (label, condition result) rows: trial counts, then each stage's cells."""
    lines = [f"| {first_column} | valid (invalid) | " + " | ".join(s.replace("_", " ") for s in (*STAGES, "success"))
             + " |", "|---|---|" + "---|" * (len(STAGES) + 1)]
    for label, result in rows:
        lines.append(f"| {label} | {result['valid']} ({result['invalid']}) | " + " | ".join(_stage_cells(result)) + " |")
    return lines


def _stage_table(summary: dict[str, Any]) -> list[str]:
    return _stage_rows("condition", [(CONDITION_NAMES.get(condition, condition), result)
                                     for condition, result in summary["conditions"].items()])


def _tolerance_lines(summary: dict[str, Any]) -> list[str]:
    """Per condition: trials re-seeded for unstable physics, and the served trials the judge's
    tolerances decided (a little spilled; one of two blocks served)."""
    lines = []
    for condition, result in summary["conditions"].items():
        if "reseeded" not in result:  # a summary written before these were counted
            continue
        served = result["stages"]["success"]["successes"]
        lines.append(f"- {CONDITION_NAMES.get(condition, condition)}: {result['reseeded']} valid trials re-seeded "
                     f"for unstable physics; of {served} served, {result['served_with_spill']} spilled within the "
                     f"tolerance and {result['two_blocks_served_one']} served one of two blocks.")
    return lines + [""] if lines else []


MOTOR_SPACE_WORDS = {
    "joints": "joint angles", "grip_pose": "grip poses",
    "slide_frame": "grip poses in the turner's slide frame (lined up with the blocks in the pot; its source under `line_up`)"}


def _rests_on(summary: dict[str, Any]) -> list[str]:
    """Per condition: where its Cs(0) came from, the feedback rate it generated with, and its served
    trials against the demonstrator's on the same worlds (when the study ran the demonstrator)."""
    results = {c: r for c, r in summary["conditions"].items() if "rests_on" in r}
    if not results:  # a summary written before these were recorded
        return []
    ceiling = summary["conditions"].get("demonstrator")
    served_by_demo = ceiling["stages"]["success"]["successes"] if ceiling else None
    lines = []
    model = summary.get("model")
    if model:
        noise = (f"input noise {model['mtrnn_input_noise']:g} on {', '.join(model['mtrnn_input_noise_blocks'])}"
                 if model["mtrnn_input_noise"] else "no input noise")
        space = MOTOR_SPACE_WORDS.get(model.get("motor_space", "joints"), model.get("motor_space"))
        lines += [f"The model conditions ran `{model['path']}`: {model['encoder']} image features, "
                  f"{model['modalities']}, {model['motor_source']} motor values as {space}, {noise}, "
                  f"{model['mtrnn_epochs']} MTRNN epochs on {model['training_sequences']} training sequences.", ""]
    lines += ["| condition | Cs(0) from | generation feedback rate | served / the demonstrator's on these worlds |",
              "|---|---|---|---|"]
    for condition, result in results.items():
        rates = ", ".join(f"{rate:g}" for rate in result["rests_on"]["generation_feedback_rates"]) or "-"
        served = result["stages"]["success"]["successes"]
        against = (f"{served} / {served_by_demo} ({served / served_by_demo:.2f})" if served_by_demo
                   else "no demonstrator in this study" if served_by_demo is None else f"{served} / 0")
        lines.append(f"| {CONDITION_NAMES.get(condition, condition)} | {result['rests_on']['slow_context']} | "
                     f"{rates} | {against} |")
    return lines + [""]


def _per_kind(summary: dict[str, Any]) -> list[str]:
    """Right tool first and served per ingredient kind, one row per condition."""
    results = {c: r for c, r in summary["conditions"].items() if r.get("per_kind")}
    kinds = sorted({kind for r in results.values() for kind in r["per_kind"]})
    if not kinds:
        return []
    lines = ["| condition | " + " | ".join(f"{kind}: right tool first / served" for kind in kinds) + " |",
             "|---|" + "---|" * len(kinds)]
    for condition, result in results.items():
        cells = []
        for kind in kinds:
            entry = result["per_kind"].get(kind)
            cells.append(f"{entry['tool_selection']}/{entry['trials']}, {entry['success']}/{entry['trials']}"
                         if entry else "")
        lines.append(f"| {CONDITION_NAMES.get(condition, condition)} | " + " | ".join(cells) + " |")
    return lines + [""]


def _per_ingredient(summary: dict[str, Any], condition: str) -> list[str]:
    result = summary["conditions"].get(condition)
    if not result:
        return []
    entries = result["per_ingredient"]
    recognised = any("nearest_training" in entry for entry in entries.values())
    lines = ["| ingredient | trials | right tool first | served |"
             + (" nearest training latent (trials) |" if recognised else ""),
             "|---|---|---|---|" + ("---|" if recognised else "")]
    for key, entry in entries.items():
        taken_for = sorted(entry.get("nearest_training", {}).items(), key=lambda item: (-item[1], item[0]))
        lines.append(f"| {key} | {entry['trials']} | {entry['tool_selection']} | {entry['success']} |"
                     + (" " + ", ".join(f"{pair} x{count}" for pair, count in taken_for) + " |" if recognised else ""))
    if recognised:
        lines += ["", "Nearest training latent: the training sequence whose learned Cs(0) lies closest to the one "
                  "the search found, by its ingredient and amount; what the robot took the ingredient for."]
    return lines


def _set_label(name: str) -> str:
    """An input set ("image,force") as the report names it ("image+force")."""
    return name.replace(",", "+")


def _ablation_table(summaries: dict[str, dict[str, Any]]) -> list[str]:
    return _stage_rows("inputs (+ motor, grip)", [(_set_label(name), summary["conditions"]["fast"])
                                                  for name, summary in summaries.items()])


def stage_figure(studies: dict[str, dict[str, Any]], path: Path) -> Path:
    """Success at each cumulative stage per study and condition (the paper's Figs. 9-10)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, ax = plt.subplots(figsize=(7.5, 4.2))
    labels = [*STAGES]
    for study, summary in studies.items():
        for condition, result in summary["conditions"].items():
            rates = [100 * result["stages"][stage]["rate"] for stage in labels]
            lows = [100 * result["stages"][stage]["wilson95"][0] for stage in labels]
            highs = [100 * result["stages"][stage]["wilson95"][1] for stage in labels]
            line = ax.plot(range(len(labels)), rates, marker="o", label=f"{study}: {condition} (n={result['valid']})")
            ax.fill_between(range(len(labels)), lows, highs, alpha=0.12, color=line[0].get_color())
    ax.set_xticks(range(len(labels)), [label.replace("_", " ") for label in labels])
    ax.set_ylabel("success rate (%) with Wilson 95 % band")
    ax.set_ylim(-2, 102)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    figure.tight_layout()
    with atomic_path(path) as tmp:
        figure.savefig(tmp, dpi=120)
    plt.close(figure)
    return path


def _relative(path: Path, run_dir: Path) -> Path:
    return path.relative_to(run_dir) if path.is_relative_to(run_dir) else path


def _trial_figures(stems: list[str], studies: dict[str, Path], run_dir: Path) -> dict[str, Path]:
    """The studies' pictures of the shown trials (``toolsense evaluate --figures``; the shown trials
    repeat the studies' ``fast`` trials of the same name), the first study's where several have one."""
    found: dict[str, Path] = {}
    for stem in stems:
        for folder in studies.values():
            if (folder / "fast" / f"{stem}.png").is_file():
                found[stem] = _relative(folder / "fast" / f"{stem}.png", run_dir)
                break
    return found


def _showcase_section(showcase_dir: Path, run_dir: Path, studies: dict[str, Path] | None = None) -> list[str]:
    """The trials looked at closely: Fig. 7 (latent search), Fig. 8 (generated motion), videos, and
    the studies' trial pictures where they were drawn."""
    index = read_json(showcase_dir / "showcase.json")
    if index is None:
        return []
    folder = _relative(showcase_dir, run_dir)
    search = index["search"]
    paper, fast = search["paper"], search["fast"]
    lines = ["", "## Looked at closely", "",
             f"Latent search on the stirring data of {search['trial']} (untrained, seed {search['seed']}), like the "
             f"paper's Fig. 7: `paper` (descent from 0) reached loss {paper['final_loss']:.4g} after "
             f"{paper['iterations']} iterations in {paper['seconds']:.1f} s; `fast` reached {fast['final_loss']:.4g} "
             f"after {fast['iterations']} in {fast['seconds']:.2f} s.", "",
             f"![latent search]({folder}/latent_search.png)", "",
             "Generated motion (the paper's Fig. 8): the commands sent in the motion part, solid for the untrained "
             "ingredient, dotted for the trained one.", "", f"![generated motion]({folder}/trajectories.png)", "",
             "| trial (seed, fast search) | first tool | outcome | record | video |", "|---|---|---|---|---|"]
    figures = _trial_figures(list(index["trials"]), studies or {}, run_dir)
    if figures:
        lines[-2:] = [lines[-2] + " figure |", lines[-1] + "---|"]
    for stem, trial in index["trials"].items():
        video = f"videos/{stem}.mp4"
        outcome = "served" if trial["success"] else trial["failure"]
        lines.append(f"| {stem} | {trial['first_tool'] or 'none'} | {outcome} | [json]({folder}/trials/{stem}.json) | "
                     + (f"[mp4]({folder}/{video})" if video in index["files"] else "") + " |"
                     + ((f" [png]({figures[stem]}) |" if stem in figures else " |") if figures else ""))
    return lines


def _side_by_side(summaries: dict[str, dict[str, Any]]) -> list[str]:
    """Right tool first and served per condition, one column per study: whether the figures hold
    from one set of ingredients to another."""
    conditions = [c for c in next(iter(summaries.values()))["conditions"]
                  if all(c in s["conditions"] for s in summaries.values())]
    lines = ["", "## Side by side", "", "| condition | " + " | ".join(f"{name}: right tool first / served"
                                                               for name in summaries) + " |",
             "|---|" + "---|" * len(summaries)]
    for condition in conditions:
        cells = []
        for summary in summaries.values():
            result = summary["conditions"][condition]
            cells.append(" / ".join(_stage_cells(result)[index] for index in (0, len(STAGES))))
        lines.append(f"| {CONDITION_NAMES.get(condition, condition)} | " + " | ".join(cells) + " |")
    return lines


def write_report(run_dir: Path, studies: dict[str, Path], latent_dir: Path | None = None,
                 header: list[str] | None = None, ablation: dict[str, Path] | None = None,
                 showcase_dir: Path | None = None, side_by_side: bool = False) -> Path:
    """``report.md`` in ``run_dir`` from the studies' summaries (name -> folder), the latent analysis,
    the modality ablation's studies (input set -> folder) and the trials looked at closely;
    ``side_by_side`` adds a table of the studies' headline figures next to each other."""
    summaries = {name: s for name, folder in studies.items() if (s := read_json(folder / "summary.json")) is not None}
    ablated = {name: s for name, folder in (ablation or {}).items()
               if (s := read_json(folder / "summary.json")) is not None}
    lines = ["# toolsense report", ""] + (header or [])
    if side_by_side and len(summaries) > 1:
        lines += _side_by_side(summaries)
    if summaries:
        stage_figure(summaries, run_dir / "stages.png")
    for name, summary in summaries.items():
        folder = studies[name]
        lines += ["", f"## {name}", "",
                  f"Per-trial records: `{_relative(folder, run_dir)}/<condition>/*.json`; "
                  "stages are cumulative; cells: successes/valid trials (rate, Wilson 95 % interval).", ""]
        lines += _stage_table(summary)
        seeds = sorted({seed for result in summary["conditions"].values() for seed in result["seeds"]})
        lines += ["", f"Seeds: {', '.join(str(s) for s in seeds)}.", ""]
        lines += _rests_on(summary)
        lines += _tolerance_lines(summary)
        lines += _per_kind(summary)
        lines += _per_ingredient(summary, next(iter(summary["conditions"])))
    if summaries:
        lines += ["", "![stage success](stages.png)"]
    if ablated:
        lines += ["", "## Modality ablation (trained ingredients, active perception)", ""] + _ablation_table(ablated)
        # the paper's Fig. 10: each input set's success at each stage
        stage_figure({_set_label(name): {"conditions": {"fast": summary["conditions"]["fast"]}}
                      for name, summary in ablated.items()}, run_dir / "ablation_stages.png")
        lines += ["", "![stage success per input set](ablation_stages.png)"]
    if showcase_dir is not None:
        lines += _showcase_section(showcase_dir, run_dir, studies)
    latent = read_json(latent_dir / "latent.json") if latent_dir is not None else None
    if latent is not None:
        rates = ", ".join(f"PC{i + 1} {100 * v:.1f} %" for i, v in enumerate(latent["contribution"]))
        seps = ", ".join(f"PC{i + 1} {v:.2f}" for i, v in enumerate(latent["tool_separability"]))
        lines += ["", "## Latent space (Cs(0) PCA)", "", f"Contribution: {rates}.",
                  f"Tool separability (best single threshold on one component): {seps}; the tool lies on "
                  f"PC{latent['tool_component']}.", "",
                  f"![Cs(0) PCA]({_relative(latent_dir / 'latent_pca.png', run_dir)})"]
    lines += ["", "## Beside the paper", "", "| measure | paper | here |", "|---|---|---|"]
    untrained = summaries.get("untrained ingredients", {}).get("conditions", {}).get("fast")
    if untrained:
        entry = untrained["stages"]["tool_selection"]
        lines.append(f"| tool selection, untrained ingredients | {PAPER['untrained tool selection']} | "
                     f"{entry['successes']} of {untrained['valid']} |")
    trained = summaries.get("trained ingredients", {}).get("conditions", {}).get("fast")
    if trained:
        entry = trained["stages"]["success"]
        lines.append(f"| full success, trained ingredients, image+force+tactile | "
                     f"{PAPER['trained full success (image+force+tactile)']} | "
                     f"{100 * entry['rate']:.1f} % ({entry['successes']} of {trained['valid']}) |")
    full = ablated.get("image,force,tactile")
    if full is not None:
        best = full["conditions"]["fast"]["stages"]["success"]["rate"]
        others = {name: s["conditions"]["fast"]["stages"]["success"]["rate"] for name, s in ablated.items()
                  if name != "image,force,tactile"}
        doubled = all(best > 2 * rate for rate in others.values()) if others else False
        lines.append("| image+force+tactile against the other input sets | more than double every other | "
                     f"{100 * best:.1f} % against " + ", ".join(f"{n.replace(',', '+')} {100 * r:.1f} %" for n, r in others.items())
                     + f" ({'more' if doubled else 'not more'} than double each) |")
    if latent is not None:
        lines.append(f"| Cs(0) PCA | {PAPER['PCA']} | PC{latent['tool_component']} "
                     f"({100 * latent['contribution'][latent['tool_component'] - 1]:.1f} %) separates the tool, "
                     f"accuracy {latent['tool_separability'][latent['tool_component'] - 1]:.2f} |")
    report = run_dir / "report.md"
    with atomic_path(report) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return report
