"""``fourcnet view``: open a run's recording in the rerun viewer (imports neither torch nor
MuJoCo, so ``fourcnet view --help`` answers at once)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import tyro

from testbed.app.viewer import DEFAULT_WEB_PORT, view
from testbed.core.cli import parse


@dataclass(frozen=True)
class ViewArgs:
    """Open a run's recording (recording.rrd) in the rerun viewer, natively or on the web."""

    target: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="RUN")]
    """Run folder (runs/out/<study>/<trial-id>/) or .rrd file."""
    web: bool = False
    """Serve the web viewer on 127.0.0.1 instead of opening a window."""
    port: int = DEFAULT_WEB_PORT
    """Web viewer HTTP port on 127.0.0.1 (1-65535; 0 = any free port, printed in the URL)."""
    grpc_port: int | None = None
    """Port the web viewer streams the recording from (None = the HTTP port + 1, or a free
    port when that is 0). Forward both over ssh to view a remote run (docs/viewer.md)."""


def main(argv: list[str], prog: str = "fourcnet view") -> int:
    """Run ``fourcnet view``; return the exit code."""
    args = parse(ViewArgs, argv, prog, ViewArgs.__doc__)
    return view(args.target, web=args.web, port=args.port, grpc_port=args.grpc_port)
