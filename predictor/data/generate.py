"""Generate the map-trajectory dataset D_MT (paper Section V) into sharded, checked files.

``generate(out_dir, preset, seed=...)`` draws ``preset.samples_per_map`` samples on each of
``ceil(count / samples_per_map)`` terrains (`make_map_samples`), writes them in shards of
``preset.shard_size`` samples across worker processes, and writes ``manifest.json`` last.
Each shard depends only on ``(preset, seed, its sample range)``, so the bytes are the same
for any worker count, and an interrupted run resumes: a shard directory that exists, was
made with the same generation key and whose files still match their sha256 is kept.

The split is by map: a permutation seeded by ``seed`` puts ``test_fraction`` of the maps in
the test split, so no terrain appears in both train and test.
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from predictor.data.families import family_spec
from predictor.data.presets import DataPreset, format_bytes
from predictor.data.samples import make_map_samples
from predictor.data.store import (
    GENERATOR_VERSION,
    KIND_MAP,
    MANIFEST,
    DatasetError,
    ShardWriter,
    check_shard,
    load_manifest,
    map_fields,
    remove_stale_temporaries,
    shard_name,
    shard_table,
    write_json_atomic,
)
from testbed.core.config import to_dict

__all__ = ["generate", "make_map_samples", "split_maps", "generation_key", "shard_plan"]

_SPLIT_TAG = 0x5B117  # SeedSequence tag of the train/test permutation


def generation_key(preset: DataPreset, seed: int) -> str:
    """Return the sha256 naming everything a shard's bytes depend on besides its range."""
    fields = {"version": GENERATOR_VERSION, "preset": to_dict(preset), "seed": seed}
    spec = family_spec(preset.family)
    if spec is not None:  # a randomised family's ranges shape the bytes too
        fields["family"] = spec
    text = json.dumps(fields, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def shard_plan(preset: DataPreset, count: int) -> list[tuple[int, int, int]]:
    """Return ``(shard index, first sample, sample count)`` for every shard of `count` samples."""
    b = preset.shard_size
    return [(k, k * b, min(b, count - k * b)) for k in range(math.ceil(count / b))]


def split_maps(seed: int, n_maps: int, test_fraction: float) -> np.ndarray:
    """Return the sorted int map ids of the test split (a seeded share of the maps)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, _SPLIT_TAG]))
    perm = rng.permutation(n_maps)
    n_test = round(test_fraction * n_maps)
    if test_fraction > 0 and n_maps > 1:
        n_test = min(max(n_test, 1), n_maps - 1)  # both splits non-empty when possible
    return np.sort(perm[:n_test]).astype(np.int64)


def write_shard(
    out_dir: str, preset: DataPreset, seed: int, index: int, start: int, count: int, key: str
) -> dict:
    """Return the record of shard `index` after generating and writing it (worker entry)."""
    spm = preset.samples_per_map
    writer = ShardWriter(map_fields(len(preset.csp)), count, preset.cells)
    for m in range(start // spm, math.ceil((start + count) / spm)):
        for sample in make_map_samples(preset, seed, m)[: count - writer.n]:
            writer.add(sample)
    meta = {"key": key, "index": index, "start": start}
    return writer.write(Path(out_dir), shard_name(index), meta)


def _regenerate_hint(preset: DataPreset, count: int, seed: int, out: Path) -> str:
    """Return the command (or call) that regenerates this dataset."""
    from predictor.presets import PRESETS  # here: predictor.presets imports this package

    if preset.name in PRESETS and PRESETS[preset.name].data == preset:
        return (
            f"fourcnet data generate --preset {preset.name} --count {count} --seed {seed} "
            f"--out {out}"
        )
    return (
        f"predictor.data.generate({str(out)!r}, <preset {preset.name!r} of this manifest>, "
        f"count={count}, seed={seed})"
    )


def _shard_task(job: tuple) -> dict:
    """`write_shard` of one ``(out, preset, seed, index, start, n, key)`` (a Ray task)."""
    import os

    from testbed.core.tasks import THREAD_ENV

    os.environ.update(THREAD_ENV)
    return write_shard(*job)


def _run_shards(
    todo: list[tuple[int, int, int]],
    args: tuple[str, DataPreset, int],
    key: str,
    workers: int,
    bar: tqdm,
    ray: str | None = None,
    retries: int = 2,
) -> list[dict]:
    """Return the records of the `todo` shards, generated in-process, by `workers` processes
    or as Ray tasks (``ray``: ``auto`` or a cluster address; the workers must see ``out``,
    e.g. on a shared filesystem). A shard that fails stops the generation with an error
    naming it; finished shards stay and a rerun keeps them."""
    out, preset, seed = args
    records = []
    if ray:
        from testbed.core.tasks import ray_tasks

        jobs = [(out, preset, seed, index, start, n, key) for index, start, n in todo]
        for i, rec, error in ray_tasks(_shard_task, jobs, ray, retries):
            if error is not None:
                raise DatasetError(
                    f"shard {shard_name(todo[i][0])} failed on Ray ({error}); finished shards "
                    f"are kept in {out}: rerun the same command to resume"
                )
            if not (Path(out) / shard_name(rec["index"]) / "shard.json").is_file():
                raise DatasetError(
                    f"a Ray worker wrote {shard_name(rec['index'])} where this machine cannot "
                    f"see it: --out {out} must be on a filesystem every worker shares"
                )
            records.append(rec)
            bar.update(rec["count"])
        return records
    if workers <= 1 or len(todo) <= 1:
        for index, start, n in todo:
            records.append(write_shard(out, preset, seed, index, start, n, key))
            bar.update(n)
        return records
    ctx = multiprocessing.get_context("spawn")  # safe with threads and on every platform
    with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx) as pool:
        pending = {
            pool.submit(write_shard, out, preset, seed, index, start, n, key)
            for index, start, n in todo
        }
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_EXCEPTION)
                for fut in done:
                    rec = fut.result()  # re-raises a worker's exception here
                    records.append(rec)
                    bar.update(rec["count"])
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise
    return records


def generate(
    out_dir: str | Path,
    preset: DataPreset | str,
    count: int | None = None,
    seed: int = 0,
    workers: int = 2,
    resume: bool = True,
    progress: bool = True,
    ray: str | None = None,
) -> dict:
    """Return the manifest after generating `count` samples (default: the preset's) into `out_dir`.

    Same ``(preset, count, seed)``, same bytes, whatever `workers` (or ``ray``: the shards
    as Ray tasks on ``auto`` or a cluster address, `_run_shards`). With `resume`, complete
    and intact shards from an earlier run with the same key are kept; without it every
    shard is rewritten. `progress` prints the expected size and shows a progress bar.
    Workers are spawned processes, so a script calling this with ``workers > 1`` needs the
    usual ``if __name__ == "__main__":`` guard.
    """
    if isinstance(preset, str):
        from predictor.presets import get_preset

        preset = get_preset(preset).data
    count = preset.count if count is None else int(count)
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    key = generation_key(preset, seed)
    plan = shard_plan(preset, count)
    if progress:
        print(
            f"fourcnet data: {count} samples of preset {preset.name!r} "
            f"({preset.cells} x {preset.cells} cells, {preset.n_maps(count)} maps, "
            f"{len(plan)} shards) -> {out}; expected size on disk "
            f"{format_bytes(preset.expected_bytes(count))}",
            flush=True,
        )
    remove_stale_temporaries(out)
    old = _old_shard_hashes(out) if resume else {}
    # The manifest goes first and comes back last, so a half-rewritten dataset never loads.
    (out / MANIFEST).unlink(missing_ok=True)
    records: dict[int, dict] = {}
    todo = []
    for index, start, n in plan:
        expect: dict[str, Any] = {"key": key, "index": index, "start": start, "count": n}
        if shard_name(index) in old:
            expect["sha256"] = old[shard_name(index)]
        rec = check_shard(out / shard_name(index), expect) if resume else None
        if rec is None:
            todo.append((index, start, n))
        else:
            records[index] = rec
    kept = sum(r["count"] for r in records.values())
    with tqdm(
        total=count, initial=kept, unit="sample", desc="generate", disable=not progress
    ) as bar:
        for rec in _run_shards(todo, (str(out), preset, seed), key, workers, bar, ray):
            records[rec["index"]] = rec
    manifest = _manifest(preset, count, seed, out, [records[k] for k, _, _ in plan], key)
    write_json_atomic(out / MANIFEST, manifest)
    return manifest


def _old_shard_hashes(out: Path) -> dict[str, str]:
    """Return ``{shard name: sha256}`` from an earlier manifest in `out`, or {} if none."""
    try:
        return {s["name"]: s["sha256"] for s in load_manifest(out)["shards"]}
    except (DatasetError, KeyError, TypeError):  # no, unreadable or older manifest: shards
        # are then checked against their own shard.json only
        return {}


def _manifest(
    preset: DataPreset, count: int, seed: int, out: Path, records: list[dict], key: str
) -> dict:
    """Return the manifest of a finished generation."""
    n_maps = preset.n_maps(count)
    test_maps = split_maps(seed, n_maps, preset.test_fraction)
    per_map = np.bincount(np.arange(count) // preset.samples_per_map, minlength=n_maps)
    n_test = int(per_map[test_maps].sum())
    return {
        "format": "fourcnet-dataset",
        "kind": KIND_MAP,
        "version": GENERATOR_VERSION,
        "key": key,
        "preset": to_dict(preset),
        **({"family": spec} if (spec := family_spec(preset.family)) is not None else {}),
        "seed": seed,
        "counts": {
            "total": count,
            "train": count - n_test,
            "test": n_test,
            "maps": n_maps,
            "train_maps": n_maps - len(test_maps),
            "test_maps": len(test_maps),
        },
        "split": {
            "by": "map",
            "test_fraction": preset.test_fraction,
            "test_maps": test_maps.tolist(),
        },
        **shard_table(map_fields(len(preset.csp)), records, out),
        "regenerate": _regenerate_hint(preset, count, seed, out),
    }
