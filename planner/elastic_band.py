"""Elastic-band local planner and tracking controller (stand-in for the paper's TEB [85]).

The global A* path is cut to a horizon ahead of the robot, resampled to evenly spaced nodes
and deformed by two forces: tension pulls each interior node toward the midpoint of its
neighbours (shortening and smoothing), and obstacle points from the latest LiDAR scan, other
robots included, push nodes away within an influence distance. The controller then steers a
unicycle (v, omega) toward a lookahead node on the band.

Repulsion takes its direction from the (influence - d)-weighted sum of unit vectors away from
every point in range, and its magnitude from the nearest point scaled by how one-sided the
points are (|weighted sum| / total weight). That keeps the force independent of scan density
and makes two facing walls cancel, so a band in a corridor settles on the centre line instead
of bouncing between walls.
"""

from __future__ import annotations

import math

import numpy as np

from planner.config import NavigationConfig

# Jackal body (508 x 430 mm) seen from its centre, plus a few centimetres of margin.
# m, half-width of the lane the body sweeps. The wheel spheres (r 0.098 m at y = 0.188 m)
# reach 0.286 m, so a point beside a front wheel lies outside the lane (the stall guard
# covers that case). A lane of 0.30 m makes a robot sliding along a hedge back off forever,
# since a point beside the body then counts as ahead of the bumper.
_HALF_WIDTH = 0.25
_FRONT_EXTENT = 0.30  # m, centre to front bumper
_BACKOFF_SPEED = 0.15  # m/s, reversing speed when blocked ahead
_STALL_CLEARANCE = 0.03  # m, free distance ahead at or below which the lane counts as blocked
_ESCAPE_YAW_RATE = 0.8  # rad/s, turn rate away from the blocking side


