"""DB (paper ref. [20], Saroya et al. 2020): predict by retrieving the most similar known map.

The paper's DB picks the database heightmap whose features best resemble the robot's map,
aligns it, and merges it into the unexplored area with Gaussian filtering (Sec. VII.A). Here:

1. Features: the observed image area-averaged to a ``grid`` x ``grid`` coarse map (each coarse
   cell is the mean of its observed cells) with the observed fraction of each coarse cell as
   its weight. References are area-averaged the same way, in all 8 dihedral transforms
   (4 for non-square maps) of each.
2. Match: the weighted MSE between the query's coarse map and every transformed reference,
   for every integer shift of up to ``max_shift`` coarse cells (cells shifted in from
   outside the reference are left out). This is one matmul against a precomputed
   ``[2 K^2, 8 N]`` matrix (``sum w (q - r)^2 = sum w q^2 - 2 (w q) . r + w . r^2``), so
   5,000 references x 8 transforms x 25 shifts cost tens of milliseconds. The best
   ``refine`` candidates are re-ranked by the masked MSE at full resolution.
3. Merge: the aligned reference fills the unobserved cells, plus the Gaussian-blurred residual
   ``G_sigma * (mask (observed - reference))``. Where reference and observation agree this
   adds nothing; at a seam where they differ it carries the observed values into the
   prediction and fades over ``sigma`` cells. Observed cells are returned unchanged.

The paper draws 5,000 of its training maps anew for every prediction; here they are drawn
once (``DatabasePredictor.build``), so a trial is deterministic and the search reads no files.
The paper's feature ("highest likelihood of feature resemblance", Sec. II.A) is not specified
further; the masked coarse MSE above is this implementation's choice.

The database is stored in float16 (error < 5e-4 in image units): 5,000 maps at 224 x 224 take
0.5 GB. It may have any resolution; queries of another size are matched on the coarse grid
(which does not depend on size), refined at the database's resolution and filled by
resampling the aligned reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from predictor.base import Prediction, check_batch
from predictor.baselines.inpaint import FREE_FILL
from predictor.fsim import as_tensor
from testbed.core.resources import weights_dir

PAPER_DATABASE_SIZE = 5000  # maps, as in the paper and its ref. [20]
DATABASE_FILE = "db_small.npz"  # in the weights folder (`default_database`)
FORMAT_VERSION = 1  # of the .npz written by DatabasePredictor.save
MIN_OVERLAP = 0.5  # a shift must keep this share of the unshifted observed weight


def default_database(root: str | Path | None = None) -> Path:
    """Return the DB database file of weights folder ``root`` (None: `weights_dir`)."""
    return weights_dir(root) / DATABASE_FILE


def dihedral(a: np.ndarray, d: int) -> np.ndarray:
    """Return the dihedral transform ``d`` (0-7) of ``a [..., H, W]``: optional flip, rotate.

    ``d >= 4`` mirrors left-right first; then ``d % 4`` quarter turns counter-clockwise.
    """
    if d >= 4:
        a = a[..., :, ::-1]
    return np.rot90(a, d % 4, axes=(-2, -1))


def _resize(img: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Return ``img [H, W]`` resampled to ``shape`` (area when shrinking, bilinear otherwise)."""
    if img.shape == shape:
        return img
    shrink = shape[0] <= img.shape[0] and shape[1] <= img.shape[1]
    interp = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
    return cv2.resize(np.ascontiguousarray(img), (shape[1], shape[0]), interpolation=interp)


def _coarse(images: np.ndarray, k: int, chunk: int = 512) -> tuple[np.ndarray, bool]:
    """Return images ``[N, H, W]`` area-averaged to ``[N, k, k]`` float32, and whether all
    values are finite and in [0, 1].

    Exact block means when ``k`` divides the size (adaptive pooling otherwise); converted in
    chunks (in torch: numpy's float16 arithmetic is slow) so a float16 database never exists
    as one float32 copy.
    """
    out, valid = [], True
    for i in range(0, len(images), chunk):
        x = as_tensor(images[i : i + chunk], images.dtype).float()
        lo, hi = torch.aminmax(x)  # NaN propagates, and fails both comparisons
        valid = valid and bool(lo >= 0) and bool(hi <= 1)
        out.append(F.adaptive_avg_pool2d(x[:, None], k)[:, 0])
    return torch.cat(out).numpy(), valid


