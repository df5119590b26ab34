"""Benchmark of the GPU path: per-pass and total times at 1920x1080 and 3840x2160, qualities
8/16/32, features on/off, the viewport's depth readback/upload cost, the ratio to the numpy path,
and fragment vs compute passes (the measurement behind gpu.pipeline.MODE).

    .venv/bin/python tools/bench_gpu.py            # full table (~5 min on a 2-core llvmpipe box)
    .venv/bin/python tools/bench_gpu.py --quick    # 1080p only, one repeat

Times are wall-clock medians. The gpu module has no timer queries or fences, so per-pass times
come from a run that drains the GPU after each pass (a one-pixel readback); "total" is a separate
run without those drains, including upload and readback, as compute_vao_gpu is called.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from vaopp_addon.core import Settings, compute_vao  # noqa: E402
from vaopp_addon.core.testscenes import Scene, perspective  # noqa: E402

FEATURES = {
    "on": {},  # the default pipeline: adaptive, careful culling, enhanced blur
    "off": dict(adaptive=False, culling="OFF", blur="OFF"),
}
PASSES = ("upload", "cull", "vao", "blur", "stats", "readback")


def scene(w, h):
    rng = np.random.default_rng(3)
    sc = Scene().plane((0, 0, 0), (0, 0, 1)).plane((0, 6, 0), (0, -1, 0))
    for _ in range(12):
        lo = rng.uniform(-4, 4, 3) * (1, 1, 0)
        sc.box(tuple(lo), tuple(lo + rng.uniform(0.3, 1.5, 3)))
    sc.sphere((1.5, 1.0, 0.8), 0.8)
    cam = perspective((6, -8, 4), (0, 1, 0.5), w, h, lens=30)
    return (*sc.render(cam), cam)


MINIMA: dict[int, float] = {}  # id(result) -> fastest repeat (contention shows as median >> min)


def median_time(fn, reps):
    ts = []
    out = None
    for _ in range(reps):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    MINIMA[id(out)] = min(ts)
    return statistics.median(ts), out


def run_config(depth, nrm, cam, s, reps):
    """(synced GPU result, GPU median s, GPU result, numpy median s, numpy result)."""
    from vaopp_addon.gpu.pipeline import compute_vao_gpu

    compute_vao_gpu(depth, cam, s, normal=nrm)  # compile + warm up
    _, synced = median_time(lambda: compute_vao_gpu(depth, cam, s, normal=nrm), reps)
    t_gpu, res = median_time(lambda: compute_vao_gpu(depth, cam, s, normal=nrm, sync=False), reps)
    t_np, ref = median_time(lambda: compute_vao(depth, cam, s, normal=nrm), reps)
    return synced, t_gpu, res, t_np, ref


def bench_viewport(w, h, reps):
    """read_depth of a bound framebuffer + storage-buffer upload + linearisation pass."""
    import gpu

    from vaopp_addon.blender.viewport import ViewportVao
    from vaopp_addon.core.testscenes import perspective as persp

    cam = persp((3, -4, 2), (0, 0, 0), w, h)
    proj = cam.projection_matrix(w, h)
    off = gpu.types.GPUOffScreen(w, h, format="RGBA32F")
    r = ViewportVao()
    with off.bind():
        fb = gpu.state.active_framebuffer_get()
        fb.clear(color=(1, 1, 1, 1), depth=0.5)
        r._resize(w, h)
        spec = r._depth_spec(False)
        par = r.vao.params(Settings(), w, h, cam.intrinsics(w, h), False, np.eye(3))
        par["view_p22"], par["view_p23"] = np.float32(proj[2, 2]), np.float32(proj[2, 3])

        def read():
            fb.read_depth(0, 0, w, h, data=r._buf)

        def upload():
            r._ssbo.update(r._buf)

        def linearise():
            tex = r.runner.run(spec, "view_depth", (w, h), {"raw_depth": r._ssbo}, par)
            r.runner.sync(tex)

        res = {name: median_time(f, reps)[0] for name, f in
               (("read_depth", read), ("ssbo_upload", upload), ("linearise", linearise))}
    r.free()
    off.free()
    return res


def bench_modes(depth, nrm, cam, reps):
    """The same passes as fragment and as compute shaders (default pipeline, quality 16)."""
    from vaopp_addon.gpu.pipeline import compute_vao_gpu

    out = {}
    for mode in ("fragment", "compute"):
        compute_vao_gpu(depth, cam, Settings(), normal=nrm, mode=mode)  # compile
        t, res = median_time(lambda m=mode: compute_vao_gpu(depth, cam, Settings(), normal=nrm,
                                                            mode=m), reps)
        out[mode] = (t, res.stats["seconds"].get("vao", 0.0), res.ao)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1080p only, one repeat")
    args = ap.parse_args(argv)
    from vaopp_addon.gpu import gpu_available

    ok, why = gpu_available()
    if not ok:
        print(f"bench_gpu: no GPU path here: {why}", file=sys.stderr)
        return 1
    print(f"GPU: {why}; load average at start {os.getloadavg()[0]:.2f} "
          f"({os.cpu_count()} CPUs)")
    sizes = [(1920, 1080, 1 if args.quick else 3)]
    if not args.quick:
        sizes.append((3840, 2160, 1))
    rows = []
    for w, h, reps in sizes:
        depth, nrm, cam = scene(w, h)
        for q in (8, 16, 32):
            for feat, kw in FEATURES.items():
                s = Settings(quality=q, **kw)
                synced, t_gpu, res, t_np, ref = run_config(depth, nrm, cam, s, reps)
                d = float(np.abs(res.ao - ref.ao).mean())
                rows.append((w, h, q, feat, synced.stats["seconds"], t_gpu, t_np,
                             res.stats["samples_per_pixel"], d, MINIMA[id(res)],
                             MINIMA[id(ref)]))
                print(f"  {w}x{h} q{q} {feat}: gpu {t_gpu * 1e3:.0f} ms, numpy "
                      f"{t_np * 1e3:.0f} ms", file=sys.stderr)
    print()
    head = ("| size | q | features | " + " | ".join(PASSES)
            + " | GPU total ms (min) | numpy ms (min) | GPU/numpy | spp | mean abs diff |")
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for w, h, q, feat, sec, t_gpu, t_np, spp, d, m_gpu, m_np in rows:
        per = " | ".join(f"{sec[p] * 1e3:.1f}" if p in sec else "-" for p in PASSES)
        print(f"| {w}x{h} | {q} | {feat} | {per} | {t_gpu * 1e3:.0f} ({m_gpu * 1e3:.0f}) | "
              f"{t_np * 1e3:.0f} ({m_np * 1e3:.0f}) | {t_gpu / t_np:.2f} | {spp:.1f} | {d:.1e} |")
    print()
    print("| viewport size | read_depth ms | storage-buffer upload ms | linearise pass ms |")
    print("|---|---|---|---|")
    for w, h, reps in sizes:
        v = bench_viewport(w, h, 3 if reps > 1 else 2)
        print(f"| {w}x{h} | {v['read_depth'] * 1e3:.1f} | {v['ssbo_upload'] * 1e3:.1f} | "
              f"{v['linearise'] * 1e3:.1f} |")
    print()
    depth, nrm, cam = scene(1920, 1080)
    m = bench_modes(depth, nrm, cam, 1 if args.quick else 3)
    same = np.array_equal(m["fragment"][2], m["compute"][2])
    print("| 1920x1080 q16 default | total ms | vao pass ms |")
    print("|---|---|---|")
    for mode in ("fragment", "compute"):
        print(f"| {mode} | {m[mode][0] * 1e3:.0f} | {m[mode][1] * 1e3:.0f} |")
    print(f"\nfragment and compute outputs identical: {same}")
    print(f"load average at end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
