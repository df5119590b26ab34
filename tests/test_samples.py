"""Sample sets: rotation-aware Poisson property, ordering, determinism and the public API.

Distances here are computed by the tests' own code (complex-number rotations), not by the
generator's helpers, except where a test is about the generator itself.
"""

import importlib.util
import itertools
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vaopp_addon.core import sample_data, samples, settings

ROOT = Path(__file__).resolve().parent.parent
COUNTS = settings.SAMPLE_COUNTS


def _load_gen():
    spec = importlib.util.spec_from_file_location("gen_samples", ROOT / "tools" / "gen_samples.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


gen = _load_gen()
ANGLES = np.exp(1j * np.radians(np.arange(9) * 40.0))


def _pts(n):
    return np.asarray(samples.sample_set(n), dtype=np.float64)


def _union(p):
    z = p[:, 0] + 1j * p[:, 1]
    return (ANGLES[:, None] * z[None, :]).ravel()


def _min_dist(z):
    d = np.abs(z[:, None] - z[None, :])
    np.fill_diagonal(d, np.inf)
    return float(d.min())


def _rot_matrix(p):
    """M[i, j] = min over the 9 rotations of |s_i - R s_j|, self-pairs via the own orbit."""
    z = p[:, 0] + 1j * p[:, 1]
    d = np.abs(z[:, None, None] - ANGLES[None, :, None] * z[None, None, :])  # (i, r, j)
    idx = np.arange(len(z))
    d[idx, 0, idx] = np.inf
    return d.min(axis=1)


def _prefix_d(m, order):
    return np.array([m[np.ix_(order[:k], order[:k])].min() for k in range(1, len(order) + 1)])


# --- API: shapes, dtypes, errors -------------------------------------------------------------


def test_counts_match_schema():
    assert gen.SAMPLE_COUNTS == settings.SAMPLE_COUNTS
    assert tuple(sample_data.SAMPLES) == COUNTS


@pytest.mark.parametrize("n", COUNTS)
def test_shapes_dtypes_read_only_cached(n):
    s = samples.sample_set(n)
    r = samples.rotated_sets(n)
    assert s.shape == (n, 2) and s.dtype == np.float32
    assert r.shape == (9, n, 2) and r.dtype == np.float32
    assert samples.sample_set(n) is s and samples.rotated_sets(n) is r
    with pytest.raises(ValueError):
        s[0, 0] = 0.5
    with pytest.raises(ValueError):
        r[0, 0, 0] = 0.5
    np.testing.assert_array_equal(s, np.array(sample_data.SAMPLES[n], dtype=np.float32))


@pytest.mark.parametrize("bad", [0, 3, 12, 128, -4, 2.5, "16", True, None])
def test_bad_count_names_allowed_values(bad):
    for f in (samples.sample_set, samples.rotated_sets):
        with pytest.raises(ValueError, match="2, 4, 8, 16, 32, 64"):
            f(bad)


def test_numpy_integer_count_accepted():
    assert samples.sample_set(np.int64(16)).shape == (16, 2)


@pytest.mark.parametrize("n", COUNTS)
def test_rotated_sets_are_ccw_rotations_in_shipped_order(n):
    assert sorted(samples.ROTATION_ORDER_DEG) == list(range(0, 360, 40))
    assert samples.ROTATION_ORDER_DEG == (0, 160, 280, 80, 240, 40, 200, 320, 120)
    z = _pts(n)[:, 0] + 1j * _pts(n)[:, 1]
    r = samples.rotated_sets(n).astype(np.float64)
    for t, deg in enumerate(samples.ROTATION_ORDER_DEG):
        want = z * np.exp(1j * math.radians(deg))  # counter-clockwise, y up
        np.testing.assert_allclose(r[t, :, 0], want.real, atol=2e-7)
        np.testing.assert_allclose(r[t, :, 1], want.imag, atol=2e-7)
    np.testing.assert_array_equal(r[0], samples.sample_set(n))


def test_rotation_direction_is_counter_clockwise():
    # 80 degrees CCW from the positive x axis must land in the upper half plane (y up).
    s = _pts(64)
    t = samples.ROTATION_ORDER_DEG.index(80)
    i = int(np.argmin(np.abs(np.arctan2(s[:, 1], s[:, 0]))))  # the sample closest to +x
    assert s[i, 0] > 0
    assert samples.rotated_sets(64)[t, i, 1] > 0.5 * np.hypot(*s[i])


def test_interleave_index():
    idx = samples.interleave_index(5, 7)
    assert idx.shape == (5, 7) and idx.dtype == np.int32
    assert idx[0].tolist() == [0, 1, 2, 0, 1, 2, 0]
    assert idx[:, 0].tolist() == [0, 3, 6, 0, 3]
    assert idx[2, 2] == 8 and idx[4, 5] == 1 * 3 + 2
    # The 9 pixels of a tile see 9 different rotations.
    assert sorted(idx[:3, :3].ravel().tolist()) == list(range(9))
    assert samples.interleave_index(0, 4).shape == (0, 4)
    with pytest.raises(ValueError):
        samples.interleave_index(-1, 3)


# --- geometry --------------------------------------------------------------------------------


@pytest.mark.parametrize("n", COUNTS)
def test_inside_disc_with_half_spacing_margin(n):
    p = _pts(n)
    radius = np.hypot(p[:, 0], p[:, 1])
    d = _min_dist(_union(p))
    assert radius.max() < 1.0
    # The rim is a wall at half a spacing: no sample hugs the edge of the disc.
    assert (1.0 - radius).min() >= 0.49 * d


@pytest.fixture(scope="module")
def baseline_min_dist():
    """The talk's 'left' picture: the same generator, ignoring rotations, then rotated."""
    out = {}
    for n in COUNTS:
        plain = gen.generate_points(n, n_rot=1)
        out[n] = _min_dist(_union(plain))
    return out


@pytest.mark.parametrize("n", COUNTS)
def test_union_min_distance_beats_rotate_afterwards(n, baseline_min_dist):
    ours = _min_dist(_union(_pts(n)))
    assert ours >= 1.8 * baseline_min_dist[n], (ours, baseline_min_dist[n])


@pytest.mark.parametrize("n", COUNTS)
def test_union_min_distance_near_packing_limit(n):
    # Hexagonal spacing of 9n points filling the unit disc's area: no set does much better, a
    # well-spread one is not far below (rotational symmetry and the rim cost a little).
    ours = _min_dist(_union(_pts(n)))
    hex_d = math.sqrt(2.0 * math.pi / (math.sqrt(3.0) * 9 * n))
    assert 0.78 * hex_d <= ours <= 1.02 * hex_d, (ours, hex_d)


@pytest.mark.parametrize("n", COUNTS)
def test_recorded_min_distance_and_api_agree(n):
    ours = _min_dist(_union(_pts(n)))
    assert sample_data.MIN_DISTANCE[n] == pytest.approx(ours, abs=2e-6)
    assert samples.union_min_distance(n) == pytest.approx(ours, abs=2e-6)


@pytest.mark.parametrize("n", [16, 32, 64])
def test_uniform_by_area_mean_radius_squared(n):
    # Uniform by area: |s|^2 is uniform on [0, 1], mean 0.5.
    assert abs((_pts(n) ** 2).sum(1).mean() - 0.5) < 0.03


def _cell_areas(z, res=400):
    """Area of the disc nearest to each point (Voronoi cells clipped to the disc), on a grid."""
    g = (np.arange(res) + 0.5) / res * 2.0 - 1.0
    q = (g[None, :] + 1j * g[:, None]).ravel()
    q = q[np.abs(q) < 1.0]
    near = np.concatenate([np.argmin(np.abs(c[:, None] - z[None, :]), axis=1)
                           for c in np.array_split(q, max(1, q.size * z.size // 2_000_000))])
    return np.bincount(near, minlength=z.size) / q.size * np.pi


@pytest.mark.parametrize("n", COUNTS)
def test_each_sample_covers_an_equal_area(n):
    # Each sample stands for an equal-area pipe: its cell of the union's Voronoi diagram should
    # hold ~1/(9n) of the disc, with no bias between the inner and the outer samples.
    p = _pts(n)
    area = _cell_areas(_union(p))[:n]  # cells of one copy (the others are rotations of it)
    rel = area / (math.pi / (9 * n))
    assert rel.std() < 0.12 and 0.85 < rel.min() and rel.max() < 1.4, rel
    if n >= 4:
        order = np.argsort(np.hypot(p[:, 0], p[:, 1]))
        inner, outer = rel[order[: n // 2]].mean(), rel[order[n // 2:]].mean()
        assert 0.9 < inner / outer < 1.1, (inner, outer)


# --- ordering --------------------------------------------------------------------------------


def _prefix_scores_all(m):
    perms = np.array(list(itertools.permutations(range(len(m)))))
    run = np.full(len(perms), np.inf)
    total = np.zeros(len(perms))
    for k in range(len(m)):
        for j in range(k + 1):
            run = np.minimum(run, m[perms[:, k], perms[:, j]])
        total += math.sqrt(k + 1) * run
    return total


@pytest.mark.parametrize("n", [2, 4, 8])
def test_small_sets_are_the_best_permutation(n):
    # Identity order of the shipped set must score as high as any of the n! orders.
    m = _rot_matrix(_pts(n))
    scores = _prefix_scores_all(m)
    ident = float((np.sqrt(np.arange(1, n + 1)) * _prefix_d(m, list(range(n)))).sum())
    assert ident >= scores.max() - 1e-6
    if n > 2:
        assert ident > np.median(scores) + 1e-3  # the order matters: not a trivial property


def test_morton_key_known_values():
    k = gen.morton_key(np.array([[-1.0, -1.0], [0.0, -1.0], [-1.0, 0.0], [0.0, 0.0],
                                 [0.999, 0.999]]), bits=2)
    # 2 bits per axis: (0,0)->0, x=2->0b0100, y=2->0b1000, (2,2)->0b1100, (3,3)->0b1111.
    assert k.tolist() == [0, 4, 8, 12, 15]


@pytest.mark.parametrize("n", [16, 32, 64])
def test_large_sets_morton_inside_groups_of_8(n):
    keys = gen.morton_key(_pts(n))
    for g in range(0, n, 8):
        assert np.all(np.diff(keys[g:g + 8]) > 0), f"group {g // 8} not in Morton order"


def test_first_group_of_16_is_best_8_subset():
    m = _rot_matrix(_pts(16))
    best = max(m[np.ix_(c, c)].min() for c in itertools.combinations(range(16), 8))
    assert m[:8, :8].min() >= best - 1e-6


@pytest.mark.parametrize("n", [32, 64])
def test_group_prefixes_beat_random_subsets(n):
    # Truncating at a group boundary keeps a spread set: better than 95% of random subsets.
    m = _rot_matrix(_pts(n))
    rng = np.random.default_rng(0)
    for k in range(8, n, 8):
        ours = m[:k, :k].min()
        rand = [m[np.ix_(s, s)].min() for s in (rng.permutation(n)[:k] for _ in range(200))]
        assert ours > np.quantile(rand, 0.95), (k, ours, np.quantile(rand, 0.95))


# --- determinism -----------------------------------------------------------------------------


def test_generator_is_deterministic():
    a = gen.generate_points(8, restarts=2, iters=100)
    b = gen.generate_points(8, restarts=2, iters=100)
    np.testing.assert_array_equal(a, b)


def test_check_detects_stale_file(tmp_path, monkeypatch):
    committed = {n: np.array(v, dtype=np.float64) for n, v in sample_data.SAMPLES.items()}
    monkeypatch.setattr(gen, "build_sets", lambda: committed)
    out = tmp_path / "sample_data.py"
    out.write_text((ROOT / "vaopp_addon" / "core" / "sample_data.py").read_text())
    monkeypatch.setattr(gen, "OUT_PATH", out)
    assert gen.main(["--check"]) == 0  # the committed literals round-trip through render()
    out.write_text(out.read_text().replace(f"{committed[8][3, 0]: .7f}", " 0.1234567", 1))
    assert gen.main(["--check"]) == 1


def test_committed_data_matches_generator():
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "gen_samples.py"), "--check"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
