"""Atomic file output: write to a temporary name beside the target, rename when complete.

A reader (or a resumed run) therefore never sees a half-written file under the final name, and an
earlier complete file is only replaced by a complete new one.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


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
