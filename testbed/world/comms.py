"""Trajectory exchange between robots in range, with Bernoulli dropout (CSP, paper Eq. 4)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from testbed.core.config import check_range
from testbed.core.maps import GridMap


@dataclass(frozen=True)
class CommsConfig:
    """Who hears whom, and how much of it arrives."""

    range: float = 1.5
    """Communication range s in metres (paper: the sensing range, 1.5 m)."""
    csp: float = 1.0
    """Communication success probability q in [0, 1]: each trajectory point arrives with q."""
    period: float = 0.5
    """Seconds between exchange rounds."""
    point_spacing: float = 0.1
    """A robot appends its position to its trajectory once it moved this far (metres)."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        check_range(n, "range", self.range, 0.0, 1e4)
        check_range(n, "csp", self.csp, 0.0, 1.0)
        check_range(n, "period", self.period, 0.0, 1e3, lo_open=True)
        check_range(n, "point_spacing", self.point_spacing, 0.0, 10.0, lo_open=True)


def thin(points: np.ndarray, q: float, rng: np.random.Generator) -> np.ndarray:
    """Return the points that survive one Bernoulli(q) trial each (Eq. 4)."""
    points = np.asarray(points)
    return points[rng.random(len(points)) < q]


def rasterize_points(
    points_xy: np.ndarray, grid: GridMap, out: np.ndarray | None = None
) -> np.ndarray:
    """Return the binary trajectory image (float32 [rows, cols]) with the points' cells set."""
    img = np.zeros(grid.shape, dtype=np.float32) if out is None else out
    if len(points_xy):
        rc = grid.world_to_cell(np.asarray(points_xy))
        rc = rc[grid.in_bounds(rc)]
        img[rc[:, 0], rc[:, 1]] = 1.0
    return img


class Comms:
    """The team's radio: trajectories, exchange rounds, and each receiver's trajectory image.

    Each point of a sender's trajectory meets one Bernoulli event per receiver (Eq. 4): an
    exchange sends only the points the receiver has not been offered before, so a dropped
    point stays dropped, as with a lost packet.
    """

    def __init__(
        self, cfg: CommsConfig, grid: GridMap, n: int, rngs: list[np.random.Generator]
    ) -> None:
        self.cfg = cfg
        self.grid = grid
        self.n = n
        self.rngs = rngs
        self.trajectories: list[list[np.ndarray]] = [[] for _ in range(n)]
        self._offered = np.zeros((n, n), dtype=np.int64)  # [sender, receiver] points offered
        self.images = [np.zeros(grid.shape, dtype=np.float32) for _ in range(n)]
        self.exchanges = np.zeros(n, dtype=np.int64)  # exchanges each robot received
        self.points_received = np.zeros(n, dtype=np.int64)
        # (sender, receiver, surviving points [k, 2] m) of the latest round, for a transport
        # that forwards exactly what the radio let through (testbed.app.bridge).
        self.last_round: list[tuple[int, int, np.ndarray]] = []
        self._next = 0.0

    def record(self, i: int, xy: np.ndarray) -> None:
        """Append robot ``i``'s position (m) to its trajectory if it moved ``point_spacing``."""
        traj = self.trajectories[i]
        xy = np.asarray(xy, dtype=np.float64)[:2]
        if not traj or np.linalg.norm(xy - traj[-1]) >= self.cfg.point_spacing:
            traj.append(xy.copy())

    def maybe_exchange(
        self, t: float, positions: np.ndarray, active: np.ndarray | None = None
    ) -> int:
        """Run an exchange round if one is due at time ``t`` (s); return transmissions made."""
        if t + 1e-9 < self._next:
            return 0
        self._next = t + self.cfg.period
        return self.exchange(positions, active)

    def exchange(self, positions: np.ndarray, active: np.ndarray | None = None) -> int:
        """Send every receiver in range the senders' new trajectory points, thinned by CSP."""
        pos = np.asarray(positions)[:, :2]
        act = np.ones(self.n, bool) if active is None else np.asarray(active, bool)
        sent = 0
        self.last_round = []
        for r in range(self.n):
            if not act[r]:
                continue
            got = False
            for s in range(self.n):
                if s == r or np.linalg.norm(pos[s] - pos[r]) > self.cfg.range:
                    continue
                traj = self.trajectories[s]
                new = traj[self._offered[s, r] :]
                self._offered[s, r] = len(traj)
                if not new:
                    continue
                kept = thin(np.array(new), self.cfg.csp, self.rngs[r])
                rasterize_points(kept, self.grid, self.images[r])
                self.last_round.append((s, r, kept))
                self.points_received[r] += len(kept)
                got = True
                sent += 1
            self.exchanges[r] += int(got)
        return sent
