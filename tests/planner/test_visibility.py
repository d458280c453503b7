"""The visibility utility: line-of-sight gain along paths, occlusion, teammates, budgets."""

from __future__ import annotations

import numpy as np
import pytest

from planner.belief import Belief, cost_field
from planner.config import PlannerConfig
from planner.frontiers import find_frontiers
from planner.lanes import lane_axis, lane_indices
from planner.lineofsight import SweepGain, sight_lines, viewpoints, visible, visible_reference
from planner.policy import ExplorationPolicy
from planner.territory import team_territories, territory_mask, territory_masks
from planner.visibility import VisibilityCycle, deep_goals, sweep_gain
from testbed.core.config import from_dict
from testbed.core.maps import GridMap
from tests.planner.helpers import candidates, config, cycle

RES = 0.1
CFG = config(sensor_range=1.5, robot_radius=0.0)


def evaluate_frontiers(belief, frontiers, start, cfg, energy_left=None, field=None, **kw):
    return cycle("visibility", belief, start, cfg, energy_left, field).candidates(frontiers, **kw)


def evaluate_goal(belief, field, goal, cfg, energy_left=None):
    return VisibilityCycle(cfg, belief, field, energy_left).score(goal)


def evaluate_lane(belief, field, lane, entry, end, cfg):
    return VisibilityCycle(cfg, belief, field, None).lane(lane, entry, end)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_visibility_matches_the_line_marching_twin(seed):
    # Inside the grid and with the disc cut by one or two edges (a non-square grid, so rows
    # and columns are not confused in the flat offsets).
    rng = np.random.default_rng(seed)
    occ = rng.random((40, 33)) < 0.12
    for view in ((20, 16), (2, 3), (39, 0), (5, 32), (20, 31)):
        grid = occ.copy()
        grid[view] = False
        fast = np.sort(visible(grid, view, 15.0, np.ones_like(grid)))
        assert np.array_equal(fast, visible_reference(grid, view, 15.0)), view


def test_sight_lines_cover_the_disc_and_stay_inside_it():
    targets, lines = sight_lines(15.0)
    assert len(targets) == int((np.hypot(*np.mgrid[-15:16, -15:16]) <= 15).sum()) - 1
    assert (np.hypot(lines[..., 0], lines[..., 1]) <= 15.0 + 1e-9).all()


def test_a_wall_hides_what_lies_behind_it():
    occ = np.zeros((31, 31), dtype=bool)
    occ[:, 20] = True  # a north-south wall 5 cells east of the viewpoint
    seen = visible(occ, (15, 15), 12.0, np.ones_like(occ))
    cols = seen % 31
    assert cols.max() == 20  # the wall is seen, nothing beyond it
    free = visible(np.zeros_like(occ), (15, 15), 12.0, np.ones_like(occ))
    assert (free % 31).max() == 27


def test_gain_counts_unobserved_cells_once_in_square_metres():
    weights = np.zeros((40, 40))
    weights[:, 20:] = 1.0  # the east is unknown
    sweep = SweepGain(weights, np.zeros((40, 40), bool), 10.0, RES**2)
    one = sweep.gain(np.array([[20, 15]]))
    twice = sweep.gain(np.array([[20, 15], [20, 15]]))
    assert one == twice > 0
    # Each cell is 0.01 m^2: the gain is the number of east cells seen times that area.
    ids = visible(np.zeros((40, 40), bool), (20, 15), 10.0, weights > 0)
    assert one == pytest.approx(len(ids) * RES**2)
    # Moving east sees more of the unknown; looking from deep in the known west sees none.
    assert sweep.gain(np.array([[20, 25]])) > one
    assert sweep.gain(np.array([[20, 2]])) == 0.0


