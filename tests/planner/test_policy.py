"""Per-robot exploration policy on synthetic beliefs, with a kinematic unicycle."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from planner.belief import Belief
from planner.config import PlannerConfig
from planner.policy import ExplorationPolicy
from planner.registry import PLANNERS
from tests.planner.helpers import config

RES = 0.1  # m per cell


def paper(cfg: PlannerConfig | None = None) -> ExplorationPolicy:
    """Return the ``paper`` planner (Eq. 15-17, the behaviour these tests pin down)."""
    return PLANNERS.make("paper", config=cfg or PlannerConfig())


def east_unknown_belief(confidence=None) -> Belief:
    """6 x 6 m flat world; the western half (columns 0-29, x < 3 m) is observed."""
    observed = np.zeros((60, 60), dtype=bool)
    observed[:, :30] = True
    return Belief(np.zeros((60, 60), np.float32), observed, RES, confidence=confidence)


def band_belief(confidence=None) -> Belief:
    """6 x 6 m flat world observed only in the band 2 <= x < 4 m: frontiers west and east."""
    observed = np.zeros((60, 60), dtype=bool)
    observed[:, 20:40] = True
    return Belief(np.zeros((60, 60), np.float32), observed, RES, confidence=confidence)


def test_goal_on_the_eastern_frontier():
    policy = paper()
    cand = policy.plan(east_unknown_belief(), (1.5, 3.0, 0.0), energy_left=100.0)
    assert cand is not None
    assert cand.goal[1] == 29
    assert_allclose(policy.goal_xy, [2.95, 3.05], atol=0.11)
    path = policy.path_xy
    assert_allclose(path[0], [1.55, 3.05])
    assert_allclose(path[-1], policy.goal_xy)
    assert cand.distance == pytest.approx(1.4, abs=0.15)
    assert cand.cost <= 100.0 and not policy.done


def test_tiny_energy_budget_gives_no_goal():
    policy = paper()
    assert policy.plan(east_unknown_belief(), (1.5, 3.0, 0.0), energy_left=0.1) is None
    assert policy.done
    assert policy.goal_xy is None and policy.path_xy.shape == (0, 2)
    assert policy.control((1.5, 3.0, 0.0), np.zeros((0, 2))) == (0.0, 0.0)


def test_fully_observed_map_is_done():
    belief = Belief(np.zeros((30, 30), np.float32), np.ones((30, 30), bool), RES)
    policy = ExplorationPolicy()
    assert policy.plan(belief, (1.5, 1.5, 0.0), energy_left=None) is None
    assert policy.done


def test_goal_is_kept_unless_clearly_beaten():
    cfg = config(replan_improvement=0.1)
    policy = paper(cfg)
    first = policy.plan(band_belief(), (3.05, 3.05, 0.0))
    assert first is not None and first.goal[1] == 39  # east is one cell nearer
    # One cell west, the western frontier is marginally better: the held goal stays.
    kept = policy.plan(band_belief(), (2.95, 3.05, 0.0))
    assert kept is not None and kept.goal == first.goal
    fresh = paper(cfg).plan(band_belief(), (2.95, 3.05, 0.0))
    assert fresh is not None and fresh.goal[1] == 20
    # Now the east is predicted with certainty (no information left): switch west.
    confidence = np.zeros((60, 60))
    confidence[:, 40:] = 1.0
    switched = policy.plan(band_belief(confidence), (2.95, 3.05, 0.0))
    assert switched is not None and switched.goal[1] == 20
    assert switched.utility > kept.utility


def test_drives_to_the_goal_and_does_not_choose_it_again():
    cfg = PlannerConfig()
    policy = ExplorationPolicy(cfg)
    belief = east_unknown_belief()
    x, y, yaw = 1.5, 3.0, math.pi / 2  # facing north, goal to the east
    goal = policy.plan(belief, (x, y, yaw), energy_left=100.0)
    assert goal is not None
    dt = 0.1
    travelled = 0.0
    for _ in range(80):
        v, omega = policy.control((x, y, yaw), np.zeros((0, 2)))
        nav = cfg.navigation
        assert 0.0 <= v <= nav.max_speed and abs(omega) <= nav.max_yaw_rate
        x, y = x + v * math.cos(yaw) * dt, y + v * math.sin(yaw) * dt
        yaw += omega * dt
        travelled += v * dt
        if math.hypot(x - policy.goal_xy[0], y - policy.goal_xy[1]) <= nav.goal_tolerance:
            break
    else:
        pytest.fail(f"robot did not reach the goal, ended at {(x, y)}")
    assert travelled < 2.0 * goal.distance
    assert policy.band_xy.shape[1] == 2
    reached = policy.goal_xy
    nxt = policy.plan(belief, (x, y, yaw), energy_left=100.0)
    assert_allclose(policy.reached_xy, [reached])
    assert nxt is not None
    assert math.dist(policy.goal_xy, reached) > cfg.navigation.goal_tolerance
    assert policy.stats()["goals_reached"] == 1 and policy.stats()["goals_abandoned"] == 0


def test_control_drops_passed_path_points():
    policy = paper()  # a 1.4 m path, shorter than the band's horizon
    policy.plan(east_unknown_belief(), (1.5, 3.0, 0.0), energy_left=100.0)
    path = policy.path_xy
    policy.control((1.5, 3.0, 0.0), np.zeros((0, 2)))
    band_start = policy.band_xy
    policy.control((2.2, 3.05, 0.0), np.zeros((0, 2)))
    band_mid = policy.band_xy
    assert_allclose(band_mid[0], [2.2, 3.05])
    # No band node goes back west of the robot once the path behind it is dropped.
    assert band_mid[:, 0].min() >= 2.2 - 1e-9
    assert band_start[-1, 0] == pytest.approx(path[-1, 0])


@pytest.mark.parametrize("give_up", [None, 8.0])
def test_a_robot_held_in_place_gives_up_only_when_asked(give_up):
    # A wedged robot: it is commanded but never moves. With stuck_timeout 2 s it abandons
    # goal after goal; with give_up_time 8 s it stops exploring for good after 8 s.
    cfg = config(stuck_timeout=2.0, give_up_time=give_up)
    policy = ExplorationPolicy(cfg)
    belief = east_unknown_belief()
    pose = (1.5, 3.0, 0.0)
    for second in range(12):
        policy.plan(belief, pose, energy_left=100.0)
        for _ in range(10):
            policy.control(pose, np.zeros((0, 2)), dt=0.1)
        if give_up is not None and second < 7:
            assert not policy.gave_up
    if give_up is None:
        assert not policy.gave_up and not policy.done and policy.abandoned >= 3
        stats = policy.stats()
        assert stats["goals_abandoned"] == policy.abandoned and not stats["gave_up"]
        assert stats["goals_reached"] == len(policy.reached_xy) - policy.abandoned
    else:
        assert policy.gave_up and policy.done and policy.goal is None and policy.stats()["gave_up"]
        assert policy.plan(belief, pose, energy_left=100.0) is None
        assert policy.control(pose, np.zeros((0, 2))) == (0.0, 0.0)


def test_give_up_time_must_be_positive():
    with pytest.raises(ValueError, match="give_up_time"):
        config(give_up_time=0.0)


def test_a_teammate_return_stands_for_its_body_by_default():
    # A teammate's puck 0.5 m ahead and 0.3 m to the left: outside the 0.25 m bumper lane,
    # so as a bare point it does not slow the robot, though its body reaches into the lane.
    puck = np.array([[2.0, 3.35]])
    pose = (1.5, 3.05, 0.0)
    bare = paper(config(teammate_body=0.0))
    bare.plan(east_unknown_belief(), pose, energy_left=100.0)
    v_bare, _ = bare.control(pose, np.zeros((0, 2)), teammate_xy=puck)
    assert v_bare > 0.1
    body = paper()  # teammate_body 0.3
    body.plan(east_unknown_belief(), pose, energy_left=100.0)
    v_body, _ = body.control(pose, np.zeros((0, 2)), teammate_xy=puck)
    assert v_body <= 0.0  # the body's circle is in the lane at the bumper: stop or back off
    with pytest.raises(ValueError, match="teammate_body"):
        config(teammate_body=1.5)


def test_a_band_back_off_lasts_one_tick():
    # A point at the bumper: the band backs off; once the point is gone it drives on.
    pose = (1.5, 3.05, 0.0)
    plain = paper()
    plain.plan(east_unknown_belief(), pose, energy_left=100.0)
    assert plain.control(pose, np.array([[1.82, 3.05]]), dt=0.1)[0] < 0.0
    assert plain.control(pose, np.zeros((0, 2)), dt=0.1, tilt=0.5)[0] > 0.0


def test_a_body_held_against_a_point_while_the_wheels_drive_backs_off_straight():
    # A trunk beside the front wheel, just outside the bumper lane (0.32 m from the centre):
    # the controller commands full speed, but the body does not advance.
    pose = (1.5, 3.05, 0.0)
    trunk = np.array([[1.6, 3.05 + 0.30]])
    policy = paper(config(stall_guard=True))
    policy.plan(east_unknown_belief(), pose, energy_left=100.0)
    v, _ = policy.control(pose, trunk, dt=0.1)
    assert v >= 0.5
    # Moving freely (0.09 m in a tick at ~1 m/s): no stall.
    moved = (pose[0] + 0.09, pose[1], 0.0)
    assert policy.control(moved, trunk + [0.09, 0.0], dt=0.1)[0] >= 0.5
    # Held: 2 cm per tick, two ticks in a row -> straight back for 0.5 s.
    held = (moved[0] + 0.02, pose[1], 0.0)
    assert policy.control(held, trunk + [0.09, 0.0], dt=0.1)[0] > 0.0  # one tick is not enough
    held2 = (held[0] + 0.02, pose[1], 0.0)
    v, w = policy.control(held2, trunk + [0.09, 0.0], dt=0.1)
    assert v < 0.0 and w == 0.0 and policy.stall_backoffs == 1
    backs = [policy.control(held2, trunk + [0.09, 0.0], dt=0.1) for _ in range(4)]
    assert all(cmd == (v, 0.0) for cmd in backs)
    # The same slow ticks with no point near the body (a steep climb, a soft spot): no guard.
    open_ground = paper(config(stall_guard=True))
    open_ground.plan(east_unknown_belief(), pose, energy_left=100.0)
    for k in range(4):
        assert open_ground.control((pose[0] + 0.02 * k, pose[1], 0.0), np.zeros((0, 2)))[0] > 0.0
    assert open_ground.stall_backoffs == 0
    assert policy.stats()["stall_backoffs"] == 1
    # On by default; off, the held body drives on.
    assert PlannerConfig().navigation.stall_guard
    plain = paper(config(stall_guard=False))
    plain.plan(east_unknown_belief(), pose, energy_left=100.0)
    for k in range(4):
        assert plain.control((pose[0] + 0.02 * k, pose[1], 0.0), trunk, dt=0.1)[0] > 0.0


def _bent_path_policy(observed_cols: slice, obstacle_at: tuple[int, int] | None = None):
    """A policy holding a path that runs 1 m east from (1.0, 1.0) and then north: a corner
    the controller cuts when it aims far enough ahead. Observed are the columns given."""
    cfg = config(lookahead=0.3, lookahead_observed=1.3, band_iterations=0)
    policy = ExplorationPolicy(cfg)
    observed = np.zeros((60, 60), dtype=bool)
    observed[:, observed_cols] = True
    image = np.zeros((60, 60), np.float32)
    if obstacle_at is not None:
        image[obstacle_at] = 1.0
    belief = Belief(image, observed, RES)
    policy.plan(belief, (1.0, 1.0, 0.0), energy_left=100.0)  # stores the clear cells
    east = np.stack([np.linspace(1.0, 2.0, 11), np.full(11, 1.0)], axis=1)
    north = np.stack([np.full(10, 2.0), np.linspace(1.1, 2.0, 10)], axis=1)
    policy._path_xy = np.concatenate([east, north])
    policy._goal_xy = policy._path_xy[-1].copy()
    return policy


def test_lookahead_observed_aims_further_only_over_clear_observed_cells():
    pose = (1.0, 1.0, 0.0)
    # Everything observed and free: the controller steers at the band point 1.3 m ahead, past
    # the corner, so it turns left already (omega > 0).
    seen = _bent_path_policy(slice(0, 60))
    _, omega_seen = seen.control(pose, np.zeros((0, 2)))
    assert seen._lookahead(pose) == 1.3
    assert omega_seen > 0.05
    # The corner's ground unobserved (x >= 1.5 m): the default 0.3 m holds, straight ahead.
    unseen = _bent_path_policy(slice(0, 15))
    _, omega_unseen = unseen.control(pose, np.zeros((0, 2)))
    assert unseen._lookahead(pose) is None
    assert abs(omega_unseen) < 1e-6
    # Observed everywhere, but an observed obstacle beside the cut chord: default again.
    blocked = _bent_path_policy(slice(0, 60), obstacle_at=(13, 16))
    blocked.control(pose, np.zeros((0, 2)))
    assert blocked._lookahead(pose) is None
    # The map clear, but the latest scan has a point beside the chord: default again.
    scan = np.array([[1.65, 1.45]])
    assert seen._lookahead(pose, scan) is None
    assert seen._lookahead(pose, np.array([[1.0, 2.5]])) == 1.3  # far from the chord


def test_lookahead_observed_none_steers_at_lookahead_only():
    assert ExplorationPolicy().config.navigation.lookahead_observed == 1.0  # the default
    policy = _bent_path_policy(slice(0, 60))
    cfg = config(lookahead=0.3, lookahead_observed=None, band_iterations=0)
    off = ExplorationPolicy(cfg)
    off._clear_seen, off._clear_grid = policy._clear_seen, policy._clear_grid
    off._path_xy, off._goal_xy = policy._path_xy, policy._goal_xy
    _, omega = off.control((1.0, 1.0, 0.0), np.zeros((0, 2)))
    assert off._lookahead((1.0, 1.0, 0.0)) is None
    assert abs(omega) < 1e-6  # straight at the point 0.3 m ahead, before the corner


def test_unsure_predicted_obstacles_fall_back_to_npe_and_sure_ones_stay():
    from planner.config import BeliefConfig

    observed = np.zeros((60, 60), dtype=bool)
    observed[:, :30] = True
    image = np.full((60, 60), 0.2, np.float32)
    image[:, 40:42] = 1.0  # a predicted wall across the unobserved east
    confidence = np.full((60, 60), 0.9, np.float32)
    confidence[:30, 40:42] = 0.1  # unsure of its southern half
    prob = np.where(image > 0.5, 0.95, 0.0).astype(np.float32)
    belief = Belief(image, observed, RES, confidence=confidence, obstacle_prob=prob)
    gated = belief.gated(0.5)
    assert not gated.obstacles[:30, 40:42].any() and gated.obstacles[30:, 40:42].all()
    assert_allclose(gated.image[:30, 40:42], 0.2, rtol=1e-6)  # NPE's fill: observed mean
    assert (gated.obstacle_prob[:30, 40:42] == 0).all() and gated.confidence is confidence
    assert np.array_equal(gated.image[:, :30], image[:, :30])  # observed cells untouched
    assert belief.gated(0.0) is belief
    assert Belief(image, observed, RES).gated(0.5).obstacles[:, 40:42].all()  # no CN: no gate
    # The wall spans the world: east of it is unreachable on the prediction, and reachable
    # through the unsure southern half on the gated belief.
    from planner.belief import cost_field

    cfg = PlannerConfig(belief=BeliefConfig(min_confidence=0.5))
    east = (10, 50)
    assert not np.isfinite(cost_field(belief, (10, 10), cfg, None).cost[east])
    assert np.isfinite(cost_field(gated, (10, 10), cfg, None).cost[east])
    assert PLANNERS.make("paper", config=cfg).plan(belief, (1.0, 1.0, 0.0), 50.0) is not None
    with pytest.raises(Exception, match="min_confidence"):
        BeliefConfig(min_confidence=1.5)
