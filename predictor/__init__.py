"""fourcnet predictor: the predictor interface, baselines, metrics and (later) 4CNet."""
