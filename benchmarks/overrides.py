"""Settings a benchmark may override from the command line, as JSON: scoop, slide, layout, world.

Shared by ``demo_success.py`` and ``ladle_scoop.py`` (run as scripts from this folder).
"""

from __future__ import annotations

import json
import math

from toolsense.world import WorldConfig, world_preset
from toolsense.world.layout import KitchenLayout
from toolsense.control.scripted import ScoopSettings, SlideSettings


def scoop_settings(text: str) -> ScoopSettings:
    """``ScoopSettings`` with the JSON's fields replaced (``dig_tilt``, ``entry_tip`` in degrees)."""
    fields = json.loads(text)
    for name in ("dig_tilt", "entry_tip"):
        if fields.get(name) is not None:
            fields[name] = math.radians(fields[name])
    return ScoopSettings(**fields)


def layout_from(text: str) -> KitchenLayout:
    """``KitchenLayout`` with the JSON's fields replaced (e.g. ``{"pot_radius": 0.075}``)."""
    return KitchenLayout(**json.loads(text))


def slide_settings(text: str) -> SlideSettings:
    """``SlideSettings`` with the JSON's fields replaced (e.g. ``{"yaw_range_deg": [-45, 45]}``)."""
    return SlideSettings.from_fields(json.loads(text))


def world_from(preset: str, text: str) -> WorldConfig:
    """The named world preset with the JSON's fields replaced (e.g. ``{"wrist_spring": 300}``)."""
    return world_preset(preset).replace(**json.loads(text))
