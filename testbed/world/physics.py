"""The MuJoCo world: tiled heightfield terrain, obstacle meshes and N namespaced Jackals.

Composition uses dm-control: an `Arena` entity holds the terrain, obstacles and walls,
`testbed.world.jackal.Jackal` entities attach to it with free joints (namespaced
``robot0/...``), and every id comes from binding an MJCF element (``physics.bind``), never from
a name. Stepping and ray casting call MuJoCo directly on the wrapped model for speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from dm_control import composer, mjcf

from testbed.core.config import ConfigError, RunFailed, check_range
from testbed.world.jackal import WHEEL_RADIUS, DriveConfig, Jackal, quat_yaw, yaw_quat
from testbed.world.lidar import (
    HIT_NONE,
    HIT_OBSTACLE,
    HIT_ROBOT,
    HIT_TERRAIN,
    LidarCaster,
    LidarConfig,
    ScanFrame,
)
from testbed.world.resources import Stages, estimate_world
from testbed.world.terrain import Terrain

_WARNING_NAMES = [mujoco.mjtWarning(i).name for i in range(mujoco.mjtWarning.mjNWARNING)]
# MuJoCo's arena (contacts, constraints, solver stack) in MB: a Jackal on the heightfield makes
# about 360 contacts, so the default arena (about 14 MB + 0.5 MB per robot) overflows beyond
# about 20 robots (mjWARN_CNSTRFULL, stack overflow); 32 robots need about 60 MB.
ARENA_MB_BASE = 16
ARENA_MB_PER_ROBOT = 3


def tilt_of(wxyz: np.ndarray) -> float:
    """Return the tilt in radians of a body with orientation quaternion `wxyz` (w, x, y, z):
    the angle between its up axis and the world's (0 upright, pi upside down)."""
    _, x, y, _ = (float(q) for q in wxyz)
    up_z = 1.0 - 2.0 * (x * x + y * y)
    return float(np.arccos(np.clip(up_z, -1.0, 1.0)))


class PhysicsDivergence(RunFailed, RuntimeError):
    """The simulation produced a MuJoCo warning or a non-finite state; the trial is invalid."""


