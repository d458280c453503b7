"""FSIM, the feature similarity index of Zhang et al. 2011 (grayscale), batched in torch.

FSIM (IEEE TIP 20(8), 2011) compares two images through phase congruency PC (Kovesi's
log-Gabor measure, ``phasecong2``: 4 scales, 4 orientations, minimum wavelength 6, scale
factor 2, sigma_f 0.55, angular ratio 1.2, noise k = 2) and Scharr gradient magnitude G:

    S_PC = (2 PC_x PC_y + T1) / (PC_x^2 + PC_y^2 + T1)        T1 = 0.85
    S_G  = (2 G_x G_y + T2) / (G_x^2 + G_y^2 + T2)            T2 = 160 (values on 0-255)
    FSIM = sum(S_PC S_G PC_m) / sum(PC_m),   PC_m = max(PC_x, PC_y)

This follows the authors' MATLAB code (FeatureSIM.m) as ``piq.fsim`` (0.8.0) does, which the
tests check it against to ~1e-6: images are rescaled to 0-255 and, from a shorter side of
384 px, averaged over non-overlapping ``round(min(H, W) / 256)``-pixel blocks first (Python's
round, as piq; MATLAB's differs only where min(H, W) / 256 is exactly 2.5, 4.5, ...).
The region variant restricts the PC_m-weighted mean to a mask; PC and G still see the whole
image, so a region's score includes the context its edges need.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import torch
import torch.nn.functional as F

SCALES = 4  # log-Gabor wavelet scales
ORIENTATIONS = 4  # filter orientations
MIN_WAVELENGTH = 6  # px, wavelength of the smallest-scale filter
MULT = 2.0  # scale factor between successive filters
SIGMA_F = 0.55  # radial bandwidth: sigma of the log-Gabor over its centre frequency
D_THETA_ON_SIGMA = 1.2  # orientation spacing over the angular Gaussian's sigma
NOISE_K = 2.0  # noise threshold in standard deviations of the noise energy
T1 = 0.85  # S_PC stability constant
T2 = 160.0  # S_G stability constant, for images on the 0-255 scale
_CHUNK_PIXELS = 16384  # pixels per FSIM pass on CPU (a 4 x 64 x 64 batch)
_PC2_NOISE_RESCALE = 1.7  # Kovesi: the PC_1 noise estimate overshoots PC_2 by about 1.7

# Scharr derivative kernel of FeatureSIM.m (the /16 keeps T2 meaningful on 0-255 values).
_SCHARR = torch.tensor([[3.0, 0.0, -3.0], [10.0, 0.0, -10.0], [3.0, 0.0, -3.0]]) / 16.0


def _freq_range(n: int) -> np.ndarray:
    """Return the normalised frequency coordinates of one axis, as MATLAB's phasecong2."""
    if n % 2:
        return np.arange(-(n - 1) / 2, (n - 1) / 2 + 1) / (n - 1)
    return np.arange(-n / 2, n / 2) / n


