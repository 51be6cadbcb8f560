"""Models that ship with the package, so that a first closed-loop trial needs no collection or
training: ``toolsense run --model builtin:quick ...``. Each is an ordinary model folder (the format
of `toolsense.model.checkpoint`) with a model card, ``README.md``, that says how it was made, how
to rebuild it and what it measured.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ..checkpoint import ModelFormatError

BUILTIN_PREFIX = "builtin:"


@dataclass(frozen=True)
class BuiltinModel:
    """A shipped model: its name, the world preset it was trained in and runs in, one line on it."""

    name: str
    world: str
    summary: str


BUILTIN_MODELS = {
    "quick": BuiltinModel("quick", "quick", "keypoint image features + input noise 0.2, the 48 quick "
                                            "demonstrations, 10,000 MTRNN epochs"),
}


def builtin_model_dir(name: str) -> Path:
    """The folder of the shipped model ``name`` (a ``ModelFormatError`` for a name not shipped)."""
    if name not in BUILTIN_MODELS:
        raise ModelFormatError(f"{BUILTIN_PREFIX}{name}: no such built-in model; known: "
                               + ", ".join(BUILTIN_PREFIX + known for known in BUILTIN_MODELS))
    return Path(str(resources.files(__name__).joinpath(name)))


def model_path(path: str | Path) -> Path:
    """A model folder from what a user typed: ``builtin:NAME`` or a path."""
    text = str(path)
    return builtin_model_dir(text[len(BUILTIN_PREFIX):]) if text.startswith(BUILTIN_PREFIX) else Path(path)


__all__ = ["BUILTIN_MODELS", "BUILTIN_PREFIX", "BuiltinModel", "builtin_model_dir", "model_path"]
