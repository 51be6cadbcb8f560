"""The trial viewer: one closed-loop trial as one picture, to see why it served or failed.

A study counts outcomes; this figure shows one trial at a glance: the camera frames at the stage
changes (the start, the end of stirring, the first tool grasped, the tool leaving the pot with its
load, the first of the ingredient in the bowl, a drop, the end), the sensor traces over both parts
with those moments marked, the latent search's loss curve, and the judge's verdict. It needs only
the trial's record (a study's JSON document or ``TrialRecord.to_dict()``) and the arrays the trial
kept (``ClosedLoop.run(..., keep_arrays=True)``; for the demonstrator, `ObservationKeeper`).
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..atomic import atomic_path
from ..data.media import SENSOR_PANELS

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..world.kitchen import Kitchen, Observation

FRAMES_TITLE = "camera"  # prefix of every frame axis' title
TRACES_TITLE = "sensor traces, stages marked"
LOSS_TITLE = "latent search loss (Eq. 8)"
VERDICT_TITLE = "verdict"


@dataclass(frozen=True)
class StageMark:
    """A moment of the trial worth a frame: what happened, and its index among the trial's steps
    (stirring then motion, as the kept frames and traces are laid out)."""

    label: str
    frame: int


def _amount(value: float) -> str:
    """An amount as read: ml to one decimal (a particle is several ml), blocks whole."""
    return f"{round(float(value), 1):g}"


def stage_marks(record: dict[str, Any], frames: int, stir_steps: int,
                bowl: np.ndarray | None = None) -> list[StageMark]:
    """The moments of the trial from the judge's ``stage_steps`` (motion steps, counted from 1),
    the stirring/motion boundary and, where kept, the amount in the bowl; in time order, those of
    one step merged."""
    stages = record.get("stages") or {}
    steps = stages.get("stage_steps") or {}
    unit = stages.get("unit", record.get("unit", ""))
    marks = [StageMark("start", 0), StageMark("stirring ends", stir_steps - 1)]

    def at_motion_step(label: str, step: int | None) -> None:
        if step is not None:
            marks.append(StageMark(label, stir_steps + int(step) - 1))

    at_motion_step(f"grasped the {record.get('first_tool') or stages.get('first_tool')}", steps.get("grasped"))
    at_motion_step(f"left the pot with {_amount(stages.get('picked_amount', 0.0))} {unit}", steps.get("left_pot"))
    at_motion_step("dropped the tool", steps.get("dropped"))
    if bowl is not None and len(bowl):
        filled = np.flatnonzero(np.asarray(bowl) > 0)
        if len(filled):
            at_motion_step("first in the bowl", int(filled[0]) + 1)
    marks.append(StageMark("end", frames - 1))
    merged: dict[int, list[str]] = {}
    for mark in sorted(marks, key=lambda m: m.frame):
        if 0 <= mark.frame < frames:
            merged.setdefault(mark.frame, []).append(mark.label)
    return [StageMark(" / ".join(labels), frame) for frame, labels in merged.items()]


def verdict_lines(record: dict[str, Any], width: int = 46) -> list[str]:
    """The judge's verdict as short lines: served or why not, the tools, the amounts, the search."""
    stages = record.get("stages") or {}
    unit = stages.get("unit", record.get("unit", ""))
    lines = ["SERVED" if stages.get("success") else "NOT SERVED"]
    if stages.get("failure"):
        lines += textwrap.wrap(f"why: {stages['failure']}", width, subsequent_indent="  ")
    first, right = record.get("first_tool") or stages.get("first_tool"), stages.get("right_tool")
    lines += [f"right tool: {right}", f"first tool: {first or 'none'}"
              + (" (right)" if first and first == right else " (wrong)" if first else "")]
    lines += [f"picked up: {_amount(stages.get('picked_amount', 0.0))} {unit} ({stages.get('pot_exits', 0)} pot exits)",
              f"in the bowl: {_amount(stages.get('bowl_amount', 0.0))} {unit}",
              f"spilled: {_amount(stages.get('spilled_amount', 0.0))} {unit}",
              f"held at the end: {stages.get('held_at_end') or 'nothing'}"]
    passed = [name.replace("_", " ") for name in ("tool_selection", "tool_grasping", "picking_up", "pouring")
              if stages.get(name)]
    lines += textwrap.wrap(f"stages passed: {', '.join(passed) or 'none'}", width, subsequent_indent="  ")
    if record.get("search_mode") is not None:
        lines += [f"search: {record['search_mode']}, loss {record.get('search_loss', float('nan')):.4g},",
                  f"  {record.get('search_iterations', 0)} iterations"]
        nearest = record.get("nearest_training") or {}
        if nearest:
            lines += textwrap.wrap(f"nearest training: {nearest.get('name')}", width, subsequent_indent="  ")
        drawn = record.get("drawn_training")
        if drawn:
            lines += textwrap.wrap(f"drawn training: {drawn.get('name')}", width, subsequent_indent="  ")
    if record.get("mean_grip") is not None:
        lines.append(f"mean grip: {record['mean_grip']:.1f} N")
    if record.get("work_tilt_deg") is not None:
        lines.append(f"working tilt: {record['work_tilt_deg']:g} deg")
    choices = record.get("choices")
    if choices:
        lines.append(f"plan: {choices.get('tool')}, grip {choices.get('grip', 0.0):g} N")
    return lines


