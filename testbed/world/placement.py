"""Obstacle placement: random sequential placement up to a requested share of the world area.

A draw picks a kind, a reference point and a shape (`testbed.world.obstacles.MAKERS`). A gapped
draw must keep ``min_gap`` from every obstacle; a joined draw (probability
``ObstacleConfig.join``) must overlap exactly one group of obstacles and keep ``min_gap``
from all others, so groups stay ``min_gap`` apart and the corridors between them stay open.
Rasters make most refusals cheap; exact polygon distances settle the rest.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from testbed.core.config import ConfigError
from testbed.world.obstacles import MAKERS, Obstacle, ObstacleConfig, footprint, room_walls

FRACTION_TOLERANCE = 0.005  # share of the area (0.5 percentage points) placement may miss by,
# or one obstacle's area (the mean of those placed) where that is more (small worlds)
OVERSHOOT_TRIES = 100  # fitting draws refused for overshooting before one may overshoot
SETTLE_TRIES = 200  # refused draws after which a share within tolerance below target is kept
POCKET_SLACK = 0.25  # m^2 of passable space a join may cut off (slivers between lobes)
SEVERAL = -1  # `near_group` value of a cell near two or more groups
PATCH_TRIES = 300  # refused draws in a row after which the thicket patches count as full


def place_obstacles(
    cfg: ObstacleConfig,
    extent: tuple[float, float],
    rng: np.random.Generator,
    heights: np.ndarray,
    resolution: float,
) -> list[Obstacle]:
    """Return obstacles whose footprint covers ``cfg.fraction`` of the ``heights`` grid.

    With ``cfg.rooms`` the garden rooms' walls (`testbed.world.obstacles.room_walls`) are
    laid first. Then in phases: with ``cfg.shares`` one phase per kind in the listed order,
    each up to its cumulative share of what the walls left of the target (a phase that stops
    fitting after ``cfg.attempts`` draws
    leaves the rest to later ones); without, one phase drawing kinds uniformly. The last
    phase stops at the target, or within the tolerance below it once SETTLE_TRIES draws in a
    row fail, and refuses draws overshooting by more than the tolerance (until OVERSHOOT_TRIES
    such refusals). The tolerance is FRACTION_TOLERANCE of the area or the mean area of the
    obstacles placed, whichever is more, and at most half the target. If placement stops
    fitting further below, ConfigError says what share it reached and what to change.
    """
    rows, cols = heights.shape
    n_cells = rows * cols
    target = cfg.fraction * n_cells
    placer = _Placer(cfg, extent, heights, resolution)
    if cfg.rooms > 0:
        # The walls are laid first, as one group (they touch at the crossings); the kinds
        # then keep min_gap from them or, joined, grow onto them.
        for piece in room_walls(cfg, extent, rng):
            placer.fix("hedge", [piece])
        if placer.covered > target:
            raise ConfigError(
                f"ObstacleConfig.fraction = {cfg.fraction}: the garden rooms' walls alone "
                f"cover {placer.covered / n_cells:.3f} of the {extent[0]:g} x {extent[1]:g} m "
                f"world; raise fraction, raise rooms (now {cfg.rooms} m) or open_walls "
                f"(now {cfg.open_walls})"
            )
    if cfg.patches > 0:
        # Thickets first: `clustered` of the target inside the patches, kinds drawn by share.
        placer.region(thicket_mask(cfg, heights.shape, resolution, rng))
        _fill_patches(cfg, placer, rng, placer.covered + cfg.clustered * (target - placer.covered))
        placer.region(None)
    if cfg.shares:  # the kinds share what the walls left of the target
        cum = placer.covered + np.cumsum(cfg.shares) / sum(cfg.shares) * (target - placer.covered)
        phases = [((k,), float(t)) for k, t in zip(cfg.kinds, cum, strict=True)]
    else:
        phases = [(cfg.kinds, target)]
    for i, (kinds, goal) in enumerate(phases):
        last = i == len(phases) - 1
        misses = over = 0
        while placer.covered < goal:
            tol = min(max(FRACTION_TOLERANCE * n_cells, placer.mean_area), 0.5 * target)
            if last and placer.covered >= target - tol:
                # Within tolerance below the target: stop once the last gap is hard to fill.
                if over >= SETTLE_TRIES or misses >= SETTLE_TRIES:
                    break
            if misses >= cfg.attempts or placer.exhausted:
                if last:
                    raise _shortfall(cfg, extent, placer)
                break
            misses += 1
            kind = kinds[int(rng.integers(len(kinds)))] if len(kinds) > 1 else kinds[0]
            cand = placer.draw(kind, rng)
            if cand is None:
                continue
            if placer.covered + cand.new > target + tol and (not last or over < OVERSHOOT_TRIES):
                over += 1
                continue
            if placer.accept(cand):
                misses = over = 0
    return placer.placed


def thicket_mask(
    cfg: ObstacleConfig, shape: tuple[int, int], resolution: float, rng: np.random.Generator
) -> np.ndarray:
    """Return bool ``shape``: the `cfg.patches` share of cells where white noise blurred with
    sigma `cfg.patch_radius` (metres) is highest (the thicket patches)."""
    noise = rng.standard_normal(shape)
    field = ndimage.gaussian_filter(noise, cfg.patch_radius / resolution, mode="reflect")
    return field >= np.quantile(field, 1.0 - cfg.patches)


def _fill_patches(
    cfg: ObstacleConfig, placer: _Placer, rng: np.random.Generator, goal: float
) -> None:
    """Place obstacles drawn in the placer's region until `goal` cells are covered or
    PATCH_TRIES draws in a row fail (the patches are full; the later phases then place what
    is missing anywhere). Kinds are drawn with probability by `cfg.shares` (uniform
    without)."""
    probs = np.asarray(cfg.shares or [1.0] * len(cfg.kinds), dtype=np.float64)
    probs = probs / probs.sum()
    misses = 0
    while placer.covered < goal and misses < min(cfg.attempts, PATCH_TRIES):
        if placer.exhausted:
            break
        misses += 1
        cand = placer.draw(cfg.kinds[int(rng.choice(len(cfg.kinds), p=probs))], rng)
        if cand is not None and placer.accept(cand):
            misses = 0


def _shortfall(cfg: ObstacleConfig, extent: tuple[float, float], placer: _Placer) -> ConfigError:
    reached = placer.covered / placer.occupied.size
    return ConfigError(
        f"ObstacleConfig.fraction = {cfg.fraction}: placement reached only {reached:.3f} "
        f"({len(placer.placed)} obstacles) on the {extent[0]:g} x {extent[1]:g} m world before "
        f"{cfg.attempts} draws in a row failed to fit; lower fraction to <= "
        f"{np.floor(reached * 100) / 100:.2f}, lower min_gap (now {cfg.min_gap} m) or border "
        f"(now {cfg.border} m), raise join (now {cfg.join}), or give small kinds (bush, trees) "
        "a larger share"
    )


class _Candidate:
    """A drawn shape that passed the raster checks: pieces, window mask, group, new cells."""

    def __init__(
        self, kind: str, pieces: list[np.ndarray], r0: int, c0: int, win: np.ndarray, group: int
    ) -> None:
        self.kind = kind
        self.pieces = pieces
        self.r0, self.c0, self.win = r0, c0, win
        self.group = group  # the group it joins, 0 = a new group
        self.new = 0


class _Placer:
    """Placement state: occupancy rasters, the obstacles and their groups.

    ``near_group`` marks cells whose centre is nearer than ``min_gap`` to an obstacle cell's
    centre with that cell's group (SEVERAL if near two). A draw covering such a cell of
    another group is certainly too close (both centres lie inside the two footprints) and is
    refused without polygon maths; survivors get exact polygon distances to the obstacles of
    other groups whose bounding boxes come within ``min_gap``. With joins, ``blocked`` marks
    cells nearer than ``min_gap / 2`` to an obstacle or the edge: the robots' passable space
    is the rest, and a join may not split it (the free space between groups stays open).
    """

    def __init__(
        self, cfg: ObstacleConfig, extent: tuple[float, float], heights: np.ndarray, res: float
    ) -> None:
        self.cfg = cfg
        self.extent = np.asarray(extent, dtype=float)
        self.heights = heights
        self.res = res
        rows, cols = shape = heights.shape
        self.occupied = np.zeros(shape, dtype=bool)
        self.group_of_cell = np.zeros(shape, dtype=np.int32)
        self.near_group = np.zeros(shape, dtype=np.int32)
        # With min_gap 0 the raster still keeps obstacles from covering each other's cells.
        self.disc = _disc(cfg.min_gap / res) if cfg.min_gap > 0 else np.ones((1, 1), bool)
        b = int(np.ceil(cfg.border / res))
        self.inner = np.zeros(shape, dtype=bool)
        self.inner[b : rows - b, b : cols - b] = True
        self.within: np.ndarray | None = None  # where reference points may lie (None: inner)
        self.placed: list[Obstacle] = []
        self.groups: list[int] = []  # group id of each placed obstacle
        self._boxes = np.zeros((64, 4))  # lo x, lo y, hi x, hi y per placed obstacle (grown)
        self.covered = 0
        self.mean_area = 0.0  # cells per placed obstacle
        self.n_groups = 0
        self.wall_group = 0  # the room walls' group once laid (0 = none yet)
        if cfg.join > 0:
            self.half = _disc(cfg.min_gap / 2 / res) if cfg.min_gap > 0 else np.ones((1, 1), bool)
            e = self.half.shape[0] // 2
            blocked = np.ones(shape, dtype=bool)
            blocked[e : rows - e, e : cols - e] = False
            self.space = _Passable(blocked)
            self.passable = int((~blocked).sum())
        self._refresh()

    def region(self, mask: np.ndarray | None) -> None:
        """Draw reference points only within bool `mask` (and the border), or anywhere."""
        self.within = None if mask is None else self.inner & mask
        self._refresh()

    def _refresh(self) -> None:
        """Recompute the cells reference points are drawn from (after each placement)."""
        inner = self.inner if self.within is None else self.within
        self.free = _CellSet(inner & (self.near_group == 0))
        # Joins start from cells near exactly one group, outside it.
        self.ring = _CellSet(
            inner & (self.near_group > 0) & ~self.occupied
            if self.cfg.join > 0
            else np.zeros(self.occupied.shape, dtype=bool)
        )

    def _refresh_near(self, sl: tuple[slice, slice]) -> None:
        """Update the draw cells within ``sl``, the only ones a placement changed."""
        inner = (self.inner if self.within is None else self.within)[sl]
        ng = self.near_group[sl]
        self.free.update(sl, inner & (ng == 0))
        if self.cfg.join > 0:
            self.ring.update(sl, inner & (ng > 0) & ~self.occupied[sl])

    @property
    def exhausted(self) -> bool:
        """Return whether no cell is left to draw a reference point from (gapped or joined)."""
        return self.free.size == self.ring.size == 0

    def draw(self, kind: str, rng: np.random.Generator) -> _Candidate | None:
        """Return `candidate` of `kind`, joined with probability `join` (always once no
        cell is left that is clear of all obstacles: joins then grow them), else gapped."""
        join = self.ring.size > 0 and (self.free.size == 0 or rng.uniform() < self.cfg.join)
        return self.candidate(kind, rng, join)

    def candidate(self, kind: str, rng: np.random.Generator, join: bool) -> _Candidate | None:
        """Return a draw that passed the border and raster checks, or None if refused."""
        cells = self.ring if join else self.free
        r, c = divmod(int(cells[rng.integers(cells.size)]), self.occupied.shape[1])
        centre = (np.array([c, r], dtype=float) + rng.uniform(0.0, 1.0, 2)) * self.res
        pieces = MAKERS[kind](centre, rng)
        if not pieces:
            return None
        pts = np.vstack(pieces)
        if (pts.min(axis=0) < self.cfg.border).any() or (
            pts.max(axis=0) > self.extent - self.cfg.border
        ).any():
            return None
        r0, c0, win = footprint(pieces, self.occupied.shape, self.res)
        wr, wc = slice(r0, r0 + win.shape[0]), slice(c0, c0 + win.shape[1])
        hits = np.unique(self.near_group[wr, wc][win])
        hits = hits[hits != 0]
        group = 0
        if join:
            if hits.size != 1 or hits[0] == SEVERAL:
                return None
            group = int(hits[0])
            # A join must overlap its group, not merely come close to it.
            if not (self.group_of_cell[wr, wc][win] == group).any():
                return None
        elif hits.size:
            return None
        cand = _Candidate(kind, pieces, r0, c0, win, group)
        cand.new = int((win & ~self.occupied[wr, wc]).sum())
        return cand if cand.new else None

    def accept(self, cand: _Candidate) -> bool:
        """Place ``cand`` if its exact gaps and the passable space allow; return whether."""
        gap = self.cfg.min_gap
        pts = np.vstack(cand.pieces)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        boxes = self._boxes[: len(self.placed)]
        close = np.flatnonzero(
            np.all(boxes[:, 2:] >= lo - gap, axis=1) & np.all(boxes[:, :2] <= hi + gap, axis=1)
        )
        others = [self.placed[i] for i in close if self.groups[i] != cand.group]
        if not _gap_ok(cand.pieces, others, gap):
            return False
        if self.cfg.join > 0 and not self._keeps_passable(cand):
            return False
        self._commit(cand)
        return True

    def fix(self, kind: str, pieces: list[np.ndarray]) -> None:
        """Place pieces that the layout fixes (room walls) without any check, in one group."""
        r0, c0, win = footprint(pieces, self.occupied.shape, self.res)
        cand = _Candidate(kind, pieces, r0, c0, win, self.wall_group)
        wr, wc = slice(r0, r0 + win.shape[0]), slice(c0, c0 + win.shape[1])
        cand.new = int((win & ~self.occupied[wr, wc]).sum())
        if self.cfg.join > 0:
            sl, grown = _grown(self.occupied.shape, cand.win, cand.r0, cand.c0, self.half)
            self.passable, _, change = self.space.test(sl, grown)
            self.space.commit(change)
        self._commit(cand)
        self.wall_group = self.groups[-1]

    def _commit(self, cand: _Candidate) -> None:
        """Add ``cand`` to the placed obstacles, rasters and groups."""
        pts = np.vstack(cand.pieces)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        group = cand.group or self.n_groups + 1
        self.n_groups = max(self.n_groups, group)
        shape = np.array(self.occupied.shape)
        rc = np.clip(np.floor(pts[:, ::-1] / self.res).astype(int), 0, shape - 1)
        rlo, rhi = rc.min(axis=0), rc.max(axis=0)
        under = self.heights[rlo[0] : rhi[0] + 1, rlo[1] : rhi[1] + 1]
        self.placed.append(
            Obstacle(
                kind=cand.kind,
                pieces=tuple(cand.pieces),
                z_bottom=float(under.min()) - 0.05,
                z_top=float(under.max()) + self.cfg.height,
            )
        )
        self.groups.append(group)
        k = len(self.placed) - 1
        if k == len(self._boxes):
            self._boxes = np.concatenate([self._boxes, np.zeros_like(self._boxes)])
        self._boxes[k] = (*lo, *hi)
        win = cand.win
        wr, wc = slice(cand.r0, cand.r0 + win.shape[0]), slice(cand.c0, cand.c0 + win.shape[1])
        self.occupied[wr, wc] |= win
        self.group_of_cell[wr, wc][win] = group
        self.covered += cand.new
        self.mean_area = self.covered / len(self.placed)
        sl, grown = _grown(self.occupied.shape, win, cand.r0, cand.c0, self.disc)
        ng = self.near_group[sl]
        ng[grown & (ng == 0)] = group
        ng[grown & (ng > 0) & (ng != group)] = SEVERAL
        self._refresh_near(sl)

    def _keeps_passable(self, cand: _Candidate) -> bool:
        """Return whether ``cand``, grown by half the gap, leaves the passable space in one
        piece (and commit it)."""
        sl, grown = _grown(self.occupied.shape, cand.win, cand.r0, cand.c0, self.half)
        largest, newly, change = self.space.test(sl, grown)
        # Everything passable before is still reachable, but for the cells the draw covers.
        if largest < self.passable - newly - POCKET_SLACK / self.res**2:
            return False
        self.space.commit(change)
        self.passable = largest
        return True


class _CellSet:
    """The True cells of a bool raster as flat indices in row-major order, as
    ``np.flatnonzero`` lists them, kept as the raster and its per-row counts: indexing costs
    one pass over the rows and one row, and an update only the rows it touches, so placing
    thousands of obstacles on a 400 m world stays linear in their number."""

    def __init__(self, mask: np.ndarray) -> None:
        self.mask = np.array(mask, dtype=bool)
        self.counts = self.mask.sum(axis=1, dtype=np.int64)
        self.size = int(self.counts.sum())

    def __getitem__(self, k: int) -> int:
        """Return the flat index of the ``k``-th True cell (``np.flatnonzero(mask)[k]``)."""
        if not 0 <= k < self.size:
            raise IndexError(k)
        cum = np.cumsum(self.counts)
        r = int(np.searchsorted(cum, k, side="right"))
        before = int(cum[r] - self.counts[r])
        return r * self.mask.shape[1] + int(np.flatnonzero(self.mask[r])[k - before])

    def update(self, sl: tuple[slice, slice], window: np.ndarray) -> None:
        """Set the raster to ``window`` within ``sl``."""
        self.mask[sl] = window
        rs = sl[0]
        self.size -= int(self.counts[rs].sum())
        self.counts[rs] = self.mask[rs].sum(axis=1, dtype=np.int64)
        self.size += int(self.counts[rs].sum())


def _disc(radius_cells: float) -> np.ndarray:
    """Return the bool disc of cell offsets whose centre distance is below ``radius_cells``."""
    r = int(np.ceil(radius_cells))
    d = np.arange(-r, r + 1)
    return d[:, None] ** 2 + d[None, :] ** 2 < radius_cells**2


class _Passable:
    """The passable cells (not blocked; 4-connected, as `scipy.ndimage.label`) with their
    connected components and each component's size, updated where an obstacle changes them.

    Blocking cells can only split or shrink components. `test` first checks locally: the
    passable cells next to the newly blocked ones, grouped by their old component, must
    still connect inside a window around them; then no component split, and the sizes only
    drop by the cells blocked. Otherwise it labels the whole grid again, as before. Either
    way the sizes are exact.
    """

    MARGIN = 16  # cells around the newly blocked ones in which a detour is looked for

    def __init__(self, blocked: np.ndarray) -> None:
        self.blocked = blocked
        self.labels, n = ndimage.label(~blocked)
        self.sizes = np.bincount(self.labels.ravel(), minlength=n + 1)
        self.sizes[0] = 0

    def test(self, sl: tuple[slice, slice], grown: np.ndarray) -> tuple[int, int, tuple]:
        """Return ``(largest component after, cells newly blocked, change)`` for blocking
        ``grown`` at ``sl``; `commit` applies ``change``. Nothing changes before it."""
        removed = grown & ~self.blocked[sl]
        newly = int(removed.sum())
        if newly == 0:
            return int(self.sizes.max()), 0, ("none",)
        rows, cols = self.blocked.shape
        m = self.MARGIN
        r0, r1 = max(sl[0].start - m, 0), min(sl[0].stop + m, rows)
        c0, c1 = max(sl[1].start - m, 0), min(sl[1].stop + m, cols)
        hole = np.zeros((r1 - r0, c1 - c0), dtype=bool)
        hole[sl[0].start - r0 : sl[0].stop - r0, sl[1].start - c0 : sl[1].stop - c0] = removed
        old = self.labels[r0:r1, c0:c1]
        after = (old > 0) & ~hole
        edge = ndimage.binary_dilation(hole) & after  # passable cells next to the hole
        local, _ = ndimage.label(after)
        pairs = np.unique(np.stack([old[edge], local[edge]], axis=1), axis=0)
        if np.unique(pairs[:, 0]).size == pairs.shape[0]:
            # Each old component's cells around the hole still meet (or the hole swallowed
            # whole components and touches no other cell): no component split.
            sizes = self.sizes - np.bincount(old[hole], minlength=self.sizes.size)
            return int(sizes.max()), newly, ("local", (r0, c0), hole, sizes)
        blocked = self.blocked.copy()
        blocked[sl] |= grown
        labels, n = ndimage.label(~blocked)
        sizes = np.bincount(labels.ravel(), minlength=n + 1)
        sizes[0] = 0
        return int(sizes.max()) if n else 0, newly, ("full", blocked, labels, sizes)

    def commit(self, change: tuple) -> None:
        """Apply a ``change`` that `test` returned."""
        if change[0] == "local":
            (r0, c0), hole, sizes = change[1], change[2], change[3]
            win = (slice(r0, r0 + hole.shape[0]), slice(c0, c0 + hole.shape[1]))
            self.blocked[win] |= hole
            self.labels[win][hole] = 0
            self.sizes = sizes
        elif change[0] == "full":
            self.blocked, self.labels, self.sizes = change[1], change[2], change[3]


def _grown(
    shape: tuple[int, int], win: np.ndarray, r0: int, c0: int, disc: np.ndarray
) -> tuple[tuple[slice, slice], np.ndarray]:
    """Return ``(grid slices, mask)``: window ``win`` at ``(r0, c0)`` dilated by ``disc``."""
    k = disc.shape[0] // 2
    grown = ndimage.binary_dilation(np.pad(win, k), structure=disc)
    rows, cols = shape
    gr0, gc0 = r0 - k, c0 - k
    rs, cs = max(gr0, 0), max(gc0, 0)
    re, ce = min(gr0 + grown.shape[0], rows), min(gc0 + grown.shape[1], cols)
    return (slice(rs, re), slice(cs, ce)), grown[rs - gr0 : re - gr0, cs - gc0 : ce - gc0]


def _gap_ok(candidate: list[np.ndarray], others: list[Obstacle], min_gap: float) -> bool:
    """Return True when the candidate's pieces keep ``min_gap`` from every obstacle of others."""
    boxes = [(p.min(axis=0) - min_gap, p.max(axis=0) + min_gap) for p in candidate]
    for ob in others:
        for q in ob.pieces:
            qlo, qhi = q.min(axis=0), q.max(axis=0)
            for p, (lo, hi) in zip(candidate, boxes, strict=True):
                if np.any(qhi < lo) or np.any(qlo > hi):
                    continue
                if _poly_distance(p, q) < min_gap:
                    return False
    return True


