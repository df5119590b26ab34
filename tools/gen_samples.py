"""Generate the VAO++ sample sets (``vaopp_addon/core/sample_data.py``).

Run from the repo root::

    python tools/gen_samples.py            # rewrite vaopp_addon/core/sample_data.py
    python tools/gen_samples.py --check    # exit 1 if the committed file is stale

What is generated, for every n in ``settings.SAMPLE_COUNTS``: n points in the unit disc whose
*union with its 9 copies rotated by multiples of 40 degrees* (the 3x3 interleave) is a Poisson-disc
set, i.e. has the largest minimum distance we can find (talk: "take rotations into account when
generating"). Steps:

1. Best-candidate init (Mitchell): each new point is the candidate, of many drawn uniformly by area,
   farthest from the rotated union so far.
2. Relaxation: gradient descent on a soft-min energy sum (m / d)^p over all pairs of the union
   (computed on the n base points through the rotation symmetry), p annealed upward so the
   closest pairs dominate. The rim of the disc is a wall: the mirror image of a point across the
   circle counts as a neighbour (distance 2 (1 - |s|)), which keeps points half a spacing inside the
   disc. That gives equal area per sample (each sample stands for an equal-area pipe of the sphere)
   instead of the piling-up on the rim that plain max-min distance produces.
   Several seeded restarts; the best union minimum distance wins.
3. Ordering ("best permutation", then Morton). The talk says only "select best permutation ...
   maximize distance between all samples ... for groups of size 8"; the distances of the full set do
   not depend on the order, so our reading is that the order is chosen so that *prefixes* of the set
   are well spread (a truncated set -- adaptive sampling, careful culling -- stays a good
   rotation-aware Poisson set). Score of an order: sum over prefixes k of sqrt(k) * d_k, d_k the
   minimum distance of the 9-rotation union of the first k samples (sqrt(k) makes prefixes of
   different size count alike, as spacing falls like 1/sqrt(k)).
   * n <= 8: exhaustive over all n! orders, every prefix counts.
   * n > 8: groups of 8. Group g is the 8 points that make the prefix of g + 1 whole groups best
     spread (greedy farthest-point pick, then swap refinement against the remaining points), so the
     prefixes 8, 16, 32 of the 64-set are good sets. Inside a group the points are in Morton
     (Z-curve) order, so consecutive texture fetches of a pixel stay close (cache coherence); inside
     a group of 8 spread points the prefix order buys nothing that a truncation at the group
     boundary would use.
   For n <= 8 there is no Morton step: the order *is* the permutation (a Morton walk over <= 8
   points scattered over the whole disc gives no locality to speak of).

Deterministic, also across machines: a fixed seed per n through ``numpy.random.default_rng``
(PCG64: the same stream everywhere; no global state, no time), and only IEEE correctly rounded
operations (+ - * / sqrt, min/max; no trig, pow, hypot or BLAS, whose last bits vary between
libm/SIMD builds) -- necessary because the relaxation is chaotic: a 1e-13 change of the start
gives a different (equally good) set. Literals are rounded to 7 decimals.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT_PATH = ROOT / "vaopp_addon" / "core" / "sample_data.py"
SAMPLE_COUNTS = (2, 4, 8, 16, 32, 64)  # == settings.SAMPLE_COUNTS (checked in the tests)
N_ROT = 9
SEED = 20170619  # EGSR 2017; any fixed value, it only has to stay fixed
GROUP = 8
DECIMALS = 7


# (cos, sin) of k * 40 degrees as literals: libm/SIMD trig may differ by an ulp between machines,
# and the relaxation amplifies any difference into a different set (breaking --check).
_COS_SIN_40 = (
    (1.0, 0.0),
    (0.766044443118978, 0.6427876096865393),
    (0.17364817766693041, 0.984807753012208),
    (-0.4999999999999998, 0.8660254037844387),
    (-0.9396926207859083, 0.3420201433256689),
    (-0.9396926207859084, -0.34202014332566866),
    (-0.5000000000000004, -0.8660254037844384),
    (0.17364817766692997, -0.9848077530122081),
    (0.7660444431189778, -0.6427876096865396),
)


def rotations(n_rot: int = N_ROT) -> np.ndarray:
    """(n_rot, 2, 2) counter-clockwise rotation matrices by multiples of 360/n_rot degrees."""
    if n_rot == 9:
        cs = np.array(_COS_SIN_40)
    elif n_rot == 1:
        cs = np.array([[1.0, 0.0]])
    else:  # not used for the shipped data
        a = np.arange(n_rot) * (2.0 * math.pi / n_rot)
        cs = np.stack([np.cos(a), np.sin(a)], -1)
    c, s = cs[:, 0], cs[:, 1]
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def _norm(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    # sqrt of +,*: IEEE correctly rounded everywhere, unlike hypot (bit-reproducible output).
    return np.sqrt(x * x + y * y)


def _pow2k(r: np.ndarray, k: int) -> np.ndarray:
    """r ** (2 ** k) by squaring (exact IEEE ops only, unlike pow)."""
    for _ in range(k):
        r = r * r
    return r


def rotate(points: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """(n, 2) points -> (r, n, 2) rotated copies (element-wise, no matmul)."""
    x, y = points[None, :, 0], points[None, :, 1]
    return np.stack([rot[:, 0, 0, None] * x + rot[:, 0, 1, None] * y,
                     rot[:, 1, 0, None] * x + rot[:, 1, 1, None] * y], -1)


def union(points: np.ndarray, n_rot: int = N_ROT) -> np.ndarray:
    """(n_rot * n, 2) union of the rotated copies."""
    return rotate(points, rotations(n_rot)).reshape(-1, 2)


def min_distance(points: np.ndarray) -> float:
    """Smallest pairwise distance of a point set (no symmetry assumed)."""
    p = np.asarray(points, dtype=np.float64)
    d = _norm(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
    d[np.diag_indices(len(p))] = np.inf
    return float(d.min())


def _pair_geometry(x: np.ndarray, rot: np.ndarray):
    """V[i, r, j] = x_i - R_r x_j and its length; the (i, 0, i) self pairs are +inf."""
    y = rotate(x, rot)  # (r, n, 2)
    v = x[:, None, None, :] - y[None, :, :, :]
    d = _norm(v[..., 0], v[..., 1])
    idx = np.arange(len(x))
    d[idx, 0, idx] = np.inf
    return v, d


def _union_min(x: np.ndarray, rot: np.ndarray) -> tuple[float, float]:
    """(min pair distance of the union, min rim-mirror distance 2 (1 - |x|))."""
    _, d = _pair_geometry(x, rot)
    return float(d.min()), float((2.0 * (1.0 - _norm(x[:, 0], x[:, 1]))).min())


def _best_candidate(n: int, rot: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    pts = np.zeros((0, 2))
    for _ in range(n):
        k = 32 * (len(pts) + 1)
        # Uniform by area through rejection from the square (no trig: reproducible bits).
        cand = rng.random((2 * k, 2)) * 2.0 - 1.0
        r = _norm(cand[:, 0], cand[:, 1])
        cand, r = cand[r < 1.0][:k], r[r < 1.0][:k]
        score = 2.0 * (1.0 - r)  # rim wall
        if len(rot) > 1:  # a candidate's own orbit
            own = rotate(cand, rot[1:])
            diff = cand[None] - own
            score = np.minimum(score, _norm(diff[..., 0], diff[..., 1]).min(0))
        if len(pts):
            u = union(pts, len(rot))
            dd = _norm(cand[:, None, 0] - u[None, :, 0], cand[:, None, 1] - u[None, :, 1])
            score = np.minimum(score, dd.min(1))
        pts = np.concatenate([pts, cand[np.argmax(score)][None]])
    return pts


def _relax(x: np.ndarray, rot: np.ndarray, iters: int) -> tuple[np.ndarray, float]:
    """Soft-min repulsion of the union plus the rim wall; returns the best iterate and its score."""
    best, best_score = x.copy(), min(_union_min(x, rot))
    for it in range(iters):
        t = it / max(iters - 1, 1)
        k = 3 + min(3, 4 * it // iters)  # p = 8, 16, 32, 64: from smooth spreading to
        # pushing only the closest pairs
        lr = 0.05 * (1.0 - t) + 0.002
        v, d = _pair_geometry(x, rot)
        radius = _norm(x[:, 0], x[:, 1])
        b = 2.0 * (1.0 - radius)
        m = min(d.min(), b.min())
        # -dE/dx_i: by the rotation symmetry, twice the sum over the "i" side of every (i, r, j)
        w = _pow2k(m / d, k) / (d * d)
        push = 2.0 * (w[..., None] * v).sum(axis=(1, 2))
        wb = _pow2k(m / np.maximum(b, 1e-12), k) / np.maximum(b, 1e-12)
        push -= (2.0 * wb / np.maximum(radius, 1e-12))[:, None] * x
        norm = _norm(push[:, 0], push[:, 1]).max()
        if norm > 0:
            x = x + (lr * m / norm) * push
        # Keep strictly inside the disc even if a step overshoots the wall.
        radius = _norm(x[:, 0], x[:, 1])
        x = x * np.minimum(1.0, 0.999 / np.maximum(radius, 1e-12))[:, None]
        score = min(_union_min(x, rot))
        if score > best_score:
            best, best_score = x.copy(), score
    return best, best_score


def generate_points(n: int, n_rot: int = N_ROT, seed: int = SEED, restarts: int | None = None,
                    iters: int = 600) -> np.ndarray:
    """n base points whose n_rot-rotation union is a Poisson-disc set (n_rot=1: plain set)."""
    rot = rotations(n_rot)
    rng = np.random.default_rng([seed, n, n_rot])
    if restarts is None:
        restarts = max(2, 48 // n)
    best, best_score = None, -1.0
    for _ in range(restarts):
        x, score = _relax(_best_candidate(n, rot, rng), rot, iters)
        if score > best_score:
            best, best_score = x, score
    return best


# --- ordering -------------------------------------------------------------------------------


def rotated_distance_matrix(points: np.ndarray, n_rot: int = N_ROT) -> np.ndarray:
    """M[i, j] = min over rotations r of |s_i - R_r s_j| (diagonal: a point's own orbit).

    The min distance of the union of the rotated copies of any subset S is min M[S, S]."""
    _, d = _pair_geometry(np.asarray(points, dtype=np.float64), rotations(n_rot))
    return d.min(axis=1)


def prefix_min_distances(points: np.ndarray, n_rot: int = N_ROT) -> np.ndarray:
    """d_k for k = 1..n: min distance of the rotation union of the first k points."""
    m = rotated_distance_matrix(points, n_rot)
    return np.array([m[:k, :k].min() for k in range(1, len(points) + 1)])


def prefix_score(points: np.ndarray, n_rot: int = N_ROT) -> float:
    d = prefix_min_distances(points, n_rot)
    return float((np.sqrt(np.arange(1, len(d) + 1)) * d).sum())


def best_permutation(m: np.ndarray) -> tuple[int, ...]:
    """Exhaustive: the order of all points maximising sum_k sqrt(k) * d_k (ties: first found)."""
    n = len(m)
    perms = np.array(list(itertools.permutations(range(n))), dtype=np.intp)
    run = np.full(len(perms), np.inf)
    score = np.zeros(len(perms))
    for k in range(n):
        pk = perms[:, k]
        run = np.minimum(run, m[pk, pk])
        for j in range(k):
            run = np.minimum(run, m[pk, perms[:, j]])
        score += math.sqrt(k + 1) * run
    return tuple(int(i) for i in perms[int(np.argmax(score))])


def morton_key(points: np.ndarray, bits: int = 16) -> np.ndarray:
    """Z-order key of points in [-1, 1]^2 (x bits in the even positions, y in the odd ones)."""
    q = np.clip(((np.asarray(points, dtype=np.float64) + 1.0) * 0.5 * (1 << bits)).astype(np.int64),
                0, (1 << bits) - 1)
    key = np.zeros(len(q), dtype=np.int64)
    for b in range(bits):
        key |= ((q[:, 0] >> b) & 1) << (2 * b)
        key |= ((q[:, 1] >> b) & 1) << (2 * b + 1)
    return key


def _group_members(m: np.ndarray, chosen: list[int], rest: list[int]) -> list[int]:
    """The GROUP points of ``rest`` that, added to ``chosen``, keep the union best spread."""
    def spread(sel: list[int]) -> float:
        return float(m[np.ix_(sel, sel)].min())

    group: list[int] = []
    pool = list(rest)
    for _ in range(GROUP):  # greedy farthest point under the rotation-aware metric
        gain = [spread(chosen + group + [c]) for c in pool]
        c = pool[int(np.argmax(gain))]
        group.append(c)
        pool.remove(c)
    improved = True
    while improved and pool:  # swap refinement: first improving swap, until none is left
        improved = False
        cur = spread(chosen + group)
        for gi, a in enumerate(group):
            for b in pool:
                trial = group[:gi] + [b] + group[gi + 1:]
                if spread(chosen + trial) > cur + 1e-12:
                    pool[pool.index(b)] = a
                    group, improved = trial, True
                    break
            if improved:
                break
    return group


def order_points(points: np.ndarray) -> np.ndarray:
    """Apply the ordering of the module docstring (step 3)."""
    m = rotated_distance_matrix(points)
    n = len(points)
    if n <= GROUP:
        return points[list(best_permutation(m))]
    chosen: list[int] = []
    rest = list(range(n))
    while rest:
        group = _group_members(m, chosen, rest)
        keys = morton_key(points[group])
        group = [group[i] for i in np.argsort(keys, kind="stable")]
        chosen += group
        rest = [i for i in rest if i not in group]
    return points[chosen]


# --- output ---------------------------------------------------------------------------------


def build_sets() -> dict[int, np.ndarray]:
    sets = {}
    for n in SAMPLE_COUNTS:
        pts = order_points(generate_points(n))
        sets[n] = np.round(pts, DECIMALS).astype(np.float64)
    return sets


def render(sets: dict[int, np.ndarray]) -> str:
    lines = [
        '"""GENERATED by `python tools/gen_samples.py` -- do not edit; rerun the script instead.',
        "",
        "SAMPLES[n]: n (x, y) points in the unit disc, in their final order. The union of the 9",
        "copies rotated by multiples of 40 degrees is a Poisson-disc set; see tools/gen_samples.py",
        "for how they are made and ordered, vaopp_addon/core/samples.py for the API.",
        "MIN_DISTANCE[n]: minimum pair distance of that 9n-point union (documentation and tests).",
        '"""',
        "",
        "SAMPLES = {",
    ]
    for n, pts in sets.items():
        lines.append(f"    {n}: (")
        for x, y in pts:
            lines.append(f"        ({x: .{DECIMALS}f}, {y: .{DECIMALS}f}),")
        lines.append("    ),")
    lines.append("}")
    lines.append("")
    lines.append("MIN_DISTANCE = {")
    for n, pts in sets.items():
        lines.append(f"    {n}: {min_distance(union(pts)):.{DECIMALS}f},")
    lines.append("}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true",
                    help="regenerate in memory; exit 1 if the committed file differs")
    args = ap.parse_args(argv)
    text = render(build_sets())
    if args.check:
        current = OUT_PATH.read_text() if OUT_PATH.exists() else ""
        if current != text:
            print(f"{OUT_PATH} is stale: run python tools/gen_samples.py", file=sys.stderr)
            return 1
        print(f"{OUT_PATH} is up to date")
        return 0
    OUT_PATH.write_text(text)
    print(f"wrote {OUT_PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