def _headline(record: dict[str, Any]) -> str:
    seed = record.get("seed", record.get("requested_seed"))
    asked = record.get("requested_seed")
    condition = f"{record['condition']}: " if record.get("condition") else ""
    outcome = "served" if (record.get("stages") or {}).get("success") else "not served"
    return (f"{condition}{record.get('ingredient')} {record.get('amount', 0.0):g} {record.get('unit', '')}, "
            f"seed {seed}" + (f" (asked {asked})" if asked is not None and asked != seed else "") + f": {outcome}")


def draw_trial(record: dict[str, Any], arrays: dict[str, np.ndarray], stir_steps: int, control_hz: float) -> Figure:
    """The trial's figure (not saved): frames at the stage changes, the traces with the stages as
    labelled lines, the search's loss on a log scale, the verdict. Made without pyplot, so a
    worker drawing many keeps no figures open."""
    from matplotlib.figure import Figure

    images = np.asarray(arrays["image"]) if "image" in arrays else np.zeros((0, 1, 1, 3), np.uint8)
    steps = max(len(images), *(len(arrays[p.key]) for p in SENSOR_PANELS if p.key in arrays), 1)
    bowl = np.asarray(arrays["bowl"], dtype=float) if "bowl" in arrays else None
    marks = stage_marks(record, steps, stir_steps, bowl)
    colours = [f"C{i % 10}" for i in range(len(marks))]
    panels = [(panel, np.asarray(arrays[panel.key], dtype=float).reshape(len(arrays[panel.key]), -1)[:, panel.columns])
              for panel in SENSOR_PANELS if panel.key in arrays and len(arrays[panel.key])]
    heights = [panel.height for panel, _ in panels] + ([1] if bowl is not None else [])

    figure = Figure(figsize=(16, 12), dpi=100, layout="constrained")
    figure.suptitle(_headline(record), fontsize=13)
    outer = figure.add_gridspec(2, 1, height_ratios=[1, 3.4])
    strip = outer[0].subgridspec(1, len(marks))
    for index, (mark, colour) in enumerate(zip(marks, colours)):
        axis = figure.add_subplot(strip[0, index])
        if mark.frame < len(images):
            axis.imshow(images[mark.frame])
            if not images[mark.frame].any():
                axis.text(0.5, 0.5, "not rendered", transform=axis.transAxes, ha="center", va="center",
                          color="w", fontsize=8)
        axis.set_xticks([])
        axis.set_yticks([])
        for spine in axis.spines.values():
            spine.set_color(colour)
            spine.set_linewidth(2.5)
        axis.set_title(f"{FRAMES_TITLE} {index + 1}: {mark.label}\n{mark.frame / control_hz:.1f} s",
                       fontsize=8, color=colour)

    lower = outer[1].subgridspec(1, 2, width_ratios=[3, 1.1])
    if heights:
        column = lower[0, 0].subgridspec(len(heights), 1, height_ratios=heights)
        trace_axes = [figure.add_subplot(column[0, 0])]
        trace_axes += [figure.add_subplot(column[i, 0], sharex=trace_axes[0]) for i in range(1, len(heights))]
        duration = (steps - 1) / control_hz
        for axis, (panel, values) in zip(trace_axes, panels):
            times = np.arange(len(values)) / control_hz
            names = list(panel.names) if len(panel.names) == values.shape[1] else []
            for c in range(values.shape[1]):
                axis.plot(times, values[:, c], linewidth=0.8, label=names[c] if names else None)
            axis.set_ylabel(panel.label, fontsize=8)
            if names:
                axis.legend(loc="upper left", fontsize=6, ncol=min(len(names), 4), framealpha=0.6)
        if bowl is not None:
            axis = trace_axes[-1]
            axis.step((stir_steps + np.arange(len(bowl))) / control_hz, bowl, where="post", color="k", linewidth=1.0)
            axis.set_ylabel(f"in the bowl\n({(record.get('stages') or {}).get('unit', record.get('unit', ''))})",
                            fontsize=8)
        for axis in trace_axes:
            axis.axvline(stir_steps / control_hz, color="0.4", linestyle="--", linewidth=0.8)
            for mark, colour in zip(marks, colours):
                axis.axvline(mark.frame / control_hz, color=colour, linewidth=1.0, alpha=0.8)
            axis.set_xlim(0, max(duration, 1e-3))
            axis.tick_params(labelsize=7)
            if axis is not trace_axes[-1]:
                axis.tick_params(labelbottom=False)
        top = trace_axes[0]
        for index, (mark, colour) in enumerate(zip(marks, colours)):
            top.annotate(f"{index + 1}", (mark.frame / control_hz, 1.0), xycoords=("data", "axes fraction"),
                         xytext=(0, 2), textcoords="offset points", ha="center", va="bottom", fontsize=8,
                         color=colour, fontweight="bold")
        top.set_title(f"{TRACES_TITLE} (numbered as the frames above; dashed: stirring | motion)", fontsize=9,
                      pad=14, loc="left")
        trace_axes[-1].set_xlabel("time (s)")

    side = lower[0, 1].subgridspec(2, 1, height_ratios=[1.3, 1])
    verdict = figure.add_subplot(side[0, 0])
    verdict.axis("off")
    verdict.set_title(VERDICT_TITLE, fontsize=10, loc="left")
    verdict.text(0.0, 1.0, "\n".join(verdict_lines(record)), transform=verdict.transAxes, va="top", ha="left",
                 family="monospace", fontsize=8.5,
                 color="darkgreen" if (record.get("stages") or {}).get("success") else "darkred")
    loss_axis = figure.add_subplot(side[1, 0])
    loss_axis.set_title(LOSS_TITLE, fontsize=10, loc="left")
    curve = np.asarray(arrays.get("search_loss", []), dtype=float).ravel()
    curve = curve[np.isfinite(curve)]
    if len(curve):
        loss_axis.semilogy(np.arange(1, len(curve) + 1), np.maximum(curve, 1e-12),
                           marker="." if len(curve) < 3 else None)  # one point: the mean or a drawn latent
        loss_axis.set_xlabel("iteration", fontsize=8)
        loss_axis.grid(alpha=0.3, which="both")
        loss_axis.tick_params(labelsize=7)
    else:
        loss_axis.text(0.5, 0.5, "no latent search\n(the demonstrator knows the ingredient)" if record.get("choices")
                       is not None or record.get("condition") == "demonstrator" else "no latent search kept",
                       transform=loss_axis.transAxes, ha="center", va="center", fontsize=9)
        loss_axis.set_xticks([])
        loss_axis.set_yticks([])
    return figure


