"""Atomic file output: write to a temporary name beside the target, rename when complete.

A reader (or a resumed run) therefore never sees a half-written file under the final name, and an
earlier complete file is only replaced by a complete new one.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


def read_json(path: str | Path) -> Any:
    """The JSON in ``path``, or None if it is absent or unreadable (a reader of what may not have
    been written yet, or was written by an older version, decides what None means)."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def finished_files(folder: str | Path, pattern: str) -> list[Path]:
    """Files in ``folder`` matching ``pattern``, sorted, without `atomic_path`'s hidden temporary
    files (a writer killed mid-write leaves one; pathlib's glob matches hidden names too)."""
    return sorted(p for p in Path(folder).glob(pattern) if not p.name.startswith("."))


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; on success rename it onto ``path``."""
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    # keep the real extension last: some writers (ffmpeg) pick their format from it
    fd, tmp = tempfile.mkstemp(prefix=f".{final.stem}.", suffix=f".part{final.suffix}", dir=final.parent)
    os.close(fd)
    temporary = Path(tmp)
    try:
        yield temporary
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)  # mkstemp makes it owner-only; give it a normal file's mode
        os.replace(temporary, final)
    finally:
        temporary.unlink(missing_ok=True)


@contextmanager
def atomic_folder(path: str | Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; on success it takes the place of ``path`` whole.

    A folder of several files (a LeRobot export) is then never seen half-written under its final
    name: an earlier one stays until the new one is complete, and is removed after the swap.
    """
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    temporary = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".part", dir=final.parent))
    try:
        yield temporary
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o777 & ~umask)  # mkdtemp makes it owner-only; give it a normal folder's mode
        if final.exists() or final.is_symlink():
            retired = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".old", dir=final.parent))
            os.replace(final, retired / final.name)
            os.replace(temporary, final)
            shutil.rmtree(retired, ignore_errors=True)
        else:
            os.replace(temporary, final)
    finally:
        if temporary.exists():
            shutil.rmtree(temporary, ignore_errors=True)
