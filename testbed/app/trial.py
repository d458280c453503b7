"""One decentralized exploration trial (4CNet-E, paper Fig. 2) from config to run folder.

Each robot owns its map, its received trajectories, its predictor call, its frontier choice
and its budget; the loop below only hands each robot its own data. Logging observes.
"""

from __future__ import annotations

import dataclasses
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from planner.base import STATS, Planner
from planner.belief import Belief, belief_from
from planner.config import PlannerConfig
from planner.registry import DEFAULT, PLANNERS
from planner.territory import team_territories
from predictor import metrics, registry
from testbed.core.config import ConfigError, check_choice, check_range, to_dict
from testbed.core.plugins import Context
from testbed.core.runio import SUMMARY, MetricsLog, StagedRun, sha256_file, write_json_atomic
from testbed.world.presets import world_names
from testbed.world.sim import SimConfig, TeamSim
from testbed.world.starts import LAYOUTS, start_poses
from testbed.world.terrain import TerrainConfig, cached_terrain

BUDGETS = {"low": 0.2, "medium": 0.4, "high": 0.6}  # share of the area the budget could sweep


@dataclass(frozen=True)
class TrialConfig:
    """A whole trial: world, team, method, budget and logging."""

    study: str = "default"
    """Study name: the run folder is runs/out/<study>/<trial-id>/."""
    world: str = "sparse"
    """World preset name (a TOML file in assets/worlds/, merged beneath the other fields by
    `testbed.app.worlds.trial_config`); recorded in the trial id."""
    seed: int = 0
    """Trial seed: terrain, starts, sensing noise and radio dropout all derive from it."""
    robots: int = 3
    """Team size."""
    layout: Literal["opposite", "center", "random"] = "opposite"
    """Start layout (paper Fig. 8b): opposite, center or random (>= 3 m apart)."""
    budget: Literal["low", "medium", "high"] = "medium"
    """Energy budget level: low, medium or high (see budget_for)."""
    budget_energy: float | None = None
    """Explicit per-robot energy budget (Eq. 1 units), overriding `budget`; None = use level."""
    predictor: str = "4cnet"
    """Map predictor by name (`fourcnet predictors` lists the installed ones); recorded in
    the trial id."""
    planner: str = DEFAULT
    """Exploration planner by name: visibility (the gain the LiDAR would newly see per unit
    of energy), paper (Eq. 15-17), nearest-frontier (Yamauchi's nearest reachable frontier);
    `fourcnet planners` lists the installed ones. Recorded in the trial id unless it is
    visibility."""
    max_time: float = 600.0
    """Simulated seconds after which the trial stops even if budgets remain."""
    plan_period: float = 2.0
    """Seconds between planning cycles (predictor call + goal choice) per robot."""
    log_period: float = 1.0
    """Seconds between map images and metrics rows in the recording and metrics.jsonl."""
    record: bool = True
    """Write recording.rrd (rerun) into the run folder."""
    device: str = "cpu"
    """Where a learned predictor's networks run: cpu, cuda, cuda:N or auto (CUDA when
    available). Not part of the trial id: a trial's result does not depend on it beyond
    floating-point rounding."""
    terrain: TerrainConfig = TerrainConfig()
    """The generated world."""
    sim: SimConfig = SimConfig()
    """Physics, sensing, mapping, energy and radio."""
    planning: PlannerConfig = PlannerConfig()
    """The planner's parameters: energy model, goal utility, territories and navigation."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        check_range(n, "seed", self.seed, 0, 2**32 - 1)
        check_range(n, "robots", self.robots, 1, 32)
        check_choice(n, "layout", self.layout, LAYOUTS)
        check_choice(n, "budget", self.budget, tuple(BUDGETS))
        if self.budget_energy is not None:
            check_range(n, "budget_energy", self.budget_energy, 0.0, 1e6, lo_open=True)
        check_range(n, "max_time", self.max_time, 0.0, 1e5, lo_open=True)
        check_range(n, "plan_period", self.plan_period, 0.05, 60.0)
        check_range(n, "log_period", self.log_period, 0.05, 600.0)
        if not self.study or "/" in self.study or self.study.startswith("."):
            raise ConfigError(f"{n}.study = {self.study!r}; use a plain folder name")
        check_choice(n, "world", self.world, world_names())
        if self.predictor not in registry.names():
            raise ConfigError(f"{n}.predictor: {registry.PREDICTORS.unknown(self.predictor)}")
        if self.planner not in PLANNERS.names():
            raise ConfigError(f"{n}.planner: {PLANNERS.unknown(self.planner)}")

    @property
    def trial_id(self) -> str:
        """Return the run folder name: method, world and size, team, layout, budget and seed,
        then ``__p-<planner>`` for a planner other than the default, and ``__f-<stem>-<hash>``
        (the file's stem and the first 8 hex digits of its sha256) for a world from a terrain
        file, so two files never share a folder."""
        size = "x".join(f"{v:g}" for v in self.terrain.size)
        planner = "" if self.planner == DEFAULT else f"__p-{self.planner}"
        terrain = "" if self.terrain.file is None else f"__f-{_file_tag(self.terrain.file)}"
        return (
            f"{self.predictor}__{self.world}-{size}__r{self.robots}__{self.layout}__"
            f"{self.budget}__s{self.seed}{planner}{terrain}"
        )


_FILE_TAGS: dict[tuple[str, int, int], str] = {}


def _file_tag(file: str) -> str:
    """Return ``<stem>-<sha256[:8]>`` of a terrain file (cached by path, size and mtime); the
    stem is reduced to letters, digits, ``.``, ``_`` and ``-``."""
    path = Path(file).expanduser()
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", path.stem)[:40] or "file"
    try:
        st = path.stat()
    except OSError:
        return f"{stem}-missing"  # loading the world names the missing file
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _FILE_TAGS:
        _FILE_TAGS[key] = sha256_file(path)[:8]
    return f"{stem}-{_FILE_TAGS[key]}"


def planning_config(cfg: TrialConfig) -> PlannerConfig:
    """Return the `PlannerConfig` the planners of `cfg` get: its own, with the visibility
    gain's sensing range set to the LiDAR's when it is None."""
    planning = cfg.planning
    if planning.utility.sensor_range is None:
        utility = dataclasses.replace(planning.utility, sensor_range=cfg.sim.lidar_range)
        planning = dataclasses.replace(planning, utility=utility)
    return planning


def make_planner(cfg: TrialConfig, resolution: float, robot: int = 0) -> Planner:
    """Return the planner of robot index `robot` in `cfg` (`TrialConfig.planner` built by its
    registered factory from `planning_config`), on a map of `resolution` metres per cell."""
    ctx = Context(config=planning_config(cfg), seed=cfg.seed, robot=robot,
                  resolution=resolution)
    return PLANNERS.make(cfg.planner, ctx)


def budget_for(cfg: TrialConfig) -> float:
    """Return the per-robot energy budget (Eq. 1 units) of ``cfg``.

    Size-independent rule: a level's share f (low 0.2, medium 0.4, high 0.6) of the world
    area A, swept by a swath as wide as the sensor (2 s, s = sensing range), is a path of
    length f * A / (2 s); the team shares it equally, at w energy per metre. A perfect
    lawnmower would cover exactly f; real exploration overlaps, detours and climbs.
    """
    if cfg.budget_energy is not None:
        return float(cfg.budget_energy)
    area = cfg.terrain.size[0] * cfg.terrain.size[1]
    f = BUDGETS[cfg.budget]
    return cfg.sim.energy.w * f * area / (2.0 * cfg.sim.lidar_range * cfg.robots)


def sweep_limit(cfg: TrialConfig, initial_coverage: float, budgets: list[float]) -> float:
    """Return the most team coverage (%) the budgets could buy: the sweep limit.

    A robot sweeping fresh ground sees a swath 2 s wide (s = sensing range), so coverage
    cannot exceed the initial view plus 2 s times the team's affordable path length over the
    area (budget / w metres per robot, climbing free), capped at 100 %.
    """
    area = cfg.terrain.size[0] * cfg.terrain.size[1]
    path = sum(budgets) / cfg.sim.energy.w
    return min(100.0, initial_coverage + 100.0 * 2.0 * cfg.sim.lidar_range * path / area)


def overlap_share(observed: list[np.ndarray]) -> float:
    """Return the share (%) of the world's cells observed by more than one robot."""
    count = np.sum(np.stack([np.asarray(o, dtype=np.int32) for o in observed]), axis=0)
    return float(100.0 * (count > 1).mean())


class Trial:
    """A running trial; ``run()`` executes it to the end and writes the run folder."""

    def __init__(
        self,
        cfg: TrialConfig,
        out_root: Path = Path("runs/out"),
        viewer: bool = False,
        on_plan: Callable[..., None] | None = None,
    ) -> None:
        """Build the world, team and predictor of ``cfg``.

        ``on_plan(trial, active, observed, mask, trajectories)``, if given, observes every
        planning cycle's predictor inputs (world grid, one row per active robot) before the
        call; it must not change them (`testbed.app.trial_data` samples datasets this way).
        """
        self.cfg = cfg
        self.on_plan = on_plan
        self.run_dir = Path(out_root) / cfg.study / cfg.trial_id
        self.viewer = viewer
        ss = np.random.SeedSequence([cfg.seed, 0x7121A1])
        start_rng = np.random.default_rng(ss.spawn(1)[0])
        cfg.terrain.check_resources(cfg.robots)  # refuses a world this machine cannot hold
        self.terrain = cached_terrain(cfg.terrain, cfg.seed)
        self.starts = start_poses(self.terrain.grid, cfg.robots, cfg.layout, start_rng)
        self.budget = budget_for(cfg)
        self.sim = TeamSim(self.terrain, self.starts, cfg.sim, [self.budget] * cfg.robots, cfg.seed)
        g = self.terrain.grid
        self.planners = [make_planner(cfg, g.resolution, i) for i in range(cfg.robots)]
        starts_xy = np.array([p[:2] for p in self.starts])
        self.territories: list[np.ndarray | None] = team_territories(
            g, starts_xy, cfg.planning.territory.mode
        )
        self.predictor = registry.make(
            cfg.predictor,
            self.terrain.grid,
            resolution=self.terrain.grid.resolution,
            seed=cfg.seed,
            device=cfg.device,
        )
        self.last_prediction: list[Any] = [None] * cfg.robots
        self.plan_calls = 0
        self.initial_coverage = 100.0 * self.sim.team_coverage()
        self.sweep_limit = sweep_limit(cfg, self.initial_coverage, [self.budget] * cfg.robots)
        self.dt = 1.0 / cfg.sim.control_rate
        """Control period (s)."""
        self.plan_every = max(1, int(round(cfg.plan_period / self.dt)))
        """Control ticks per planning cycle."""
        self.max_ticks = int(round(cfg.max_time / self.dt))
        """Control ticks after which the trial stops."""

    def beliefs(self) -> list[tuple[int, Belief]]:
        """Return ``(robot, belief)`` of every active robot for this planning cycle: one
        batched predictor call on the robots' own maps (empty when every robot is out of
        energy). Keeps each robot's prediction and confidence for the recording."""
        sim = self.sim
        active = [i for i in range(sim.n) if not sim.energy[i].exhausted]
        if not active:
            return []
        obs = np.stack([sim.maps[i].image() for i in active])
        mask = np.stack([sim.maps[i].observed for i in active])
        traj = np.stack([sim.comms.images[i] for i in active])
        if self.on_plan is not None:
            self.on_plan(self, active, obs, mask, traj)
        t0 = time.perf_counter()
        pred = self.predictor.predict(obs, mask, traj)
        sim.timers.add("prediction", time.perf_counter() - t0)
        g = self.terrain.grid
        out = []
        for k, i in enumerate(active):
            belief = belief_from(pred, k, g, mask[k], traj[k], self.territories[i])
            # Log the confidence the planner used: uniform (0) on predicted cells without a CN.
            self.last_prediction[i] = (pred.image[k], 1.0 - belief.uncertainty())
            out.append((i, belief))
        return out

    def pose_xy_yaw(self, robot: int) -> tuple[float, float, float]:
        """Return robot `robot`'s ``(x, y, yaw)`` (m, rad), as its planner receives it."""
        pose = self.sim.world.pose(robot)
        return pose[0], pose[1], pose[3]

    def _plan(self) -> None:
        """Run one planning cycle for every active robot: predict (batched), then choose."""
        beliefs = self.beliefs()
        if not beliefs:
            return
        t1 = time.perf_counter()
        for i, belief in beliefs:
            self.planners[i].plan(belief, self.pose_xy_yaw(i), self.sim.energy[i].left)
        self.sim.timers.add("planning", time.perf_counter() - t1)
        self.plan_calls += 1

    def finished(self) -> bool:
        """Return True once every robot is out of energy or its planner is done."""
        sim = self.sim
        return all(sim.energy[i].exhausted or self.planners[i].done for i in range(sim.n))

    def run(self, progress: bool = False, overwrite: bool = False) -> dict[str, Any]:
        """Run to completion; return the summary (also written to summary.json, last).

        Every file goes into a staging folder that becomes ``run_dir`` only once the trial is
        complete (`testbed.core.runio.StagedRun`), so an earlier run there survives a failed or
        killed rerun. Raises OutputError before simulating when ``run_dir`` holds a complete
        run and ``overwrite`` is False, or when another process is writing it.
        """
        staged = StagedRun(self.run_dir, overwrite)
        with staged as stage:
            summary = self._run_into(stage, progress)
            write_json_atomic(stage / SUMMARY, summary)
            staged.commit()
        return summary

    def _run_into(self, folder: Path, progress: bool) -> dict[str, Any]:
        """Return the summary after simulating to the end, writing config, metrics and
        recording into ``folder``."""
        from testbed.app.recording import TrialRecorder

        cfg, sim = self.cfg, self.sim
        write_json_atomic(folder / "config.json", to_dict(cfg))
        log = MetricsLog(folder / "metrics.jsonl")
        names = [f"robot{i}" for i in range(sim.n)]
        rec = None
        if cfg.record or self.viewer:
            rec = TrialRecorder(
                folder / "recording.rrd" if cfg.record else None,
                recording_id=f"{cfg.study}/{cfg.trial_id}",
                robot_names=names,
                spawn_viewer=self.viewer,
            )
            rec.log_world(self.terrain.grid)
        bar = _progress(progress)
        wall0 = time.perf_counter()
        try:
            tick = 0
            while tick < self.max_ticks:
                self._plan()
                if self.finished():
                    break
                tick = self.drive(tick, rec, log, bar)
            summary = self.summary(time.perf_counter() - wall0)
            if rec is not None:
                rec.log_event(f"trial finished: coverage {summary['team_coverage']:.1f}%")
        finally:
            if bar is not None:
                bar.close()
            sim.close()
            log.close()
            if rec is not None:
                rec.close()
        return summary

    def drive(
        self, tick: int, rec: Any = None, log: MetricsLog | None = None, bar: Any = None
    ) -> int:
        """Simulate from control tick `tick` to the next planning cycle (or `max_ticks`):
        each robot's planner steers, the team moves, and the recording, metrics log and
        progress bar (each optional) observe. Return the tick reached."""
        cfg, sim = self.cfg, self.sim
        body = cfg.planning.navigation.teammate_body
        log_every = max(1, int(round(cfg.log_period / self.dt)))
        stop = min(self.max_ticks, tick + self.plan_every)
        while tick < stop:
            cmds = np.zeros((sim.n, 2))
            for i in range(sim.n):
                pose = sim.world.pose(i)
                points, mates = sim.scans[i].control_points(body)
                cmds[i] = self.planners[i].control(
                    (pose[0], pose[1], pose[3]),
                    points,
                    self.dt,
                    teammate_xy=mates,
                    tilt=sim.world.tilt(i),
                )
            sim.tick(cmds)
            tick += 1
            if rec is not None:  # robots that tipped over in this tick
                for i in np.flatnonzero(sim.tipped_at == sim.time):
                    rec.log_event(f"robot{i} tipped over at t={sim.tipped_at[i]:.1f} s", "WARN")
            if log is not None and (rec is not None or tick % log_every == 0):
                t0 = time.perf_counter()
                self._log(tick, rec, log, full=tick % log_every == 0)
                sim.timers.add("logging", time.perf_counter() - t0)
            if bar is not None and tick % log_every == 0:
                spent = (
                    100
                    * sum(min(e.used, e.budget) for e in sim.energy)
                    / (sum(e.budget for e in sim.energy))
                )
                bar.update(int(spent) - bar.n)
                bar.set_postfix(cov=f"{100 * sim.team_coverage():.1f}%", t=f"{sim.time:.0f}s")
        return tick

    def _log(self, tick: int, rec, log: MetricsLog, full: bool) -> None:
        sim = self.sim
        poses = sim.poses()
        if rec is not None:
            rec.set_time(tick, sim.time)
            for i in range(sim.n):
                name = f"robot{i}"
                p = self.planners[i]
                hits = sim.scans[i].hit_points()
                rec.log_robot(
                    name,
                    pose=tuple(poses[i]),
                    scan_xy=hits[:, :2],
                    path_xy=p.path_xy if len(p.path_xy) else None,
                    goal_xy=None if p.goal_xy is None else tuple(p.goal_xy),
                    trail_xy=np.array(sim.comms.trajectories[i]) if full else None,
                )
                if full:
                    e = sim.energy[i]
                    rec.log_scalars(
                        name, energy_used=e.used, energy_left=e.left, distance=e.distance
                    )
                    pred = self.last_prediction[i]
                    rec.log_maps(
                        name,
                        observed=sim.maps[i].image(),
                        observed_mask=sim.maps[i].observed,
                        predicted=None if pred is None else pred[0],
                        confidence=None if pred is None else pred[1],
                        trajectories=sim.comms.images[i],
                    )
        if not full:
            return
        # Team figures once per logging period, for the recording and metrics.jsonl alike.
        coverage = 100.0 * sim.team_coverage()
        overlap = overlap_share([m.observed for m in sim.maps])
        used = sum(e.used for e in sim.energy)
        if rec is not None:
            rec.log_team(
                coverage=coverage,
                sweep_limit=self.sweep_limit,
                efficiency=100.0 * coverage / max(self.sweep_limit, 1e-9),
                overlap=overlap,
                energy_used=used,
            )
        log.write(
            {
                "tick": tick,
                "sim_time": sim.time,
                "team_coverage": coverage,
                "team_energy_used": used,
                "overlap": overlap,
                "energy_used": [e.used for e in sim.energy],
                "coverage": [100 * m.coverage() for m in sim.maps],
                "poses": poses[:, [0, 1, 3]].round(4),
            }
        )

    def summary(self, wall: float) -> dict[str, Any]:
        """Return the trial summary: team coverage and per-robot energy, distance, contacts."""
        sim = self.sim
        truth = self.terrain.grid.image()
        ecfg = self.cfg.sim.energy
        robots = []
        stats = [{**STATS, **p.stats()} for p in self.planners]
        for i in range(sim.n):
            e = sim.energy[i]
            coverage = 100 * sim.maps[i].coverage()
            row: dict[str, Any] = {
                "name": f"robot{i}",
                "coverage": coverage,
                "energy_used": e.used,
                "energy_budget": e.budget,
                "coverage_per_energy": coverage / e.used if e.used > 0 else None,
                "energy_climbing": ecfg.k * e.climbed,
                "energy_abandoned_goals": stats[i]["energy_abandoned_goals"],
                "energy_seen_ground": float(sim.energy_seen_ground[i]),
                "distance": e.distance,
                "distance_passive": e.passive,
                "climbed": e.climbed,
                "obstacle_contact_ticks": int(sim.contacts[i, 0]),
                "robot_contact_ticks": int(sim.contacts[i, 1]),
                "exchanges": int(sim.comms.exchanges[i]),
                "points_received": int(sim.comms.points_received[i]),
                "goals_reached": stats[i]["goals_reached"],
                "goals_abandoned": stats[i]["goals_abandoned"],
                "stall_backoffs": stats[i]["stall_backoffs"],
                "gave_up": stats[i]["gave_up"],
                "tipped_over": bool(sim.tipped[i]),
                "tipped_at": float(sim.tipped_at[i]) if sim.tipped[i] else None,
            }
            row.update({k: v for k, v in stats[i].items() if k not in row})
            pred = self.last_prediction[i]
            if pred is not None:
                unobs = ~sim.maps[i].observed
                img = pred[0][None]
                row["prediction"] = {
                    "mse_unobserved": float(metrics.mse(img, truth[None], unobs)[0]),
                    "oiou_unobserved": float(metrics.oiou(img, truth[None], unobs)[0]),
                    "mse_map": float(metrics.mse(img, truth[None])[0]),
                    "oiou_map": float(metrics.oiou(img, truth[None])[0]),
                }
            robots.append(row)
        team = 100 * sim.team_coverage()
        used = sum(e.used for e in sim.energy)
        return {
            "trial_id": self.cfg.trial_id,
            "seed": self.cfg.seed,
            "predictor": self.cfg.predictor,
            "planner": self.cfg.planner,
            "world": self.cfg.world,
            "team_coverage": team,
            "initial_coverage": self.initial_coverage,
            "sweep_limit": self.sweep_limit,
            "efficiency": 100.0 * team / max(self.sweep_limit, 1e-9),
            "overlap": overlap_share([m.observed for m in sim.maps]),
            "team_energy_used": used,
            "coverage_per_energy": team / used if used > 0 else None,
            "energy": {
                "distance": sum(ecfg.w * e.distance for e in sim.energy),
                "climbing": sum(ecfg.k * e.climbed for e in sim.energy),
                "abandoned_goals": sum(s["energy_abandoned_goals"] for s in stats),
                "seen_ground": float(sim.energy_seen_ground.sum()),
            },
            "sim_time": sim.time,
            "wall_time": wall,
            "real_time_factor": sim.time / max(wall, 1e-9),
            "budget_per_robot": self.budget,
            "planning_cycles": self.plan_calls,
            "timers": sim.timers.as_dict(),
            "robots": robots,
            "contacts_total": int(sim.contacts.sum()),
        }


def _progress(on: bool):
    """Return a progress bar over the team's energy budget (percent spent), or None."""
    if not on:
        return None
    from tqdm import tqdm

    return tqdm(total=100, unit="%", desc="budget spent", leave=False)
