"""In-the-loop datasets: what robots really hold at planning cycles, sampled from real trials.

``fourcnet data from-trials STUDY.toml --out DIR`` runs every trial of a study file's grid
(the same TOML as ``fourcnet study``: methods x worlds x sizes x budgets x layouts x seeds)
and, every ``every``-th planning cycle, stores one sample per active robot: the true map,
the robot's observed mask, the trajectory image it has received and its own path. Worlds
larger than the predictor's window give the window around the robot (the window the
predictor's tiling would also see). Samples are resampled to the preset's grid exactly as
the learned predictors resample a robot's map (`predictor.tiling.resample`).

The result is a map-trajectory dataset in the same store and manifest as ``fourcnet data
generate`` (`predictor.data.store`), so `fourcnet eval` and `fourcnet train` read it
unchanged. One shard per trial, written atomically; a rerun keeps every intact shard made
from the same trial config (resumable). The split is by heights: every trial of every
``test_every``-th group of trials with the same terrain heights (same seed and terrain
fields but the obstacles, `heights_groups`; ``garden`` and ``dense-garden`` of one seed are
one group) is held out, so no held-out sample shows hills a network trained on (its
samples are the val/test maps); a split by world and seed alone would leak shared heights
between the splits. The observed *image* of
a sample is ``truth * mask`` (the store's convention), so LiDAR height noise of the robot's
own map is not kept; masks, coverage and received trajectories are the robot's own.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import tyro

from testbed.core.config import ConfigError, to_dict
from testbed.core.maps import OBSTACLE_THRESHOLD, TERRAIN_SCALE

SAMPLER_VERSION = 1  # bump when what a sample holds changes


@dataclass(frozen=True)
class FromTrialsArgs:
    """``fourcnet data from-trials``: sample robots' maps at planning cycles of real trials."""

    study: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="FILE")]
    """Study file (TOML, the `fourcnet study` format) whose grid of trials to run."""
    out: Path
    """Dataset directory (created; a rerun resumes it)."""
    preset: Literal["small", "paper"] = "small"
    """Predictor preset whose grid (cells, metres per window) the samples are stored on."""
    every: int = 5
    """Sample every `every`-th planning cycle of each trial (1 = every cycle)."""
    test_every: int = 5
    """Hold out every `test_every`-th terrain (a world and seed; by grid order) with all of
    its trials as val/test maps."""
    only: Annotated[
        tuple[str, ...], tyro.conf.UseAppendAction, tyro.conf.arg(metavar="AXIS=V1,V2")
    ] = ()
    """Run a sub-grid, as `fourcnet study --only` (repeatable)."""
    progress: bool = True
    """Print one line per trial."""


