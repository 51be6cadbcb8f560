"""Videos and figures of recorded episodes: camera view beside the sensor traces."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

SENSOR_PANELS = (
    ("joints", "arm joints (rad) / gripper (m)"),
    ("force", "wrist force (N) / torque (N m)"),
    ("tactile", "touch (N)"),
    ("grip", "grip strength (N)"),
)


def _atomic_target(path: Path) -> tuple[Path, Path]:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    return path, Path(tmp)


def plot_sensors(traces: dict[str, np.ndarray], path: str | Path, title: str = "", control_hz: float = 10.0,
                 phase_boundary: int | None = None) -> Path:
    """One panel per modality over time; the boundary between stirring and motion marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(key, label) for key, label in SENSOR_PANELS if key in traces]
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.0 * len(panels)), sharex=True)
    axes = np.atleast_1d(axes)
    for axis, (key, label) in zip(axes, panels):
        values = np.asarray(traces[key])
        time = np.arange(len(values)) / control_hz
        axis.plot(time, values, linewidth=0.9)
        axis.set_ylabel(label, fontsize=8)
        if phase_boundary is not None:
            axis.axvline(phase_boundary / control_hz, color="k", linestyle="--", linewidth=0.8)
    axes[-1].set_xlabel("time (s)")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    final, tmp = _atomic_target(Path(path))
    fig.savefig(tmp, dpi=110, format=final.suffix.lstrip(".") or "png")
    plt.close(fig)
    os.replace(tmp, final)
    return final


def write_video(frames: np.ndarray, path: str | Path, fps: float = 10.0, scale: int = 3) -> Path:
    """Write (T, H, W, 3) uint8 frames as mp4 (or gif by suffix), upscaled for viewing."""
    import imageio.v2 as imageio

    frames = np.asarray(frames, dtype=np.uint8)
    if scale > 1:
        frames = frames.repeat(scale, axis=1).repeat(scale, axis=2)
    final, tmp = _atomic_target(Path(path))
    if final.suffix.lower() == ".gif":
        imageio.mimsave(tmp, list(frames), format="GIF", duration=1.0 / fps)
    else:
        with imageio.get_writer(tmp, format="FFMPEG", fps=fps, codec="libx264", macro_block_size=1,
                                pixelformat="yuv420p") as writer:
            for frame in frames:
                writer.append_data(frame)
    os.replace(tmp, final)
    return final