def _masked_mean(
    observed: np.ndarray, mask: np.ndarray, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Return (mean observed value, observed fraction) per cell of ``shape``, both float32.

    ``observed``/``mask`` ``[B, H, W]`` give ``[B, *shape]``; a square ``shape`` smaller than
    the map uses the same pooling as the database's coarse features.
    """
    m = mask.astype(np.float32)
    s = np.where(mask, observed, 0.0).astype(np.float32)
    if shape[0] == shape[1] and shape[0] < min(observed.shape[-2:]):
        w, s = _coarse(m, shape[0])[0], _coarse(s, shape[0])[0]
    else:
        w = np.stack([_resize(x, shape) for x in m])
        s = np.stack([_resize(x, shape) for x in s])
    q = np.where(w > 1e-6, s / np.maximum(w, 1e-6), 0.0).astype(np.float32)
    return q, np.clip(w, 0.0, 1.0).astype(np.float32)


@dataclass(frozen=True)
class Match:
    """The aligned reference chosen for each query of a batch (all arrays ``[B]``)."""

    index: np.ndarray
    """Database index of the reference (int64), -1 where the query observed nothing."""
    transform: np.ndarray
    """Dihedral transform applied to it (0-7, see ``dihedral``)."""
    shift: np.ndarray
    """``[B, 2]`` shift (rows, cols) in coarse cells applied after the transform."""
    score: np.ndarray
    """Full-resolution masked MSE (image units squared) of the aligned reference."""


class DatabasePredictor:
    """DB: fill unobserved cells from the best-matching aligned database map (no confidence).

    maps: ground-truth map images ``[N, H, W]`` in [0, 1] (the training split; 5,000 as in the
    paper). grid: coarse matching grid in cells per side. max_shift: shift search in coarse
    cells. refine: candidates re-ranked at full resolution. sigma: seam blur in query cells.
    """

    name = "db"

    def __init__(
        self,
        maps: np.ndarray,
        grid: int = 16,
        max_shift: int = 2,
        refine: int = 16,
        sigma: float = 3.0,
    ) -> None:
        maps = np.asarray(maps)
        if maps.ndim != 3 or len(maps) == 0:
            raise ValueError(f"DatabasePredictor.maps must be [N, H, W], N >= 1; got {maps.shape}")
        for field, value, low in (("grid", grid, 2), ("max_shift", max_shift, 0)):
            if int(value) != value or value < low:
                raise ValueError(f"DatabasePredictor.{field} must be an integer >= {low}")
        if refine < 1:
            raise ValueError(f"DatabasePredictor.refine must be >= 1, got {refine}")
        if not sigma > 0:
            raise ValueError(f"DatabasePredictor.sigma must be > 0 cells, got {sigma}")
        if maps.dtype != np.float16:
            maps = as_tensor(maps, np.float32).half().numpy()
        self.maps = maps
        self.grid, self.max_shift = int(grid), int(max_shift)
        self.refine, self.sigma = int(refine), float(sigma)
        square = maps.shape[1] == maps.shape[2]
        # A quarter turn of a non-square map changes its shape: keep the 4 that do not.
        self.transforms = np.arange(8) if square else np.array([0, 2, 4, 6])
        coarse, valid = _coarse(self.maps, self.grid)
        if not valid:
            raise ValueError("DatabasePredictor.maps must be finite map images in [0, 1]")
        # Transforming the coarse map equals coarsening the transformed map when the grid
        # divides the map size, and is within interpolation error otherwise.
        r = np.concatenate([dihedral(coarse, int(d)) for d in self.transforms])
        r = torch.from_numpy(np.ascontiguousarray(r.reshape(len(r), -1)))
        self._basis = torch.cat([-2.0 * r, r**2], dim=1).T.contiguous()  # [2 K^2, T N]

    @property
    def shape(self) -> tuple[int, int]:
        """Return the database maps' ``(rows, cols)``."""
        return self.maps.shape[1], self.maps.shape[2]

    def __len__(self) -> int:
        return len(self.maps)

    @classmethod
    def build(
        cls,
        maps: np.ndarray,
        path: str | Path | None = None,
        size: int = PAPER_DATABASE_SIZE,
        rng: np.random.Generator | None = None,
        **options: float,
    ) -> DatabasePredictor:
        """Return a database of ``size`` maps drawn without replacement, saved to ``path``
        (None: `default_database`).

        All maps are kept when there are at most ``size``; drawing fewer needs ``rng``.
        """
        maps = np.asarray(maps)
        if len(maps) > size:
            if rng is None:
                raise ValueError(f"DatabasePredictor.build: pass rng to draw {size} of {len(maps)}")
            maps = maps[np.sort(rng.choice(len(maps), size, replace=False))]
        db = cls(maps, **options)  # type: ignore[arg-type]
        db.save(default_database() if path is None else path)
        return db

    def save(self, path: str | Path) -> Path:
        """Write the database and its options to ``path`` (.npz); return the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(
            tmp,
            maps=self.maps,
            grid=self.grid,
            max_shift=self.max_shift,
            refine=self.refine,
            sigma=self.sigma,
            format_version=FORMAT_VERSION,
        )
        tmp.replace(path)  # atomic: a reader never sees half a database
        return path

    @classmethod
    def load(cls, path: str | Path) -> DatabasePredictor:
        """Return the database saved at ``path``; raise naming the file if it is not one."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(
                f"DB map database {path} does not exist; build it from training-split map "
                "images with predictor.baselines.DatabasePredictor.build(maps, path)"
            )
        with np.load(path) as f:
            missing = {"maps", "grid", "max_shift", "refine", "sigma", "format_version"} - set(f)
            if missing:
                raise ValueError(f"{path} is not a DB database (missing {sorted(missing)})")
            if int(f["format_version"]) != FORMAT_VERSION:
                raise ValueError(
                    f"{path} has DB format {int(f['format_version'])}, expected "
                    f"{FORMAT_VERSION}; rebuild it with DatabasePredictor.build"
                )
            return cls(
                f["maps"],
                grid=int(f["grid"]),
                max_shift=int(f["max_shift"]),
                refine=int(f["refine"]),
                sigma=float(f["sigma"]),
            )

    def _shifts(self) -> np.ndarray:
        """Return the coarse shifts ``[S, 2]`` (rows, cols), the zero shift first."""
        r = range(-self.max_shift, self.max_shift + 1)
        shifts = sorted(((dy, dx) for dy in r for dx in r), key=lambda s: abs(s[0]) + abs(s[1]))
        return np.array(shifts, dtype=np.int64)

    def _aligned(self, index: int, d: int, shift: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """Return the transformed, shifted reference and where it has data, at database size.

        Cells shifted in from outside the reference repeat its edge and are marked invalid.
        """
        ref = dihedral(self.maps[index].astype(np.float32), d)
        rows, cols = ref.shape
        py = round(shift[0] * rows / self.grid)
        px = round(shift[1] * cols / self.grid)
        yy, xx = np.arange(rows) - py, np.arange(cols) - px
        valid = ((yy >= 0) & (yy < rows))[:, None] & ((xx >= 0) & (xx < cols))[None, :]
        ref = ref[np.clip(yy, 0, rows - 1)][:, np.clip(xx, 0, cols - 1)]
        return ref, valid

    def _candidates(self, observed: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the ``refine`` best coarse candidates ``[B, refine]`` and observed weight [B].

        A candidate is a flat index ``(shift * T + transform) * N + reference``.
        """
        b = len(observed)
        k, s = self.grid, self.max_shift
        q = np.zeros((b, k + 2 * s, k + 2 * s), np.float32)
        w = np.zeros_like(q)
        q[:, s : s + k, s : s + k], w[:, s : s + k, s : s + k] = _masked_mean(
            observed, mask, (k, k)
        )
        # Comparing q(u + shift) with r(u) is comparing q with r moved by +shift.
        win = [(s + dy, s + dx) for dy, dx in self._shifts()]
        qs = np.stack([q[:, y : y + k, x : x + k] for y, x in win], 1).reshape(b, len(win), -1)
        ws = np.stack([w[:, y : y + k, x : x + k] for y, x in win], 1).reshape(b, len(win), -1)
        wsum = torch.from_numpy(ws.sum(-1))  # [B, S]
        lhs = torch.from_numpy(np.concatenate([ws * qs, ws], -1))
        const = torch.from_numpy((ws * qs**2).sum(-1))
        score = (lhs @ self._basis).add_(const[..., None]).div_(wsum.clamp(min=1e-9)[..., None])
        score.masked_fill_((wsum < MIN_OVERLAP * wsum[:, :1])[..., None], torch.inf)
        top = min(self.refine, score.shape[1] * score.shape[2])
        cand = torch.topk(score.view(b, -1), top, dim=1, largest=False, sorted=True).indices
        return cand.numpy(), wsum[:, 0].numpy()

    def match(self, observed: np.ndarray, mask: np.ndarray) -> Match:
        """Return the best aligned reference for each query ``[B, H, W]`` (see ``Match``)."""
        observed, mask, _ = check_batch(observed, mask, np.zeros(np.shape(observed), np.float32))
        b, n, t = len(observed), len(self.maps), len(self.transforms)
        shifts = self._shifts()
        cand, weight = self._candidates(observed, mask)
        index = np.full(b, -1, np.int64)
        transform = np.zeros(b, np.int64)
        shift = np.zeros((b, 2), np.int64)
        score = np.full(b, np.nan)
        for i in range(b):
            if weight[i] <= 0:
                continue  # nothing observed, nothing to match: predict falls back to free
            qo, qw = (a[0] for a in _masked_mean(observed[i : i + 1], mask[i : i + 1], self.shape))
            for c in cand[i]:
                si, rest = divmod(int(c), t * n)
                ti, m = divmod(rest, n)
                d = int(self.transforms[ti])
                ref, valid = self._aligned(m, d, tuple(shifts[si]))
                wv = qw * valid
                mse = float((wv * (qo - ref) ** 2).sum() / max(wv.sum(), 1e-9))
                if not mse >= score[i]:  # also true while score[i] is still nan
                    index[i], transform[i], shift[i], score[i] = m, d, shifts[si], mse
        return Match(index, transform, shift, score)

    def predict(
        self, observed: np.ndarray, mask: np.ndarray, trajectories: np.ndarray
    ) -> Prediction:
        """Return the DB predictions ``[B, H, W]`` in [0, 1], observed cells unchanged."""
        observed, mask, _ = check_batch(observed, mask, trajectories)
        chosen = self.match(observed, mask)
        out = observed.copy()
        for i in range(len(out)):
            if chosen.index[i] < 0:
                out[i][~mask[i]] = FREE_FILL
                continue
            ref, _ = self._aligned(
                int(chosen.index[i]), int(chosen.transform[i]), tuple(chosen.shift[i])
            )
            ref = _resize(ref, observed.shape[1:])
            out[i] = blend(observed[i], mask[i], ref, self.sigma)
        return Prediction(image=out, confidence=None)


def blend(observed: np.ndarray, mask: np.ndarray, ref: np.ndarray, sigma: float) -> np.ndarray:
    """Return ``ref`` merged into the observed map ``[H, W]`` in [0, 1], observed cells kept.

    Unobserved cells get ``ref + G_sigma * (mask (observed - ref))``: the reference corrected
    by the Gaussian-blurred disagreement along the seam (``sigma`` in cells).
    """
    residual = np.where(mask, observed - ref, 0.0).astype(np.float32)
    seam = cv2.GaussianBlur(residual, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    fill = np.clip(ref + seam, 0.0, 1.0)
    return np.where(mask, observed, fill).astype(np.float32)
