"""The simulated kitchen (MuJoCo). Knows nothing of torch or of the model above it."""

from .config import WORLD_PRESETS, WorldConfig, WorldConfigError, world_preset
from .ingredients import Catalogue, Ingredient, IngredientError, Kind, default_catalogue, load_catalogue
from .kitchen import Kitchen, Observation, WorldUnstableError
from .truth import GroundTruth, KitchenTruth

from .. import ENV_ID  # registered with Gymnasium by ``import toolsense`` itself

__all__ = [
    "ENV_ID", "WORLD_PRESETS", "Catalogue", "GroundTruth", "Ingredient", "IngredientError", "Kind", "Kitchen",
    "KitchenTruth",
    "Observation", "WorldConfig", "WorldConfigError", "WorldUnstableError", "default_catalogue",
    "load_catalogue", "world_preset",
]
