"""Videos and figures of recorded episodes: camera view beside the sensor traces."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import atomic_path


@dataclass(frozen=True)
class SensorPanel:
    """One axis of the sensor figure: some columns of one trace, in one unit, named in a legend."""

    key: str  # the trace it draws
    columns: slice  # which of the trace's columns
    label: str  # y axis, with the unit
    short: str  # y axis in the small print beside the camera
    names: tuple[str, ...]  # one per column, for the legend (none: a single trace needs none)
    height: int  # share of the figure's height


# The observation's layout (world.kitchen.Observation): 6 arm joints and the gripper's opening;
# wrist force then torque; the 4 touch points, upper and lower half of each finger pad.
SENSOR_PANELS = (
    SensorPanel("joints", slice(0, 7), "arm joints (rad)\ngripper (m)", "joints (rad, m)",
                tuple(f"joint {i}" for i in range(1, 7)) + ("gripper",), 3),
    SensorPanel("force", slice(0, 3), "wrist force (N)", "force (N)", ("x", "y", "z"), 2),
    SensorPanel("force", slice(3, 6), "wrist torque (N m)", "torque (N m)", ("x", "y", "z"), 2),
    SensorPanel("tactile", slice(0, 4), "touch (N)", "touch (N)",
                ("left upper", "left lower", "right upper", "right lower"), 2),
    SensorPanel("grip", slice(0, 1), "grip (N)", "grip (N)", (), 1),
)


def _panels(traces: dict[str, np.ndarray]) -> list[tuple[SensorPanel, np.ndarray]]:
    """The panels ``traces`` has data for, each with its columns (time along the first axis)."""
    found = []
    for panel in SENSOR_PANELS:
        if panel.key not in traces:
            continue
        values = np.asarray(traces[panel.key], dtype=float)
        values = values.reshape(len(values), -1)[:, panel.columns]
        if values.shape[1]:
            found.append((panel, values))
    return found


def _legend_names(panel: SensorPanel, count: int) -> list[str]:
    """The panel's names for ``count`` columns; numbered ones when the trace has another width."""
    if count == len(panel.names):
        return list(panel.names)
    return [f"{panel.short.split(' (')[0]} {i}" for i in range(1, count + 1)] if count > 1 else []


