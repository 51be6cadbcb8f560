"""Where the trials of a study or the episodes of a collection run: local processes, or a Ray cluster.

Both are embarrassingly parallel over groups of trials (one world, and one model, built per
group), so a backend only has to run ``function(*arguments)`` for every group and hand back the
results as they finish. Every group writes its own records under the study's folder, so what a
group computes does not depend on where it ran: the records are byte-identical whichever backend
ran them (tested). On a cluster that folder must be on a file system every node sees.

``local``: a pool of spawned processes (not forked: each opens its own OpenGL context for the
camera). ``ray``: ``ray.init(address=...)``, one task of one CPU per group; the ``ray`` extra
(``pip install "toolsense[ray]"``) installs it.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

from ..errors import ToolsenseError

BACKENDS = ("local", "ray")


class BackendError(ToolsenseError, ValueError):
    """A backend that is unknown, not installed, or cannot be reached."""


@dataclass(frozen=True)
class Backend:
    """How groups are run: ``local`` processes (``workers`` of them) or a Ray cluster at ``address``
    (None: a Ray instance started on this machine for the run; ``"auto"``: the cluster this
    machine belongs to; ``"ray://host:10001"``: a remote one)."""

    kind: str = "local"
    address: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in BACKENDS:
            raise BackendError(f"backend: field 'kind': must be one of {', '.join(BACKENDS)}, got {self.kind!r}")
        if self.kind == "local" and self.address is not None:
            raise BackendError("backend: field 'address': only the ray backend connects to an address")


def run_groups(function: Callable[..., Any], arguments: Sequence[tuple[Any, ...]], *, workers: int,
               backend: Backend = Backend()) -> Iterator[Any]:
    """``function(*a)`` for every ``a`` in ``arguments``, yielded as each finishes (in any order)."""
    if not arguments:
        return
    if backend.kind == "ray":
        yield from _ray_groups(function, arguments, backend.address)
        return
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=max(1, min(workers, len(arguments))), mp_context=context) as pool:
        futures = [pool.submit(function, *group) for group in arguments]
        for future in as_completed(futures):
            yield future.result()


def _ray_groups(function: Callable[..., Any], arguments: Sequence[tuple[Any, ...]],
                address: str | None) -> Iterator[Any]:
    try:
        import ray
    except ImportError:
        raise BackendError('backend ray: Ray is not installed; pip install "toolsense[ray]"') from None
    if not ray.is_initialized():
        try:
            ray.init(address=address, log_to_driver=False, include_dashboard=False)
        except (ConnectionError, RuntimeError, ValueError) as error:
            raise BackendError(f"backend ray: cannot reach {address or 'a local instance'}: "
                               f"{str(error).splitlines()[0] if str(error) else type(error).__name__}") from None
    remote = ray.remote(num_cpus=1, max_retries=0)(function)
    pending = [remote.remote(*group) for group in arguments]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        yield ray.get(done[0])


__all__ = ["BACKENDS", "Backend", "BackendError", "run_groups"]
