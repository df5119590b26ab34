"""Scoring AO images against a ground truth: valid-pixel mask, RMSE, MAE and masked SSIM.

Pure numpy (float32 images). Only valid pixels are scored: finite depth in (0, 1e9) (Blender's
background is 1e10) and, where a Normal pass is given, |normal| > 0.999 -- Cycles averages normals
over a pixel's samples, so edge pixels are shorter than unit length and their AO mixes two
surfaces (blender-notes.md). Reductions accumulate in float64 so that a million-pixel mean does not
lose digits; the images themselves stay float32.
"""

from __future__ import annotations

import math

import numpy as np

BACKGROUND_DEPTH = 1e9
NORMAL_MIN_LENGTH = 0.999


class MetricsError(ValueError):
    """Images of different shapes, or nothing valid to score (one-line message)."""


def valid_mask(depth: np.ndarray, normal: np.ndarray | None = None) -> np.ndarray:
    """H x W bool: pixels with a real surface (and, given ``normal`` H x W x 3, a unit normal)."""
    d = np.asarray(depth)
    if d.ndim != 2:
        raise MetricsError(f"depth must be H x W, got shape {d.shape}")
    with np.errstate(invalid="ignore"):
        m = np.isfinite(d) & (d > 0) & (d < BACKGROUND_DEPTH)
    if normal is not None:
        n = np.asarray(normal, dtype=np.float32)
        if n.shape[:2] != d.shape or n.ndim != 3 or n.shape[2] < 3:
            raise MetricsError(f"normal must be H x W x 3 matching depth {d.shape}, "
                               f"got shape {n.shape}")
        length = np.sqrt(np.sum(n[..., :3] * n[..., :3], axis=-1))
        with np.errstate(invalid="ignore"):
            m &= np.isfinite(length) & (length > NORMAL_MIN_LENGTH)
    return m


def _pair(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None):
    a = np.asarray(a, dtype=np.float32)
    b = np.asarray(b, dtype=np.float32)
    if a.shape != b.shape or a.ndim != 2:
        raise MetricsError(f"images must be H x W of the same shape, got {a.shape} and {b.shape}")
    if mask is None:
        mask = np.ones(a.shape, bool)
    else:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != a.shape:
            raise MetricsError(f"mask shape {mask.shape} does not match image shape {a.shape}")
    mask = mask & np.isfinite(a) & np.isfinite(b)
    if not mask.any():
        raise MetricsError("no valid pixels to score")
    return a, b, mask


def rmse(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Root mean squared difference over the masked pixels."""
    a, b, mask = _pair(a, b, mask)
    d = (a - b)[mask]
    return math.sqrt(float(np.sum(d.astype(np.float64) ** 2) / d.size))


def mae(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Mean absolute difference over the masked pixels."""
    a, b, mask = _pair(a, b, mask)
    d = np.abs(a - b)[mask]
    return float(np.sum(d, dtype=np.float64) / d.size)


def gaussian_kernel(sigma: float = 1.5, radius: int | None = None) -> np.ndarray:
    """Normalised 1-D Gaussian taps; radius defaults to ceil(3.5 sigma) (11 taps at 1.5, as in
    Wang et al. 2004)."""
    if not sigma > 0:
        raise MetricsError(f"SSIM sigma must be positive, got {sigma!r}")
    r = int(math.ceil(3.5 * sigma)) if radius is None else int(radius)
    x = np.arange(-r, r + 1, dtype=np.float32)
    k = np.exp(-0.5 * (x / np.float32(sigma)) ** 2).astype(np.float32)
    return k / k.sum(dtype=np.float32)


def _blur(img: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Separable convolution with zero padding (float32)."""
    r = k.size // 2
    h, w = img.shape
    p = np.pad(img, r)
    tmp = np.zeros((h + 2 * r, w), np.float32)
    for i, t in enumerate(k):
        tmp += t * p[:, i:i + w]
    out = np.zeros((h, w), np.float32)
    for i, t in enumerate(k):
        out += t * tmp[i:i + h, :]
    return out


def ssim_map(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None, sigma: float = 1.5,
             data_range: float = 1.0, k1: float = 0.01, k2: float = 0.03):
    """Per-pixel SSIM (Gaussian window) using only masked pixels in each window.

    Local means and (co)variances are normalised convolutions: sums over the window weighted by
    the mask, divided by the window's masked weight, so background pixels never leak in and image
    borders need no padding rule. Returns (ssim H x W float32, usable H x W bool); a pixel is
    usable where it is masked and its window holds at least 10% of a full window's weight.
    """
    a, b, mask = _pair(a, b, mask)
    m = mask.astype(np.float32)
    a = np.where(mask, a, 0).astype(np.float32)
    b = np.where(mask, b, 0).astype(np.float32)
    k = gaussian_kernel(sigma)
    wsum = _blur(m, k)
    usable = mask & (wsum > 0.1)
    inv = np.where(usable, 1.0 / np.maximum(wsum, 1e-12), 0).astype(np.float32)
    mu_a = _blur(a, k) * inv
    mu_b = _blur(b, k) * inv
    # Moments about the global mean: E[x^2] - mu^2 in float32 cancels badly when x ~ 1 (open
    # AO); shifting by a constant leaves (co)variances unchanged and keeps magnitudes small.
    sa = np.float32(np.mean(a[mask], dtype=np.float64))
    sb = np.float32(np.mean(b[mask], dtype=np.float64))
    ac = np.where(mask, a - sa, 0).astype(np.float32)
    bc = np.where(mask, b - sb, 0).astype(np.float32)
    mac = mu_a - sa
    mbc = mu_b - sb
    var_a = np.maximum(_blur(ac * ac, k) * inv - mac * mac, 0)
    var_b = np.maximum(_blur(bc * bc, k) * inv - mbc * mbc, 0)
    cov = _blur(ac * bc, k) * inv - mac * mbc
    c1 = np.float32((k1 * data_range) ** 2)
    c2 = np.float32((k2 * data_range) ** 2)
    s = ((2 * mu_a * mu_b + c1) * (2 * cov + c2)
         / ((mu_a * mu_a + mu_b * mu_b + c1) * (var_a + var_b + c2)))
    return np.where(usable, s, 1).astype(np.float32), usable


def ssim(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None, sigma: float = 1.5,
         data_range: float = 1.0) -> float:
    """Mean SSIM over usable masked pixels (1 = identical)."""
    s, usable = ssim_map(a, b, mask, sigma=sigma, data_range=data_range)
    if not usable.any():
        raise MetricsError("no pixel has enough valid neighbours for SSIM")
    return float(np.sum(s[usable], dtype=np.float64) / usable.sum())


def score(ao: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None) -> dict:
    """RMSE, MAE and SSIM of ``ao`` against ``reference`` on the masked pixels."""
    a, b, mask = _pair(ao, reference, mask)
    return {"rmse": rmse(a, b, mask), "mae": mae(a, b, mask), "ssim": ssim(a, b, mask),
            "valid_pixels": int(mask.sum())}
