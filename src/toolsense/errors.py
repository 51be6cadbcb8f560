"""The project's one error base: what a user can fix, said in one line naming the file and field."""

from __future__ import annotations


class ToolsenseError(Exception):
    """Bad input or a state the user can act on; the command line prints its message and exits 2.

    Each layer's errors derive from it (and from ValueError or RuntimeError, as their callers
    expect), so one handler at the top meets them all and nothing else becomes a one-liner by
    accident: a bug still shows its traceback.
    """
