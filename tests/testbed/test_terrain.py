import numpy as np
import pytest
import trimesh
from scipy import ndimage
from scipy.spatial import ConvexHull

from testbed.core.config import ConfigError, from_dict
from testbed.world.obstacles import ObstacleConfig
from testbed.world.terrain import (
    TerrainConfig,
    cached_terrain,
    diamond_square,
    generate_terrain,
)


@pytest.mark.parametrize("size", [(15.0, 15.0), (30.0, 30.0), (45.0, 15.0)])
def test_sizes_and_elevation_range(size):
    t = generate_terrain(TerrainConfig(size=size), seed=4)
    g = t.grid
    assert g.shape == (round(size[1] / 0.1), round(size[0] / 0.1))
    assert g.size == pytest.approx(size)
    assert g.heights.min() == pytest.approx(0.0)
    assert g.heights.max() == pytest.approx(0.3, abs=1e-6)
    assert 0.05 < g.obstacles.mean() < 0.15


def test_same_seed_same_bytes_other_seed_differs():
    a = generate_terrain(TerrainConfig(), seed=7)
    b = generate_terrain(TerrainConfig(), seed=7)
    c = generate_terrain(TerrainConfig(), seed=8)
    assert a.grid.heights.tobytes() == b.grid.heights.tobytes()
    assert a.grid.obstacles.tobytes() == b.grid.obstacles.tobytes()
    assert a.grid.heights.tobytes() != c.grid.heights.tobytes()


def test_roughness_and_range_are_configurable():
    smooth = generate_terrain(TerrainConfig(roughness=0.3, z_max=0.5), seed=1).grid.heights
    rough = generate_terrain(TerrainConfig(roughness=0.9, z_max=0.5), seed=1).grid.heights
    assert smooth.max() == pytest.approx(0.5, abs=1e-6)
    # Rougher terrain has larger cell-to-cell differences.
    assert np.abs(np.diff(rough, axis=1)).mean() > 1.5 * np.abs(np.diff(smooth, axis=1)).mean()


def test_hills_blend_smooth_relief_into_the_same_range():
    flat = generate_terrain(TerrainConfig(size=(12.0, 12.0)), seed=0).grid.heights
    cfg = TerrainConfig(size=(12.0, 12.0), hills=0.8, hill_radius=2.0)
    hilly = generate_terrain(cfg, seed=0).grid.heights
    again = generate_terrain(cfg, seed=0).grid.heights
    assert hilly.tobytes() == again.tobytes() != flat.tobytes()
    assert hilly.min() == pytest.approx(0.0) and hilly.max() == pytest.approx(0.3, abs=1e-6)

    # Hills are smooth: less of the relief is detail finer than 0.5 m.
    def rough(h):
        h = h.astype(np.float64)
        return np.abs(h - ndimage.gaussian_filter(h, 5)).mean()

    assert rough(hilly) < 0.7 * rough(flat)
    with pytest.raises(ConfigError, match="TerrainConfig.hills"):
        TerrainConfig(hills=1.5)
    with pytest.raises(ConfigError, match="TerrainConfig.hill_radius"):
        TerrainConfig(hill_radius=0.1)


def test_diamond_square_shape_and_range():
    h = diamond_square(5, 0.5, np.random.default_rng(0))
    assert h.shape == (33, 33)
    assert h.min() == 0.0 and h.max() == 1.0


def test_density_is_configurable():
    lo = generate_terrain(TerrainConfig(obstacles=ObstacleConfig(fraction=0.03)), 2)
    hi = generate_terrain(TerrainConfig(obstacles=ObstacleConfig(fraction=0.10)), 2)
    assert lo.grid.obstacles.mean() == pytest.approx(0.03, abs=0.005)
    assert hi.grid.obstacles.mean() == pytest.approx(0.10, abs=0.005)


def _in_convex_mesh(mesh: trimesh.Trimesh, pts: np.ndarray) -> np.ndarray:
    """Return which points lie inside a convex mesh: behind every face plane."""
    v0 = mesh.vertices[mesh.faces[:, 0]]
    side = np.einsum("fk,pfk->pf", mesh.face_normals, pts[:, None, :] - v0[None])
    return np.all(side <= 1e-9, axis=1)


def test_footprint_is_rasterisation_of_the_mesh_pieces():
    t = generate_terrain(TerrainConfig(size=(15.0, 15.0)), seed=3)
    g = t.grid
    rows, cols = g.shape
    rc = np.argwhere(np.ones(g.shape, bool))
    xy = g.cell_to_world(rc)
    inside = np.zeros(len(rc), bool)
    for ob in t.obstacles:
        for mesh in ob.meshes():
            z = 0.5 * (ob.z_bottom + ob.z_top)
            pts = np.column_stack([xy, np.full(len(xy), z)])
            near = np.all((xy >= mesh.bounds[0, :2] - 0.1) & (xy <= mesh.bounds[1, :2] + 0.1), 1)
            inside[near] |= _in_convex_mesh(mesh, pts[near])
    expected = inside.reshape(rows, cols)
    assert (expected != g.obstacles).sum() == 0
    assert g.obstacles.sum() > 100


