"""Per-robot mapping from LiDAR scans: the SLAM stand-in.

The paper builds its maps with RTAB-Map on a 3D LiDAR and a height-mapping stack. This
simulator knows the robot's pose exactly (GPS + odometry as the paper assumes), so mapping
reduces to line of sight: every grid cell a beam passes over before its return (or its
maximum range) becomes observed, with its terrain height (plus optional noise) standing in
for 3D height mapping; the cell where a beam hits an obstacle becomes obstacle. Beams that
stop on another robot reveal the cells before it and nothing behind it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from testbed.core.config import check_range
from testbed.core.maps import GridMap, heights_to_image
from testbed.world.lidar import HIT_OBSTACLE, ScanFrame

_SHIFT = 4  # fractional bits of the polygon vertices given to OpenCV
_SUB = 1 << _SHIFT


@dataclass(frozen=True)
class MappingConfig:
    """How scans become a robot's observed map."""

    height_noise: float = 0.0
    """Standard deviation in metres of Gaussian noise on each observed height."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        check_range(n, "height_noise", self.height_noise, 0.0, 1.0)


class RobotMap:
    """What one robot has observed: heights, obstacle cells and the observed mask."""

    def __init__(self, truth: GridMap, cfg: MappingConfig | None = None) -> None:
        self.cfg = cfg or MappingConfig()
        self.truth = truth
        shape = truth.shape
        self.observed = np.zeros(shape, dtype=bool)
        self.obstacles = np.zeros(shape, dtype=bool)
        self.heights = np.zeros(shape, dtype=np.float32)

    def integrate(self, frame: ScanFrame, rng: np.random.Generator | None = None) -> int:
        """Add one scan to the map; return how many cells became newly observed.

        The cells passed over by the beams are those whose centres lie inside the star-shaped
        polygon through the beams' end points (return or maximum range), filled with OpenCV
        at 1/16-cell precision; the reference twin in the tests marches each beam instead.
        """
        g = self.truth
        res = g.resolution
        rows, cols = g.shape
        dirs = frame.directions[:, :2]
        horiz = np.linalg.norm(dirs, axis=1)
        ranges = frame.scan.ranges
        reach = np.where(np.isfinite(ranges), ranges, frame.scan.range_max) * horiz
        unit = dirs / np.maximum(horiz, 1e-9)[:, None]
        ends = frame.origin[None, :2] + unit * reach[:, None]
        # Pixel coordinates with cell centres on integers.
        px = (ends - np.asarray(g.origin)) / res - 0.5
        org = (frame.origin[:2] - np.asarray(g.origin)) / res - 0.5
        lo = np.floor(np.minimum(px.min(axis=0), org)).astype(int) - 1
        hi = np.ceil(np.maximum(px.max(axis=0), org)).astype(int) + 1
        c0, r0 = max(lo[0], 0), max(lo[1], 0)
        c1, r1 = min(hi[0], cols - 1), min(hi[1], rows - 1)
        new_count = 0
        if c1 >= c0 and r1 >= r0:
            roi = np.zeros((r1 - r0 + 1, c1 - c0 + 1), dtype=np.uint8)
            poly = np.round((px - [c0, r0]) * _SUB).astype(np.int32)
            cv2.fillPoly(roi, [poly], 1, lineType=cv2.LINE_8, shift=_SHIFT)
            seen = roi.astype(bool)
            # The sensor's own cell is always seen (the polygon may degenerate to a point).
            oc, orr = int(np.floor(org[0] + 0.5)), int(np.floor(org[1] + 0.5))
            if c0 <= oc <= c1 and r0 <= orr <= r1:
                seen[orr - r0, oc - c0] = True
            rr, cc = np.nonzero(seen & ~self.observed[r0 : r1 + 1, c0 : c1 + 1])
            self._observe((rr + r0) * cols + (cc + c0), rng)
            new_count = len(rr)
        hit = (frame.hit_kind == HIT_OBSTACLE) & np.isfinite(ranges)
        if hit.any():
            # Nudge the hit point 1 mm into the surface so it lands in the obstacle's cell.
            p = frame.origin[:2] + unit[hit] * (reach[hit, None] + 1e-3)
            hrc = g.world_to_cell(p)
            hrc = hrc[g.in_bounds(hrc)]
            hflat = hrc[:, 0] * cols + hrc[:, 1]
            fresh = np.unique(hflat[~self.observed.flat[hflat]])
            self._observe(fresh, rng)
            self.obstacles.flat[hflat] = True
            new_count += len(fresh)
        return int(new_count)

    def _observe(self, flat: np.ndarray, rng: np.random.Generator | None) -> None:
        if len(flat) == 0:
            return
        h = self.truth.heights.flat[flat]
        if self.cfg.height_noise > 0 and rng is not None:
            h = h + rng.normal(0.0, self.cfg.height_noise, len(flat)).astype(np.float32)
        self.heights.flat[flat] = np.clip(h, 0.0, self.truth.z_max)
        self.observed.flat[flat] = True

    def image(self) -> np.ndarray:
        """Return the observed map image of DESIGN.md; unobserved cells are 0."""
        img = heights_to_image(self.heights, self.obstacles, self.truth.z_max)
        img[~self.observed] = 0.0
        return img

    def coverage(self) -> float:
        """Return the observed share of the map in [0, 1]."""
        return float(self.observed.mean())
