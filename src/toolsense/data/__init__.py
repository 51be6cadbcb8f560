"""Episodes: recording, storage on disk, videos and figures."""