@pytest.mark.parametrize("seed", [0, 1])
def test_upper_bound_is_never_below_the_gain_and_exact_without_occluders(seed):
    rng = np.random.default_rng(seed)
    weights = rng.random((60, 45)) * (rng.random((60, 45)) < 0.6)
    occ = rng.random((60, 45)) < 0.08
    for occluders in (occ, np.zeros_like(occ)):
        sweep = SweepGain(weights, occluders, 9.5, RES**2)
        for _ in range(30):
            views = rng.integers(0, [60, 45], size=(int(rng.integers(1, 6)), 2))
            bound, gain = sweep.upper_bound(views), sweep.gain(views)
            assert bound >= gain
            if not occluders.any():
                # Unoccluded, the bound is the gain plus the viewpoint cells themselves.
                own = weights[views[:, 0], views[:, 1]].sum() * RES**2
                assert gain <= bound <= gain + own + 1e-5


def _speed_belief(seed: int) -> Belief:
    rng = np.random.default_rng(seed)
    n = 90
    obstacles = rng.random((n, n)) < 0.03
    rr, cc = np.mgrid[0:n, 0:n]
    observed = np.zeros((n, n), dtype=bool)
    for r, c in rng.integers(10, n - 10, size=(6, 2)):
        observed |= (rr - r) ** 2 + (cc - c) ** 2 <= 15**2
    image = (0.2 * rng.random((n, n))).astype(np.float32)
    image[obstacles] = 1.0  # walls, seen or predicted
    return Belief(image, observed, RES)


@pytest.mark.parametrize("lanes", [False, True])
def test_best_only_returns_the_same_best_candidate_and_casts_fewer_rays(lanes):
    cfg = config(sensor_range=1.5, robot_radius=0.0, lanes=lanes)
    dropped = 0
    for seed in range(4):
        belief = _speed_belief(seed)
        free = np.argwhere(belief.observed & ~belief.obstacles)
        for k, pick in enumerate(np.random.default_rng(seed).integers(len(free), size=3)):
            start = tuple(int(v) for v in free[pick])
            energy = None if k == 0 else 2.0 + 3.0 * k
            field = cost_field(belief, start, cfg)
            frontiers = find_frontiers(
                belief.observed, belief.obstacles, cfg.utility.min_frontier_size
            )
            full = evaluate_frontiers(belief, frontiers, start, cfg, energy, field, best_only=False)
            fast = evaluate_frontiers(belief, frontiers, start, cfg, energy, field)
            assert bool(full) == bool(fast)
            if full:
                a, b = full[0], fast[0]
                assert (a.goal, a.utility, a.lane, a.via) == (b.goal, b.utility, b.lane, b.via)
                assert {c.goal for c in fast} <= {c.goal for c in full}
            dropped += len(full) - len(fast)
    assert dropped > 0


def test_viewpoints_keep_both_ends_and_the_spacing():
    cells = np.stack([np.zeros(21, int), np.arange(21)], axis=1)
    views = viewpoints(cells, 5.0)
    assert views[0].tolist() == [0, 0] and views[-1].tolist() == [0, 20]
    assert np.all(np.diff(views[:, 1]) <= 5)
    assert len(views) == 5


def _east_unknown(obstacle_east: bool = False) -> Belief:
    observed = np.zeros((60, 60), dtype=bool)
    observed[:, :30] = True
    image = np.zeros((60, 60), np.float32)
    if obstacle_east:
        image[:, 32] = 1.0  # a believed wall just past the eastern frontier
        image[25:35, 32] = 0.0  # with a door
    return Belief(image, observed, RES)


def test_predicted_obstacles_lower_the_gain_of_a_goal():
    start = (30, 15)
    for_free = _east_unknown()
    walled = _east_unknown(obstacle_east=True)
    gains = []
    for belief in (for_free, walled):
        field = cost_field(belief, start, CFG)
        cand = evaluate_goal(belief, field, (10, 29), CFG)
        gains.append(cand.info)
    assert gains[1] < 0.5 * gains[0]


def test_known_cells_are_worth_nothing_and_confidence_scales_the_gain():
    observed = np.ones((40, 40), dtype=bool)
    belief = Belief(np.zeros((40, 40), np.float32), observed, RES)
    assert sweep_gain(belief, CFG).gain(np.array([[20, 20]])) == 0.0
    sure = _east_unknown()
    half = Belief(sure.image, sure.observed, RES, confidence=np.full((60, 60), 0.5))
    views = np.array([[30, 29]])
    assert sweep_gain(half, CFG).gain(views) == pytest.approx(
        0.5 * sweep_gain(sure, CFG).gain(views)
    )


