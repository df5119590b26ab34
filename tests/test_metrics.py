"""Scoring on images with known answers: mask, RMSE, MAE, SSIM (against a brute-force window)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vaopp_addon.core import metrics
from vaopp_addon.core.metrics import MetricsError


def test_valid_mask_rejects_background_nan_and_short_normals():
    depth = np.array([[1.0, 1e10, np.nan, 0.0], [-1.0, 5.0, 2.0, np.inf]], np.float32)
    m = metrics.valid_mask(depth)
    assert m.tolist() == [[True, False, False, False], [False, True, True, False]]
    normal = np.zeros((2, 4, 3), np.float32)
    normal[..., 2] = 1.0
    normal[1, 1] = (0.0, 0.0, 0.99)  # an edge pixel: averaged normal shorter than unit
    normal[1, 2] = (np.nan, 0.0, 1.0)
    m = metrics.valid_mask(depth, normal)
    assert m.tolist() == [[True, False, False, False], [False, False, False, False]]


def test_valid_mask_shape_errors():
    with pytest.raises(MetricsError, match="depth must be H x W"):
        metrics.valid_mask(np.zeros((2, 2, 1)))
    with pytest.raises(MetricsError, match="normal must be"):
        metrics.valid_mask(np.ones((2, 2)), np.ones((2, 3, 3)))


def test_rmse_mae_known_values_and_mask():
    a = np.zeros((2, 2), np.float32)
    b = np.array([[0.3, 0.4], [0.0, 9.0]], np.float32)
    mask = np.array([[True, True], [True, False]])  # the 9 is background: must not count
    assert metrics.rmse(a, b, mask) == pytest.approx(math.sqrt((0.09 + 0.16) / 3), rel=1e-6)
    assert metrics.mae(a, b, mask) == pytest.approx(0.7 / 3, rel=1e-6)
    assert metrics.rmse(a, a + 0.5) == pytest.approx(0.5)
    assert metrics.mae(a, a - 0.25) == pytest.approx(0.25)


def test_errors_are_one_line_value_errors():
    with pytest.raises(MetricsError, match="same shape"):
        metrics.rmse(np.zeros((2, 2)), np.zeros((2, 3)))
    with pytest.raises(MetricsError, match="no valid pixels"):
        metrics.mae(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2), bool))
    with pytest.raises(MetricsError, match="mask shape"):
        metrics.rmse(np.zeros((2, 2)), np.zeros((2, 2)), np.ones((3, 2), bool))
    assert issubclass(MetricsError, ValueError)


def test_ssim_identical_is_one_and_constants_follow_the_luminance_term():
    rng = np.random.default_rng(0)
    a = rng.random((20, 24), dtype=np.float32)
    assert metrics.ssim(a, a) == pytest.approx(1.0, abs=1e-5)
    # Two flat images: variances are 0, so SSIM = (2 mu_a mu_b + C1) / (mu_a^2 + mu_b^2 + C1).
    c1 = 0.01 ** 2
    x, y = 0.8, 0.5
    expect = (2 * x * y + c1) / (x * x + y * y + c1)
    got = metrics.ssim(np.full((16, 16), x, np.float32), np.full((16, 16), y, np.float32))
    assert got == pytest.approx(expect, rel=1e-5)


def _brute_ssim(a, b, mask, r, c, sigma=1.5):
    """SSIM at one pixel straight from the definition (float64, explicit 2-D window)."""
    rad = int(math.ceil(3.5 * sigma))
    num = den = 0.0
    ws, sa, sb = [], [], []
    for dr in range(-rad, rad + 1):
        for dc in range(-rad, rad + 1):
            rr, cc = r + dr, c + dc
            if 0 <= rr < a.shape[0] and 0 <= cc < a.shape[1] and mask[rr, cc]:
                ws.append(math.exp(-0.5 * (dr * dr + dc * dc) / sigma ** 2))
                sa.append(float(a[rr, cc]))
                sb.append(float(b[rr, cc]))
    w = np.array(ws) / sum(ws)
    xa, xb = np.array(sa), np.array(sb)
    ma, mb = w @ xa, w @ xb
    va, vb = w @ (xa - ma) ** 2, w @ (xb - mb) ** 2
    cov = w @ ((xa - ma) * (xb - mb))
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    num = (2 * ma * mb + c1) * (2 * cov + c2)
    den = (ma * ma + mb * mb + c1) * (va + vb + c2)
    return num / den


def test_ssim_map_matches_brute_force_window_including_mask_edges():
    rng = np.random.default_rng(1)
    a = (0.6 + 0.4 * rng.random((18, 21))).astype(np.float32)
    b = np.clip(a + 0.1 * rng.standard_normal(a.shape), 0, 1).astype(np.float32)
    mask = np.ones(a.shape, bool)
    mask[:, 14:] = False  # a background region on the right
    mask[3, 4] = False
    smap, usable = metrics.ssim_map(a, b, mask)
    for r, c in ((9, 7), (0, 0), (5, 13), (17, 2), (2, 4)):
        assert usable[r, c]
        assert smap[r, c] == pytest.approx(_brute_ssim(a, b, mask, r, c), abs=2e-4)
    assert not usable[:, 14:].any()
    # Background pixels never influence the score, whatever they hold.
    b2 = b.copy()
    b2[:, 14:] = 0.0
    assert metrics.ssim(a, b2, mask) == pytest.approx(metrics.ssim(a, b, mask), abs=1e-6)


def test_ssim_ranks_noise_and_inversion():
    rng = np.random.default_rng(2)
    yy, xx = np.mgrid[0:32, 0:32]
    a = (0.5 + 0.4 * np.sin(xx / 3.0) * np.cos(yy / 4.0)).astype(np.float32)
    small = a + 0.02 * rng.standard_normal(a.shape).astype(np.float32)
    big = a + 0.2 * rng.standard_normal(a.shape).astype(np.float32)
    s_small, s_big, s_inv = (metrics.ssim(a, x) for x in (small, big, 1.0 - a))
    assert 1.0 > s_small > s_big > s_inv
    assert s_inv < 0.0


def test_score_reports_all_and_counts_valid_pixels():
    a = np.full((12, 12), 0.5, np.float32)
    mask = np.ones((12, 12), bool)
    mask[0] = False
    out = metrics.score(a, a + 0.1, mask)
    assert out["valid_pixels"] == 132
    assert out["rmse"] == pytest.approx(0.1, rel=1e-5)
    assert out["mae"] == pytest.approx(0.1, rel=1e-5)
    assert 0 < out["ssim"] < 1


@settings(max_examples=30, deadline=None)
@given(arrays(np.float32, (9, 11), elements=st.floats(0, 1, width=32)),
       arrays(np.float32, (9, 11), elements=st.floats(0, 1, width=32)))
def test_properties_rmse_ge_mae_and_ssim_symmetric(a, b):
    assert metrics.rmse(a, b) >= metrics.mae(a, b) - 1e-7
    assert metrics.ssim(a, b) == pytest.approx(metrics.ssim(b, a), abs=1e-5)
    assert metrics.ssim(a, b) <= 1.0 + 1e-5