def trial_figure(record: dict[str, Any], arrays: dict[str, np.ndarray], path: str | Path, stir_steps: int,
                 control_hz: float) -> Path:
    """Write `draw_trial`'s figure as a PNG, atomically (a study's reader never sees half a file)."""
    figure = draw_trial(record, arrays, stir_steps, control_hz)
    final = Path(path)
    with atomic_path(final) as tmp:
        figure.savefig(tmp, format="png", dpi=100)
    return final


class ObservationKeeper:
    """The arrays ``ClosedLoop.run(keep_arrays=True)`` keeps, gathered from observations handed over
    one by one (``demonstration_trial``'s ``on_step``): the demonstrator's trial keeps none itself.
    After each motion step it also reads the judge's amount in the bowl; reading changes nothing."""

    def __init__(self, kitchen: Kitchen) -> None:
        from ..world.truth import KitchenTruth

        self._truth = KitchenTruth(kitchen)
        self._stir_steps = kitchen.config.stir_steps
        self._observations: list[Observation] = []
        self._bowl: list[float] = []

    def __call__(self, observation: Observation) -> None:
        self._observations.append(observation)
        if len(self._observations) > self._stir_steps:
            self._bowl.append(self._truth.ground_truth().amount("bowl"))

    def arrays(self) -> dict[str, np.ndarray]:
        """Frames and traces over stirring and motion, and the bowl's amount per motion step."""
        if not self._observations:
            return {}
        kept = {key: np.stack([getattr(o, key) for o in self._observations])
                for key in ("image", "joints", "grip", "force", "tactile")}
        return {**kept, "bowl": np.asarray(self._bowl, dtype=float)}


__all__ = ["ObservationKeeper", "StageMark", "draw_trial", "stage_marks", "trial_figure", "verdict_lines"]