@dataclass(frozen=True)
class WorldConfig:
    """How the MuJoCo world is built and stepped."""

    timestep: float = 0.002
    """Physics timestep in seconds (500 Hz)."""
    tile_cells: int = 10
    """Heightfield tile edge in grid cells; tiling keeps ray casts from walking the whole grid.
    On 0-1 m hills the LiDAR rides inside the tiles' boxes, where small tiles pay: a scan
    costs 2.1 ms at 10 against 3.7 ms at 30; on 0-0.3 m terrain 0.9 against 0.75 ms
    (`python -m benchmarks.scan_speed`)."""
    settle_time: float = 0.3
    """Seconds simulated with zero commands after placing robots, so they rest on the terrain."""
    rangefinder_ring: bool = False
    """Give every robot a ring of MuJoCo rangefinder sensors, one per LiDAR beam, read by
    ``World.rangefinder_ranges``. Trials cast the same beams with mj_multiRay (cheaper), so it
    is off unless comparing the two."""
    walls: bool = True
    """Fence the world with 0.7 m walls just outside its extent so robots cannot drive off."""
    drive: DriveConfig = DriveConfig()
    """Differential-drive mapping onto the four wheel motors."""
    lidar: LidarConfig = LidarConfig()
    """The LiDAR on every robot."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        check_range(n, "timestep", self.timestep, 1e-4, 0.01)
        check_range(n, "tile_cells", self.tile_cells, 4, 1000)
        check_range(n, "settle_time", self.settle_time, 0.0, 10.0)


class Arena(composer.Arena):
    """The world's MJCF root as a dm-control arena: options, light, and what robots attach to.

    Not dm-control's default arena file: its elliptic cones and noslip iterations would change
    the calibrated drive dynamics.
    """

    def _build(self, name: str = "fourcnet_world", timestep: float = 0.002, memory_mb: int = 16):
        """Create an empty world with the physics options every trial uses."""
        root = mjcf.RootElement(model=name)
        root.option.timestep = timestep
        root.option.integrator = "implicitfast"
        root.size.memory = f"{memory_mb}M"
        root.visual.headlight.ambient = [0.4, 0.4, 0.4]
        root.worldbody.add("light", pos=[0, 0, 10], dir=[0, 0, -1], directional=True)
        self._mjcf_root = root


def _add_terrain(arena: mjcf.RootElement, terrain: Terrain, tile: int) -> list[tuple]:
    """Add hfield tiles whose vertices sit on the GridMap cell centres.

    Return ``(geom, hfield, row slice, column slice)`` per tile.
    """
    g = terrain.grid
    rows, cols = g.shape
    res = g.resolution
    tiles = []
    # Tiles share their boundary row/column of vertices, so the surface is continuous.
    r_edges = list(range(0, rows - 1, tile)) + [rows - 1]
    c_edges = list(range(0, cols - 1, tile)) + [cols - 1]
    material = arena.asset.add("material", name="terrain", rgba=[0.45, 0.55, 0.35, 1])
    for i, (r0, r1) in enumerate(zip(r_edges[:-1], r_edges[1:], strict=True)):
        for j, (c0, c1) in enumerate(zip(c_edges[:-1], c_edges[1:], strict=True)):
            name = f"terrain_{i}_{j}"
            hx = 0.5 * (c1 - c0) * res
            hy = 0.5 * (r1 - r0) * res
            hf = arena.asset.add(
                "hfield", name=name, nrow=r1 - r0 + 1, ncol=c1 - c0 + 1, size=[hx, hy, g.z_max, 0.1]
            )
            cx = g.origin[0] + (0.5 * (c0 + c1) + 0.5) * res
            cy = g.origin[1] + (0.5 * (r0 + r1) + 0.5) * res
            geom = arena.worldbody.add(
                "geom",
                name=name,
                type="hfield",
                hfield=hf,
                pos=[cx, cy, 0],
                material=material,
                friction=[1.0, 0.02, 0.001],
                contype=1,
                conaffinity=1,
            )
            tiles.append((geom, hf, slice(r0, r1 + 1), slice(c0, c1 + 1)))
    return tiles


def _add_obstacles(arena: mjcf.RootElement, terrain: Terrain) -> list:
    """Add every obstacle piece as a mesh geom; return the geoms."""
    geoms = []
    material = arena.asset.add("material", name="obstacle", rgba=[0.2, 0.45, 0.2, 1])
    for k, ob in enumerate(terrain.obstacles):
        for p, mesh in enumerate(ob.meshes()):
            name = f"obstacle{k}_{p}"
            mesh_el = arena.asset.add(
                "mesh", name=name, vertex=mesh.vertices.reshape(-1), face=mesh.faces.reshape(-1)
            )
            geom = arena.worldbody.add(
                "geom",
                name=name,
                type="mesh",
                mesh=mesh_el,
                material=material,
                contype=2,
                conaffinity=2,
            )
            geoms.append(geom)
    return geoms


def _add_walls(arena: mjcf.RootElement, terrain: Terrain) -> list:
    """Add four thin box walls just outside the world's extent; return the geoms."""
    w, h = terrain.grid.size
    ox, oy = terrain.grid.origin
    t = 0.05
    z = 0.35 + terrain.grid.z_max / 2
    hz = 0.35 + terrain.grid.z_max / 2 + 0.1
    specs = {
        "wall_south": ([ox + w / 2, oy - t, z], [w / 2 + 2 * t, t, hz]),
        "wall_north": ([ox + w / 2, oy + h + t, z], [w / 2 + 2 * t, t, hz]),
        "wall_west": ([ox - t, oy + h / 2, z], [t, h / 2 + 2 * t, hz]),
        "wall_east": ([ox + w + t, oy + h / 2, z], [t, h / 2 + 2 * t, hz]),
    }
    return [
        arena.worldbody.add(
            "geom",
            name=name,
            type="box",
            pos=pos,
            size=size,
            rgba=[0.5, 0.5, 0.5, 0.3],
            contype=2,
            conaffinity=2,
        )
        for name, (pos, size) in specs.items()
    ]