def test_obstacles_are_non_convex_unions_of_convex_pieces():
    t = generate_terrain(TerrainConfig(), seed=5)
    kinds = {ob.kind for ob in t.obstacles}
    assert kinds == {"bush", "trees", "bed"}
    non_convex = 0
    for ob in t.obstacles:
        meshes = ob.meshes()
        assert all(m.is_convex for m in meshes)
        assert all(m.extents[2] == pytest.approx(ob.z_top - ob.z_bottom) for m in meshes)
        union_area = sum(trimesh.convex.convex_hull(m.vertices).area for m in meshes)
        hull = trimesh.convex.convex_hull(np.vstack([m.vertices for m in meshes]))
        # A footprint is non-convex when its convex hull is much larger than the pieces.
        non_convex += hull.volume > 1.3 * sum(m.volume for m in meshes)
        assert union_area > 0
    # Trunk clusters and bent beds are far from convex; a bush's lobes mostly fill its hull.
    assert non_convex >= len(t.obstacles) // 3


def test_obstacles_are_0_7_m_above_terrain():
    t = generate_terrain(TerrainConfig(), seed=6)
    g = t.grid
    for ob in t.obstacles[:10]:
        lo, hi = ob.bounds()
        rc = g.world_to_cell(np.array([lo, hi]))
        under = g.heights[rc[0, 0] : rc[1, 0] + 1, rc[0, 1] : rc[1, 1] + 1]
        assert ob.z_top == pytest.approx(float(under.max()) + 0.7, abs=0.02)


def test_bad_terrain_config_names_the_field():
    with pytest.raises(ConfigError, match="TerrainConfig.size"):
        TerrainConfig(size=(-15.0, 15.0))
    with pytest.raises(ConfigError, match="unknown config key sise"):
        from_dict(TerrainConfig, {"sise": [15, 15]})
    with pytest.raises(ConfigError, match="ObstacleConfig.fraction"):
        from_dict(TerrainConfig, {"obstacles": {"fraction": 0.9}})
    with pytest.raises(ConfigError, match="ObstacleConfig.kinds"):
        ObstacleConfig(kinds=("boulder",))
    with pytest.raises(ConfigError, match="whole number"):
        TerrainConfig(size=(15.05, 15.0))


def test_ridges_add_sharp_crests_in_the_same_range():
    base = TerrainConfig(size=(12.0, 12.0))
    flat = generate_terrain(base, seed=0).grid
    cfg = TerrainConfig(size=(12.0, 12.0), ridges=0.6)
    ridged = generate_terrain(cfg, seed=0).grid
    assert ridged.heights.tobytes() == generate_terrain(cfg, seed=0).grid.heights.tobytes()
    assert ridged.heights.tobytes() != flat.heights.tobytes()
    assert ridged.heights.min() == pytest.approx(0.0)
    assert ridged.heights.max() == pytest.approx(0.3, abs=1e-6)
    # Ridges are drawn after everything else: the obstacles of the same seed do not move.
    assert np.array_equal(ridged.obstacles, flat.obstacles)

    # A crest is a kink: the second difference of ridged relief is larger than plain DS's.
    def kinks(h):
        return np.abs(np.diff(h.astype(np.float64), n=2, axis=1)).mean()

    assert kinks(ridged.heights) > 1.2 * kinks(flat.heights)
    with pytest.raises(ConfigError, match="TerrainConfig.ridges"):
        TerrainConfig(ridges=-0.1)


@pytest.mark.parametrize("kind", ["rock", "outcrop"])
def test_rock_kinds_are_angular_convex_pieces(kind):
    from testbed.world.obstacles import MAKERS

    rng = np.random.default_rng(3)
    for _ in range(20):
        pieces = MAKERS[kind](np.array([5.0, 5.0]), rng)
        assert (len(pieces) == 1) if kind == "rock" else (3 <= len(pieces) <= 6)
        for poly in pieces:
            # Convex, counter-clockwise, few vertices (angular, unlike the 8-9-gon bushes).
            assert 3 <= len(poly) <= 11
            assert len(ConvexHull(poly).vertices) == len(poly)
            x, y = poly[:, 0], poly[:, 1]
            assert np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)) > 0
        span = np.ptp(np.vstack(pieces), axis=0).max()
        assert (0.4 < span < 1.5) if kind == "rock" else (1.0 < span < 7.0)
    cfg = TerrainConfig(size=(15.0, 15.0), obstacles=ObstacleConfig(
        fraction=0.15, border=0.7, kinds=("outcrop", "rock"), shares=(2.0, 1.0), join=0.2))
    g = generate_terrain(cfg, seed=1).grid
    assert abs(g.obstacles.mean() - 0.15) <= 0.01
    # An outcrop's boulders overlap: each one is a single connected obstacle blob.
    if kind == "outcrop":
        from testbed.world.obstacles import Obstacle, rasterize

        for _ in range(10):
            pieces = MAKERS[kind](np.array([10.0, 10.0]), rng)
            mask = rasterize([Obstacle("outcrop", tuple(pieces), 0.0, 0.7)], (200, 200), 0.1)
            assert ndimage.label(mask, structure=np.ones((3, 3)))[1] == 1


def test_cached_terrain_is_the_generated_world_shared_read_only():
    cfg = TerrainConfig(size=(8.0, 8.0))
    first = cached_terrain(cfg, 1)
    fresh = generate_terrain(cfg, 1)
    assert np.array_equal(first.grid.heights, fresh.grid.heights)
    assert np.array_equal(first.grid.obstacles, fresh.grid.obstacles)
    assert cached_terrain(cfg, 1) is first  # a study worker's next trial reuses it
    assert cached_terrain(cfg, 2) is not first
    with pytest.raises(ValueError, match="read-only"):
        first.grid.heights[0, 0] = 1.0  # a trial that wrote to it would change the next
    with pytest.raises(ValueError, match="read-only"):
        first.obstacles[0].pieces[0][0, 0] = 0.0
    assert first.obstacles[0].meshes() is first.obstacles[0].meshes()  # built once