def _sensor_figure(traces: dict[str, np.ndarray], figsize: tuple[float, float] | None, dpi: float, control_hz: float,
                   phase_boundary: int | None, title: str, compact: bool):
    """One panel per sensor and unit over time, the stirring/motion boundary dashed; (figure, axes, end time).

    ``figsize`` None: a size that follows the panels' heights. ``compact`` is the small-print
    variant drawn beside the camera in episode videos.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    panels = _panels(traces)
    if not panels:
        raise ValueError(f"no sensor traces to plot among {sorted(traces)}")
    heights = [panel.height for panel, _ in panels]
    fig, axes = plt.subplots(len(panels), 1, figsize=figsize or (9, 0.85 * sum(heights)), dpi=dpi, sharex=True,
                             gridspec_kw={"height_ratios": heights}, squeeze=False)
    axes = axes[:, 0]
    duration = (len(panels[0][1]) - 1) / control_hz
    for axis, (panel, values) in zip(axes, panels):
        times = np.arange(len(values)) / control_hz
        names = _legend_names(panel, values.shape[1])
        for column in range(values.shape[1]):
            axis.plot(times, values[:, column], linewidth=0.7 if compact else 0.9,
                      label=names[column] if names else None)
        axis.set_ylabel(panel.short if compact else panel.label, fontsize=6 if compact else 8)
        if names and (not compact or fig.get_figheight() * dpi >= 200):  # beside the axis, not over the traces
            axis.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0) if compact else (1.01, 1.0),
                        fontsize=4 if compact else 7, frameon=False, handlelength=0.8 if compact else 2.0,
                        labelspacing=0.15 if compact else 0.5, borderaxespad=0.1 if compact else 0.5)
        if compact:
            axis.tick_params(labelsize=6)
            if panel.height > 1:
                axis.yaxis.set_major_locator(MaxNLocator(nbins=3))
            elif np.isfinite(values).any():  # a thin panel has room for its extremes only
                low, high = round(float(np.nanmin(values))), round(float(np.nanmax(values)))
                axis.set_yticks(sorted({low, high}))
                pad = 0.2 * (high - low) or 1.0
                axis.set_ylim(low - pad, high + pad)
        axis.set_xlim(0, duration)
        if phase_boundary is not None:
            axis.axvline(phase_boundary / control_hz, color="k", linestyle="--", linewidth=0.6 if compact else 0.8)
    axes[-1].set_xlabel("time (s)", fontsize=7 if compact else None)
    if title:
        axes[0].set_title(title, fontsize=8 if compact else None)
    fig.tight_layout(pad=0.4 if compact else 1.08)
    return fig, axes, duration


def sensor_figure(traces: dict[str, np.ndarray], title: str = "", control_hz: float = 10.0,
                  phase_boundary: int | None = None):
    """The figure ``plot_sensors`` writes, for a caller that wants to show or change it first."""
    fig, _, _ = _sensor_figure(traces, None, 100, control_hz, phase_boundary, title, compact=False)
    return fig


def plot_sensors(traces: dict[str, np.ndarray], path: str | Path, title: str = "", control_hz: float = 10.0,
                 phase_boundary: int | None = None) -> Path:
    """One panel per sensor and unit over time; the boundary between stirring and motion marked."""
    import matplotlib.pyplot as plt

    fig = sensor_figure(traces, title, control_hz, phase_boundary)
    final = Path(path)
    with atomic_path(final) as tmp:
        fig.savefig(tmp, dpi=110, format=final.suffix.lstrip(".") or "png")
    plt.close(fig)
    return final


def write_video(frames: np.ndarray, path: str | Path, fps: float = 10.0, scale: int = 3) -> Path:
    """Write (T, H, W, 3) uint8 frames as mp4 (or gif by suffix), upscaled for viewing."""
    import imageio.v2 as imageio

    frames = np.asarray(frames, dtype=np.uint8)
    if scale > 1:
        frames = frames.repeat(scale, axis=1).repeat(scale, axis=2)
    final = Path(path)
    with atomic_path(final) as tmp:
        if final.suffix.lower() == ".gif":
            imageio.mimsave(tmp, list(frames), format="GIF", duration=1.0 / fps)
        else:
            with imageio.get_writer(tmp, format="FFMPEG", fps=fps, codec="libx264", macro_block_size=1,
                                    pixelformat="yuv420p") as writer:
                for frame in frames:
                    writer.append_data(frame)
    return final


def _traces_canvas(traces: dict[str, np.ndarray], height: int, width: int, control_hz: float,
                   phase_boundary: int | None, title: str) -> tuple[np.ndarray, tuple[float, float]]:
    """The sensor panels rendered once as an RGB array, and the pixel columns of t=0 and t=end."""
    import matplotlib.pyplot as plt

    dpi = 100
    fig, axes, duration = _sensor_figure(traces, (width / dpi, height / dpi), dpi, control_hz, phase_boundary,
                                         title, compact=True)
    fig.canvas.draw()
    canvas = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    left = axes[0].transData.transform((0, 0))[0]
    right = axes[0].transData.transform((duration, 0))[0]
    plt.close(fig)
    return canvas, (left, right)


def write_episode_video(images: np.ndarray, traces: dict[str, np.ndarray], path: str | Path, *,
                        control_hz: float = 10.0, phase_boundary: int | None = None, title: str = "",
                        scale: int = 3) -> Path:
    """Camera view beside the sensor traces, with a cursor marking the current step."""
    images = np.asarray(images, dtype=np.uint8)
    steps, h, w, _ = images.shape
    height = h * scale
    canvas, (left, right) = _traces_canvas(traces, height, int(height * 1.6), control_hz, phase_boundary, title)
    canvas = canvas[:height]
    if canvas.shape[0] < height:
        canvas = np.pad(canvas, ((0, height - canvas.shape[0]), (0, 0), (0, 0)), constant_values=255)
    frames = []
    for t in range(steps):
        camera = images[t].repeat(scale, axis=0).repeat(scale, axis=1)
        panel = canvas.copy()
        column = int(round(left + (right - left) * t / max(steps - 1, 1)))
        panel[:, max(column - 1, 0):column + 1] = (220, 30, 30)
        frames.append(np.concatenate([camera, panel], axis=1))
    frame_array = np.stack(frames)
    if frame_array.shape[2] % 2:
        frame_array = frame_array[:, :, :-1]
    return write_video(frame_array, path, fps=control_hz, scale=1)
