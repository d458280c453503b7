"""On-disk datasets: sharded, memory-mappable .npy fields, sha256-checked, with a manifest.

Layout of a dataset directory::

    manifest.json            written last, atomically; lists every shard with its hashes
    shard-00000/             one directory per shard, renamed into place when complete
        truth.npy            uint8  [n, S, S]           round(255 * map image)
        observed.npy         uint8  [n, S, ceil(S/8)]   bit-packed bool mask (np.packbits)
        trajectories.npy     uint8  [n, C, S, ceil(S/8)] bit-packed, one image per CSP
        own_path.npy         uint8  [n, S, ceil(S/8)]   bit-packed
        n_robots.npy map_id.npy coverage.npy terrain_seed.npy   per-sample scalars
        shard.json           the shard's own record (index, sample range, sha256 per file)

"Compressed" here means quantised to uint8 and bit-packed along the last axis (about 4x
smaller than float32 images and 32x smaller than float32 masks), not entropy-coded: every
field stays a plain uncompressed .npy, so ``np.load(mmap_mode="r")`` maps it and a batch
reads only its rows. A predicted-map dataset (D_PM) has the same layout with one field,
``predicted.npy`` (uint8 [n, S, S]), and its manifest names the source dataset it pairs with.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from testbed.core import runio
from testbed.core.config import UserError
from testbed.core.runio import sha256_file

GENERATOR_VERSION = "fourcnet-data/1"  # bump whenever the sampling algorithm or layout changes
MANIFEST = "manifest.json"
SHARD_RECORD = "shard.json"
KIND_MAP = "map-trajectory"
KIND_PREDICTED = "predicted"


class DatasetError(UserError, RuntimeError):
    """A dataset on disk is missing, incomplete, corrupt or of another version."""


@dataclass(frozen=True)
class Field:
    """One per-sample array of a shard file."""

    name: str
    dtype: str
    kind: str
    """"image" (uint8 [.., S, S]), "mask" (bool, stored bit-packed) or "scalar"."""
    channels: int = 0
    """Length of a leading per-sample channel axis (trajectory images: one per CSP), or 0."""

    def shape(self, cells: int) -> tuple[int, ...]:
        """Return the decoded per-sample shape."""
        if self.kind == "scalar":
            return ()
        lead = (self.channels,) if self.channels else ()
        return (*lead, cells, cells)

    def stored_shape(self, cells: int) -> tuple[int, ...]:
        """Return the per-sample shape on disk (masks packed to ceil(S/8) bytes per row)."""
        shape = self.shape(cells)
        if self.kind == "mask":
            return (*shape[:-1], (cells + 7) // 8)
        return shape

    def stored_dtype(self) -> np.dtype:
        """Return the dtype on disk."""
        return np.dtype(np.uint8) if self.kind == "mask" else np.dtype(self.dtype)

    def encode(self, value: Any) -> np.ndarray:
        """Return `value` (one sample or a batch) as stored: masks bit-packed."""
        if self.kind == "mask":
            return np.packbits(np.asarray(value, dtype=bool), axis=-1)
        return np.asarray(value, dtype=self.dtype)

    def decode(self, raw: np.ndarray, cells: int) -> np.ndarray:
        """Return stored rows decoded: masks unpacked to bool ``[..., S]``."""
        if self.kind == "mask":
            return np.unpackbits(raw, axis=-1, count=cells).view(bool)
        return np.asarray(raw)


def map_fields(n_csp: int) -> tuple[Field, ...]:
    """Return the fields of a map-trajectory shard with `n_csp` trajectory images."""
    return (
        Field("truth", "uint8", "image"),
        Field("observed", "bool", "mask"),
        Field("trajectories", "bool", "mask", channels=n_csp),
        Field("own_path", "bool", "mask"),
        Field("n_robots", "int16", "scalar"),
        Field("map_id", "int32", "scalar"),
        Field("coverage", "float32", "scalar"),
        Field("terrain_seed", "uint32", "scalar"),
    )


PREDICTED_FIELDS = (Field("predicted", "uint8", "image"),)


def combined_sha256(files: Mapping[str, str]) -> str:
    """Return one sha256 over ``{file name: sha256}`` (sorted), the hash of a whole shard."""
    text = "".join(f"{name} {files[name]}\n" for name in sorted(files))
    return hashlib.sha256(text.encode()).hexdigest()


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write `obj` as a manifest or shard record: JSON with one-space indents, atomically
    (`testbed.core.runio.write_json_atomic`)."""
    runio.write_json_atomic(path, obj, indent=1)