def _poly_distance(p: np.ndarray, q: np.ndarray) -> float:
    """Return the distance in metres between convex CCW polygons (0 if they overlap)."""
    if _overlap(p, q):
        return 0.0

    # Vertex-to-edge distances both ways give the exact distance of disjoint convex polygons.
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

    return min(vert_edge(p, q), vert_edge(q, p))


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return the z of ``(a - o) x (b - o)`` over broadcast point arrays ``[..., 2]``."""
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
        b[..., 0] - o[..., 0]
    )


def _overlap(p: np.ndarray, q: np.ndarray) -> bool:
    """Return whether convex CCW polygons share a point: a vertex inside, or crossing edges."""
    pa, pb = p, np.roll(p, -1, axis=0)
    qa, qb = q, np.roll(q, -1, axis=0)
    # A vertex of one inside (or on) the other: left of (or on) every edge.
    if (_cross(pa[:, None], pb[:, None], q[None]) >= 0).all(axis=0).any():
        return True
    if (_cross(qa[:, None], qb[:, None], p[None]) >= 0).all(axis=0).any():
        return True
    # Proper edge crossings: each edge's ends lie on opposite sides of the other edge.
    d1 = _cross(pa[:, None], pb[:, None], qa[None])
    d2 = _cross(pa[:, None], pb[:, None], qb[None])
    d3 = _cross(qa[None], qb[None], pa[:, None])
    d4 = _cross(qa[None], qb[None], pb[:, None])
    return bool(((d1 * d2 < 0) & (d3 * d4 < 0)).any())
