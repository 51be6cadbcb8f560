"""Episodes: recording, storage on disk, videos and figures."""

__all__ = ["RecordEpisode"]


def __getattr__(name: str):
    """``RecordEpisode`` imported on first use, so that reading episodes never imports Gymnasium or MuJoCo."""
    if name == "RecordEpisode":
        from .record_env import RecordEpisode

        return RecordEpisode
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