def _window(n_rows: int, n_cols: int, rc: np.ndarray, n: int) -> tuple[slice, slice]:
    """Return the ``n``-cell window (clipped to the grid) centred as near `rc` as it fits."""
    r0 = 0 if n_rows <= n else int(np.clip(rc[0] - n // 2, 0, n_rows - n))
    c0 = 0 if n_cols <= n else int(np.clip(rc[1] - n // 2, 0, n_cols - n))
    return slice(r0, r0 + min(n, n_rows)), slice(c0, c0 + min(n, n_cols))


def resample_truth(image: np.ndarray, cells: int) -> np.ndarray:
    """Return a map image resampled to ``cells x cells``: a cell is an obstacle (1.0) where
    the nearest fine cell is one; elsewhere the area mean of the fine terrain cells under it
    (obstacle cells left out, so no obstacle height bleeds into the ground)."""
    from predictor.tiling import resample

    solid = (image > OBSTACLE_THRESHOLD).astype(np.float32)
    free = 1.0 - solid
    num = resample((image * free)[None], (cells, cells), "area")[0]
    den = resample(free[None], (cells, cells), "area")[0]
    terrain = np.where(den > 1e-6, num / np.maximum(den, 1e-6), 0.0)
    obst = resample(solid[None], (cells, cells), "nearest")[0] > 0.5
    return np.where(obst, 1.0, np.clip(terrain, 0.0, TERRAIN_SCALE)).astype(np.float32)


class CycleSampler:
    """A `Trial` planning-cycle hook that keeps every `every`-th cycle's robots as samples."""

    def __init__(self, cells: int, extent: float, every: int, map_id: int) -> None:
        self.cells, self.extent, self.every, self.map_id = cells, extent, every, map_id
        self.cycle = 0
        self.samples: list[dict[str, Any]] = []
        self._truth: np.ndarray | None = None

    def __call__(self, trial, active, obs, mask, traj) -> None:
        """Record the active robots' maps of this cycle (called by `Trial._plan`)."""
        from predictor.tiling import resample
        from testbed.world.comms import rasterize_points

        self.cycle += 1
        if (self.cycle - 1) % self.every:
            return
        grid = trial.terrain.grid
        if self._truth is None:  # the world does not change during a trial
            self._truth = grid.image()
        truth = self._truth
        n = max(1, int(round(self.extent / grid.resolution)))
        s = self.cells
        for k, i in enumerate(active):
            pose = trial.sim.world.pose(i)
            rc = grid.world_to_cell(np.asarray([pose[:2]]))[0]
            win = _window(*grid.shape, rc, n)
            own = rasterize_points(np.asarray(trial.sim.comms.trajectories[i]).reshape(-1, 2), grid)
            m = resample(mask[k][win][None].astype(np.float32), (s, s), "nearest")[0] > 0.5
            self.samples.append(
                {
                    "truth": np.round(255 * resample_truth(truth[win], s)).astype(np.uint8),
                    "observed": m,
                    "trajectories": resample(traj[k][win][None], (s, s), "max")[:1] > 0.5,
                    "own_path": resample(own[win][None], (s, s), "max")[0] > 0.5,
                    "n_robots": trial.cfg.robots,
                    "map_id": self.map_id,
                    "coverage": float(m.mean()),
                    "terrain_seed": trial.cfg.seed,
                }
            )


def _key(config: dict[str, Any], args: FromTrialsArgs) -> str:
    """Return the hash naming what one trial's shard was made from."""
    blob = json.dumps(
        {"trial": config, "every": args.every, "preset": args.preset, "v": SAMPLER_VERSION},
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def from_trials(args: FromTrialsArgs) -> dict[str, Any]:
    """Run the study's trials, write the dataset into ``args.out``; return its manifest."""
    from predictor.data.store import (
        GENERATOR_VERSION,
        KIND_MAP,
        MANIFEST,
        ShardWriter,
        check_shard,
        map_fields,
        remove_stale_temporaries,
        shard_name,
        shard_table,
        write_json_atomic,
    )
    from predictor.presets import get_preset
    from testbed.app.study import expand, load_study, parse_only
    from testbed.app.trial import Trial, TrialConfig
    from testbed.core.config import from_dict

    if args.every < 1:
        raise ConfigError(f"--every = {args.every}: sample at least every cycle (>= 1)")
    if args.test_every < 2:
        raise ConfigError(f"--test-every = {args.test_every}: must be >= 2 (some trials train)")
    study = load_study(args.study)
    specs = expand(study, args.out / ".trials", parse_only(args.only))
    csps = sorted({spec.config["sim"]["comms"]["csp"] for spec in specs})
    if len(csps) != 1:
        raise ConfigError(
            f"{args.study}: the trials use CSP {csps}; an in-loop dataset holds one trajectory "
            "image per sample, so give one sim.comms.csp (run one dataset per CSP)"
        )
    base = get_preset(args.preset).data
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out)
    fields = map_fields(1)
    records = []
    for index, spec in enumerate(specs):
        cfg = replace(from_dict(TrialConfig, spec.config), record=False)
        if min(cfg.terrain.size) < base.world_size - 1e-9:
            raise ConfigError(
                f"{args.study}: trial {cfg.trial_id} is {cfg.terrain.size[0]:g} x "
                f"{cfg.terrain.size[1]:g} m, smaller than the {base.world_size:g} m window of "
                f"preset {args.preset!r}; sample worlds at least that large (e.g. size = "
                f'"{base.world_size:g}x{base.world_size:g}")'
            )
        key = _key(spec.config, args)
        shard = out / shard_name(index)
        rec = check_shard(shard, {"key": key, "index": index}) if shard.is_dir() else None
        if rec is None:
            sampler = CycleSampler(base.cells, base.world_size, args.every, index)
            with tempfile.TemporaryDirectory(prefix="fourcnet-trial-") as tmp:
                trial = Trial(cfg, out_root=Path(tmp), on_plan=sampler)
                summary = trial.run()
            if not sampler.samples:
                raise ConfigError(f"trial {cfg.trial_id} ended before its first planning cycle")
            writer = ShardWriter(fields, len(sampler.samples), base.cells)
            for smp in sampler.samples:
                writer.add(smp)
            meta = {
                "key": key,
                "index": index,
                "trial": cfg.trial_id,
                "team_coverage": summary["team_coverage"],
            }
            rec = writer.write(out, shard_name(index), meta)
            if args.progress:
                print(
                    f"[{index + 1}/{len(specs)}] {cfg.trial_id}: {rec['count']} samples, "
                    f"team coverage {summary['team_coverage']:.1f}%",
                    flush=True,
                )
        records.append(rec)
    start = 0
    for rec in records:
        rec["start"] = start
        start += rec["count"]
    terrain_of = heights_groups([spec.config for spec in specs])
    n_groups = max(terrain_of) + 1 if terrain_of else 0
    held = set(range(args.test_every - 1, n_groups, args.test_every)) or {n_groups - 1}
    test_maps = [i for i, t in enumerate(terrain_of) if t in held]
    count = start
    n_test = sum(r["count"] for r in records if r["index"] in test_maps)
    preset = replace(
        base, name=f"trials-{args.preset}", count=count, csp=(csps[0],), samples_per_map=1
    )
    manifest = {
        "format": "fourcnet-dataset",
        "kind": KIND_MAP,
        "version": GENERATOR_VERSION,
        "key": hashlib.sha256("".join(r["key"] for r in records).encode()).hexdigest()[:16],
        "preset": to_dict(preset),
        "seed": 0,
        "counts": {
            "total": count,
            "train": count - n_test,
            "test": n_test,
            "maps": len(specs),
            "train_maps": len(specs) - len(test_maps),
            "test_maps": len(test_maps),
        },
        "split": {
            "by": "heights (all trials of every test_every-th group of trials whose terrain "
            "heights are the same: same seed and terrain fields but the obstacles)",
            "test_fraction": 1 / args.test_every,
            "test_maps": test_maps,
            "terrains": n_groups,
            "held_out_terrains": sorted(held),
        },
        **shard_table(fields, records, out),
        "trials": [r.get("trial") for r in records],
        "regenerate": f"fourcnet data from-trials {args.study} --out {out} --preset "
        f"{args.preset} --every {args.every} --test-every {args.test_every}",
    }
    write_json_atomic(out / MANIFEST, manifest)
    return manifest


def heights_groups(configs: list[dict[str, Any]]) -> list[int]:
    """Return, per trial config (`to_dict` form), the index of its heights group.

    A world's heights depend on its seed and its terrain fields but not on its obstacles:
    ``garden`` and ``dense-garden`` of one seed share their hills exactly. Holding out whole
    terrains (world and seed) would so test on heights a network trained on; trials are
    grouped by seed and terrain-without-obstacles instead, in order of first appearance.
    """
    groups: dict[str, int] = {}
    out = []
    for cfg in configs:
        terrain = {k: v for k, v in dict(cfg["terrain"]).items() if k != "obstacles"}
        key = json.dumps({"terrain": terrain, "seed": cfg["seed"]}, sort_keys=True, default=str)
        out.append(groups.setdefault(key, len(groups)))
    return out


def run_from_trials(args: FromTrialsArgs) -> int:
    """Build the dataset of ``args``, print a summary; return 0."""
    m = from_trials(args)
    c = m["counts"]
    print(
        f"wrote {args.out}: {c['total']} samples from {c['maps']} trials ({c['train']} train, "
        f"{c['test']} held out)"
    )
    return 0


def main_data(argv: list[str], prog: str) -> int:
    """``fourcnet data ...``: the predictor's dataset commands plus ``from-trials``."""
    from predictor.data.cli import main

    line = "sample robots' maps at planning cycles of a study's trials (in-loop dataset)"
    return main(argv, prog, extra={"from-trials": (FromTrialsArgs, run_from_trials, line)})
