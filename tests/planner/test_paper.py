"""Eq. 15-17 frontier utility (the ``paper`` planner), checked against numbers worked out by
hand; the belief and its cost field."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import planner.belief as belief_module
from planner.belief import Belief, belief_from, cost_field
from planner.frontiers import find_frontiers
from planner.paper import PaperUtility, information_gain
from planner.policy import ExplorationPolicy
from tests.planner.helpers import candidates, config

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


def tiny_config(**kw):
    return config(robot_radius=0.0, info_radius=1.5, **kw)


def evaluate_frontiers(belief, frontiers, start, cfg, energy_left=None, field=None):
    return candidates("paper", belief, frontiers, start, cfg, energy_left, field)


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
    field = cost_field(belief, (3, 0), cfg, limit=3.5)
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
    real = belief_module.costs_from

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(belief_module, "costs_from", counting)
    cands = evaluate_frontiers(belief, frontiers, (10, 10), config())
    assert len(calls) == 1
    assert len(cands) == 2
    assert [c.utility for c in cands] == sorted((c.utility for c in cands), reverse=True)
    # A planning cycle of the policy runs Dijkstra once too.
    ExplorationPolicy(config(), PaperUtility(config())).plan(belief, (1.05, 1.05, 0.0), 50.0)
    assert len(calls) == 2


def test_max_candidates_keeps_the_cheapest():
    observed = np.zeros((30, 60), dtype=bool)
    observed[10:20, 5:55] = True
    observed[10:20, 14:16] = False  # two unobserved slots cut frontiers at different ranges
    observed[10:20, 44:46] = False
    belief = Belief(np.zeros((30, 60), np.float32), observed, resolution=0.1)
    frontiers = find_frontiers(observed, belief.obstacles, min_size=5)
    cfg = config(max_candidates=1, robot_radius=0.0)
    everything = evaluate_frontiers(belief, frontiers, (15, 30), config(robot_radius=0.0))
    (cheapest,) = evaluate_frontiers(belief, frontiers, (15, 30), cfg)
    assert len(everything) > 1
    assert cheapest.cost == pytest.approx(min(c.cost for c in everything))


def test_robot_inside_the_inflation_margin_can_still_leave():
    image = np.zeros((30, 30), dtype=np.float32)
    image[:, 10] = 1.0  # a wall one cell west of the robot
    observed = np.zeros((30, 30), dtype=bool)
    observed[:, :20] = True
    belief = Belief(image, observed, resolution=0.1)
    cfg = config(robot_radius=0.25)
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
    cfg = config(robot_radius=0.0, predicted_obstacles=mode)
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
        config(predicted_obstacles="ignore")


def test_the_world_edge_is_inflated_like_an_obstacle():
    # 3 x 3 m open world at 0.1 m; robot_radius 0.3 m: cell centres 0.05-0.25 m from the
    # edge are blocked, 0.35 m is free. A bush 0.45 m from the south edge closes the gap
    # between them, which the body (0.43 m wide) could not pass.
    image = np.zeros((30, 30), dtype=np.float32)
    observed = np.ones((30, 30), dtype=bool)
    cfg = config(robot_radius=0.3)
    field = cost_field(Belief(image, observed, resolution=0.1), (15, 15), cfg)
    assert np.isinf(field.cost[:3]).all() and np.isinf(field.cost[:, -3:]).all()
    assert np.isfinite(field.cost[3, 3:-3]).all()
    image[4:12, 14:16] = 1.0  # rows 4-11: its south face 0.4 m from the edge
    field = cost_field(Belief(image, observed, resolution=0.1), (3, 5), cfg)
    straight = 2.0  # row 3 from column 5 to 25, were the edge corridor open
    assert field.cost[3, 25] > straight + 1.0  # round the bush's north end instead


def test_belief_from_reads_one_robot_of_a_batched_prediction():
    from types import SimpleNamespace

    from testbed.core.maps import GridMap

    grid = GridMap(np.zeros((6, 5), np.float32), np.zeros((6, 5), bool), 0.2, (1.0, -2.0))
    image = np.stack([np.full((6, 5), v, np.float32) for v in (0.1, 0.2)])
    conf = np.stack([np.full((6, 5), v) for v in (0.3, 0.4)])
    observed = np.zeros((6, 5), bool)
    traj = np.ones((6, 5), np.float32)
    pred = SimpleNamespace(image=image, confidence=conf, obstacle_prob=None, threshold=0.7)
    belief = belief_from(pred, 1, grid, observed, traj)
    assert belief.image[0, 0] == pytest.approx(0.2) and belief.confidence[0, 0] == 0.4
    assert (belief.resolution, belief.origin, belief.threshold) == (0.2, (1.0, -2.0), 0.7)
    assert belief.obstacle_prob is None and belief.territory is None
    assert belief.trajectories is traj and belief.z_max == grid.z_max