class World:
    """A compiled MuJoCo world for one trial."""

    def __init__(
        self,
        terrain: Terrain,
        starts: list[tuple[float, float, float]],
        cfg: WorldConfig | None = None,
    ) -> None:
        self.cfg = cfg = cfg or WorldConfig()
        self.terrain = terrain
        if not starts:
            raise ConfigError("World needs at least one robot start pose")
        self.arena = Arena(
            timestep=cfg.timestep, memory_mb=ARENA_MB_BASE + ARENA_MB_PER_ROBOT * len(starts)
        )
        root = self.arena.mjcf_model
        g = terrain.grid
        pieces = sum(len(ob.pieces) for ob in terrain.obstacles)
        stages = Stages(
            estimate_world(g.size, g.resolution, 0.0, len(starts), from_file=True, pieces=pieces),
            "physics model",
        )
        tiles = _add_terrain(root, terrain, cfg.tile_cells)
        stages.done(f"{len(tiles)} heightfield tiles")
        solid = _add_obstacles(root, terrain) + (_add_walls(root, terrain) if cfg.walls else [])
        stages.done(f"{pieces} obstacle meshes")
        ring = cfg.lidar.beams if cfg.rangefinder_ring else 0
        self.robots = [Jackal(f"robot{i}", cfg.drive, ring) for i in range(len(starts))]
        for r in self.robots:
            self.arena.add_free_entity(r)
        self.physics = mjcf.Physics.from_mjcf_model(root)
        stages.done("compiled")
        self.model: mujoco.MjModel = self.physics.model.ptr
        self.data: mujoco.MjData = self.physics.data.ptr
        self._set_heights(tiles)
        self._classify_geoms([geom for geom, *_ in tiles], solid)
        self.enable_rangefinders(False)
        bind = self.physics.bind
        self._act = [np.asarray(bind(r.actuators).element_id) for r in self.robots]
        self._base = [int(bind(r.base).element_id) for r in self.robots]
        self._root = [bind(r.root_joint) for r in self.robots]
        self._casters = [
            LidarCaster(
                cfg.lidar,
                self.model,
                int(bind(r.lidar_site).element_id),
                int(bind(r.lidar_body).element_id),
                self._geom_kind,
                self._robot_of_geom == i,
                f"{r.name}/lidar",
            )
            for i, r in enumerate(self.robots)
        ]
        for i, start in enumerate(starts):
            self.place(i, *start)
        mujoco.mj_forward(self.model, self.data)
        self.check()
        if cfg.settle_time > 0:
            self.step(int(round(cfg.settle_time / cfg.timestep)))

    # ----------------------------------------------------------------- build helpers
    def _set_heights(self, tiles: list[tuple]) -> None:
        g = self.terrain.grid
        for _, hfield, rs, cs in tiles:
            adr = self.model.hfield_adr[self.physics.bind(hfield).element_id]
            block = (g.heights[rs, cs] / g.z_max).astype(np.float32)
            self.model.hfield_data[adr : adr + block.size] = block.reshape(-1)

    def _classify_geoms(self, terrain_geoms: list, solid_geoms: list) -> None:
        """Tabulate per geom id what a beam hitting it saw and which robot owns it (-1: none)."""
        kind = np.full(self.model.ngeom, HIT_NONE, dtype=np.int8)
        robot_of = np.full(self.model.ngeom, -1, dtype=np.int64)

        def ids(elements: list) -> np.ndarray:
            return np.asarray(self.physics.bind(elements).element_id)

        kind[ids(terrain_geoms)] = HIT_TERRAIN
        if solid_geoms:
            kind[ids(solid_geoms)] = HIT_OBSTACLE
        for i, r in enumerate(self.robots):
            own = ids(r.geoms)
            kind[own] = HIT_ROBOT
            robot_of[own] = i
        self._geom_kind = kind
        self._robot_of_geom = robot_of

    # ----------------------------------------------------------------- state
    def place(self, i: int, x: float, y: float, yaw: float) -> None:
        """Put robot ``i`` at world (x, y) m facing ``yaw`` rad, wheels on the terrain."""
        z = float(self.terrain.grid.height_at(np.array([x, y]))) + WHEEL_RADIUS + 0.01
        root = self._root[i]
        root.qpos = np.concatenate([[x, y, z], yaw_quat(yaw)])
        root.qvel = np.zeros(6)

    @property
    def time(self) -> float:
        """Return the simulation time in seconds."""
        return float(self.data.time)

    @property
    def n_robots(self) -> int:
        """Return the number of robots."""
        return len(self.robots)

    def pose(self, i: int) -> np.ndarray:
        """Return robot ``i``'s ground-truth pose ``(x, y, z, yaw)`` (GPS + odometry stand-in)."""
        b = self._base[i]
        x, y, z = self.data.xpos[b]
        return np.array([x, y, z, quat_yaw(self.data.xquat[b])])

    def tilt(self, i: int) -> float:
        """Return robot ``i``'s tilt in radians: the angle between its body's up axis and the
        world's (0 upright, pi upside down)."""
        return tilt_of(self.data.xquat[self._base[i]])

    def set_command(self, i: int, v: float, omega: float) -> None:
        """Command robot ``i`` with forward speed ``v`` m/s and yaw rate ``omega`` rad/s."""
        self.data.ctrl[self._act[i]] = self.robots[i].wheel_targets(v, omega)

    def step(self, n: int = 1) -> None:
        """Advance physics by ``n`` timesteps; raise PhysicsDivergence on any warning."""
        mujoco.mj_step(self.model, self.data, nstep=n)
        # mj_step leaves positions from before its last integration; refresh them so poses
        # and scans describe the state the next step starts from.
        mujoco.mj_kinematics(self.model, self.data)
        self.check()

    def check(self) -> None:
        """Raise PhysicsDivergence when MuJoCo counted a warning or the state is not finite."""
        counts = self.data.warning.number
        if counts.any():
            bad = [f"{_WARNING_NAMES[k]} x{counts[k]}" for k in np.flatnonzero(counts)]
            raise PhysicsDivergence(
                f"MuJoCo warning at t={self.time:.3f} s: {', '.join(bad)}; the trial is "
                "invalid (try a smaller WorldConfig.timestep or check the start poses)"
            )
        if not (np.isfinite(self.data.qpos).all() and np.isfinite(self.data.qvel).all()):
            raise PhysicsDivergence(f"non-finite physics state at t={self.time:.3f} s")

    # ----------------------------------------------------------------- sensing
    def scan(
        self, i: int, rng: np.random.Generator | None = None, scan_time: float = 0.0
    ) -> ScanFrame:
        """Return robot ``i``'s LiDAR scan at the current state.

        Noise (if configured) is drawn from ``rng``; ``scan_time`` is the caller's scan period
        in seconds, reported in ``LaserScan.scan_time`` (0 for a one-off scan).
        """
        return self._casters[i].cast(self.data, rng, scan_time)

    def enable_rangefinders(self, on: bool) -> None:
        """Switch MuJoCo's sensor stage (the rangefinder ring, when built) on or off."""
        flag = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
        if on:
            self.model.opt.disableflags &= ~flag
        else:
            self.model.opt.disableflags |= flag

    def rangefinder_ranges(self, i: int) -> np.ndarray:
        """Return robot ``i``'s rangefinder-ring readings in m (-1 = no hit), one per beam."""
        if not self.robots[i].rangefinders:
            raise ConfigError(
                "WorldConfig.rangefinder_ring is off: no rangefinders to read; set it to true"
            )
        self.enable_rangefinders(True)
        mujoco.mj_forward(self.model, self.data)
        vals = np.array([self.physics.bind(s).sensordata[0] for s in self.robots[i].rangefinders])
        self.enable_rangefinders(False)
        return vals

    def contacts(self) -> np.ndarray:
        """Return ``[robots, 2]`` counts of active contacts: (with obstacles, with robots).

        Wheel-on-terrain contact is driving, not a collision, and is not counted.
        """
        out = np.zeros((self.n_robots, 2), dtype=np.int64)
        ncon = self.data.ncon
        if ncon == 0:
            return out
        pair = np.asarray(self.data.contact.geom[:ncon])
        for a, b in ((pair[:, 0], pair[:, 1]), (pair[:, 1], pair[:, 0])):
            ra, rb = self._robot_of_geom[a], self._robot_of_geom[b]
            kb = self._geom_kind[b]
            mine = ra >= 0
            np.add.at(out[:, 0], ra[mine & (kb == HIT_OBSTACLE)], 1)
            np.add.at(out[:, 1], ra[mine & (kb == HIT_ROBOT) & (rb != ra)], 1)
        return out
