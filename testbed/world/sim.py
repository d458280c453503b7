"""The team simulation loop: physics at 500 Hz, LiDAR + mapping + energy + comms at 10 Hz.

`TeamSim` owns the world and everything a robot senses and spends; it knows nothing about
planning. A trial (``testbed.app.trial``) drives it with commands from per-robot policies.
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from testbed.core.config import ConfigError, check_range
from testbed.world.comms import Comms, CommsConfig
from testbed.world.energy import EnergyConfig, EnergyMeter
from testbed.world.jackal import MAX_SPEED
from testbed.world.lidar import ScanFrame
from testbed.world.mapping import MappingConfig, RobotMap
from testbed.world.physics import World, WorldConfig
from testbed.world.terrain import Terrain


@dataclass(frozen=True)
class SimConfig:
    """Everything physical about a trial: world, sensing, mapping, energy, radio."""

    control_rate: float = 10.0
    """Control, scan and mapping rate in Hz (physics runs at 1 / world.timestep)."""
    sensing_threads: int = 0
    """Threads casting the robots' scans in parallel (MuJoCo's ray casts release the GIL);
    1 = sequential; 0 = auto: 1 for up to 3 robots, 2 above (``benchmarks/world_speed.py``
    on 2 cores: a second thread slowed 3 robots by ~12 % and sped 6 robots up by ~10 %).
    Results do not depend on it: each robot owns its map and noise stream."""
    overlap_mapping: bool = True
    """Integrate tick k's scans into the maps on a background thread while physics advances
    to tick k+1 (``mj_step`` and OpenCV release the GIL). Reading ``TeamSim.maps`` waits for
    it, and the next scans are cast only after it, so every result, random draws included,
    equals the sequential order; False does everything on the calling thread."""
    tip_angle: float = 1.2
    """Tilt in radians (body up axis against the world's) beyond which a robot counts as
    tipped over: it is stopped for the rest of the trial, its map frozen, and its summary
    row says ``tipped_over``. 1.2 rad (69 degrees) is far past any slope a Jackal drives; a
    wheel that climbs an obstacle's flank rolls it over. In [0.3, 3.2] (above pi: never)."""
    world: WorldConfig = WorldConfig()
    """The MuJoCo world."""
    mapping: MappingConfig = MappingConfig()
    """The SLAM stand-in."""
    energy: EnergyConfig = EnergyConfig()
    """Eq. 1 energy model."""
    comms: CommsConfig = CommsConfig()
    """Trajectory exchange (range, CSP)."""

    def __post_init__(self) -> None:
        check_range(type(self).__name__, "control_rate", self.control_rate, 0.1, 100.0)
        check_range(type(self).__name__, "sensing_threads", self.sensing_threads, 0, 64)
        check_range(type(self).__name__, "tip_angle", self.tip_angle, 0.3, 3.2)

    @property
    def lidar_range(self) -> float:
        """Return the sensing range s in metres."""
        return self.world.lidar.range_max

    @property
    def substeps(self) -> int:
        """Return physics steps per control tick."""
        return max(1, int(round(1.0 / (self.control_rate * self.world.timestep))))


@dataclass
class Timers:
    """Wall-clock seconds spent per stage, for benchmarks and trial summaries."""

    physics: float = 0.0
    sensing: float = 0.0
    comms: float = 0.0
    extra: dict[str, float] = field(default_factory=dict)

    def add(self, key: str, dt: float) -> None:
        """Accumulate ``dt`` seconds under ``key``."""
        if key in ("physics", "sensing", "comms"):
            setattr(self, key, getattr(self, key) + dt)
        else:
            self.extra[key] = self.extra.get(key, 0.0) + dt

    def as_dict(self) -> dict[str, float]:
        """Return all stage times in seconds."""
        return {"physics": self.physics, "sensing": self.sensing, "comms": self.comms, **self.extra}


class TeamSim:
    """N robots in one MuJoCo world, each with its own map, energy meter and radio inbox."""

    def __init__(
        self,
        terrain: Terrain,
        starts: list[tuple[float, float, float]],
        cfg: SimConfig,
        budgets: list[float],
        seed: int,
    ) -> None:
        if len(budgets) != len(starts):
            raise ValueError(f"{len(budgets)} budgets for {len(starts)} robots")
        self.cfg = cfg
        self.terrain = terrain
        res = terrain.grid.resolution
        if cfg.lidar_range < res:
            raise ConfigError(
                f"SimConfig.world.lidar.range_max = {cfg.lidar_range:g} m is shorter than one "
                f"map cell (TerrainConfig.resolution = {res:g} m), so the LiDAR maps nothing; "
                f"use range_max >= {res:g} m (a coarser world needs a longer range)"
            )
        ss = np.random.SeedSequence([seed, 0x5E45])
        children = ss.spawn(len(starts))
        # Per robot: one stream for sensing noise, one for radio dropout.
        streams = [c.spawn(2) for c in children]
        self.sense_rngs = [np.random.default_rng(s[0]) for s in streams]
        comms_rngs = [np.random.default_rng(s[1]) for s in streams]
        self.world = World(terrain, starts, cfg.world)
        n = self.world.n_robots
        self._maps = [RobotMap(terrain.grid, cfg.mapping) for _ in range(n)]
        self.energy = [
            EnergyMeter(cfg.energy, b, self.world.pose(i)[:3]) for i, b in enumerate(budgets)
        ]
        self.comms = Comms(cfg.comms, terrain.grid, n, comms_rngs)
        self.commands = np.zeros((n, 2))
        self.contacts = np.zeros((n, 2), dtype=np.int64)  # ticks in contact: obstacle, robot
        # Simulated time at which each robot tipped over (NaN while upright); see tip_angle.
        self.tipped_at = np.full(n, np.nan)
        # Where the energy goes: the last tick's Eq. 1 energy and distance per robot, and the
        # energy spent while the scan revealed less than a fresh swath (see _integrate).
        self._step_energy = np.zeros(n)
        self._step_distance = np.zeros(n)
        self.energy_seen_ground = np.zeros(n)
        self.tick_count = 0
        self.timers = Timers()
        threads = cfg.sensing_threads or (1 if len(starts) <= 3 else 2)
        self._pool = (
            ThreadPoolExecutor(threads, thread_name_prefix="sensing")
            if threads > 1 and len(starts) > 1
            else None
        )
        self._mapper = (
            ThreadPoolExecutor(1, thread_name_prefix="mapping") if cfg.overlap_mapping else None
        )
        self._pending: Future | None = None
        self.scans: list[ScanFrame] = [self._scan(i) for i in range(n)]
        self._integrate()
        for i in range(n):
            self.comms.record(i, self.world.pose(i)[:2])

    @property
    def maps(self) -> list[RobotMap]:
        """Return the robots' maps, with every scan cast so far integrated."""
        self._sync()
        return self._maps

    def _sync(self) -> None:
        """Wait for the background map update (and re-raise its error, if any)."""
        if self._pending is not None:
            pending, self._pending = self._pending, None
            pending.result()

    def _integrate(self) -> None:
        """Integrate every robot's latest scan and book the tick's energy as seen-ground waste.

        A tick that moved a robot ``d`` metres could reveal at most a fresh swath of
        ``2 s d`` (s = sensing range); the share of its energy not matched by newly observed
        area is counted in `energy_seen_ground` (energy spent re-seeing known ground).
        """
        swath = 2.0 * self.cfg.lidar_range / self.terrain.grid.resolution**2
        tipped = self.tipped
        for i in range(self.n):
            if tipped[i]:
                continue  # its LiDAR no longer scans the plane it maps
            new = self._maps[i].integrate(self.scans[i], self.sense_rngs[i])
            expected = swath * self._step_distance[i]
            if self._step_energy[i] > 0 and expected > 0:
                fresh = min(1.0, new / expected)
                self.energy_seen_ground[i] += self._step_energy[i] * (1.0 - fresh)

    @property
    def n(self) -> int:
        """Return the number of robots."""
        return self.world.n_robots

    @property
    def time(self) -> float:
        """Return simulation time in seconds."""
        return self.world.time

    @property
    def tipped(self) -> np.ndarray:
        """Return a bool per robot: True once it has tipped over (see SimConfig.tip_angle)."""
        return np.isfinite(self.tipped_at)

    def active(self) -> np.ndarray:
        """Return a bool per robot: True while its energy budget is not spent."""
        return np.array([not e.exhausted for e in self.energy])

    def poses(self) -> np.ndarray:
        """Return ``[n, 4]`` poses (x, y, z, yaw)."""
        return np.array([self.world.pose(i) for i in range(self.n)])

    def tick(self, commands: np.ndarray) -> None:
        """Apply ``[n, 2]`` (v m/s, omega rad/s) commands for one control period and sense."""
        commands = np.asarray(commands, dtype=np.float64).reshape(self.n, 2)
        dt = 1.0 / self.cfg.control_rate
        for i in range(self.n):
            e = self.energy[i]
            # A robot whose budget would run out during this tick stops now, pricing the tick
            # at the command clipped to the wheels' top speed. It coasts to a halt in this
            # tick, which is charged; being pushed afterwards is not (EnergyMeter).
            if not e.exhausted and e.left <= e.cfg.w * min(abs(commands[i, 0]), MAX_SPEED) * dt:
                e.retire()
        active = self.active()
        for i in range(self.n):
            v, w = commands[i] if active[i] else (0.0, 0.0)
            self.commands[i] = (v, w)
            self.world.set_command(i, v, w)
        t0 = time.perf_counter()
        self.world.step(self.cfg.substeps)
        t1 = time.perf_counter()
        self.timers.add("physics", t1 - t0)
        poses = self.poses()
        self._sync()  # last tick's map update ran beside this tick's physics
        for i in np.flatnonzero(~self.tipped):
            if self.world.tilt(i) > self.cfg.tip_angle:
                self.tipped_at[i] = self.time
                self.energy[i].retire()
        for i in range(self.n):
            before = self.energy[i].distance
            self._step_energy[i] = self.energy[i].update(poses[i, :3])
            self._step_distance[i] = self.energy[i].distance - before
        if self._pool is not None:
            self.scans = list(self._pool.map(self._scan, range(self.n)))
        else:
            self.scans = [self._scan(i) for i in range(self.n)]
        if self._mapper is not None:
            self._pending = self._mapper.submit(self._integrate)
        else:
            self._integrate()
        self.contacts += self.world.contacts() > 0
        t2 = time.perf_counter()
        self.timers.add("sensing", t2 - t1)
        for i in range(self.n):
            self.comms.record(i, poses[i, :2])
        self.comms.maybe_exchange(self.time, poses, self.active())
        self.timers.add("comms", time.perf_counter() - t2)
        self.tick_count += 1

    def _scan(self, i: int) -> ScanFrame:
        """Cast robot ``i``'s LiDAR (its own noise stream); one scan per control period."""
        return self.world.scan(i, self.sense_rngs[i], 1.0 / self.cfg.control_rate)

    def close(self) -> None:
        """Finish the pending map update and stop the threads (idempotent)."""
        self._sync()
        for name in ("_pool", "_mapper"):
            pool = getattr(self, name)
            if pool is not None:
                pool.shutdown()
                setattr(self, name, None)

    def team_coverage(self) -> float:
        """Return the share of the world observed by any robot, in [0, 1]."""
        seen = np.zeros(self.terrain.grid.shape, dtype=bool)
        for m in self.maps:
            seen |= m.observed
        return float(seen.mean())
