"""The ``nearest-frontier`` planner: the reachable frontier nearest by path, not the largest."""

from __future__ import annotations

import numpy as np

from planner.belief import Belief
from planner.frontiers import find_frontiers
from planner.registry import PLANNERS
from tests.planner.helpers import candidates, config

RES = 0.1
CFG = config(robot_radius=0.0)
START = (20, 10)  # row, col of the robot: (1.05, 2.05) m
POSE = (1.05, 2.05, 0.0)


def three_frontiers(pocket_seen: bool = False) -> Belief:
    """4 x 6 m, flat and observed but for three unknown regions: a 3 x 3-cell pocket 1.7 m
    east of the robot (a 16-cell frontier), the whole strip x >= 5 m 3.9 m east (a 40-cell
    frontier), and a pocket 1.2 m north inside a box of observed walls (its frontier is
    nearest in a straight line, but no path reaches it)."""
    observed = np.ones((40, 60), dtype=bool)
    image = np.zeros((40, 60), np.float32)
    if not pocket_seen:
        observed[18:21, 28:31] = False
    observed[:, 50:] = False
    image[2:11, 8] = image[2:11, 16] = 1.0  # the box: walls on all four sides
    image[2, 8:17] = image[10, 8:17] = 1.0
    observed[5:8, 11:14] = False
    return Belief(image, observed, RES)


def test_it_picks_the_nearest_reachable_frontier_not_the_largest_nor_the_walled_one():
    belief = three_frontiers()
    frontiers = find_frontiers(belief.observed, belief.obstacles, 5)
    assert sorted(f.size for f in frontiers) == [16, 16, 40]
    cands = candidates("nearest", belief, frontiers, START, CFG)
    assert len(cands) == 2  # the walled pocket's frontier is unreachable
    best = cands[0]
    assert best.frontier_size == 16 and best.goal[1] == 27 and 17 <= best.goal[0] <= 21
    assert best.utility == -best.cost and best.cost < cands[1].cost
    assert cands[1].frontier_size == 40 and cands[1].goal[1] == 49
    # The Eq. 15-17 utility ranks the large frontier first on the same belief.
    assert candidates("paper", belief, frontiers, START, CFG)[0].frontier_size == 40


def test_the_planner_drives_to_the_nearest_then_on_once_it_is_seen():
    planner = PLANNERS.make("nearest-frontier", config=CFG)
    goal = planner.plan(three_frontiers(), POSE, energy_left=100.0)
    assert goal is not None and goal.goal[1] == 27 and not planner.done
    assert planner.goal_xy is not None and planner.path_xy.shape[1] == 2
    # The pocket observed: the held goal is no longer a frontier, the strip is next.
    nxt = planner.plan(three_frontiers(pocket_seen=True), POSE, energy_left=100.0)
    assert nxt is not None and nxt.goal[1] == 49
    # The budget does not prune goals; with nothing left to explore the planner is done.
    assert planner.plan(three_frontiers(), POSE, energy_left=0.1) is not None
    done = Belief(np.zeros((40, 60), np.float32), np.ones((40, 60), bool), RES)
    assert planner.plan(done, POSE, energy_left=100.0) is None and planner.done
    assert planner.stats()["goals_reached"] == 0
