"""Shared checks for the bad-input tests.

A refusal is the project's own error (a ``ValueError`` subclass), one short line that names the
file (or the setting) it is about; anything else escaping a loader fails the test. Every
property test here runs derandomized, so CI sees the same cases on every run.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

T = TypeVar("T")

MAX_MESSAGE = 400
"""Characters a refusal may use beyond the file's path: a sentence, not a dump of the file."""

FUZZ = settings(derandomize=True, deadline=None, database=None, print_blob=False,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
"""Base settings of every property test here; each sets its own ``max_examples`` on top."""


def check_refusal(error: BaseException, kind: type[ValueError], *names: object) -> str:
    """``error`` is a one-line ``kind`` whose message contains every one of ``names``."""
    assert type(error) is kind, f"{type(error).__name__} instead of {kind.__name__}: {error}"
    message = str(error)
    assert message.strip(), "empty message"
    assert "\n" not in message and "\r" not in message, f"multi-line message: {message!r}"
    longest = max((len(str(name)) for name in names), default=0)
    assert len(message) <= MAX_MESSAGE + longest, f"{len(message)} characters: {message[:300]}..."
    for name in names:
        assert str(name) in message, f"{name} not named in: {message}"
    return message


def refused(kind: type[ValueError], call: Callable[[], Any], *names: object) -> str:
    """Call ``call``, which must refuse with a one-line ``kind`` naming ``names``."""
    try:
        result = call()
    except kind as error:
        return check_refusal(error, kind, *names)
    raise AssertionError(f"accepted: {result!r}"[:300])


def loaded_or_refused(kind: type[ValueError], call: Callable[[], T], *names: object) -> T | None:
    """``call``'s result, or None when it refused with a one-line ``kind`` naming ``names``.

    For mutations that may happen to leave the input valid; any other exception propagates.
    """
    try:
        return call()
    except kind as error:
        check_refusal(error, kind, *names)
        return None


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` with its bytes, to show a loader changed and added nothing."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


# --- strategies ----------------------------------------------------------------------------

numbers = st.one_of(
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True),
    st.sampled_from([0, -1, 1, 2**63, -(2**63), 10**400, 1e308, -0.0, 5e-324]),
)
"""Numbers a hand-edited file may hold, the troublesome ones included (NaN, inf, huge ints)."""

scalars = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=12))

json_values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)),
    max_leaves=8)
"""Any value JSON (with Python's NaN/Infinity) can carry; also what TOML can mostly carry."""

garbage = st.one_of(
    st.binary(max_size=300),
    st.text(max_size=200).map(lambda text: text.encode("utf-8", "surrogatepass")),
    st.sampled_from([b"", b"\x00" * 64, b"\xff\xfe\xfa", b"\x89HDF\r\n\x1a\n", b"[" * 5000,
                     b"{" * 5000, b"[[ingredient]]\n" * 3, b'{"format": "toolsense-model"}']),
)
"""Bytes that are not the file they claim to be (random, NUL-filled, wrong magic, deep nesting)."""


def edited(document: Any, data: st.DataObject) -> Any:
    """``document`` with one place (drawn from ``data``) dropped, replaced or given an extra key."""
    if not isinstance(document, dict) or not document:
        return data.draw(json_values)
    key = data.draw(st.sampled_from(sorted(document)))
    action = data.draw(st.sampled_from(["drop", "replace", "extra", "descend"]))
    changed = dict(document)
    if action == "drop":
        del changed[key]
    elif action == "replace":
        changed[key] = data.draw(json_values)
    elif action == "extra":
        changed[data.draw(st.text(max_size=8))] = data.draw(json_values)
    else:
        changed[key] = edited(document[key], data)
    return changed


def json_text(value: Any) -> str:
    """JSON as Python writes it, NaN and Infinity included (what a careless writer produces)."""
    return json.dumps(value, allow_nan=True)


def toml_value(value: Any) -> str:
    """One value in TOML syntax (enough of TOML for the catalogue tests)."""
    if value is None:
        raise ValueError("TOML has no null")
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(item) for item in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{toml_value(str(k))} = {toml_value(v)}"
                               for k, v in value.items()) + "}"
    raise TypeError(f"no TOML form for {type(value).__name__}")


def toml_without_nulls(value: Any) -> Any:
    """``value`` with every None dropped or replaced, since TOML cannot write null."""
    if value is None:
        return ""
    if isinstance(value, list):
        return [toml_without_nulls(item) for item in value if item is not None]
    if isinstance(value, dict):
        return {k: toml_without_nulls(v) for k, v in value.items() if v is not None}
    return value
