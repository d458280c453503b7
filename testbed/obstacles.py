"""Irregular obstacles (bushes, tree clusters, flower beds) as unions of convex prisms.

MuJoCo collides a mesh as its convex hull, so a non-convex obstacle must be several convex
meshes. Each obstacle here is a set of convex footprint polygons extruded to prisms; the
ground-truth obstacle mask is the rasterisation of exactly those polygons (a cell is an
obstacle when its centre lies inside any piece), so map and physics agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from testbed.config import ConfigError, check_range
from testbed.maps import OBSTACLE_HEIGHT

KINDS = ("bush", "trees", "bed")


@dataclass(frozen=True)
class ObstacleConfig:
    """How many obstacles a world gets and what they look like."""

    fraction: float = 0.10
    """Target share of the world area covered by obstacle footprints, in [0, 0.4]."""
    height: float = OBSTACLE_HEIGHT
    """Obstacle height above the terrain in metres (paper: 0.7, not traversable)."""
    min_gap: float = 0.7
    """Least free distance in metres between two obstacles, so a Jackal (0.43 m) can pass."""
    border: float = 0.4
    """Free margin in metres kept along the world edge."""
    kinds: tuple[str, ...] = KINDS
    """Obstacle kinds drawn uniformly: bush (lobed blob), trees (trunk cluster), bed (long bent)."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        check_range(n, "fraction", self.fraction, 0.0, 0.4)
        check_range(n, "height", self.height, 0.0, 5.0, lo_open=True)
        check_range(n, "min_gap", self.min_gap, 0.0, 5.0)
        check_range(n, "border", self.border, 0.0, 5.0)
        if not self.kinds:
            raise ConfigError(f"{n}.kinds is empty; choose from {', '.join(KINDS)}")
        for k in self.kinds:
            if k not in KINDS:
                raise ConfigError(f"{n}.kinds has {k!r}; choose from {', '.join(KINDS)}")


@dataclass(frozen=True)
class Obstacle:
    """One obstacle: convex footprint pieces (CCW polygons, world metres) and its z span."""

    kind: str
    pieces: tuple[np.ndarray, ...]
    z_bottom: float
    z_top: float

    def meshes(self) -> list[trimesh.Trimesh]:
        """Return one convex trimesh prism per piece, vertices in world metres."""
        out = []
        for poly in self.pieces:
            bottom = np.column_stack([poly, np.full(len(poly), self.z_bottom)])
            top = np.column_stack([poly, np.full(len(poly), self.z_top)])
            out.append(trimesh.convex.convex_hull(np.vstack([bottom, top])))
        return out

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the footprint's ``(min_xy, max_xy)`` in metres."""
        pts = np.vstack(self.pieces)
        return pts.min(axis=0), pts.max(axis=0)


def _hull(points: np.ndarray) -> np.ndarray:
    """Return the CCW convex hull polygon of 2-D points."""
    hull = ConvexHull(points)
    return points[hull.vertices]  # scipy returns 2-D hull vertices counter-clockwise


def _circle_poly(centre: np.ndarray, radius: float, n: int, rng: np.random.Generator) -> np.ndarray:
    ang = np.sort(rng.uniform(0.0, 2 * np.pi, n))
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(0, 2 * np.pi)
    r = radius * rng.uniform(0.8, 1.0, n)
    return _hull(centre + np.column_stack([r * np.cos(ang), r * np.sin(ang)]))


