"""Worlds from a user's survey data: point clouds, elevation models and occupancy maps.

Every reader returns a `Site` (heights in metres from 0, obstacle mask, cell size, where its
corner lies in the source's frame) that `testbed.world.terrain_file` loads like an ``.npz``
world and ``fourcnet world import`` writes as one:

- point clouds, ``.ply`` (RTAB-Map's ``rtabmap-export``, any vertex PLY) and ``.las``/``.laz``
  (`points`): rasterised at a resolution into a ground height per cell and an obstacle mask;
- GeoTIFF elevation models, ``.tif``/``.tiff`` (`dem`), with an optional obstacle raster;
- ROS map_server maps, ``.yaml`` beside their image (`occupancy`), optionally with a DEM for
  heights.

How heights become ground and obstacles is `testbed.world.survey.ground`; a site's files
(`write_site`) are `testbed.world.survey.site`, what it must hold for a trial
`testbed.world.survey.check`.
Every problem with a file is a ConfigError that names the file and what is wrong.
"""

from __future__ import annotations

from pathlib import Path

from testbed.core.config import ConfigError
from testbed.world.survey.site import (
    GROUND_CLEARANCE,
    Site,
    SurveyOptions,
    site_summary,
    write_site,
)

CLOUD_SUFFIXES = (".ply", ".las", ".laz")
DEM_SUFFIXES = (".tif", ".tiff")
MAP_SUFFIXES = (".yaml", ".yml")
SUFFIXES = CLOUD_SUFFIXES + DEM_SUFFIXES + MAP_SUFFIXES
"""File suffixes `read_site` reads (lower case)."""

__all__ = [
    "GROUND_CLEARANCE",
    "SUFFIXES",
    "Site",
    "SurveyOptions",
    "read_site",
    "site_summary",
    "write_site",
]


def read_site(path: str | Path, options: SurveyOptions | None = None) -> Site:
    """Return the Site of survey file ``path`` (chosen by its suffix) under ``options``."""
    path = Path(path)
    options = options or SurveyOptions()
    if not path.is_file():
        raise ConfigError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix in CLOUD_SUFFIXES:
        from testbed.world.survey.points import cloud_site

        return cloud_site(path, options)
    if suffix in DEM_SUFFIXES:
        from testbed.world.survey.dem import dem_site

        return dem_site(path, options)
    if suffix in MAP_SUFFIXES:
        from testbed.world.survey.occupancy import map_site

        return map_site(path, options)
    raise ConfigError(
        f"{path}: unknown survey format {path.suffix!r}; use a point cloud (.ply, .las, .laz), "
        "a GeoTIFF elevation model (.tif) or a ROS map_server .yaml"
    )