def test_received_teammate_trajectories_are_discounted():
    plain = _east_unknown()
    traj = np.zeros((60, 60), np.float32)
    traj[5:15, 35] = 1.0  # a teammate drove here (north-east)
    told = Belief(plain.image, plain.observed, RES, trajectories=traj)
    views = np.array([[10, 29]])
    cfg = config(sensor_range=1.5, teammate_weight=0.0)
    assert sweep_gain(told, cfg).gain(views) < 0.2 * sweep_gain(plain, cfg).gain(views)
    # Robot in the middle of the frontier: with the teammate heard, it prefers the south.
    start = (30, 20)
    frontiers = find_frontiers(told.observed, told.obstacles, CFG.utility.min_frontier_size)
    best = evaluate_frontiers(told, frontiers, start, cfg)[0]
    assert best.goal[0] > 30


def test_goal_beyond_the_budget_counts_only_the_paid_part_of_the_path():
    belief = _east_unknown()
    start = (30, 5)
    field = cost_field(belief, start, CFG)
    full = evaluate_goal(belief, field, (30, 29), CFG, energy_left=None)
    short = evaluate_goal(belief, field, (30, 29), CFG, energy_left=0.5)
    assert short.info < full.info
    # A little budget still yields a goal: the robot spends what is left on the way.
    policy = ExplorationPolicy(CFG)
    assert policy.plan(belief, (1.55, 3.05, 0.0), energy_left=0.5) is not None


def test_policy_heads_into_the_unknown_east():
    frontier_only = config(sensor_range=1.5, robot_radius=0.0, deep_goals=False)
    policy = ExplorationPolicy(frontier_only)
    cand = policy.plan(_east_unknown(), (1.5, 3.0, 0.0), energy_left=100.0)
    assert cand is not None and cand.goal[1] == 29
    assert cand.info > 0 and cand.utility == pytest.approx(
        cand.info / (cand.cost + CFG.utility.rate_offset), rel=1e-6
    )
    # With goals inside believed-free unknown ground, it plans a sweep deeper east.
    deep = ExplorationPolicy(CFG).plan(_east_unknown(), (1.5, 3.0, 0.0), energy_left=100.0)
    assert deep is not None and deep.goal[1] > 29 and deep.utility > cand.utility


def test_deep_goals_stay_out_of_believed_walls():
    belief = _east_unknown(obstacle_east=True)
    field = cost_field(belief, (30, 15), CFG)
    allowed = np.isfinite(field.cost)
    goals = deep_goals(belief, field, allowed, CFG.utility)
    assert goals
    for r, c in goals:
        assert not belief.observed[r, c] and not field.blocked[r, c]
        assert field.cost[r, c] <= 3 * CFG.utility.sensing_radius * 1.25


def test_paper_utility_ignores_the_visibility_fields():
    paper = config(robot_radius=0.0)
    belief = _east_unknown()
    frontiers = find_frontiers(belief.observed, belief.obstacles, 5)
    a = candidates("paper", belief, frontiers, (30, 15), paper)
    other = config(robot_radius=0.0, teammate_weight=0.0, goal_spacing=0.2, lanes=False)
    b = candidates("paper", belief, frontiers, (30, 15), other)
    assert [c.goal for c in a] == [c.goal for c in b] and len(a) == 1


def test_territory_masks_partition_the_grid_by_nearest_start():
    starts = np.array([[0.5, 0.5], [5.5, 0.5], [3.0, 5.5]])
    grid = GridMap(np.zeros((60, 60), np.float32), np.zeros((60, 60), bool), RES)
    masks = [territory_mask(grid, starts, i) for i in range(3)]
    assert (np.sum(masks, axis=0) == 1).all()  # every cell belongs to exactly one robot
    # Cell (row 5, col 5) is at (0.55, 0.55) m, nearest the first start.
    assert masks[0][5, 5] and masks[1][5, 55] and masks[2][55, 30]
    small = GridMap(np.zeros((4, 4), np.float32), np.zeros((4, 4), bool), RES)
    assert territory_mask(small, starts[:1], 0).all()
    with pytest.raises(ValueError, match="own = 3"):
        territory_mask(small, starts, 3)