def wrap_angle(angle: float) -> float:
    """Return `angle` wrapped to [-pi, pi) in radians."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def resample_path(points: np.ndarray, spacing: float, horizon: float) -> tuple[np.ndarray, bool]:
    """Return ``(nodes [N, 2] in m, reaches_end)``: `points` resampled every `spacing` metres.

    Only the first `horizon` metres of arc length are kept; `reaches_end` says whether the last
    node is the last input point. The first node is always the first input point.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if points.shape[0] < 2:
        return points.copy(), True
    seg = np.hypot(*np.diff(points, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    total = arc[-1]
    if total <= 1e-9:
        return points[:1].copy(), True
    end = min(total, horizon)
    stations = np.arange(0.0, end, spacing)
    # A last gap under half a spacing would make a stiff, tiny segment: merge it.
    if end - stations[-1] < 0.5 * spacing and stations.size > 1:
        stations = stations[:-1]
    stations = np.append(stations, end)
    nodes = np.stack([np.interp(stations, arc, points[:, i]) for i in range(2)], axis=1)
    return nodes, end >= total - 1e-9


def repulsion(nodes: np.ndarray, obstacle_xy: np.ndarray, influence: float) -> np.ndarray:
    """Return ``[N, 2]`` repulsion per node, in metres of intrusion into `influence`.

    Each row has norm ``(influence - d_nearest) * |sum_j w_j u_j| / sum_j w_j`` with
    ``w_j = influence - d_j`` over points within `influence`; zero with none in range.
    """
    nodes = np.asarray(nodes, dtype=np.float64)
    out = np.zeros_like(nodes)
    if obstacle_xy.size == 0:
        return out
    pts = np.asarray(obstacle_xy, dtype=np.float64).reshape(-1, 2)
    # Only (node, point) pairs within `influence` contribute: find them on squared distances
    # (a little slack, so no pair the exact test keeps is lost), then work on those alone.
    dx = nodes[:, 0, None] - pts[None, :, 0]
    dy = nodes[:, 1, None] - pts[None, :, 1]
    near_i, near_j = np.nonzero(dx * dx + dy * dy < influence * influence * (1.0 + 1e-9))
    if near_i.size == 0:
        return out
    px, py = dx[near_i, near_j], dy[near_i, near_j]
    dist = np.hypot(px, py)
    weight = influence - dist
    ok = (weight > 0.0) & (dist >= 1e-9)  # a point exactly on a node has no direction
    if not ok.any():
        return out
    i, dist, weight = near_i[ok], dist[ok], weight[ok]
    n = nodes.shape[0]
    total = np.bincount(i, weights=weight, minlength=n)
    vx = np.bincount(i, weights=weight * px[ok] / dist, minlength=n)
    vy = np.bincount(i, weights=weight * py[ok] / dist, minlength=n)
    nearest = np.full(n, np.inf)
    np.minimum.at(nearest, i, dist)
    active = total > 0
    norm = np.hypot(vx[active], vy[active])
    magnitude = (influence - nearest[active]) * norm / total[active]
    scale = magnitude / np.maximum(norm, 1e-12)
    out[active, 0] = vx[active] * scale
    out[active, 1] = vy[active] * scale
    return out


def deform_band(
    nodes: np.ndarray, obstacle_xy: np.ndarray, config: NavigationConfig, fix_end: bool = True
) -> np.ndarray:
    """Return the band ``[N, 2]`` (m) after `config.band_iterations` deformation steps.

    The first node (the robot) never moves. The last node is fixed when it is the goal
    (`fix_end`); a horizon cut-off node instead feels repulsion only, so it can slide off a
    wall the global path hugs.
    """
    band = np.asarray(nodes, dtype=np.float64).copy()
    n = band.shape[0]
    if n < 2:
        return band
    obstacle_xy = _points_near(obstacle_xy, band, config.band_influence + config.band_spacing)
    max_step = 0.5 * config.band_spacing  # keeps an iteration from jumping a node past a point
    movable = np.ones(n, dtype=bool)
    movable[0] = False
    movable[-1] = not fix_end
    for _ in range(config.band_iterations):
        step = config.band_repulsion * repulsion(band, obstacle_xy, config.band_influence)
        if n > 2:
            midpoint = 0.5 * (band[:-2] + band[2:])
            step[1:-1] += config.band_tension * (midpoint - band[1:-1])
        length = np.hypot(step[:, 0], step[:, 1])
        step *= np.minimum(1.0, max_step / np.maximum(length, 1e-12))[:, None]
        step[~movable] = 0.0
        band += step
    return band


def _points_near(points: np.ndarray, band: np.ndarray, margin: float) -> np.ndarray:
    """Return the rows of `points` ``[M, 2]`` inside the band's bounding box grown by margin."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if points.size == 0:
        return points
    lo = band.min(axis=0) - margin
    hi = band.max(axis=0) + margin
    keep = np.all((points >= lo) & (points <= hi), axis=1)
    return points[keep]


def body_frame(points: np.ndarray, x: float, y: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(forward, lateral)`` metres of world `points` ``[M, 2]`` in the body frame of
    the pose ``(x, y, yaw)`` (lateral positive to the left)."""
    dx, dy = points[:, 0] - x, points[:, 1] - y
    c, s = math.cos(yaw), math.sin(yaw)
    return c * dx + s * dy, -s * dx + c * dy


class ElasticBand:
    """Elastic-band deformation of the global path plus a (v, omega) tracking controller."""

    def __init__(self, config: NavigationConfig) -> None:
        self.config = config

    def update(
        self, path_xy: np.ndarray, pose: tuple[float, float, float], obstacle_xy: np.ndarray
    ) -> np.ndarray:
        """Return the deformed band ``[N, 2]`` in world metres, first node at the robot.

        `path_xy` ``[K, 2]`` is the remaining global path (m), `pose` is ``(x, y, yaw)`` in
        metres and radians, `obstacle_xy` ``[M, 2]`` are obstacle points in the world frame.
        """
        cfg = self.config
        robot = np.asarray(pose[:2], dtype=np.float64).reshape(1, 2)
        path = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
        nodes, reaches_end = resample_path(
            np.concatenate([robot, path]), cfg.band_spacing, cfg.band_horizon
        )
        obstacles = np.asarray(obstacle_xy, dtype=np.float64).reshape(-1, 2)
        return deform_band(nodes, obstacles, cfg, fix_end=reaches_end)

    def command(
        self,
        pose: tuple[float, float, float],
        band: np.ndarray,
        obstacle_xy: np.ndarray,
        lookahead: float | None = None,
    ) -> tuple[float, float]:
        """Return ``(v in m/s, omega in rad/s)`` steering along `band`, within the limits.

        omega = yaw_gain * heading error to the lookahead node, clipped to max_yaw_rate;
        v = max_speed * cos(heading error), zero beyond turn_in_place_angle, scaled down near
        the band's end and by the free distance ahead of the body; zero when an obstacle point
        is within robot_radius in front. `lookahead` (m) replaces `config.lookahead` as the
        distance of the node steered to (the slowdown near the band's end keeps the config's).
        """
        cfg = self.config
        reach = cfg.lookahead if lookahead is None else float(lookahead)
        x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
        band = np.asarray(band, dtype=np.float64).reshape(-1, 2)
        if band.shape[0] < 2:
            return 0.0, 0.0
        rel = band - np.array([x, y])
        dist = np.hypot(rel[:, 0], rel[:, 1])
        if dist[-1] < 1e-6:
            return 0.0, 0.0
        ahead = np.nonzero(dist >= reach)[0]
        target = rel[ahead[0]] if ahead.size else rel[-1]
        error = wrap_angle(math.atan2(target[1], target[0]) - yaw)
        omega = float(np.clip(cfg.yaw_gain * error, -cfg.max_yaw_rate, cfg.max_yaw_rate))
        if abs(error) >= cfg.turn_in_place_angle:
            return 0.0, omega
        scale, side = self._clearance_scale(x, y, yaw, obstacle_xy)
        if scale <= 0.0:
            # Blocked ahead: back off slowly while turning away from the blocking side, so a
            # band that still points into an obstacle corner cannot hold the robot still.
            return -_BACKOFF_SPEED, -math.copysign(min(_ESCAPE_YAW_RATE, cfg.max_yaw_rate), side)
        v = cfg.max_speed * max(0.0, math.cos(error))
        v *= min(1.0, float(dist[-1]) / cfg.lookahead)
        v *= scale
        return float(np.clip(v, 0.0, cfg.max_speed)), omega

    def _clearance_scale(
        self, x: float, y: float, yaw: float, obstacle_xy: np.ndarray
    ) -> tuple[float, float]:
        """Return (speed factor in [0, 1], lateral offset in m of the nearest lane point).

        The factor comes from the nearest obstacle point in the body's swept lane; the
        offset (positive = left) says which side blocks.
        """
        cfg = self.config
        points = np.asarray(obstacle_xy, dtype=np.float64).reshape(-1, 2)
        if points.size == 0:
            return 1.0, 0.0
        forward, lateral = body_frame(points, x, y, yaw)
        lane = (forward > 0.0) & (np.abs(lateral) <= _HALF_WIDTH)
        if not lane.any():
            return 1.0, 0.0
        k = int(np.argmin(np.where(lane, forward, np.inf)))
        clearance = float(forward[k]) - _FRONT_EXTENT
        # Speed falls with the clearance, so without a floor a robot nosing towards a point
        # at the lane's edge creeps ever slower and never arrives (seen: 4 mm/s for 30 s,
        # then gave up); within a few centimetres it is blocked and backs off instead.
        if clearance <= _STALL_CLEARANCE:
            return 0.0, float(lateral[k])
        return min(1.0, clearance / cfg.slowdown_distance), float(lateral[k])
