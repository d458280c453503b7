"""Networks of 4CNet and its learned baselines (one file per network)."""
