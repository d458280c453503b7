"""``fourcnet world import SOURCE --out site.npz``: a trial world from a user's survey data.

SOURCE is a point cloud (.ply, .las, .laz), a GeoTIFF elevation model (.tif) or a ROS
map_server map (.yaml beside its image); `testbed.world.survey` reads it. The command writes
the ``.npz`` world that ``--terrain-file`` and study files read, a ``<stem>_preview.png``
beside it, and prints the site's size, resolution, obstacle share and largest free area. A
site that cannot hold ``--robots`` Jackals is refused, naming the problem (docs/worlds.md).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

import tyro

from testbed.core.cli import dispatch
from testbed.world.survey import SurveyOptions, read_site, site_summary, write_site
from testbed.world.survey.check import check_site


@dataclass(frozen=True)
class ImportArgs:
    """Import survey data as a trial world: a point cloud (.ply, .las, .laz) rasterised into
    ground heights and obstacles, a GeoTIFF elevation model (.tif), or a ROS map_server map
    (.yaml + .pgm). Writes OUT (.npz, for --terrain-file and study files) and a preview
    image beside it."""

    source: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="SOURCE")]
    """The survey file: .ply, .las, .laz, .tif/.tiff or a ROS map .yaml."""
    out: Path
    """The world file to write (.npz); <stem>_preview.png is written beside it."""
    robots: int = 3
    """Team size the site must hold: that many start places 1 m apart in its largest free
    area."""
    survey: Annotated[SurveyOptions, tyro.conf.arg(name="")] = field(default_factory=SurveyOptions)
    """How the file becomes a world."""


def run_import(args: ImportArgs) -> int:
    """Import ``args.source``, check it, write it; print the summary. Return 0."""
    site = read_site(args.source, args.survey)
    check_site(site, args.robots, args.survey.z_max)
    out, preview = write_site(site, args.out)
    s = site_summary(site)
    print(
        f"{out}: {s['size_x_m']:g} x {s['size_y_m']:g} m ({s['cols']} x {s['rows']} cells "
        f"of {s['resolution_m']:g} m), relief {s['relief_m']:.3f} m"
    )
    print(
        f"  obstacles {s['obstacle_share']:.1%} of the cells; largest free area "
        f"{s['largest_free_area_m2']:.1f} m^2; holds {args.robots} robot(s)"
    )
    for note in site.notes:
        print(f"  {note}")
    x, y, z, yaw = site.origin
    print(f"  world (0, 0, 0) is ({x:.3f}, {y:.3f}, {z:.3f}) yaw {yaw:.4f} rad in the source")
    print(f"  preview {preview}")
    zmax = (
        ""
        if args.survey.z_max == SurveyOptions().z_max
        else f" --terrain.z-max {args.survey.z_max:g}"
    )
    print(f"  use: fourcnet run --terrain-file {out}{zmax}")
    return 0


COMMANDS: dict[str, tuple[type, Callable, str]] = {
    "import": (ImportArgs, run_import, "import survey data (point cloud, GeoTIFF, ROS map) "
               "as a trial world (.npz)"),
}  # fmt: skip


def main(argv: list[str], prog: str = "fourcnet world") -> int:
    """Run ``fourcnet world COMMAND ...``; return the exit code."""
    lines = [f"usage: {prog} COMMAND ...", "", "commands:"]
    lines += [f"  {name:<8}  {line}" for name, (_c, _r, line) in COMMANDS.items()]
    return dispatch(argv, prog, COMMANDS, "\n".join(lines))

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
