"""``fourcnet run``: one exploration trial from flags, a config file and a world preset.

Every TrialConfig field is a flag (``--seed``, ``--terrain.size 30 30``, ``--sim.comms.csp
0.5``; dashed spellings such as ``--terrain-size 30,30`` are accepted too);
``--config FILE.toml`` reads the same fields from TOML, and ``--config FILE.json`` from a
run folder's config.json (the run's resolved config, so it reproduces the run). Precedence,
lowest first: the TrialConfig defaults, the ``--world`` preset (`testbed.app.worlds`), the
config file, the flags.
``--help`` shows the defaults that apply, so with ``--config`` or ``--world`` it shows theirs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated, Any, TypeVar

import tyro

from testbed.app.trial import TrialConfig
from testbed.app.worlds import trial_config
from testbed.core.cli import flag_overrides, parse, scan
from testbed.core.config import load_config_file, merge

A = TypeVar("A")


@dataclass(frozen=True)
class RunArgs:
    """Run one exploration trial (default: 15 x 15 m, 3 robots) into OUT/<study>/<trial-id>/."""

    config: Path | None = None
    """TOML file of TrialConfig fields (nested tables: [terrain], [sim.comms], ...), or a run
    folder's config.json (reruns that trial); flags override it, and it overrides the --world
    preset."""
    out: Path = Path("runs/out")
    """Root of the run folders."""
    viewer: bool = False
    """Stream the trial live to a rerun viewer."""
    progress: bool = True
    """Show a progress bar."""
    overwrite: bool = False
    """Replace a complete run of the same trial id (the old folder stays until the new run
    finishes)."""
    trial: Annotated[TrialConfig, tyro.conf.arg(name="")] = TrialConfig()
    """The trial."""


def parse_trial_args(
    cls: type[A], argv: Sequence[str], prog: str, description: str | None = None
) -> tuple[A, TrialConfig]:
    """Return ``(args, trial config)`` of arguments dataclass ``cls`` with a ``trial`` field.

    ``cls`` has ``config: Path | None`` and a flattened ``trial: TrialConfig``. The defaults
    shown and parsed are the ``--world`` preset under the ``--config`` file; the trial config
    returned is `trial_config` of the file's table with the given flags merged over it, the
    same resolution a study file gets (a terrain file fills in size and resolution).
    """
    config = scan(argv, cls, ("config",))
    world = scan(argv, cls, ("trial", "world"))
    data: dict[str, Any] = {}
    if config is not None:
        data = load_config_file(Path(config), "--config")
        data.pop("trials", None)
    base = trial_config(data if world is None else merge(data, {"world": world}))
    args = parse(cls, argv, prog, description, default=replace(cls(), trial=base))
    return args, trial_config(merge(data, flag_overrides(args, argv, "trial")))


def main(argv: list[str], prog: str = "fourcnet run") -> int:
    """Run ``fourcnet run``; return the exit code."""
    from testbed.app.trial import Trial
    from testbed.core.runio import check_run_folder, ensure_dir, missing_dirs, remove_empty

    args, cfg = parse_trial_args(RunArgs, argv, prog, RunArgs.__doc__)
    # Refuse before building the world: a complete run is kept unless --overwrite, and a run
    # another process is writing is left to it.
    made = missing_dirs(args.out)
    ensure_dir(args.out, "--out")
    try:
        check_run_folder(args.out / cfg.study / cfg.trial_id, overwrite=args.overwrite)
        trial = Trial(cfg, out_root=args.out, viewer=args.viewer)
    except BaseException:
        remove_empty(made)  # a world that cannot be built leaves no empty --out behind
        raise
    print(
        f"trial {cfg.trial_id}: {cfg.robots} robots, {cfg.terrain.size[0]:g} x "
        f"{cfg.terrain.size[1]:g} m, predictor {cfg.predictor}, budget {cfg.budget} "
        f"({trial.budget:.1f} per robot), seed {cfg.seed}"
    )
    summary = trial.run(progress=args.progress, overwrite=args.overwrite)
    print(
        f"team coverage {summary['team_coverage']:.1f}% in {summary['sim_time']:.1f} s simulated"
        f" ({summary['wall_time']:.1f} s wall, {summary['real_time_factor']:.1f}x real time), "
        f"contacts {summary['contacts_total']}"
    )
    for r in summary["robots"]:
        print(
            f"  {r['name']}: coverage {r['coverage']:.1f}%, energy {r['energy_used']:.1f}/"
            f"{r['energy_budget']:.1f}, distance {r['distance']:.1f} m, "
            f"exchanges {r['exchanges']}"
            + (f", TIPPED OVER at {r['tipped_at']:.1f} s" if r.get("tipped_over") else "")
            + (", gave up (held in place)" if r.get("gave_up") else "")
        )
    print(f"summary:   {trial.run_dir / 'summary.json'}")
    if cfg.record:
        print(
            f"recording: {trial.run_dir / 'recording.rrd'}   (open it: fourcnet view "
            f"{trial.run_dir})"
        )
    return 0
