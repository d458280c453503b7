"""Irregular obstacles (bushes, tree clusters, flower beds, hedges, groves) as unions of convex
prisms; `testbed.world.placement` places them at a requested share of the world area.

MuJoCo collides a mesh as its convex hull, so a non-convex obstacle must be several convex
meshes. Each obstacle here is a set of convex footprint polygons extruded to prisms; the
ground-truth obstacle mask is the rasterisation of exactly those polygons (a cell is an
obstacle when its centre lies inside any piece), so map and physics agree.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Literal, get_args

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from testbed.core.config import ConfigError, check_range
from testbed.core.maps import OBSTACLE_HEIGHT

Kind = Literal[
    "bush", "trees", "bed", "hedge", "plot", "grove", "rock", "outcrop", "ring", "vines"
]
KINDS: tuple[str, ...] = get_args(Kind)
SPARSE_KINDS = ("bush", "trees", "bed")  # the default (sparse) world's kinds


@dataclass(frozen=True)
class ObstacleConfig:
    """How many obstacles a world gets and what they look like."""

    fraction: float = 0.09
    """Share of the world area covered by obstacle footprints, in [0, 1] (generated worlds:
    [0, 0.4]). Placement reaches it within 0.5 percentage points (or overshoots by at most one
    obstacle when none small enough fits the last gap) or raises ConfigError."""
    height: float = OBSTACLE_HEIGHT
    """Obstacle height above the terrain in metres (paper: 0.7, not traversable)."""
    min_gap: float = 0.7
    """Least free distance in metres between two obstacles, so a Jackal (0.43 m wide) can pass;
    the planner's inflated map (robot_radius 0.3 m on each side) stays open at >= 0.7."""
    border: float = 0.4
    """Free margin in metres kept along the world edge (>= min_gap keeps a path along it)."""
    kinds: tuple[Kind, ...] = SPARSE_KINDS
    """Obstacle kinds to draw from: bush (lobed blob), trees (trunk cluster), bed (long bent
    bed), hedge (long straight, L- or U-shaped row), plot (rectangular flower beds in rows,
    some joined into dead-end combs), grove (ring of trunks around a pocket with one way in),
    rock (one angular, faceted boulder), outcrop (a bent ridge of overlapping boulders; rock
    and outcrop are the `rocky` data family's shapes, held out from training), ring (a round
    raised bed around a pocket, one opening), vines (parallel rows of thin posts, too close
    for a robot to pass and open to LiDAR, with aisles between them; ring and vines are in
    no data family: the `ring-vines` and `hedge-rings` worlds are held out from training)."""
    shares: tuple[float, ...] = ()
    """Share of the target area per entry of kinds (same length, >= 0, not all 0; normalised):
    kinds are then placed one after another in the listed order, each up to its share (a kind
    that no longer fits passes what it lacks on to the next), so list big kinds first and let
    small ones fill the gaps. Empty = every draw picks a kind uniformly (the sparse world)."""
    join: float = 0.0
    """Probability in [0, 1] that a draw is grown onto an obstacle (overlapping it, min_gap from
    all others) instead of min_gap from all: joined pieces make clumps, long rows and
    enclosures, and let dense gardens pass the ~19 % that gapped placement jams at. A join
    that would cut free space off (a pocket the robots could not enter) is refused. 0 = every
    obstacle stands alone (the sparse world)."""
    attempts: int = 3000
    """Rejected draws in a row after which placement stops (and raises ConfigError if the
    fraction is not reached)."""
    rooms: float = 0.0
    """Garden rooms: side in metres of a grid of rooms walled by hedges, laid out before the
    other kinds (0 = none, else 3 to 20). Each wall between two neighbouring rooms has one
    doorway (`doorway` wide) at a random place, or with probability `open_walls` is left out;
    walls stop `border` short of the world edge. The walls count towards `fraction`; the kinds
    fill the rest. Doorways keep every room reachable, but only a robot that knows where they
    are drives straight to one: the structure that punishes planning through unknown space."""
    doorway: tuple[float, float] = (1.0, 1.4)
    """Range (min, max) in metres of a doorway's clear width (rooms only; >= min_gap)."""
    open_walls: float = 0.2
    """Probability in [0, 1] that a wall between two rooms is left out (rooms only)."""
    patches: float = 0.0
    """Thickets: share of the world area, in [0, 0.8], that lies in dense patches (0 = none,
    every obstacle placed anywhere). The patches are the
    cells where a smooth random field (white noise blurred over `patch_radius`) is highest;
    `clustered` of the obstacle area is placed inside them first, the rest anywhere. Open
    meadows between thickets: ground that a robot which knows (or predicts) the map sweeps
    at the full swath, while one that plans through unknown space as free drives into
    thickets where walls and occlusion halve what it sees."""
    patch_radius: float = 2.0
    """Length scale in metres of the thicket patches (the blur's sigma; 0.5 to 10)."""
    clustered: float = 0.8
    """Share in [0, 1] of the obstacle area placed inside the patches (patches only)."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        check_range(n, "fraction", self.fraction, 0.0, 1.0)
        check_range(n, "height", self.height, 0.0, 5.0, lo_open=True)
        check_range(n, "min_gap", self.min_gap, 0.0, 5.0)
        check_range(n, "border", self.border, 0.0, 5.0)
        check_range(n, "join", self.join, 0.0, 1.0)
        check_range(n, "attempts", self.attempts, 1, 10**7)
        if self.rooms != 0.0:
            check_range(n, "rooms", self.rooms, 3.0, 20.0)
        check_range(n, "open_walls", self.open_walls, 0.0, 1.0)
        check_range(n, "patches", self.patches, 0.0, 0.8)
        check_range(n, "patch_radius", self.patch_radius, 0.5, 10.0)
        check_range(n, "clustered", self.clustered, 0.0, 1.0)
        lo, hi = self.doorway
        if not (self.min_gap <= lo <= hi <= 5.0):
            raise ConfigError(
                f"{n}.doorway = {tuple(self.doorway)!r}; give (min, max) metres with "
                f"min_gap ({self.min_gap}) <= min <= max <= 5"
            )
        if not self.kinds:
            raise ConfigError(f"{n}.kinds is empty; choose from {', '.join(KINDS)}")
        for k in self.kinds:
            if k not in KINDS:
                raise ConfigError(f"{n}.kinds has {k!r}; choose from {', '.join(KINDS)}")
        if self.shares:
            if len(self.shares) != len(self.kinds):
                raise ConfigError(
                    f"{n}.shares has {len(self.shares)} values for {len(self.kinds)} kinds "
                    f"{self.kinds!r}; give one share per kind or none (uniform draws)"
                )
            if any(not w >= 0 for w in self.shares) or sum(self.shares) <= 0:
                raise ConfigError(f"{n}.shares = {self.shares!r}; shares must be >= 0, not all 0")


@dataclass(frozen=True)
class Obstacle:
    """One obstacle: convex footprint pieces (CCW polygons, world metres) and its z span."""

    kind: str
    pieces: tuple[np.ndarray, ...]
    z_bottom: float
    z_top: float

    def meshes(self) -> list[trimesh.Trimesh]:
        """Return one convex trimesh prism per piece, vertices in world metres (built once per
        obstacle; callers must not modify them)."""
        return self._meshes

    @cached_property
    def _meshes(self) -> list[trimesh.Trimesh]:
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


def _aligned_heading(rng: np.random.Generator) -> float:
    """Return a heading in rad near a multiple of 90 degrees: garden rows follow a layout."""
    return float(rng.integers(4) * np.pi / 2 + rng.normal(0.0, 0.04))


def _strip(path: np.ndarray, half_widths: np.ndarray) -> list[np.ndarray]:
    """Return convex trapezoids along a straight polyline, one per consecutive point pair."""
    d = path[-1] - path[0]
    d = d / np.linalg.norm(d)
    nrm = np.array([-d[1], d[0]])
    out = []
    for a, b, ha, hb in zip(path[:-1], path[1:], half_widths[:-1], half_widths[1:], strict=True):
        out.append(np.array([a - nrm * ha, b - nrm * hb, b + nrm * hb, a + nrm * ha]))
    return out


def _hedge(centre: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    """Return a hedge: one to three straight arms (I, L or U) of ~1.5 m trapezoid segments."""
    width = rng.uniform(0.45, 0.7)
    shape = int(rng.choice(3, p=[0.4, 0.35, 0.25]))  # straight, L, U
    if shape == 0:
        arms = [rng.uniform(3.0, 7.0)]
    elif shape == 1:
        arms = [rng.uniform(2.5, 5.0), rng.uniform(2.0, 4.0)]
    else:
        side = rng.uniform(2.0, 4.0)
        arms = [side, rng.uniform(2.5, 4.5), side * rng.uniform(0.7, 1.0)]
    turn = float(rng.choice([-1.0, 1.0])) * np.pi / 2
    heading = _aligned_heading(rng)
    p = centre - arms[0] / 2 * np.array([np.cos(heading), np.sin(heading)])
    pieces: list[np.ndarray] = []
    for i, length in enumerate(arms):
        d = np.array([np.cos(heading), np.sin(heading)])
        # Arms after a corner start half a width back and arms before one end half a width
        # past it, so consecutive arms overlap over the corner square.
        a = p - d * width / 2 if i > 0 else p
        b = p + d * (length + (width / 2 if i < len(arms) - 1 else 0.0))
        n_seg = max(1, int(round(np.linalg.norm(b - a) / 1.5)))
        path = a + np.linspace(0.0, 1.0, n_seg + 1)[:, None] * (b - a)
        half = width / 2 * rng.uniform(0.85, 1.15, n_seg + 1)
        pieces += _strip(path, half)
        p = p + d * length
        heading += turn
    return pieces


def _plot(centre: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    """Return one to three parallel rectangular flower beds, sometimes joined into a comb.

    Aisles between beds are 0.9-1.3 m (passable); a cross bed at one end turns them into
    dead ends that only a view down the aisle reveals.
    """
    heading = _aligned_heading(rng)
    d = np.array([np.cos(heading), np.sin(heading)])
    nrm = np.array([-d[1], d[0]])
    n_beds = int(rng.integers(1, 4))
    length = rng.uniform(2.5, 5.0)
    widths = rng.uniform(0.8, 1.4, n_beds)
    aisles = rng.uniform(0.9, 1.3, max(n_beds - 1, 0))
    offsets = np.concatenate([[0.0], np.cumsum(widths[:-1] / 2 + aisles + widths[1:] / 2)])
    offsets -= offsets[-1] / 2
    pieces = []
    for off, w in zip(offsets, widths, strict=True):
        c = centre + nrm * off
        a, b = c - d * length / 2, c + d * length / 2
        pieces.append(
            np.array([a - nrm * w / 2, b - nrm * w / 2, b + nrm * w / 2, a + nrm * w / 2])
        )
    if n_beds > 1 and rng.uniform() < 0.6:
        cw = rng.uniform(0.5, 0.8)
        end = float(rng.choice([-1.0, 1.0])) * (length / 2 + cw / 2 - 0.05)
        c = centre + d * end
        lo = offsets[0] - widths[0] / 2
        hi = offsets[-1] + widths[-1] / 2
        a, b = c + nrm * lo, c + nrm * hi
        pieces.append(np.array([a - d * cw / 2, a + d * cw / 2, b + d * cw / 2, b - d * cw / 2]))
    return [p if _ccw(p) else p[::-1].copy() for p in pieces]


def _grove(centre: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    """Return a ring of trunks around a pocket, gaps too narrow to pass but for one opening."""
    radius = rng.uniform(1.3, 2.2)
    # The one way in: 1.0-1.4 m clear between the trunks (of radius <= 0.28 m) beside it.
    opening = (rng.uniform(1.0, 1.4) + 2 * 0.28) / radius
    ang = rng.uniform(0.0, 2 * np.pi) + opening / 2
    stop = ang + 2 * np.pi - opening
    pieces = []
    r = rng.uniform(0.15, 0.28)
    while ang <= stop:
        c = centre + radius * np.array([np.cos(ang), np.sin(ang)])
        # A regular octagon (convex by construction: no hull needed for ~20 trunks a grove).
        a = rng.uniform(0.0, np.pi / 4) + np.arange(8) * np.pi / 4
        pieces.append(c + r * np.column_stack([np.cos(a), np.sin(a)]))
        r_next = rng.uniform(0.15, 0.28)
        # Edge gaps of 0.05-0.2 m: LiDAR sees through, a Jackal does not fit.
        ang += (r + r_next + rng.uniform(0.05, 0.2)) / radius
        r = r_next
    return pieces


def _boulder(
    centre: np.ndarray, radius: float, rng: np.random.Generator, extra: np.ndarray | None = None
) -> np.ndarray:
    """Return an angular convex boulder: the hull of 5-8 points on a squashed, rotated ellipse
    (and of ``extra`` points, world metres, when given).

    Few vertices at random angles give long straight facets and sharp corners, unlike the
    round 8-9-gons of bushes and trunks."""
    n = int(rng.integers(5, 9))
    ang = rng.uniform(0.0, 2 * np.pi, n)
    r = radius * rng.uniform(0.6, 1.0, n)
    squash = rng.uniform(0.45, 1.0)
    pts = np.column_stack([r * np.cos(ang), squash * r * np.sin(ang)])
    h = rng.uniform(0.0, 2 * np.pi)
    rot = np.array([[np.cos(h), -np.sin(h)], [np.sin(h), np.cos(h)]])
    # Anchor three points so the hull is never degenerate (all draws on one side).
    anchors = radius * np.array([[1.0, 0.0], [-0.5, 0.8 * squash], [-0.5, -0.8 * squash]])
    out = centre + np.vstack([pts, 0.6 * anchors]) @ rot.T
    return _hull(out if extra is None else np.vstack([out, extra]))


def _rock(centre: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    """Return one boulder, 0.6-1.4 m across."""
    return [_boulder(centre, rng.uniform(0.3, 0.7), rng)]


def _outcrop(centre: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    """Return an outcrop: 3-6 boulders along a bent spine 1.5-5 m long, each pair of
    neighbours sharing a short segment across the spine, so the ridge is one solid obstacle."""
    heading = rng.uniform(0.0, 2 * np.pi)
    p = np.zeros(2)
    spine, radii = [], []
    for _ in range(int(rng.integers(3, 7))):
        radius = rng.uniform(0.35, 0.75)
        if spine:
            p = p + 0.55 * (radii[-1] + radius) * np.array([np.cos(heading), np.sin(heading)])
        spine.append(p)
        radii.append(radius)
        heading += rng.normal(0.0, 0.5)
    spine_arr = centre + np.array(spine) - (spine[0] + spine[-1]) / 2
    joints = []  # the segment neighbours i and i + 1 share: across the spine at its midpoint
    for i in range(len(spine_arr) - 1):
        a, b = spine_arr[i], spine_arr[i + 1]
        d = (b - a) / np.linalg.norm(b - a)
        half = 0.35 * min(radii[i], radii[i + 1]) * np.array([-d[1], d[0]])
        mid = (a + b) / 2
        joints.append(np.array([mid - half, mid + half]))
    pieces = []
    for i, (q, r) in enumerate(zip(spine_arr, radii, strict=True)):
        ends = [joints[j] for j in (i - 1, i) if 0 <= j < len(joints)]
        pieces.append(_boulder(q, r, rng, np.vstack(ends)))
    return pieces


def _ring(centre: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    """Return a round raised bed: a ring 0.3-0.5 m wide and 1.2-2.0 m in radius, of
    trapezoid segments, around a pocket with one 1.0-1.4 m opening."""
    radius = rng.uniform(1.2, 2.0)
    width = rng.uniform(0.3, 0.5)
    opening = rng.uniform(1.0, 1.4) / radius
    start = rng.uniform(0.0, 2 * np.pi) + opening / 2
    span = 2 * np.pi - opening
    n_seg = max(6, int(np.ceil(span * radius / 0.6)))
    ang = start + np.linspace(0.0, span, n_seg + 1)
    inner, outer = radius - width / 2, radius + width / 2
    pieces = []
    for a, b in zip(ang[:-1], ang[1:], strict=True):
        # Each segment reaches a little past its neighbours' joint so the ring stays solid.
        a0, b0 = a - 0.02, b + 0.02
        pts = [[inner * np.cos(a0), inner * np.sin(a0)], [outer * np.cos(a0), outer * np.sin(a0)],
               [outer * np.cos(b0), outer * np.sin(b0)], [inner * np.cos(b0), inner * np.sin(b0)]]
        pieces.append(_hull(centre + np.array(pts)))
    return pieces


def _vines(centre: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    """Return a vineyard block: 2-4 parallel rows 3-6 m long of octagonal posts 0.2-0.28 m
    across, 0.08-0.16 m apart (LiDAR sees through, a Jackal does not fit), 1.4-1.8 m aisles."""
    heading = rng.uniform(0.0, np.pi)
    d = np.array([np.cos(heading), np.sin(heading)])
    nrm = np.array([-d[1], d[0]])
    n_rows = int(rng.integers(2, 5))
    length = rng.uniform(3.0, 6.0)
    aisle = rng.uniform(1.4, 1.8)
    pieces = []
    for k in range(n_rows):
        row = centre + nrm * (k - (n_rows - 1) / 2) * aisle
        t = -length / 2
        while t <= length / 2:
            r = rng.uniform(0.1, 0.14)
            a = rng.uniform(0.0, np.pi / 4) + np.arange(8) * np.pi / 4
            pieces.append(row + d * t + r * np.column_stack([np.cos(a), np.sin(a)]))
            t += 2 * r + rng.uniform(0.08, 0.16)
    return pieces


WALL_WIDTH = 0.5  # m, a room wall's hedge (the hedge kind is 0.45-0.7 m wide)
WALL_JITTER = 0.15  # share of the room side a wall line may move from the regular grid


def room_walls(cfg: ObstacleConfig, extent: tuple[float, float], rng: np.random.Generator):
    """Return the hedge pieces (CCW rectangles, metres) of `cfg.rooms`' grid of garden rooms.

    Wall lines split each axis into rooms about `cfg.rooms` wide (jittered); a wall between
    two neighbouring rooms runs from one crossing to the next, is left out with probability
    `cfg.open_walls`, and otherwise has one doorway at a random place along it. Walls stop
    `cfg.border` short of the world edge, so the edge stays passable as everywhere.
    """
    w = WALL_WIDTH / 2
    lines = []
    for length in extent:
        n = max(1, int(round(length / cfg.rooms)))
        side = length / n
        cuts = side * np.arange(1, n) + rng.uniform(-1.0, 1.0, n - 1) * WALL_JITTER * side
        lines.append(np.concatenate([[cfg.border - w], cuts, [length - cfg.border + w]]))
    xs, ys = lines
    pieces: list[np.ndarray] = []

    def wall(axis: int, at: float, a: float, b: float) -> None:
        # One wall along `axis` (0 = runs in x, 1 = runs in y) at the other coordinate `at`,
        # from a to b, with a doorway unless left out; spans shorter than a door stay closed.
        if rng.uniform() < cfg.open_walls:
            return
        door = rng.uniform(*cfg.doorway)
        room = b - a - 2 * w - door
        if room <= 0:
            return  # too short for a door beside its ends: left out, so no room is shut
        d0 = a + w + rng.uniform(0.0, room)
        for lo, hi in ((a, d0), (d0 + door, b)):
            if hi - lo <= 0.05:
                continue
            if axis == 0:
                rect = [[lo, at - w], [hi, at - w], [hi, at + w], [lo, at + w]]
            else:
                rect = [[at - w, lo], [at + w, lo], [at + w, hi], [at - w, hi]]
            pieces.append(np.array(rect, dtype=float))

    for y in ys[1:-1]:  # walls running in x, between rooms stacked in y
        for x0, x1 in zip(xs[:-1], xs[1:], strict=True):
            wall(0, float(y), float(x0 + w), float(x1 - w))
    for x in xs[1:-1]:
        for y0, y1 in zip(ys[:-1], ys[1:], strict=True):
            wall(1, float(x), float(y0 + w), float(y1 - w))
    # Crossings: a square where walls meet, so joined walls leave no gap at the corner.
    for x in xs[1:-1]:
        for y in ys[1:-1]:
            square = [[x - w, y - w], [x + w, y - w], [x + w, y + w], [x - w, y + w]]
            pieces.append(np.array(square, dtype=float))
    return pieces


def _ccw(poly: np.ndarray) -> bool:
    """Return True when a polygon's vertices run counter-clockwise (positive area)."""
    x, y = poly[:, 0], poly[:, 1]
    return bool(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)) > 0)


