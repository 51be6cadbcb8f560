"""Active perception: the latent search of the initial slow context (Eq. 8)."""

from .latent_search import MODES, SearchError, SearchResult, SearchSettings, search_latent

__all__ = ["MODES", "SearchError", "SearchResult", "SearchSettings", "search_latent"]