def test_balanced_territories_give_starts_set_down_together_equal_shares():
    # Two starts 0.7 m apart in a corner and one far away: Voronoi gives the pair slivers.
    starts = np.array([[1.0, 1.0], [1.5, 1.5], [5.0, 5.0]])
    grid = GridMap(np.zeros((60, 60), np.float32), np.zeros((60, 60), bool), RES)
    plain = [territory_mask(grid, starts, i).mean() for i in range(3)]
    assert min(plain) < 0.1
    masks = [territory_mask(grid, starts, i, balanced=True) for i in range(3)]
    assert (np.sum(masks, axis=0) == 1).all()
    assert np.allclose([m.mean() for m in masks], 1 / 3, atol=0.01)
    # The same starts give the same split (every robot computes it alone), and the team's
    # split computed at once is the robots' own.
    again = territory_mask(grid, starts, 0, balanced=True)
    assert (again == masks[0]).all()
    for balanced in (False, True):
        team = territory_masks(grid, starts, balanced=balanced)
        own = [territory_mask(grid, starts, i, balanced=balanced) for i in range(3)]
        assert all((a == b).all() for a, b in zip(team, own, strict=True))
    assert config().territory.mode == "balanced"
    # A team's territories for each mode: none (and a team of one) plans without a split.
    assert team_territories(grid, starts, "none") == [None] * 3
    assert team_territories(grid, starts[:1], "balanced") == [None]
    voronoi = team_territories(grid, starts, "starts")
    assert all((a == b).all() for a, b in zip(voronoi, territory_masks(grid, starts), strict=True))


def test_teammate_territory_is_weighted_down_only_when_asked():
    plain = _east_unknown()
    # The north half (rows >= 30) is a teammate's territory.
    own = np.zeros((60, 60), bool)
    own[:30] = True
    told = Belief(plain.image, plain.observed, RES, territory=own)
    north = np.array([[50, 29]])
    south = np.array([[10, 29]])
    split = config(sensor_range=1.5, territory="starts", territory_weight=0.25)
    assert sweep_gain(told, split).gain(north) == pytest.approx(
        0.25 * sweep_gain(plain, split).gain(north)
    )
    assert sweep_gain(told, split).gain(south) == pytest.approx(
        sweep_gain(plain, split).gain(south)
    )
    # territory = "none" ignores the mask.
    alone = config(sensor_range=1.5, territory="none")
    assert sweep_gain(told, alone).gain(north) == pytest.approx(
        sweep_gain(plain, alone).gain(north)
    )
    with pytest.raises(ValueError, match="TerritoryConfig.mode"):
        config(territory="voronoi")
    with pytest.raises(ValueError, match="TerritoryConfig.mode"):
        config(territory="budget")


def test_lanes_are_a_swath_apart_along_the_longer_side():
    assert lane_indices((150, 150), 0.1, 1.5).tolist() == [15, 45, 75, 105, 135]
    assert lane_indices((300, 300), 0.1, 1.5).tolist() == list(range(15, 300, 30))
    # 45 x 15 m: lanes run along x (rows); 15 x 45 m: along y (columns).
    assert lane_axis((150, 450)) == 0 and len(lane_indices((150, 450), 0.1, 1.5)) == 5
    assert lane_axis((450, 150)) == 1 and len(lane_indices((450, 150), 0.1, 1.5)) == 5
    # A width that is not a multiple of the swath: lanes closer than 2 s, never farther.
    assert np.diff(lane_indices((100, 100), 0.1, 1.5)).max() * 0.1 <= 3.0


def _open_belief(wall_col: int | None = None) -> Belief:
    observed = np.zeros((60, 60), dtype=bool)
    observed[12:19, 2:9] = True  # the start view around (15, 5)
    image = np.zeros((60, 60), np.float32)
    if wall_col is not None:
        image[10:20, wall_col] = 1.0  # a believed obstacle across lane row 15
    return Belief(image, observed, RES)