def shard_table(fields: Iterable[Field], records: Iterable[Mapping[str, Any]], out: Path) -> dict:
    """Return the manifest entries that describe a dataset's layout: ``fields`` (name, dtype,
    kind, channels), ``shards`` (name, index, start, count, files, sha256 of each record)
    and ``bytes`` (the shard files' total size in ``out``)."""
    records = list(records)
    return {
        "fields": [
            {"name": f.name, "dtype": f.dtype, "kind": f.kind, "channels": f.channels}
            for f in fields
        ],
        "shards": [
            {k: r[k] for k in ("name", "index", "start", "count", "files", "sha256")}
            for r in records
        ],
        "bytes": int(
            sum((Path(out) / r["name"] / f).stat().st_size for r in records for f in r["files"])
        ),
    }


def shard_name(index: int) -> str:
    """Return the directory name of shard `index`."""
    return f"shard-{index:05d}"


def remove_stale_temporaries(out_dir: Path) -> None:
    """Delete half-written shard directories and files left by an interrupted run."""
    for p in out_dir.glob(".shard-*.tmp-*"):
        shutil.rmtree(p, ignore_errors=True)
    for p in out_dir.glob(f".{MANIFEST}.tmp-*"):
        p.unlink(missing_ok=True)


class ShardWriter:
    """Collects one shard's samples in their stored (packed) form, then writes it atomically."""

    def __init__(self, fields: Iterable[Field], count: int, cells: int) -> None:
        self.fields = tuple(fields)
        self.cells = cells
        self.count = count
        self.n = 0
        self.arrays = {
            f.name: np.zeros((count, *f.stored_shape(cells)), dtype=f.stored_dtype())
            for f in self.fields
        }

    def add(self, sample: Mapping[str, Any]) -> None:
        """Append one sample (a dict holding every field)."""
        self.add_batch({f.name: np.asarray(sample[f.name])[None] for f in self.fields})

    def add_batch(self, batch: Mapping[str, Any]) -> None:
        """Append a batch: a dict of arrays with a leading batch axis."""
        b = len(np.asarray(batch[self.fields[0].name]))
        if self.n + b > self.count:
            raise ValueError(f"ShardWriter holds {self.count} samples; got {self.n + b}")
        for f in self.fields:
            enc = f.encode(batch[f.name])
            want = (b, *f.stored_shape(self.cells))
            if enc.shape != want:
                raise ValueError(f"field {f.name}: shape {enc.shape}, expected {want}")
            self.arrays[f.name][self.n : self.n + b] = enc
        self.n += b

    def write(self, out_dir: Path, name: str, meta: Mapping[str, Any]) -> dict:
        """Return the shard record after writing ``out_dir/name`` (temp dir, then rename)."""
        if self.n != self.count:
            raise ValueError(f"shard {name} has {self.n} of {self.count} samples")
        out_dir = Path(out_dir)
        tmp = out_dir / f".{name}.tmp-{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        files = {}
        try:
            with runio.writing(tmp):  # a full or read-only disk: one line, no partial shard
                tmp.mkdir(parents=True)
                for f in self.fields:
                    fname = f"{f.name}.npy"
                    np.save(tmp / fname, self.arrays[f.name], allow_pickle=False)
                    files[fname] = sha256_file(tmp / fname)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        record = {**meta, "name": name, "count": self.count, "files": files}
        record["sha256"] = combined_sha256(files)
        write_json_atomic(tmp / SHARD_RECORD, record)
        final = out_dir / name
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
        return record


