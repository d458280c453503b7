"""Eq. 15-17 frontier utility, checked against numbers worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import planner.utility as utility
from planner.config import PlannerConfig
from planner.frontiers import find_frontiers
from planner.utility import Belief, cost_field, evaluate_frontiers, information_gain

DIAG = math.hypot(7, 7)  # map diagonal in cells of the 7 x 7 case


def tiny_belief(confidence=True, obstacle_prob=None) -> Belief:
    """7 x 7 cells of 1 m; columns 0-3 observed, heights 0, 0.1, 0.2, 0.3 m by column.

    Unobserved columns 4-6 are predicted flat at 0.3 m, with an obstacle at (2, 4).
    """
    heights = np.minimum(np.arange(7) * 0.1, 0.3)
    image = np.tile(0.6 * heights / 0.3, (7, 1)).astype(np.float32)
    image[2, 4] = 1.0
    observed = np.zeros((7, 7), dtype=bool)
    observed[:, :4] = True
    conf = None
    if confidence:
        conf = np.ones((7, 7))
        conf[2, 4], conf[3, 4], conf[4, 4] = 0.0, 0.25, 0.5
    return Belief(image, observed, resolution=1.0, confidence=conf, obstacle_prob=obstacle_prob)


def tiny_config(**kw) -> PlannerConfig:
    return PlannerConfig(utility="paper", robot_radius=0.0, info_radius=1.5, **kw)


def test_hand_computed_utility_on_a_7x7_map():
    belief = tiny_belief()
    frontiers = find_frontiers(belief.observed, belief.obstacles, min_size=5)
    assert len(frontiers) == 1 and frontiers[0].goal == (3, 3)
    (cand,) = evaluate_frontiers(belief, frontiers, (3, 0), tiny_config())
    # The 3 x 3 disc (radius 1.5 cells) holds 9 cells; unobserved are (2,4) obstacle -> 0,
    # (3,4) traversable x (1 - 0.25), (4,4) traversable x (1 - 0.5).
    info = (0.0 + 0.75 + 0.5) / 9
    trav = 0.0 + 0.1 + 0.2 + 0.3  # heights along the straight path (3,0)..(3,3)
    dist = 3.0
    assert cand.goal == (3, 3)
    assert_allclose(cand.path.cells, [[3, 0], [3, 1], [3, 2], [3, 3]])
    assert_allclose(cand.info, info)
    assert_allclose(cand.traversability, trav, rtol=1e-6)
    assert_allclose(cand.distance, dist)
    assert_allclose(cand.cost, 1.0 * 3.0 + 2.0 * 0.3, rtol=1e-6)
    assert_allclose(cand.t_norm, trav / (0.3 * DIAG), rtol=1e-6)
    assert_allclose(cand.d_norm, dist / DIAG)
    expected = 0.33 * info - 0.33 * trav / (0.3 * DIAG) - 0.33 * dist / DIAG
    assert_allclose(cand.utility, expected, rtol=1e-6)
    assert cand.utility == pytest.approx(-0.120842, abs=1e-5)
    assert cand.frontier_size == 7


def test_paper_tuned_preset_uses_4_minus1_minus5():
    belief = tiny_belief()
    frontiers = find_frontiers(belief.observed, belief.obstacles, min_size=5)
    (cand,) = evaluate_frontiers(
        belief, frontiers, (3, 0), tiny_config(weight_preset="paper-tuned")
    )
    expected = 4 * (1.25 / 9) - 1 * 0.6 / (0.3 * DIAG) - 5 * 3.0 / DIAG
    assert_allclose(cand.utility, expected, rtol=1e-6)


def test_uniform_uncertainty_without_confidence_and_obstacle_probability():
    belief = tiny_belief(confidence=False)
    assert_allclose(information_gain(belief.info_density(), (3, 3), 1.5), 2.0 / 9)
    prob = np.zeros((7, 7))
    prob[2, 4], prob[3, 4] = 0.9, 0.2
    belief = tiny_belief(confidence=False, obstacle_prob=prob)
    assert_allclose(information_gain(belief.info_density(), (3, 3), 1.5), (0.1 + 0.8 + 1.0) / 9)


def test_disc_area_counts_cells_beyond_the_map():
    density = np.ones((5, 5))
    # A corner goal sees 4 of the 9 disc cells; Eq. 16 still divides by 9.
    assert_allclose(information_gain(density, (0, 0), 1.5), 4 / 9)
    assert_allclose(information_gain(density, (2, 2), 1.0), 1.0)


def test_energy_budget_excludes_unaffordable_goals():
    belief = tiny_belief()
    frontiers = find_frontiers(belief.observed, belief.obstacles, min_size=5)
    cfg = tiny_config()
    assert evaluate_frontiers(belief, frontiers, (3, 0), cfg, energy_left=3.5) == []
    (cand,) = evaluate_frontiers(belief, frontiers, (3, 0), cfg, energy_left=3.7)
    assert cand.goal == (3, 3)
    # Every frontier cell (column 3) costs at least 3 m + 2 x 0.3 m climbed = 3.6.
    field = cost_field(belief, (3, 0), cfg, energy_left=3.5)
    assert np.isinf(field.cost[:, 3]).all() and np.isfinite(field.cost[3, 2])


def test_one_dijkstra_prices_all_frontiers(monkeypatch):
    observed = np.zeros((40, 40), dtype=bool)
    observed[5:15, 5:15] = True
    observed[25:35, 22:38] = True
    image = np.zeros((40, 40), dtype=np.float32)
    belief = Belief(image, observed, resolution=0.1)
    frontiers = find_frontiers(observed, belief.obstacles, min_size=5)
    assert len(frontiers) == 2
    calls = []
    real = utility.costs_from

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(utility, "costs_from", counting)
    cands = evaluate_frontiers(belief, frontiers, (10, 10), PlannerConfig(utility="paper"))
    assert len(calls) == 1
    assert len(cands) == 2
    assert [c.utility for c in cands] == sorted((c.utility for c in cands), reverse=True)


def test_max_candidates_keeps_the_cheapest():
    observed = np.zeros((30, 60), dtype=bool)
    observed[10:20, 5:55] = True
    observed[10:20, 14:16] = False  # two unobserved slots cut frontiers at different ranges
    observed[10:20, 44:46] = False
    belief = Belief(np.zeros((30, 60), np.float32), observed, resolution=0.1)
    frontiers = find_frontiers(observed, belief.obstacles, min_size=5)
    cfg = PlannerConfig(utility="paper", max_candidates=1, robot_radius=0.0)
    everything = evaluate_frontiers(
        belief, frontiers, (15, 30), PlannerConfig(utility="paper", robot_radius=0.0)
    )
    (cheapest,) = evaluate_frontiers(belief, frontiers, (15, 30), cfg)
    assert len(everything) > 1
    assert cheapest.cost == pytest.approx(min(c.cost for c in everything))


def test_robot_inside_the_inflation_margin_can_still_leave():
    image = np.zeros((30, 30), dtype=np.float32)
    image[:, 10] = 1.0  # a wall one cell west of the robot
    observed = np.zeros((30, 30), dtype=bool)
    observed[:, :20] = True
    belief = Belief(image, observed, resolution=0.1)
    cfg = PlannerConfig(robot_radius=0.25)
    field = cost_field(belief, (15, 11), cfg)
    assert not field.blocked[15, 11] and field.blocked[15, 10]
    frontiers = find_frontiers(observed, belief.obstacles, min_size=5)
    cands = evaluate_frontiers(belief, frontiers, (15, 11), cfg, field=field)
    assert cands and cands[0].goal[1] == 19


def test_belief_validates_shapes_and_decodes_heights():
    with pytest.raises(ValueError, match="observed"):
        Belief(np.zeros((4, 4), np.float32), np.zeros((3, 4), bool), resolution=0.1)
    with pytest.raises(ValueError, match="resolution"):
        Belief(np.zeros((4, 4), np.float32), np.zeros((4, 4), bool), resolution=0.0)
    belief = tiny_belief()
    assert_allclose(belief.heights[0, :4], [0.0, 0.1, 0.2, 0.3], rtol=1e-6)
    assert belief.obstacles.sum() == 1 and belief.obstacles[2, 4]
    assert_allclose(belief.grid.cell_to_world(np.array([3, 0])), [0.5, 3.5])


def test_observed_hilltops_stay_traversable_under_a_low_predictor_threshold():
    # 4cnet-paper's calibrated threshold is 0.40 and 4cnet's 0.55, below the highest terrain
    # (image 0.6 at z_max): an observed hilltop must not become a wall, a predicted one may.
    image = np.full((4, 4), 0.58, np.float32)
    image[0, 0] = 1.0  # an observed obstacle
    observed = np.zeros((4, 4), bool)
    observed[:2] = True
    belief = Belief(image, observed, resolution=0.1, threshold=0.4)
    assert belief.obstacles[0, 0] and not belief.obstacles[0, 1] and not belief.obstacles[1, 3]
    assert belief.obstacles[2:].all()  # predicted cells follow the predictor's threshold
    assert belief.heights[1, 1] == pytest.approx(0.58 / 0.6 * 0.3, rel=1e-5)
    assert belief.heights[2, 2] == pytest.approx(0.3) and belief.heights[0, 0] == pytest.approx(0.3)


@pytest.mark.parametrize("mode", ["block", "occlude"])
def test_predicted_walls_block_paths_only_when_asked(mode):
    # 9 x 9 cells of 1 m, flat; the robot observed columns 0-2. Column 5 is a predicted
    # (unobserved) wall from row 0 to row 7 and row 8 is open; column 1 has an observed
    # obstacle at row 4. "block" routes round the predicted wall's end; "occlude" goes
    # straight through it, paying the climb onto its believed height; the observed
    # obstacle blocks in both modes.
    image = np.zeros((9, 9), dtype=np.float32)
    image[:8, 5] = 1.0
    image[4, 1] = 1.0
    observed = np.zeros((9, 9), dtype=bool)
    observed[:, :3] = True
    belief = Belief(image, observed, resolution=1.0)
    cfg = PlannerConfig(robot_radius=0.0, predicted_obstacles=mode)
    field = cost_field(belief, (2, 0), cfg)
    straight = field.cost[2, 8]
    if mode == "block":
        assert np.isinf(field.cost[2, 5])
        assert straight > 10.0  # round the wall's end at row 8 and back
    else:
        assert np.isfinite(field.cost[2, 5])
        assert straight == pytest.approx(8.0 + cfg.climb_cost * 0.3, rel=1e-6)
    assert np.isinf(field.cost[4, 1])
    with pytest.raises(ValueError, match="predicted_obstacles"):
        PlannerConfig(predicted_obstacles="ignore")


def test_potential_map_sums_the_square_around_each_cell():
    # Asserts: the potential of a cell is the weight (x cell area) in the square of the
    # given half-side around it; cells beyond the map count zero.
    w = np.zeros((7, 7))
    w[0, 0], w[3, 3], w[6, 6] = 1.0, 2.0, 4.0
    pot = utility.potential_map(w, 1.0, 0.25)
    assert pot[3, 3] == pytest.approx(2.0 * 0.25)
    assert pot[1, 1] == pytest.approx(1.0 * 0.25)  # (0, 0) is within one cell; (3, 3) is not
    assert pot[2, 2] == pytest.approx(2.0 * 0.25)
    assert pot[5, 5] == pytest.approx(4.0 * 0.25)
    assert pot[0, 6] == 0.0


def test_potential_weight_prefers_a_goal_beside_large_unseen_ground():
    # 21 x 41 cells of 0.5 m, flat, no obstacles; the robot at (10, 5) has observed all but
    # a 1 x 5-cell sliver just east of it (row 10, columns 8-12) and a block of columns
    # 30-40 far east. Without the potential the sliver, close and cheap, wins on gain per
    # energy; with potential_weight 1 a goal at the block wins, because much more unseen
    # ground lies around it. (With rate_offset 0 the sliver's gain per energy is too high for
    # any weight: the option was measured, and dropped, under rate_offset 0.3.)
    observed = np.ones((21, 41), dtype=bool)
    observed[10, 8:13] = False
    observed[:, 30:] = False
    belief = Belief(np.zeros((21, 41), np.float32), observed, resolution=0.5)
    frontiers = find_frontiers(belief.observed, belief.obstacles, 1)
    picks = {}
    for w in (0.0, 1.0):
        cfg = PlannerConfig(
            robot_radius=0.0, potential_weight=w, deep_goals=False, lanes="off", rate_offset=0.3
        )
        best = evaluate_frontiers(belief, frontiers, (10, 5), cfg)[0]
        picks[w] = best.goal
    assert 7 <= picks[0.0][1] <= 13  # the sliver
    assert picks[1.0][1] >= 29  # the block
    with pytest.raises(ValueError, match="potential_weight"):
        PlannerConfig(potential_weight=-1.0)


def test_the_world_edge_is_inflated_like_an_obstacle():
    # 3 x 3 m open world at 0.1 m; robot_radius 0.3 m: cell centres 0.05-0.25 m from the
    # edge are blocked, 0.35 m is free. A bush 0.45 m from the south edge closes the gap
    # between them, which the body (0.43 m wide) could not pass.
    image = np.zeros((30, 30), dtype=np.float32)
    observed = np.ones((30, 30), dtype=bool)
    cfg = PlannerConfig(robot_radius=0.3)
    field = cost_field(Belief(image, observed, resolution=0.1), (15, 15), cfg)
    assert np.isinf(field.cost[:3]).all() and np.isinf(field.cost[:, -3:]).all()
    assert np.isfinite(field.cost[3, 3:-3]).all()
    image[4:12, 14:16] = 1.0  # rows 4-11: its south face 0.4 m from the edge
    field = cost_field(Belief(image, observed, resolution=0.1), (3, 5), cfg)
    straight = 2.0  # row 3 from column 5 to 25, were the edge corridor open
    assert field.cost[3, 25] > straight + 1.0  # round the bush's north end instead


def test_predicted_reach_drops_far_predicted_obstacles_only():
    # Columns 0-3 observed (1 m cells); predicted obstacles at 1 m and 3 m from them.
    heights = np.minimum(np.arange(7) * 0.1, 0.3)
    image = np.tile(0.6 * heights / 0.3, (7, 1)).astype(np.float32)
    image[2, 4] = 1.0  # 1 m from the observed column 3
    image[5, 6] = 1.0  # 3 m from it
    image[0, 1] = 1.0  # an observed obstacle
    observed = np.zeros((7, 7), dtype=bool)
    observed[:, :4] = True
    prob = np.where(image > 0.8, 0.9, 0.1)
    full = Belief(image, observed, resolution=1.0, obstacle_prob=prob)
    near = full.with_reach(1.5)
    assert full.with_reach(None) is full
    assert full.obstacles[2, 4] and full.obstacles[5, 6]
    assert near.obstacles[2, 4] and near.obstacles[0, 1]
    assert not near.obstacles[5, 6]
    # The dropped cell is free ground at the mean observed terrain height (NPE's fill), not
    # an obstacle's z_max, so a path across it is not charged a climb.
    ground = observed & (image <= 0.8)
    fill = float((np.clip(image / 0.6, 0, 1) * 0.3)[ground].mean())
    assert near.heights[5, 6] == pytest.approx(fill, abs=1e-6)
    assert near.traversability()[5, 6] == pytest.approx(1.0)
    assert near.traversability()[2, 4] == pytest.approx(0.1)
    assert not full.with_reach(0.0).obstacles[:, 4:].any()
    with pytest.raises(ValueError, match="obstacle_reach"):
        Belief(image, observed, resolution=1.0, obstacle_reach=-1.0)


def test_policy_plans_on_the_reach_limited_belief():
    from planner.policy import ExplorationPolicy

    # 8 x 8 m at 0.25 m: the west 2 m observed flat, a predicted wall 0.75-1 m east of it.
    image = np.full((32, 32), 0.3, dtype=np.float32)
    observed = np.zeros((32, 32), dtype=bool)
    observed[:, :8] = True
    image[:, 10:12] = 1.0
    belief = Belief(image, observed, resolution=0.25)
    pose = (1.0, 4.0, 0.0)
    walled = ExplorationPolicy(PlannerConfig(robot_radius=0.0)).plan(belief, pose, 40.0)
    reach = ExplorationPolicy(PlannerConfig(robot_radius=0.0, predicted_reach=0.5))
    opened = reach.plan(belief, pose, 40.0)
    # Beyond the reach the wall is free ground: what lies behind it is worth seeing again.
    assert walled is not None and opened is not None
    assert opened.info > walled.info
