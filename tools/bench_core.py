"""Benchmark of the numpy core: prints a table (resolution, quality, features, ms per stage,
samples/pixel, peak extra MB). Run: .venv/bin/python tools/bench_core.py [--quick]

The scene is synthetic and fixed (an interior: floor, back wall, side wall, boxes and a sphere
seen by a 35 mm camera), so numbers are comparable between runs on the same machine. Times are
medians of --repeat runs; peak memory is measured with tracemalloc (numpy reports its buffers).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from vaopp_addon.core import Camera, Settings, compute_vao  # noqa: E402


def synthetic_interior(w: int, h: int):
    """Depth and world normals of a room by ray casting planes, boxes and a sphere (float32)."""
    cam = Camera(lens=35.0, resolution_x=w, resolution_y=h,
                 matrix_world=((1, 0, 0, 0), (0, 1, 0, 1.6), (0, 0, 1, 0), (0, 0, 0, 1)))
    fx, fy, cx, cy = cam.intrinsics()
    u = (np.arange(w) + 0.5 - cx) / fx
    v = (cy - (np.arange(h) + 0.5)) / fy
    rx, ry = np.meshgrid(u, v)
    d = np.stack([rx, ry, -np.ones_like(rx)], -1)  # camera space (-z forward), world = +1.6 y
    o = np.array([0.0, 1.6, 0.0])
    best = np.full((h, w), np.inf)
    nrm = np.zeros((h, w, 3))

    def hit(t, n):
        nonlocal best
        m = (t > 1e-6) & (t < best)
        best = np.where(m, t, best)
        nrm[m] = n[m] if n.ndim == 3 else n

    def plane(axis, value, normal):
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (value - o[axis]) / d[..., axis]
        hit(np.where(np.isfinite(t), t, np.inf), np.array(normal, float))

    plane(1, 0.0, (0, 1, 0))  # floor
    plane(2, -8.0, (0, 0, 1))  # back wall
    plane(0, -3.0, (1, 0, 0))  # left wall
    plane(0, 3.5, (-1, 0, 0))  # right wall
    plane(1, 3.0, (0, -1, 0))  # ceiling
    for lo, hi in (((-2.0, 0, -6.0), (-0.8, 1.0, -4.5)), ((0.5, 0, -7.5), (2.5, 0.6, -6.0)),
                   ((1.0, 0, -4.0), (1.6, 0.5, -3.4))):
        lo, hi = np.array(lo), np.array(hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo - o) / d
            t2 = (hi - o) / d
        tn = np.nanmax(np.minimum(t1, t2), -1)
        tf = np.nanmin(np.maximum(t1, t2), -1)
        ok = (tn <= tf) & (tn > 0)
        t = np.where(ok, tn, np.inf)
        ax = np.nanargmax(np.minimum(t1, t2), -1)
        n = np.zeros((h, w, 3))
        sgn = -np.sign(np.take_along_axis(d, ax[..., None], -1)[..., 0])
        np.put_along_axis(n, ax[..., None], sgn[..., None], -1)
        hit(t, n)
    c, r = np.array([-0.2, 0.5, -5.0]), 0.5
    oc = o - c
    b = (d * oc).sum(-1)
    a = (d * d).sum(-1)
    disc = b * b - a * ((oc * oc).sum() - r * r)
    t = np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0))) / a, np.inf)
    p = o + d * t[..., None]
    hit(t, (p - c) / r)
    depth = np.where(np.isfinite(best), best, 1e10).astype(np.float32)  # t is depth (|d.z| = 1)
    return depth, nrm.astype(np.float32), cam


CONFIGS = [
    ("default (q16, adaptive, careful culling, enhanced blur)", {}),
    ("plain VAO q16 (no adaptive, no culling, no blur)",
     dict(quality=16, adaptive=False, culling="OFF", blur="OFF")),
    ("plain VAO q32", dict(quality=32, adaptive=False, culling="OFF", blur="OFF")),
    ("adaptive + careful culling q32", dict(quality=32, adaptive=True, culling="CAREFUL",
                                             blur="OFF")),
    ("adaptive + greedy culling q32", dict(quality=32, adaptive=True, culling="GREEDY",
                                            blur="OFF")),
    ("q8 default", dict(quality=8)),
]


def run(w, h, repeat, configs):
    depth, nrm, cam = synthetic_interior(w, h)
    rows = []
    for label, kw in configs:
        s = Settings(**kw)
        times, stats = [], None
        for _ in range(repeat):
            t0 = time.perf_counter()
            res = compute_vao(depth, cam, s, normal=nrm)
            times.append(time.perf_counter() - t0)
            stats = res.stats
        tracemalloc.start()
        compute_vao(depth, cam, s, normal=nrm)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        rows.append((f"{w}x{h}", s.quality, label, statistics.median(times), stats, peak / 2**20))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="1080p only, 3 repeats")
    ap.add_argument("--no-4k", action="store_true")
    a = ap.parse_args(argv)
    rows = run(1920, 1080, 3 if a.quick else a.repeat, CONFIGS)
    if not (a.quick or a.no_4k):
        rows += run(3840, 2160, 1, CONFIGS[:2])
    stage_names = ["prepare", "normals", "cull", "vao", "blur", "composite"]
    print("| resolution | q | features | " + " | ".join(f"{n} ms" for n in stage_names)
          + " | total ms (median) | samples/px | peak MB |")
    print("|" + "---|" * (len(stage_names) + 6))
    for res, q, label, med, st, peak in rows:
        sec = st["seconds"]
        cells = " | ".join(f"{1000 * sec.get(n, 0):.0f}" for n in stage_names)
        print(f"| {res} | {q} | {label} | {cells} | {1000 * med:.0f} | "
              f"{st['samples_per_pixel']:.2f} | {peak:.0f} |")
    by = {(r[0], r[2]): r[3] for r in rows}
    plain = by[("1920x1080", "plain VAO q32")]
    fast = by[("1920x1080", "adaptive + careful culling q32")]
    print(f"\nadaptive + careful culling vs plain at q32, 1080p: {plain / fast:.2f}x faster")


if __name__ == "__main__":
    main()
