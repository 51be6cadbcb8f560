"""Values as error messages show them: a file may hold anything, a message stays one short line."""

from __future__ import annotations

import math
import re
import reprlib
from typing import Any

_SHORT = reprlib.Repr()
_SHORT.maxstring = 40
_SHORT.maxother = 40
_SHORT.maxlong = 24
_SHORT.maxlist = _SHORT.maxtuple = _SHORT.maxdict = _SHORT.maxset = 4
_SHORT.maxlevel = 1


def shown(value: Any) -> str:
    """``repr(value)`` cut short and on one line, so no value can flood or break a message."""
    return re.sub(r"\s*\n\s*", " ", _SHORT.repr(value))


def shown_name(name: Any) -> str:
    """A key from a file as a message shows it inside quotes of its own: escaped and cut short."""
    return shown(str(name))[1:-1]


def finite_number(value: Any) -> float | None:
    """``value`` as a finite float, or None: not a number, a bool, NaN, infinite or too big."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None


def first_line(error: BaseException) -> str:
    """An exception's first line (libraries' messages can span several), never empty."""
    lines = str(error).strip().splitlines()
    return lines[0] if lines else type(error).__name__
