"""OpenCV inpainting as a map predictor: Telea's fast marching or Navier-Stokes.

``cv2.inpaint`` accepts single-channel 8-bit, 16-bit and float32 images, but its float32
Telea path is wrong (opencv/opencv#25404; with OpenCV 5.1.0 here it fills a 0-0.6 ramp with
values from -0.7 to 1.8). So Telea runs on the image quantised to uint16 (steps of 1.5e-5,
far below any metric's resolution) and NS on the float32 image as is. Masked pixels are never
read, so whatever the observed image holds there does not matter.
"""

from __future__ import annotations

import cv2
import numpy as np

from predictor.base import Prediction, check_batch
from testbed.core.maps import NPE_EMPTY_FILL

FREE_FILL = NPE_EMPTY_FILL  # a map with nothing observed: mid-height free terrain, as NPE
DEFAULT_RADIUS = 3.0  # cells, the neighbourhood each inpainted cell is estimated from

_U16 = 65535.0  # uint16 full scale for Telea's integer path
_METHODS = {"telea": cv2.INPAINT_TELEA, "ns": cv2.INPAINT_NS}


class Inpaint:
    """Fill unobserved cells by inpainting the observed image (no confidence).

    method: ``"telea"`` (Telea 2004, fast marching) or ``"ns"`` (Bertalmio et al. 2001,
    Navier-Stokes). radius: neighbourhood in cells. Obstacles are inpainted like any other
    value, so they bleed into the unobserved region and are obstacles where the result
    exceeds the threshold.
    """

    def __init__(self, method: str = "telea", radius: float = DEFAULT_RADIUS) -> None:
        if method not in _METHODS:
            raise ValueError(f"Inpaint.method must be one of {sorted(_METHODS)}, got {method!r}")
        if not radius > 0:
            raise ValueError(f"Inpaint.radius must be > 0 cells, got {radius}")
        self.method = method
        self.radius = float(radius)
        self.name = "inpaint" if method == "telea" else f"inpaint-{method}"

    def predict(
        self, observed: np.ndarray, mask: np.ndarray, trajectories: np.ndarray
    ) -> Prediction:
        """Return the inpainted maps ``[B, H, W]`` in [0, 1], observed cells unchanged."""
        observed, mask, _ = check_batch(observed, mask, trajectories)
        out = observed.copy()
        flag = _METHODS[self.method]
        for b in range(len(out)):
            if mask[b].all():
                continue
            if not mask[b].any():
                out[b] = FREE_FILL
                continue
            hole = (~mask[b]).astype(np.uint8)
            if self.method == "telea":
                img = np.round(np.clip(observed[b], 0.0, 1.0) * _U16).astype(np.uint16)
                filled = cv2.inpaint(img, hole, self.radius, flag).astype(np.float32) / _U16
            else:
                filled = cv2.inpaint(np.ascontiguousarray(observed[b]), hole, self.radius, flag)
            # NS can overshoot the observed range slightly; the image contract is [0, 1].
            out[b] = np.where(mask[b], observed[b], np.clip(filled, 0.0, 1.0))
        return Prediction(image=out, confidence=None)
