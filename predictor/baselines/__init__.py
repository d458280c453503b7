"""Non-learned map predictors of the paper's comparison (Sec. VII.A): inpainting and DB.

Both sit behind ``predictor.base.Predictor`` and give no confidence, so planners weight their
predicted cells with uniform uncertainty.
"""

from predictor.baselines.db import DatabasePredictor, Match
from predictor.baselines.inpaint import Inpaint

__all__ = ["DatabasePredictor", "Inpaint", "Match"]