def check_shard(shard_dir: Path, expect: Mapping[str, Any]) -> dict | None:
    """Return the shard's record if it is complete, intact and made as `expect` says, else None.

    `expect` holds record keys that must match (generation key, index, start, count, and
    optionally the manifest's sha256); every file is re-hashed.
    """
    try:
        record = json.loads((shard_dir / SHARD_RECORD).read_text())
    except (OSError, ValueError):
        return None
    if any(record.get(k) != v for k, v in expect.items()):
        return None
    files = record.get("files", {})
    for fname, digest in files.items():
        p = shard_dir / fname
        if not p.is_file() or sha256_file(p) != digest:
            return None
    return record if combined_sha256(files) == record.get("sha256") else None


def load_manifest(path: Path) -> dict:
    """Return the manifest of dataset directory `path`; raise DatasetError naming the fix."""
    path = Path(path)
    mpath = path / MANIFEST
    if not mpath.is_file():
        raise DatasetError(
            f"{mpath} not found: {path} is not a dataset or its generation did not finish; "
            f"run `fourcnet data generate --out {path} ...` (an interrupted run resumes)"
        )
    try:
        manifest = json.loads(mpath.read_text())
    except ValueError as exc:  # JSONDecodeError and UnicodeDecodeError
        raise DatasetError(f"{mpath} is not valid JSON ({exc}); regenerate the dataset") from None
    if not isinstance(manifest, dict):
        raise DatasetError(f"{mpath} is not a dataset manifest (a JSON object); regenerate it")
    version = manifest.get("version")
    if version != GENERATOR_VERSION:
        raise DatasetError(
            f"{mpath} was written by generator version {version!r}, but this code reads "
            f"{GENERATOR_VERSION!r}; regenerate it: {manifest.get('regenerate', 'rerun generate')}"
        )
    return manifest


def fields_of(manifest: Mapping[str, Any]) -> tuple[Field, ...]:
    """Return the fields a manifest's shards hold."""
    return tuple(Field(**f) for f in manifest["fields"])


def regenerate_hint(manifest: Mapping[str, Any]) -> str:
    """Return the advice for regenerating a dataset's damaged shards."""
    how = manifest.get("regenerate", "rerun the generator with the same arguments")
    return f"regenerate it (resume rewrites only the damaged shards): {how}"


def shard_problems(path: Path, manifest: Mapping[str, Any]) -> tuple[list[str], int]:
    """Return (one line per missing or corrupt shard file, number of files checked).

    Every file the manifest lists is re-hashed (sha256, about 1 s per GB) and compared with the
    manifest's digest.
    """
    problems: list[str] = []
    checked = 0
    try:
        listed = [
            (s["name"], fname, d) for s in manifest["shards"] for fname, d in s["files"].items()
        ]
    except (KeyError, TypeError, AttributeError):
        raise DatasetError(
            f"{Path(path) / MANIFEST} lists its shards wrongly; regenerate the dataset"
        ) from None
    for shard, fname, digest in listed:
        p = Path(path) / shard / fname
        checked += 1
        if not p.is_file():
            problems.append(f"missing shard file {p}")
            continue
        got = sha256_file(p)
        if got != digest:
            problems.append(
                f"corrupt shard file {p}: sha256 {got[:16]}... does not match the "
                f"manifest's {str(digest)[:16]}..."
            )
    return problems, checked


def describe(path: Path) -> str:
    """Return a human summary of the dataset at `path` (its manifest)."""
    try:
        return _describe(Path(path))
    except (KeyError, TypeError, ValueError):
        raise DatasetError(
            f"{Path(path) / MANIFEST} lacks fields this code reads; regenerate the dataset"
        ) from None


def _describe(path: Path) -> str:
    from predictor.data.presets import format_bytes

    m = load_manifest(Path(path))
    p = m["preset"]
    c = m["counts"]
    lines = [
        f"dataset   {Path(path)}  ({m['kind']}, {m['version']})",
        f"preset    {p['name']}: {p['cells']} x {p['cells']} cells for {p['world_size']} m, "
        f"CSP {p['csp']}, coverage {p['coverage_min']}-{p['coverage_max']}, "
        f"robots {p['robots_min']}-{p['robots_max']}, family {p.get('family', 'sparse')}",
        f"seed      {m['seed']}",
        f"samples   {c['total']} (train {c['train']}, test {c['test']}) on {c['maps']} maps "
        f"(test maps {c['test_maps']}, split by map)",
        f"shards    {len(m['shards'])}, {format_bytes(int(m['bytes']))} on disk",
    ]
    if m["kind"] == KIND_PREDICTED:
        pr = m["predictor"]
        lines.append(
            f"predictor {pr['name']} (threshold {pr['threshold']}, trajectories at CSP "
            f"{pr['csp']}); source {m['source']['path']}"
        )
    return "\n".join(lines)


