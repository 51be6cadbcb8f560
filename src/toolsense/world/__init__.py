"""The simulated kitchen (MuJoCo). Knows nothing of torch or of the model above it."""

import gymnasium as _gym

from .config import WORLD_PRESETS, WorldConfig, WorldConfigError, world_preset
from .ingredients import Catalogue, Ingredient, IngredientError, Kind, default_catalogue, load_catalogue
from .kitchen import GroundTruth, Kitchen, Observation, WorldUnstableError

ENV_ID = "toolsense/Kitchen-v0"
if ENV_ID not in _gym.registry:
    _gym.register(id=ENV_ID, entry_point="toolsense.world.env:KitchenEnv")

__all__ = [
    "ENV_ID", "WORLD_PRESETS", "Catalogue", "GroundTruth", "Ingredient", "IngredientError", "Kind", "Kitchen",
    "Observation", "WorldConfig", "WorldConfigError", "WorldUnstableError", "default_catalogue",
    "load_catalogue", "world_preset",
]
