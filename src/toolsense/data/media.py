"""Videos and figures of recorded episodes: camera view beside the sensor traces."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..atomic import atomic_path

SENSOR_PANELS = (
    ("joints", "arm joints (rad) / gripper (m)"),
    ("force", "wrist force (N) / torque (N m)"),
    ("tactile", "touch (N)"),
    ("grip", "grip strength (N)"),
)


def _sensor_figure(traces: dict[str, np.ndarray], figsize: tuple[float, float], dpi: float, control_hz: float,
                   phase_boundary: int | None, title: str, compact: bool):
    """One panel per modality over time, the stirring/motion boundary dashed; (figure, axes, end time).

    ``compact`` is the small-print variant drawn beside the camera in episode videos.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(key, label) for key, label in SENSOR_PANELS if key in traces]
    fig, axes = plt.subplots(len(panels), 1, figsize=figsize, dpi=dpi, sharex=True)
    axes = np.atleast_1d(axes)
    duration = (len(next(iter(traces.values()))) - 1) / control_hz
    small = 1 if compact else 0
    for axis, (key, label) in zip(axes, panels):
        values = np.asarray(traces[key])
        axis.plot(np.arange(len(values)) / control_hz, values, linewidth=0.7 if compact else 0.9)
        axis.set_ylabel(label.split(" (")[0] if compact else label, fontsize=8 - small)
        if compact:
            axis.tick_params(labelsize=6)
            axis.set_xlim(0, duration)
        if phase_boundary is not None:
            axis.axvline(phase_boundary / control_hz, color="k", linestyle="--", linewidth=0.6 if compact else 0.8)
    axes[-1].set_xlabel("time (s)", fontsize=7 if compact else None)
    if title:
        axes[0].set_title(title, fontsize=8 if compact else None)
    fig.tight_layout(pad=0.4 if compact else 1.08)
    return fig, axes, duration


def plot_sensors(traces: dict[str, np.ndarray], path: str | Path, title: str = "", control_hz: float = 10.0,
                 phase_boundary: int | None = None) -> Path:
    """One panel per modality over time; the boundary between stirring and motion marked."""
    import matplotlib.pyplot as plt

    panels = sum(key in traces for key, _ in SENSOR_PANELS)
    fig, _, _ = _sensor_figure(traces, (8, 2.0 * panels), 100, control_hz, phase_boundary, title, compact=False)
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
