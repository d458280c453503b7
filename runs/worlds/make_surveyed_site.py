"""Build runs/worlds/surveyed_site.npz the way a user builds a site from a survey.

A seeded LiDAR-style survey (`testbed.world.survey.synthetic`) of a generated 20 x 20 m
garden is written as a PLY point cloud, then imported with ``fourcnet world import``:

    .venv/bin/python runs/worlds/make_surveyed_site.py

writes runs/out/worlds/surveyed_site.ply (about 0.9 M points, not kept in git) and
runs/worlds/surveyed_site.npz with its preview. runs/studies/surveyed_site.toml runs on it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import trimesh

from testbed.app.cli import main
from testbed.app.worlds import trial_config
from testbed.world.survey.synthetic import survey_points
from testbed.world.terrain import generate_terrain

ROOT = Path(__file__).resolve().parents[2]
CLOUD = ROOT / "runs" / "out" / "worlds" / "surveyed_site.ply"
SITE = ROOT / "runs" / "worlds" / "surveyed_site.npz"
SEED = 11


def build() -> int:
    """Write the cloud and import it; return the import's exit code."""
    cfg = trial_config({"world": "garden", "terrain": {"size": [20.0, 20.0]}})
    terrain = generate_terrain(cfg.terrain, SEED)
    points = survey_points(terrain, np.random.default_rng(SEED), density=2000.0, noise=0.01)
    CLOUD.parent.mkdir(parents=True, exist_ok=True)
    trimesh.PointCloud(points.astype(np.float32)).export(CLOUD)
    argv = ["world", "import", str(CLOUD), "--out", str(SITE), "--crop", "0,0,20,20"]
    return main([*argv, "--robots", "3"])


if __name__ == "__main__":
    sys.exit(build())
