"""Exploration planners of 4CNet-E (paper Section IV.C): frontiers, goal utilities,
energy-optimal grid paths, elastic-band control and the per-robot decentralized policy.

Works on numpy arrays only (no MuJoCo), so it runs on a real robot's maps. Modules:

- `planner.base`: the `Planner` protocol a trial and the robot stack drive.
- `planner.registry`: `PLANNERS`, planners by name; `planner.catalog`: the core factories
  (``visibility``, ``paper``, ``nearest-frontier``).
- `planner.config`: `PlannerConfig` and its groups (utility, territory, navigation).
- `planner.belief`: the `Belief` a robot plans on and the Dijkstra `CostField` on it.
- `planner.policy`: `ExplorationPolicy`, goal keeping and path following for every core
  planner; `planner.goals`: candidates and the `Utility` interface; the utilities:
  `planner.paper` (Eq. 15-17), `planner.visibility` (with `planner.lineofsight` and
  `planner.lanes`), `planner.nearest`; `planner.territory`: the team's split of the world.
- `planner.frontiers`, `planner.elastic_band`: frontier detection and the local planner.

Importing this package imports nothing else, so listing the registered planners stays cheap.
"""