def test_a_lane_sweep_drives_along_its_lane_and_stops_at_an_obstacle():
    cfg = CFG
    belief = _open_belief()
    field = cost_field(belief, (15, 5), cfg)
    sweep = evaluate_lane(belief, field, (0, 15), 9, 55, cfg)
    assert sweep is not None and sweep.lane == (0, 15)
    assert sweep.goal == (15, 55) and sweep.via == (15, 9)
    # After the entry every cell of the path lies on the lane's row.
    cells = sweep.path.cells
    assert (cells[-47:, 0] == 15).all() and cells[-1].tolist() == [15, 55]
    assert sweep.cost == pytest.approx(5.0, abs=1e-6)  # 50 cells of 0.1 m on flat ground
    walled = _open_belief(wall_col=40)
    cut = evaluate_lane(walled, cost_field(walled, (15, 5), cfg), (0, 15), 9, 55, cfg)
    assert cut is not None and cut.goal == (15, 39)
    # A robot beside the run enters it abreast of where it stands, not at its far entry.
    beside = evaluate_lane(belief, cost_field(belief, (17, 30), cfg), (0, 15), 9, 55, cfg)
    assert beside is not None and beside.via == (15, 30)


def test_lane_sweeps_are_offered_only_when_asked_and_held_along_the_lane():
    belief = _open_belief()
    frontiers = find_frontiers(belief.observed, belief.obstacles, CFG.utility.min_frontier_size)
    off = config(sensor_range=1.5, robot_radius=0.0, lanes=False)
    plain = evaluate_frontiers(belief, frontiers, (15, 5), off, best_only=False)
    assert plain and all(c.lane is None for c in plain)
    mixed = evaluate_frontiers(belief, frontiers, (15, 5), CFG, best_only=False)
    assert {c.lane is None for c in mixed} == {True, False}
    # A held lane sweep, re-scored as the robot drives it: same goal, entry where it is.
    held = next(c for c in mixed if c.lane is not None)
    axis, index = held.lane
    along = 1 - axis
    mid = list(held.goal)
    mid[along] = (held.via[along] + held.goal[along]) // 2
    seen = belief.observed.copy()  # what the robot saw on the way
    lo, hi = sorted((held.via[along], mid[along]))
    if axis == 0:
        seen[max(0, index - 15) : index + 16, lo : hi + 1] = True
    else:
        seen[lo : hi + 1, max(0, index - 15) : index + 16] = True
    moved = Belief(belief.image, seen, RES)
    again = cycle("visibility", moved, tuple(mid), CFG).held(held)
    assert again is not None and again.goal == held.goal and again.via == tuple(mid)
    with pytest.raises(ValueError, match="UtilityConfig.lanes: expected true or false"):
        from_dict(PlannerConfig, {"utility": {"lanes": "first"}})


def test_driving_to_a_lane_entry_away_from_the_goal_is_progress():
    # A sweep whose entry lies on the far side from its goal: the way to the entry takes
    # the robot away from the goal for longer than the stuck timer.
    cfg = CFG
    belief = _open_belief()
    start = (35, 5)
    held = evaluate_lane(belief, cost_field(belief, start, cfg), (0, 15), 55, 9, cfg)
    assert held is not None and held.via == (15, 55) and held.goal == (15, 9)
    policy = ExplorationPolicy(cfg)
    policy._set_goal(held, belief)
    path = belief.grid.cell_to_world(held.path.cells)
    entry = int(np.flatnonzero((held.path.cells == held.via).all(axis=1))[0])
    assert np.hypot(*(path[entry] - path[-1])) > 2 * np.hypot(*(path[0] - path[-1]))
    # Creep along the path to the entry at 0.3 m/s, the goal receding the whole way.
    t, dt, s = 0.0, 0.1, 0.0
    seg = np.hypot(*np.diff(path[: entry + 1], axis=0).T)
    total = float(seg.sum())
    while s < total:
        xy = path[min(int(np.searchsorted(np.cumsum(seg), s)), entry)]
        policy.control((float(xy[0]), float(xy[1]), 0.0), np.zeros((0, 2)), dt)
        s += 0.3 * dt
        t += dt
    assert t > cfg.navigation.stuck_timeout
    assert policy.abandoned == 0 and policy.goal is not None and policy.goal.goal == held.goal
