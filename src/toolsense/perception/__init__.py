"""Active perception: the latent search of the initial slow context (Eq. 8)."""

from .latent_search import MODES, SENSOR_BALANCES, SearchError, SearchResult, SearchSettings, search_latent, sensor_weights

__all__ = ["MODES", "SENSOR_BALANCES", "SearchError", "SearchResult", "SearchSettings", "search_latent",
           "sensor_weights"]