def _bush(centre: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    size = rng.uniform(0.5, 0.9)
    pieces = [_circle_poly(centre, size * 0.55, 9, rng)]
    for _ in range(rng.integers(2, 5)):
        a = rng.uniform(0, 2 * np.pi)
        c = centre + size * 0.6 * np.array([np.cos(a), np.sin(a)])
        pieces.append(_circle_poly(c, size * rng.uniform(0.3, 0.5), 8, rng))
    return pieces


def _trees(centre: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    pieces: list[np.ndarray] = []
    trunks: list[np.ndarray] = []
    for _ in range(rng.integers(3, 7)):
        for _try in range(20):
            c = centre + rng.uniform(-0.8, 0.8, 2)
            r = rng.uniform(0.12, 0.25)
            # Trunks closer than a robot width form one impassable cluster, as in a copse.
            if all(np.linalg.norm(c - t) > 0.35 for t in trunks):
                trunks.append(c)
                pieces.append(_circle_poly(c, r, 8, rng))
                break
    return pieces


def _bed(centre: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    width = rng.uniform(0.35, 0.6)
    heading = rng.uniform(0, 2 * np.pi)
    p = centre.copy()
    pieces = []
    for _ in range(rng.integers(2, 4)):
        length = rng.uniform(0.9, 2.0)
        d = np.array([np.cos(heading), np.sin(heading)])
        nrm = np.array([-d[1], d[0]]) * width / 2
        q = p + d * length
        # Extend each segment by half a width so consecutive segments overlap at the joint.
        a, b = p - d * width / 2, q + d * width / 2
        pieces.append(_hull(np.array([a - nrm, b - nrm, b + nrm, a + nrm])))
        p = q
        heading += rng.choice([-1, 1]) * rng.uniform(np.pi / 6, np.pi / 2)
    return pieces


_MAKERS = {"bush": _bush, "trees": _trees, "bed": _bed}


def rasterize(
    obstacles: list[Obstacle] | tuple[Obstacle, ...],
    shape: tuple[int, int],
    resolution: float,
    origin: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """Return a bool ``[rows, cols]`` mask: True where a cell centre lies inside any piece."""
    rows, cols = shape
    mask = np.zeros(shape, dtype=bool)
    for ob in obstacles:
        for poly in ob.pieces:
            lo = np.floor((poly.min(axis=0) - origin) / resolution - 0.5).astype(int)
            hi = np.ceil((poly.max(axis=0) - origin) / resolution - 0.5).astype(int)
            c0, r0 = max(lo[0], 0), max(lo[1], 0)
            c1, r1 = min(hi[0], cols - 1), min(hi[1], rows - 1)
            if c1 < c0 or r1 < r0:
                continue
            xs = origin[0] + (np.arange(c0, c1 + 1) + 0.5) * resolution
            ys = origin[1] + (np.arange(r0, r1 + 1) + 0.5) * resolution
            px, py = np.meshgrid(xs, ys)
            inside = np.ones(px.shape, dtype=bool)
            for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
                inside &= (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0]) >= 0.0
            mask[r0 : r1 + 1, c0 : c1 + 1] |= inside
    return mask


def _gap_ok(candidate: list[np.ndarray], placed: list[Obstacle], min_gap: float) -> bool:
    """Return True when the candidate's pieces keep ``min_gap`` from every placed obstacle."""
    cmin = np.vstack(candidate).min(axis=0) - min_gap
    cmax = np.vstack(candidate).max(axis=0) + min_gap
    for ob in placed:
        lo, hi = ob.bounds()
        if np.any(hi < cmin) or np.any(lo > cmax):
            continue
        for p in candidate:
            for q in ob.pieces:
                if _poly_distance(p, q) < min_gap:
                    return False
    return True


def _poly_distance(p: np.ndarray, q: np.ndarray) -> float:
    """Return a lower bound on the distance in metres between convex polygons (0 if overlapping)."""

    # Vertex-to-edge distances both ways give the exact distance for disjoint convex polygons.
    def vert_edge(a: np.ndarray, b: np.ndarray) -> float:
        e0, e1 = b, np.roll(b, -1, axis=0)
        d = e1 - e0
        t = np.clip(
            np.einsum("kij,ij->ki", a[:, None, :] - e0[None], d)
            / np.einsum("ij,ij->i", d, d)[None],
            0.0,
            1.0,
        )
        proj = e0[None] + t[..., None] * d[None]
        return float(np.min(np.linalg.norm(a[:, None, :] - proj, axis=-1)))

    if _inside(p[0], q) or _inside(q[0], p):
        return 0.0
    return min(vert_edge(p, q), vert_edge(q, p))


def _inside(pt: np.ndarray, poly: np.ndarray) -> bool:
    a, b = poly, np.roll(poly, -1, axis=0)
    return bool(
        np.all(
            (b[:, 0] - a[:, 0]) * (pt[1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (pt[0] - a[:, 0]) >= 0
        )
    )


def place_obstacles(
    cfg: ObstacleConfig,
    extent: tuple[float, float],
    rng: np.random.Generator,
    heights: np.ndarray,
    resolution: float,
) -> list[Obstacle]:
    """Return obstacles placed until their footprint reaches ``cfg.fraction`` of the area."""
    width, height = extent
    target = cfg.fraction * width * height
    placed: list[Obstacle] = []
    area = 0.0
    misses = 0
    while area < target and misses < 200:
        kind = cfg.kinds[int(rng.integers(len(cfg.kinds)))]
        centre = rng.uniform([0.0, 0.0], [width, height])
        pieces = _MAKERS[kind](centre, rng)
        pts = np.vstack(pieces)
        if (pts.min(axis=0) < cfg.border).any() or (
            pts.max(axis=0) > np.array(extent) - cfg.border
        ).any():
            misses += 1
            continue
        if not pieces or not _gap_ok(pieces, placed, cfg.min_gap):
            misses += 1
            continue
        rc = np.floor(pts[:, ::-1] / resolution).astype(int)
        rc = np.clip(rc, 0, np.array(heights.shape) - 1)
        lo, hi = rc.min(axis=0), rc.max(axis=0)
        under = heights[lo[0] : hi[0] + 1, lo[1] : hi[1] + 1]
        z_bottom = float(under.min()) - 0.05
        z_top = float(under.max()) + cfg.height
        placed.append(Obstacle(kind=kind, pieces=tuple(pieces), z_bottom=z_bottom, z_top=z_top))
        ob_area = rasterize([placed[-1]], heights.shape, resolution).sum() * resolution**2
        area += ob_area
        misses = 0
    return placed