MAKERS = {
    "bush": _bush,
    "trees": _trees,
    "bed": _bed,
    "hedge": _hedge,
    "plot": _plot,
    "grove": _grove,
    "rock": _rock,
    "outcrop": _outcrop,
    "ring": _ring,
    "vines": _vines,
}


def _piece_cells(
    poly: np.ndarray, shape: tuple[int, int], resolution: float, origin: tuple[float, float]
) -> tuple[int, int, np.ndarray] | None:
    """Return ``(row0, col0, inside)``: the cells of ``shape`` whose centre lies in ``poly``.

    ``inside`` covers the piece's bounding box clipped to the grid; None when that is empty.
    """
    rows, cols = shape
    lo = np.floor((poly.min(axis=0) - origin) / resolution - 0.5).astype(int)
    hi = np.ceil((poly.max(axis=0) - origin) / resolution - 0.5).astype(int)
    c0, r0 = max(lo[0], 0), max(lo[1], 0)
    c1, r1 = min(hi[0], cols - 1), min(hi[1], rows - 1)
    if c1 < c0 or r1 < r0:
        return None
    xs = origin[0] + (np.arange(c0, c1 + 1) + 0.5) * resolution
    ys = origin[1] + (np.arange(r0, r1 + 1) + 0.5) * resolution
    px, py = np.meshgrid(xs, ys)
    inside = np.ones(px.shape, dtype=bool)
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        inside &= (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0]) >= 0.0
    return r0, c0, inside


