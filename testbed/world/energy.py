"""Energy meter of the paper's Eq. 1: ``E = w * dd + k * max(0, dz)`` per step, with a budget."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from testbed.core.config import check_range


@dataclass(frozen=True)
class EnergyConfig:
    """Energy model and budget of every robot."""

    w: float = 1.0
    """Energy per metre travelled horizontally (Eq. 1's w_i; paper: 1)."""
    k: float = 2.0
    """Energy per metre climbed (Eq. 1's k_i; paper: 2); descending is free."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        check_range(n, "w", self.w, 0.0, 1e3)
        check_range(n, "k", self.k, 0.0, 1e3)


class EnergyMeter:
    """Integrates Eq. 1 along a robot's simulated motion and says when the budget is spent.

    The trial loop feeds it the robot's pose every control tick (10 Hz): at 1 m/s that is a
    10 cm chord, so curvature is resolved, while the suspension's sub-millimetre bounces at
    500 Hz are not counted as climbing.

    Only the robot's own driving is charged. Once the robot has stopped (budget spent, retired
    or tipped over), the next tick is its braking tick and is charged; motion after it is
    passive (pushed by a teammate, sliding, tumbling) and is counted in ``passive`` metres,
    not in ``used``.
    """

    def __init__(self, cfg: EnergyConfig, budget: float, start_xyz: np.ndarray) -> None:
        self.cfg = cfg
        self.budget = float(budget)
        self.used = 0.0
        self.distance = 0.0
        self.climbed = 0.0
        self.retired = False  # stopped early so braking stays within the budget
        self.passive = 0.0  # horizontal metres moved after the braking tick, not charged
        self._braked = False
        self._last = np.asarray(start_xyz, dtype=np.float64)[:3].copy()

    def update(self, xyz: np.ndarray) -> float:
        """Add the motion from the previous position to ``xyz`` (m); return the step's energy."""
        xyz = np.asarray(xyz, dtype=np.float64)[:3]
        dd = float(np.linalg.norm(xyz[:2] - self._last[:2]))
        dz = float(xyz[2] - self._last[2])
        if self.exhausted:
            if self._braked:
                self.passive += dd
                self._last = xyz.copy()
                return 0.0
            self._braked = True
        e = self.cfg.w * dd + self.cfg.k * max(0.0, dz)
        self.used += e
        self.distance += dd
        self.climbed += max(0.0, dz)
        self._last = xyz.copy()
        return e

    @property
    def left(self) -> float:
        """Return the remaining budget (never below 0)."""
        return max(0.0, self.budget - self.used)

    def retire(self) -> None:
        """Mark the budget as spent now: the robot stops while it can still brake within it."""
        self.retired = True

    @property
    def exhausted(self) -> bool:
        """Return True once the budget is spent (or retired); the robot must stop."""
        return self.retired or self.used >= self.budget
