"""The MuJoCo world: tiled heightfield terrain, obstacle meshes and N namespaced Jackals.

Composition uses dm-control's MJCF library (an arena root, robots attached as namespaced
entities ``robot0/...``, name-bound access through ``physics.bind``) and its ``Physics``
wrapper; stepping and ray casting call MuJoCo directly on the wrapped model for speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from dm_control import mjcf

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
from testbed.world.terrain import Terrain

_WARNING_NAMES = [mujoco.mjtWarning(i).name for i in range(mujoco.mjtWarning.mjNWARNING)]
# MuJoCo's arena (contacts, constraints, solver stack) in MB: a Jackal on the heightfield makes
# about 360 contacts, so the default arena (about 14 MB + 0.5 MB per robot) overflows beyond
# about 20 robots (mjWARN_CNSTRFULL, stack overflow); 32 robots need about 60 MB.
ARENA_MB_BASE = 16
ARENA_MB_PER_ROBOT = 3


class PhysicsDivergence(RunFailed, RuntimeError):
    """The simulation produced a MuJoCo warning or a non-finite state; the trial is invalid."""


@dataclass(frozen=True)
class WorldConfig:
    """How the MuJoCo world is built and stepped."""

    timestep: float = 0.002
    """Physics timestep in seconds (500 Hz)."""
    tile_cells: int = 30
    """Heightfield tile edge in grid cells; tiling keeps ray casts from walking the whole grid."""
    settle_time: float = 0.3
    """Seconds simulated with zero commands after placing robots, so they rest on the terrain."""
    rangefinder_ring: bool = False
    """Keep the MJCF's ring of rangefinder sites and sensors in the compiled world. Trials cast
    the same beams with mj_multiRay (cheaper), so it is off unless comparing the two."""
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


def _add_terrain(arena: mjcf.RootElement, terrain: Terrain, tile: int) -> list[tuple]:
    """Add hfield tiles whose vertices sit on the GridMap cell centres; return tile slices."""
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
            arena.worldbody.add(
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
            tiles.append((name, slice(r0, r1 + 1), slice(c0, c1 + 1)))
    return tiles


def _add_obstacles(arena: mjcf.RootElement, terrain: Terrain) -> list[str]:
    names = []
    material = arena.asset.add("material", name="obstacle", rgba=[0.2, 0.45, 0.2, 1])
    for k, ob in enumerate(terrain.obstacles):
        for p, mesh in enumerate(ob.meshes()):
            name = f"obstacle{k}_{p}"
            arena.asset.add(
                "mesh", name=name, vertex=mesh.vertices.reshape(-1), face=mesh.faces.reshape(-1)
            )
            arena.worldbody.add(
                "geom",
                name=name,
                type="mesh",
                mesh=name,
                material=material,
                contype=2,
                conaffinity=2,
            )
            names.append(name)
    return names


def _add_walls(arena: mjcf.RootElement, terrain: Terrain) -> list[str]:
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
    for name, (pos, size) in specs.items():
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
    return list(specs)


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
        arena = mjcf.RootElement(model="fourcnet_world")
        arena.option.timestep = cfg.timestep
        arena.option.integrator = "implicitfast"
        arena.size.memory = f"{ARENA_MB_BASE + ARENA_MB_PER_ROBOT * len(starts)}M"
        arena.visual.headlight.ambient = [0.4, 0.4, 0.4]
        arena.worldbody.add("light", pos=[0, 0, 10], dir=[0, 0, -1], directional=True)
        tiles = _add_terrain(arena, terrain, cfg.tile_cells)
        obstacle_names = _add_obstacles(arena, terrain)
        wall_names = _add_walls(arena, terrain) if cfg.walls else []
        self.robots = [
            Jackal(f"robot{i}", cfg.drive, cfg.rangefinder_ring) for i in range(len(starts))
        ]
        for r in self.robots:
            r.attach(arena)
        self.arena = arena
        self.physics = mjcf.Physics.from_mjcf_model(arena)
        self.model: mujoco.MjModel = self.physics.model.ptr
        self.data: mujoco.MjData = self.physics.data.ptr
        self._set_heights(tiles)
        self._classify_geoms(tiles, obstacle_names + wall_names)
        self.enable_rangefinders(False)
        self._act = [np.asarray(self.physics.bind(r.actuators).element_id) for r in self.robots]
        self._base = [int(self.physics.bind(r.base).element_id) for r in self.robots]
        self._site = [int(self.physics.bind(r.lidar_site).element_id) for r in self.robots]
        self._lidar_body = [int(self.physics.bind(r.lidar_body).element_id) for r in self.robots]
        self._casters = []
        for i, r in enumerate(self.robots):
            own = self._robot_of_geom == i
            self._casters.append(
                LidarCaster(
                    cfg.lidar,
                    self.model,
                    self._site[i],
                    self._lidar_body[i],
                    self._geom_kind,
                    own,
                    f"{r.name}/lidar",
                )
            )
        for i, start in enumerate(starts):
            self.place(i, *start)
        mujoco.mj_forward(self.model, self.data)
        self.check()
        if cfg.settle_time > 0:
            self.step(int(round(cfg.settle_time / cfg.timestep)))

    # ----------------------------------------------------------------- build helpers
    def _set_heights(self, tiles: list[tuple]) -> None:
        g = self.terrain.grid
        for name, rs, cs in tiles:
            hid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_HFIELD, name)
            adr = self.model.hfield_adr[hid]
            block = (g.heights[rs, cs] / g.z_max).astype(np.float32)
            self.model.hfield_data[adr : adr + block.size] = block.reshape(-1)

    def _classify_geoms(self, tiles: list[tuple], obstacle_names: list[str]) -> None:
        m = self.model
        kind = np.full(m.ngeom, HIT_NONE, dtype=np.int8)
        robot_of = np.full(m.ngeom, -1, dtype=np.int64)
        for name, _, _ in tiles:
            kind[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)] = HIT_TERRAIN
        for name in obstacle_names:
            kind[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)] = HIT_OBSTACLE
        for i, r in enumerate(self.robots):
            root = int(self.physics.bind(r.frame).element_id)
            for gid in range(m.ngeom):
                b = m.geom_bodyid[gid]
                while b > 0 and b != root:
                    b = m.body_parentid[b]
                if b == root:
                    kind[gid] = HIT_ROBOT
                    robot_of[gid] = i
        self._geom_kind = kind
        self._robot_of_geom = robot_of
        wheel_names = {
            f"{r.name}/{w}"
            for r in self.robots
            for w in (
                "front_left_wheel",
                "front_right_wheel",
                "rear_left_wheel",
                "rear_right_wheel",
            )
        }
        self._is_wheel = np.array(
            [
                mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) in wheel_names
                for g in range(m.ngeom)
            ]
        )

    # ----------------------------------------------------------------- state
    def place(self, i: int, x: float, y: float, yaw: float) -> None:
        """Put robot ``i`` at world (x, y) m facing ``yaw`` rad, wheels on the terrain."""
        z = float(self.terrain.grid.height_at(np.array([x, y]))) + WHEEL_RADIUS + 0.01
        jnt = self.physics.bind(self.robots[i].root_joint)
        jnt.qpos = np.concatenate([[x, y, z], yaw_quat(yaw)])
        jnt.qvel = np.zeros(6)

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
    def scan(self, i: int, rng: np.random.Generator | None = None) -> ScanFrame:
        """Return robot ``i``'s LiDAR scan at the current state."""
        return self._casters[i].cast(self.data, rng)

    def enable_rangefinders(self, on: bool) -> None:
        """Switch MuJoCo's sensor stage (the MJCF rangefinder ring) on or off."""
        flag = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
        if on:
            self.model.opt.disableflags &= ~flag
        else:
            self.model.opt.disableflags |= flag

    def rangefinder_ranges(self, i: int) -> np.ndarray:
        """Return robot ``i``'s MJCF rangefinder readings in m (-1 = no hit), sensors enabled."""
        if not self.robots[i].rangefinders:
            raise RuntimeError(
                "rangefinder ring not compiled; build with WorldConfig(rangefinder_ring=True)"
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
