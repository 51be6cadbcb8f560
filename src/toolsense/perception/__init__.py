"""Active perception: the latent search of the initial slow context (Eq. 8), once or while acting."""

from .error_regression import RegressionResult, RegressionSettings, regress_latent
from .latent_search import MODES, SENSOR_BALANCES, SearchError, SearchResult, SearchSettings, search_latent, sensor_weights

__all__ = ["MODES", "SENSOR_BALANCES", "RegressionResult", "RegressionSettings", "SearchError", "SearchResult",
           "SearchSettings", "regress_latent", "search_latent", "sensor_weights"]