def rasterize(
    obstacles: list[Obstacle] | tuple[Obstacle, ...],
    shape: tuple[int, int],
    resolution: float,
    origin: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """Return a bool ``[rows, cols]`` mask: True where a cell centre lies inside any piece."""
    mask = np.zeros(shape, dtype=bool)
    for ob in obstacles:
        for poly in ob.pieces:
            cells = _piece_cells(poly, shape, resolution, origin)
            if cells is not None:
                r0, c0, inside = cells
                mask[r0 : r0 + inside.shape[0], c0 : c0 + inside.shape[1]] |= inside
    return mask


def footprint(
    pieces: list[np.ndarray], shape: tuple[int, int], resolution: float
) -> tuple[int, int, np.ndarray]:
    """Return ``(row0, col0, mask)``: a candidate's rasterisation over its bounding window."""
    pts = np.vstack(pieces)
    c0, r0 = np.maximum(np.floor(pts.min(axis=0) / resolution).astype(int) - 1, 0)
    c1, r1 = np.floor(pts.max(axis=0) / resolution).astype(int) + 2
    c1, r1 = min(c1, shape[1]), min(r1, shape[0])
    win = np.zeros((max(r1 - r0, 0), max(c1 - c0, 0)), dtype=bool)
    for poly in pieces:
        cells = _piece_cells(poly, shape, resolution, (0.0, 0.0))
        if cells is not None:
            pr, pc, inside = cells
            win[pr - r0 : pr - r0 + inside.shape[0], pc - c0 : pc - c0 + inside.shape[1]] |= inside
    return r0, c0, win