SPLITS = ("train", "val", "test", "heldout", "all")


def val_test_maps(heldout_maps) -> tuple[np.ndarray, np.ndarray]:
    """Return (validation, test) map ids: the held-out maps, sorted, alternately (test first,
    so a single held-out map is a test map)."""
    held = np.sort(np.asarray(heldout_maps, dtype=np.int64))
    return held[1::2], held[0::2]


class MapDataset:
    """A generated dataset, memory-mapped: ``len``, ``ds[i]``, ``ds.batch(indices)``.

    `split` is "train", "val", "test" (disjoint sets of maps, fixed by the seed), "heldout"
    (val and test together: every map never trained on) or "all". The held-out maps are
    divided by `val_test_maps`: in sorted order, the 1st, 3rd, ... are test maps (Table I)
    and the 2nd, 4th, ... validation maps (threshold calibration, early stopping). With
    ``verify=True`` every shard file's sha256 is checked against the manifest on open (about
    1 s per GB); a predicted-map dataset also opens (and checks) the dataset it pairs with
    and adds its ``predicted`` field. Indices run over the split in sample order.
    """

    def __init__(self, path: str | Path, split: str = "train", verify: bool = True) -> None:
        from predictor.data.presets import DataPreset
        from testbed.core.config import from_dict

        if split not in SPLITS:
            raise ValueError(f"split must be one of {', '.join(SPLITS)}; got {split!r}")
        self.path = Path(path)
        self.split = split
        self.manifest = load_manifest(self.path)
        self.kind = self.manifest["kind"]
        self.preset = from_dict(DataPreset, self.manifest["preset"])
        self.cells = self.preset.cells
        self.csp = self.preset.csp
        self.source: MapDataset | None = None
        if self.kind == KIND_PREDICTED:
            src = self.manifest["source"]
            self.source = MapDataset(self.path / src["path"], split="all", verify=verify)
            got = sha256_file(self.source.path / MANIFEST)
            if got != src["manifest_sha256"]:
                raise DatasetError(
                    f"{self.source.path / MANIFEST} changed since the predictions in "
                    f"{self.path} were made from it; rerun generate_predicted into {self.path}"
                )
        self.fields = fields_of(self.manifest)
        shards = self.manifest["shards"]
        self._starts = np.array([s["start"] for s in shards], dtype=np.int64)
        self._counts = np.array([s["count"] for s in shards], dtype=np.int64)
        self._maps: dict[int, dict[str, np.ndarray]] = {}
        if verify:
            self.verify()
        self.map_ids = self._global_map_ids()
        if split == "all":
            self._index = np.arange(int(self._counts.sum()), dtype=np.int64)
        else:
            held = np.asarray(self.manifest["split"]["test_maps"])
            if split in ("val", "test"):
                val, test = val_test_maps(held)
                held = val if split == "val" else test
            inside = np.isin(self.map_ids, held)
            self._index = np.nonzero(~inside if split == "train" else inside)[0]

    def verify(self) -> None:
        """Check every shard file's sha256 against the manifest; raise DatasetError naming it."""
        problems, _ = shard_problems(self.path, self.manifest)
        if problems:
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            raise DatasetError(f"{problems[0]}{more}; {self._fix()}")

    def _fix(self) -> str:
        """Return the advice for regenerating this dataset's damaged shards."""
        return regenerate_hint(self.manifest)

    def _shard(self, k: int) -> dict[str, np.ndarray]:
        """Return shard `k`'s fields as read-only memory maps (opened once, then cached)."""
        if k not in self._maps:
            s = self.manifest["shards"][k]
            arrays = {}
            for f in self.fields:
                p = self.path / s["name"] / f"{f.name}.npy"
                try:
                    a = np.load(p, mmap_mode="r", allow_pickle=False)
                except (OSError, ValueError) as exc:
                    raise DatasetError(
                        f"cannot read shard file {p} ({exc}); {self._fix()}"
                    ) from None
                want = (s["count"], *f.stored_shape(self.cells))
                if a.shape != want or a.dtype != f.stored_dtype():
                    raise DatasetError(
                        f"shard file {p} holds {a.dtype} {a.shape}, expected "
                        f"{f.stored_dtype()} {want}; {self._fix()}"
                    )
                arrays[f.name] = a
            self._maps[k] = arrays
        return self._maps[k]

    def _global_map_ids(self) -> np.ndarray:
        """Return int ``[total]``: the map id of every sample, in sample order."""
        if self.source is not None:
            return self.source.map_ids
        return np.concatenate(
            [np.asarray(self._shard(k)["map_id"]) for k in range(len(self._starts))]
        ).astype(np.int64)

    def __len__(self) -> int:
        """Return the number of samples in this split."""
        return len(self._index)

    def __iter__(self) -> Iterator[dict[str, Any]]:
        """Return an iterator over the split's samples, in index order."""
        return (self[i] for i in range(len(self)))

    @property
    def global_indices(self) -> np.ndarray:
        """Return int ``[len]``: each split index's position in the whole dataset."""
        return self._index.copy()

    def __getitem__(self, i: int) -> dict[str, Any]:
        """Return sample `i`: decoded arrays (bool masks, uint8 images) and Python scalars."""
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"index {i} out of range for {n} samples")
        b = self.batch([i % n])
        return {k: (v[0].item() if v.ndim == 1 else v[0]) for k, v in b.items()}

    def batch(self, indices: Iterable[int] | np.ndarray) -> dict[str, np.ndarray]:
        """Return the samples at split `indices` as stacked arrays ``[B, ...]`` (decoded)."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        if len(idx) and (idx.min() < 0 or idx.max() >= len(self)):
            raise IndexError(f"batch indices outside [0, {len(self)})")
        return self._read(self._index[idx])

    def _read(self, g: np.ndarray) -> dict[str, np.ndarray]:
        """Return decoded fields of the samples at global indices `g`."""
        out = {} if self.source is None else self.source._read(g)
        for f in self.fields:
            out[f.name] = np.empty((len(g), *f.shape(self.cells)), dtype=f.dtype)
        shard_of = np.searchsorted(self._starts, g, side="right") - 1
        for k in np.unique(shard_of):
            sel = np.nonzero(shard_of == k)[0]
            local = g[sel] - self._starts[k]
            arrays = self._shard(int(k))
            for f in self.fields:
                out[f.name][sel] = f.decode(arrays[f.name][local], self.cells)
        return out

    def csp_index(self, csp: float) -> int:
        """Return the channel of the trajectory image taken at CSP `csp`."""
        for k, q in enumerate(self.csp):
            if abs(q - csp) < 1e-9:
                return k
        raise ValueError(f"no trajectory image at CSP {csp}; this dataset has {self.csp}")

    def images(
        self, indices: Iterable[int] | np.ndarray, csp: float = 1.0
    ) -> dict[str, np.ndarray]:
        """Return float32 network inputs ``[B, S, S]`` for split `indices`.

        Keys: ``truth_image`` in [0, 1]; ``observed_image`` = truth_image * mask (the
        predictor's observed input); ``mask`` (bool, 1 = observed); ``trajectory`` (the
        binary image at CSP `csp`, float32); and ``predicted_image`` for predicted datasets.
        """
        k = self.csp_index(csp)
        b = self.batch(indices)
        truth = b["truth"].astype(np.float32) / 255.0
        out = {
            "truth_image": truth,
            "observed_image": truth * b["observed"],
            "mask": b["observed"],
            "trajectory": b["trajectories"][:, k].astype(np.float32),
        }
        if "predicted" in b:
            out["predicted_image"] = b["predicted"].astype(np.float32) / 255.0
        return out

    def trajectory(self, indices: Iterable[int] | np.ndarray, csp: float = 1.0) -> np.ndarray:
        """Return bool ``[B, S, S]`` trajectory images at CSP `csp` for split `indices`."""
        return self.batch(indices)["trajectories"][:, self.csp_index(csp)]