@functools.lru_cache(maxsize=16)
def _filter_bank(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (filters [O*S, H, W], EM_n [O], noise-energy factor [O]), all float64.

    EM_n is the summed squared smallest-scale filter (noise-power normaliser); the factor is
    ``2 sum(An^2) + 4 sum_{s<t}(Ai Aj)`` of the spatial filters, which together with the
    per-image noise power gives the expected noise energy squared. All three depend on the
    image size only, so they are cached. Built in numpy: these are many small one-off array
    operations, which torch's thread pool only slows down on a busy machine.
    """
    y, x = np.meshgrid(_freq_range(rows), _freq_range(cols), indexing="ij")
    radius = np.sqrt(x**2 + y**2)
    theta = np.arctan2(-y, x)
    # Butterworth low-pass (cutoff 0.45, order 15) keeps the FFT corners out of the filters.
    lowpass = np.fft.ifftshift(1.0 / (1.0 + (radius / 0.45) ** 30))
    radius = np.fft.ifftshift(radius)
    theta = np.fft.ifftshift(theta)
    radius[0, 0] = 1.0  # avoid log(0) at DC; the filters are zeroed there below
    sin_t, cos_t = np.sin(theta), np.cos(theta)
    theta_sigma = math.pi / ORIENTATIONS / D_THETA_ON_SIGMA
    log_gabor = []
    for s in range(SCALES):
        f0 = 1.0 / (MIN_WAVELENGTH * MULT**s)
        g = np.exp(-(np.log(radius / f0) ** 2) / (2 * math.log(SIGMA_F) ** 2)) * lowpass
        g[0, 0] = 0.0
        log_gabor.append(g)
    filters = []
    for o in range(ORIENTATIONS):
        angle = o * math.pi / ORIENTATIONS
        # Angular distance via atan2 of sine and cosine differences avoids wrap-around.
        ds = sin_t * math.cos(angle) - cos_t * math.sin(angle)
        dc = cos_t * math.cos(angle) + sin_t * math.sin(angle)
        spread = np.exp(-(np.arctan2(ds, dc) ** 2) / (2 * theta_sigma**2))
        filters.extend(g * spread for g in log_gabor)
    bank = np.stack(filters)  # [O*S, H, W], orientation-major
    by_orient = bank.reshape(ORIENTATIONS, SCALES, rows, cols)
    em_n = (by_orient[:, 0] ** 2).sum(axis=(-2, -1))
    spatial = np.fft.ifft2(by_orient).real * math.sqrt(rows * cols)
    sum_an2 = (spatial**2).sum(axis=(1, 2, 3))
    total = spatial.sum(axis=1)
    # sum over pairs s < t of Ai * Aj = ((sum A)^2 - sum A^2) / 2
    sum_ai_aj = ((total**2).sum(axis=(-2, -1)) - sum_an2) / 2
    return bank, em_n, 2 * sum_an2 + 4 * sum_ai_aj


@functools.lru_cache(maxsize=16)
def _bank(
    rows: int, cols: int, dtype: torch.dtype, device: torch.device
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Return ``_filter_bank(rows, cols)`` as tensors (cached per dtype and device)."""
    return tuple(torch.from_numpy(a).to(device, dtype) for a in _filter_bank(rows, cols))


def phase_congruency(images: torch.Tensor) -> torch.Tensor:
    """Return Kovesi's phase congruency PC_2 in [0, 1] ``[B, H, W]`` of images ``[B, H, W]``.

    Images are on the 0-255 scale (PC is scale-invariant except for the tiny epsilon).
    """
    b, rows, cols = images.shape
    dtype = images.dtype
    eps = torch.finfo(dtype).eps
    bank, em_n, noise_factor = _bank(rows, cols, dtype, images.device)
    eo = torch.fft.ifft2(torch.fft.fft2(images)[:, None] * bank[None])
    eo = eo.view(b, ORIENTATIONS, SCALES, rows, cols)
    even, odd = eo.real, eo.imag
    an = eo.abs()
    sum_e = even.sum(dim=2, keepdim=True)
    sum_o = odd.sum(dim=2, keepdim=True)
    x_energy = torch.sqrt(sum_e**2 + sum_o**2) + eps
    mean_e, mean_o = sum_e / x_energy, sum_o / x_energy
    # Energy = sum_s An (cos(dphi) - |sin(dphi)|) against the weighted mean phase.
    energy = (even * mean_e + odd * mean_o - torch.abs(even * mean_o - odd * mean_e)).sum(2)
    # Noise from the smallest scale: |EO|^2 is chi-squared (2 dof) under Gaussian noise,
    # so its median / ln 2 estimates the mean. torch.median is the lower median (as piq;
    # MATLAB averages the two middle values, a difference far below 1e-6 in FSIM).
    median_e2n = torch.median((an[:, :, 0] ** 2).reshape(b, ORIENTATIONS, -1), dim=-1).values
    noise_power = median_e2n / math.log(2.0) / em_n
    tau = torch.sqrt(noise_power * noise_factor / 2)  # Rayleigh parameter of noise energy
    threshold = tau * math.sqrt(math.pi / 2) + NOISE_K * tau * math.sqrt(2 - math.pi / 2)
    threshold = threshold / _PC2_NOISE_RESCALE
    energy = torch.clamp(energy - threshold[..., None, None], min=0.0)
    return (energy.sum(1) + eps) / (an.sum(dim=(1, 2)) + eps)


def gradient_magnitude(images: torch.Tensor) -> torch.Tensor:
    """Return the Scharr gradient magnitude ``[B, H, W]`` (image units per pixel).

    Zero padding at the border, as MATLAB's ``conv2(..., 'same')`` in FeatureSIM.m.
    """
    k = _SCHARR.to(images.device, images.dtype)
    kernels = torch.stack([k, k.T])[:, None]
    grads = F.conv2d(images[:, None], kernels, padding=1)
    return torch.sqrt((grads**2).sum(dim=1))


def _downsample_factor(rows: int, cols: int) -> int:
    """Return the block size FSIM averages over before comparing (1 up to ~384 px)."""
    return max(1, round(min(rows, cols) / 256))


def fsim_maps(
    x: torch.Tensor, y: torch.Tensor, data_range: float = 1.0
) -> tuple[torch.Tensor, torch.Tensor]:
    """Return the local similarity S_PC * S_G and the weight PC_m, both ``[B, h, w]``.

    ``h, w`` are the image size after FSIM's block averaging (the input size up to ~384 px).
    """
    if x.shape != y.shape or x.ndim != 3:
        raise ValueError(f"fsim: expected two [B, H, W] images, got {x.shape} and {y.shape}")
    if not x.is_floating_point():
        x = x.float()
    b = x.shape[0]
    both = torch.cat([x, y.to(x.dtype)]) * (255.0 / data_range)
    f = _downsample_factor(*x.shape[-2:])
    if f > 1:
        both = F.avg_pool2d(both[:, None], f)[:, 0]
    pc = phase_congruency(both)
    g = gradient_magnitude(both)
    pc_x, pc_y = pc[:b], pc[b:]
    g_x, g_y = g[:b], g[b:]
    s_pc = (2 * pc_x * pc_y + T1) / (pc_x**2 + pc_y**2 + T1)
    s_g = (2 * g_x * g_y + T2) / (g_x**2 + g_y**2 + T2)
    return s_pc * s_g, torch.maximum(pc_x, pc_y)


def pool_region(region: torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
    """Return a region mask ``[B, H, W]`` as weights in [0, 1] on the FSIM grid ``[B, h, w]``.

    Each FSIM pixel weighs the share of its block inside the region.
    """
    w = torch.broadcast_to(region.to(torch.float32), shape)
    f = _downsample_factor(*shape[-2:])
    return F.avg_pool2d(w[:, None], f)[:, 0] if f > 1 else w


def weighted_score(
    similarity: torch.Tensor, pc_m: torch.Tensor, weight: torch.Tensor | None = None
) -> torch.Tensor:
    """Return ``sum(S_L PC_m w) / sum(PC_m w)`` per sample ``[B]``, nan where the sum is 0."""
    if weight is not None:
        pc_m = pc_m * weight.to(pc_m.dtype)
    den = pc_m.sum(dim=(-2, -1))
    num = (similarity * pc_m).sum(dim=(-2, -1))
    tiny = torch.finfo(den.dtype).tiny
    return torch.where(den > 0, num / torch.clamp(den, min=tiny), torch.nan)


def fsim_torch(
    x: torch.Tensor,
    y: torch.Tensor,
    region: torch.Tensor | None = None,
    data_range: float = 1.0,
) -> torch.Tensor:
    """Return FSIM per sample ``[B]`` (1 = identical) of images ``[B, H, W]``.

    ``region`` (bool or weights ``[B, H, W]`` / ``[H, W]``) restricts the PC_m-weighted mean;
    a sample whose region is empty (or has zero PC_m everywhere in it) gives nan.
    """
    similarity, pc_m = fsim_maps(x, y, data_range)
    weight = None if region is None else pool_region(region, x.shape)
    return weighted_score(similarity, pc_m, weight)


def as_tensor(a: np.ndarray, dtype: type) -> torch.Tensor:
    """Return ``a`` as a CPU tensor of numpy ``dtype``, sharing memory when torch can.

    A copy is made for arrays torch cannot wrap: read-only (broadcast views), not
    C-contiguous, or with a negative stride (which numpy may still call contiguous).
    """
    a = np.asarray(a, dtype)
    if not (a.flags.c_contiguous and a.flags.writeable) or min(a.strides, default=0) < 0:
        a = a.copy(order="C")
    return torch.from_numpy(a)


def fsim(
    pred: np.ndarray,
    truth: np.ndarray,
    region: np.ndarray | None = None,
    data_range: float = 1.0,
) -> np.ndarray:
    """Return FSIM per sample ``[B]`` (float64, 1 = identical) of map images ``[B, H, W]``.

    numpy front end of ``fsim_torch``; 2-D inputs are a batch of one, a ``[H, W]`` truth or
    region is shared by the batch.
    """
    return fsim_regions(pred, truth, [region], data_range)[0]


def fsim_regions(
    pred: np.ndarray,
    truth: np.ndarray,
    regions: list[np.ndarray | None],
    data_range: float = 1.0,
) -> list[np.ndarray]:
    """Return FSIM per sample ``[B]`` (float64) for each region (None = whole image).

    One phase-congruency pass serves every region. Computed in float32 without autograd
    (float64 agrees to ~1e-6), a few samples at a time.
    """
    p = as_tensor(pred, np.float32)
    if p.ndim == 2:
        p = p[None]
    t = torch.broadcast_to(as_tensor(truth, np.float32), p.shape).contiguous()
    # The 16 filter responses of a batch outgrow the CPU caches quickly: measured on 2 cores,
    # 224 px images run ~1.7x faster one at a time than six together.
    chunk = max(1, _CHUNK_PIXELS // (p.shape[-1] * p.shape[-2]))
    with torch.no_grad():
        parts = [
            fsim_maps(p[i : i + chunk], t[i : i + chunk], data_range)
            for i in range(0, len(p), chunk)
        ]
        similarity = torch.cat([a for a, _ in parts])
        pc_m = torch.cat([b for _, b in parts])
        out = []
        for region in regions:
            weight = None
            if region is not None:
                weight = pool_region(as_tensor(region, np.bool_), p.shape)
            out.append(weighted_score(similarity, pc_m, weight).double().numpy())
    return out
