"""The VAO++ pipeline on numpy: validation, normals, culling pre-pass, VAO, blur, composite.

``compute_vao`` is the public entry point (contract in docs/DESIGN.md). Only the stages a call
needs run: a stage that is off is never entered, the colour is read only for luminance
sensitivity, and background pixels never reach the sample loop.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import kernel as K
from .camera import Camera, CameraError, normals_to_view, view_positions, view_positions_at
from .samples import rotated_sets
from .settings import Settings

F32 = np.float32
CHUNK = 131072  # pixels per work item: measured best of 8k..1M (numpy per-call overhead vs cache)
CULL_BLOCK = 8  # pre-pass resolution (1/8), reduced once more to 1/16 (the paper's layout)
CULL_SAMPLES = 8  # the pre-pass quality (paper: "8 samples")
CULL_OPEN = 1.0 - 1e-5  # a pre-pass pixel with visibility above this saw no occlusion at all
AUTO_CULL_MIN_PIXELS = 512 * 512  # below this the 1/16 blocks are too coarse to pay off


class InputError(ValueError):
    """The input images or camera cannot be used (the message names the problem)."""


@dataclass
class VaoResult:
    ao: np.ndarray
    stats: dict[str, Any] = field(default_factory=dict)


# --- input validation --------------------------------------------------------------------------
def as_float_image(a: Any, name: str, channels: tuple[int, ...] | None) -> np.ndarray:
    arr = np.asarray(a)
    if arr.dtype.kind != "f":
        raise InputError(f"{name} must be a floating-point image, got dtype {arr.dtype}")
    if channels is None:
        if arr.ndim == 3 and arr.shape[2] == 1:
            arr = arr[..., 0]
        if arr.ndim != 2:
            raise InputError(f"{name} must be an H x W image, got shape {arr.shape}")
    else:
        if arr.ndim != 3 or arr.shape[2] not in channels:
            want = " or ".join(str(c) for c in channels)
            raise InputError(f"{name} must be H x W x {want}, got shape {arr.shape}")
    if arr.shape[0] < 1 or arr.shape[1] < 1:
        raise InputError(f"{name} is empty (shape {arr.shape})")
    return arr


def check_camera(camera: Any, w: int, h: int) -> Camera:
    if isinstance(camera, dict):
        try:
            camera = Camera.from_dict(camera)
        except (CameraError, TypeError) as exc:
            raise InputError(f"bad camera: {exc}") from exc
    if not isinstance(camera, Camera):
        raise InputError("a camera is required (vaopp_addon.core.Camera or a dict of its fields)")
    cam_aspect = (camera.resolution_x * camera.pixel_aspect_x) / (
        camera.resolution_y * camera.pixel_aspect_y)
    img_aspect = (w * camera.pixel_aspect_x) / (h * camera.pixel_aspect_y)
    tol = max(0.02, 2.0 / min(w, h))
    if abs(cam_aspect / img_aspect - 1) > tol:
        raise InputError(f"camera resolution {camera.resolution_x}x{camera.resolution_y} does not "
                         f"match the image's {w}x{h} (different aspect ratio)")
    return camera


# --- the sample loop ----------------------------------------------------------------------------
@dataclass
class _Frame:
    """Per-call data shared by all work items (read-only while the loop runs)."""

    w: int
    h: int
    fx: float
    fy: float
    cx: float
    cy: float
    ortho: bool
    dpad: np.ndarray  # (H+2)*(W+2) flattened read depth
    c: np.ndarray  # N x 3 sphere centres (valid pixels, compacted)
    rs: np.ndarray  # N sphere radii
    depth_range_check: bool
    thickness: float


def _make_frame(depth, valid, c, rs, camera, s: Settings) -> _Frame:
    h, w = depth.shape
    fx, fy, cx, cy = camera.intrinsics(w, h)
    dpad = K.read_depth_buffer(depth, valid, s.offscreen)
    return _Frame(w, h, fx, fy, cx, cy, camera.is_ortho, dpad.ravel(), c, rs,
                  s.depth_range_check, s.thickness)


def vao_visibility(fr: _Frame, items: np.ndarray, samples: np.ndarray) -> np.ndarray:
    """Visibility (free / pipe volume) of the compacted pixels `items` with one sample set
    (n x 2, already rotated for their interleave class).

    Cost notes (numpy on 2 cores): a gather costs ~15 arithmetic ops, so each sample does one
    (the depth, via np.take(mode="clip"), 2x faster than fancy indexing) and recomputes the
    pixel's ray arithmetically instead of reading it from tables.
    """
    c = np.take(fr.c, items, axis=0)
    rs = np.take(fr.rs, items)
    cz = np.ascontiguousarray(c[:, 2])
    if fr.ortho:
        uc = F32(fr.cx + 1) + F32(fr.fx) * c[:, 0]
        vc = F32(fr.cy + 1) - F32(fr.fy) * c[:, 1]
        ru = F32(fr.fx) * rs
        rv = F32(fr.fy) * rs
    else:
        inv_cz = F32(1) / cz
        uc = F32(fr.cx + 1) + F32(fr.fx) * c[:, 0] * inv_cz
        vc = F32(fr.cy + 1) - F32(fr.fy) * c[:, 1] * inv_cz
        ru = F32(fr.fx) * rs * inv_cz
        rv = F32(fr.fy) * rs * inv_cz
    inv_ru = F32(1) / ru
    inv_rv = F32(1) / rv
    inv_rs = F32(1) / rs
    tol = K.depth_tolerance(cz, inv_rs)
    # Padded pixel centres are at fu + 0.5, i.e. fu - 0.5 in image coordinates.
    uc_h = uc - F32(0.5)
    vc_h = vc - F32(0.5)
    ray = (F32(1 / fr.fx), F32(-(0.5 + fr.cx) / fr.fx), F32(1 / fr.fy), F32((fr.cy + 0.5) / fr.fy))
    sum_free = np.zeros(len(items), F32)
    sum_pipe = np.zeros(len(items), F32)
    wp2 = np.int32(fr.w + 2)
    umax, vmax = F32(fr.w + 1), F32(fr.h + 1)
    for sx, sy in samples:
        # Snap the sample to the pixel it lands in (padded coordinates: +1 border).
        fu = np.floor(uc + ru * sx)
        fv = np.floor(vc - rv * sy)
        pix = (np.minimum(np.maximum(fv, F32(0)), vmax).astype(np.int32) * wp2
               + np.minimum(np.maximum(fu, F32(0)), umax).astype(np.int32))
        d = np.take(fr.dpad, pix, mode="clip")
        # Where the ray through that pixel centre crosses the disc plane, in Rs units.
        ssx = (fu - uc_h) * inv_ru
        ssy = (vc_h - fv) * inv_rv
        dz = (d - cz) * inv_rs + tol
        if fr.ortho:
            t, pipe = K.pipe_segment(ssx, ssy, None, None, None, dz, True)
        else:
            gx, gy, g = K.pixel_ray(fu, fv, *ray)
            t, pipe = K.pipe_segment(ssx, ssy, gx, gy, g, dz, False)
        sum_free += K.pipe_free_length(t, pipe, fr.depth_range_check, fr.thickness)
        sum_pipe += pipe
    ok = sum_pipe > 0
    return np.where(ok, sum_free / np.where(ok, sum_pipe, F32(1)), F32(1)).astype(F32)


def _run_groups(fr: _Frame, items: np.ndarray, classes: np.ndarray, counts: np.ndarray,
                pool: ThreadPoolExecutor, progress: Callable[[float], None] | None,
                progress_span: tuple[float, float]) -> np.ndarray:
    """Visibility for compacted pixels `items`, each with its interleave class and sample count.

    Pixels are grouped by (count, class) so each work item uses one sample set with scalar
    offsets, then cut into CHUNK-sized items that the pool runs in parallel. The result does not
    depend on the number of threads (each pixel's sum runs in a fixed order).
    """
    out = np.ones(len(items), F32)
    if len(items) == 0:
        return out
    key = counts.astype(np.int16) * 16 + classes.astype(np.int16)  # int16: radix sort
    order = np.argsort(key, kind="stable")
    skey = key[order]
    bounds = np.flatnonzero(np.diff(skey)) + 1
    starts = np.concatenate([[0], bounds])
    ends = np.concatenate([bounds, [len(order)]])
    jobs = []
    for a, b in zip(starts, ends, strict=True):
        k = int(skey[a])
        n, t = k // 16, k % 16
        sset = rotated_sets(n)[t]
        for lo in range(a, b, CHUNK):
            hi = min(lo + CHUNK, b)
            jobs.append((order[lo:hi], sset))
    total = float(sum(len(j[0]) * len(j[1]) for j in jobs)) or 1.0
    done = 0.0
    p0, p1 = progress_span
    futures = [(pool.submit(vao_visibility, fr, items[sel], sset), sel, len(sel) * len(sset))
               for sel, sset in jobs]
    for fut, sel, cost in futures:
        out[sel] = fut.result()
        done += cost
        if progress is not None:
            progress(p0 + (p1 - p0) * done / total)
    return out


def _workers() -> int:
    """Threads for the pool (numpy releases the GIL inside its loops)."""
    return max(1, min(os.cpu_count() or 1, 8))


def _parallel_ranges(pool: ThreadPoolExecutor, n: int, fn, size: int = CHUNK) -> list:
    """fn(lo, hi) over consecutive ranges of about `size` in 0..n on the pool, in order
    (cache-sized ranges: the N x 3 temporaries of a larger range spill out of cache)."""
    k = max(1, -(-n // size))
    bounds = [n * i // k for i in range(k + 1)]
    return list(pool.map(fn, bounds[:-1], bounds[1:]))


def _parallel_bands(pool: ThreadPoolExecutor, h: int, halo: int, fn, min_rows: int = 64):
    """fn(r0, r1, lo, hi) -> rows lo..hi of the result, computed from rows r0..r1 (the band plus
    `halo` rows each side); bands run on the pool and are stacked. Identical to one band."""
    k = max(1, min(_workers() * 2, h // min_rows))
    bounds = [h * i // k for i in range(k + 1)]
    jobs = [(max(0, lo - halo), min(h, hi + halo), lo, hi)
            for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)]
    return np.concatenate(list(pool.map(lambda j: fn(*j), jobs)), axis=0)


# --- culling pre-pass ---------------------------------------------------------------------------
def cull_prepass(fr: _Frame, valid: np.ndarray, index_of: np.ndarray,
                 pool: ThreadPoolExecutor) -> tuple[np.ndarray, float]:
    """The paper's culling pre-pass: VAO with 8 samples at 1/8 resolution marks cells with no
    occlusion at all; reduced once more to 1/16, where a block is culled only when every 1/8
    cell it covers, and the ring of cells around it, saw none (a conservative reduction: it keeps
    small occluders near block borders). Returns (culled mask at full resolution, culled share).
    """
    h, w = valid.shape
    ch, cw = -(-h // CULL_BLOCK), -(-w // CULL_BLOCK)
    rows = np.minimum(np.arange(ch) * CULL_BLOCK + CULL_BLOCK // 2, h - 1)
    cols = np.minimum(np.arange(cw) * CULL_BLOCK + CULL_BLOCK // 2, w - 1)
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    rep_valid = valid[rr, cc]
    # A cell whose representative pixel is background but holds geometry is not trusted.
    vpad = np.zeros((ch * CULL_BLOCK, cw * CULL_BLOCK), bool)
    vpad[:h, :w] = valid
    cell_any = vpad.reshape(ch, CULL_BLOCK, cw, CULL_BLOCK).any(axis=(1, 3))
    open_cell = ~cell_any  # empty cells are open
    sel = rep_valid.ravel()
    if sel.any():
        items = index_of[rr.ravel()[sel], cc.ravel()[sel]]
        classes = ((rr.ravel()[sel] % 3) * 3 + (cc.ravel()[sel] % 3)).astype(np.int64)
        counts = np.full(len(items), CULL_SAMPLES, np.int64)
        vis = _run_groups(fr, items, classes, counts, pool, None, (0, 1))
        flat = open_cell.ravel()
        flat[np.flatnonzero(sel)] = vis >= CULL_OPEN
        open_cell = flat.reshape(ch, cw)
    # 1/16 blocks: 2x2 cells plus a one-cell ring must all be open.
    bh, bw = -(-ch // 2), -(-cw // 2)
    op = np.ones((bh * 2 + 2, bw * 2 + 2), bool)
    op[1:ch + 1, 1:cw + 1] = open_cell
    block_open = np.ones((bh, bw), bool)
    for dy in range(4):
        for dx in range(4):
            block_open &= op[dy:dy + 2 * bh:2, dx:dx + 2 * bw:2]
    full = np.repeat(np.repeat(block_open, 2 * CULL_BLOCK, 0), 2 * CULL_BLOCK, 1)[:h, :w]
    culled = full & valid
    share = float(culled.sum()) / max(int(valid.sum()), 1)
    return culled, share


# --- the pipeline -------------------------------------------------------------------------------
def compute_vao(depth: Any, camera: Any, settings: Settings | dict | None = None,
                normal: Any = None, color: Any = None,
                progress: Callable[[float], None] | None = None) -> VaoResult:
    """VAO++ on numpy. See docs/DESIGN.md for the contract; returns VaoResult(ao, stats)."""
    t_start = time.perf_counter()
    seconds: dict[str, float] = {}
    stages: dict[str, bool] = {}
    decisions: dict[str, str] = {}

    def lap(name: str, t0: float) -> float:
        t1 = time.perf_counter()
        seconds[name] = seconds.get(name, 0.0) + (t1 - t0)
        return t1

    if settings is None:
        settings = Settings()
    elif isinstance(settings, dict):
        settings = Settings(**settings)
    s = settings
    t0 = time.perf_counter()
    depth = as_float_image(depth, "depth", None)
    h, w = depth.shape
    camera = check_camera(camera, w, h)
    if normal is not None:
        normal = as_float_image(normal, "normal", (3, 4))[..., :3]
        if normal.shape[:2] != (h, w):
            raise InputError(f"normal is {normal.shape[1]}x{normal.shape[0]} but depth is {w}x{h}")
    lum = s.luminance
    if lum == "OFF":
        color = None  # never read (or even converted) when luminance sensitivity is off
    if color is not None:
        color = as_float_image(color, "color", (3, 4))
        if color.shape[:2] != (h, w):
            raise InputError(f"color is {color.shape[1]}x{color.shape[0]} but depth is {w}x{h}")
    if lum == "ON" and color is None:
        raise InputError("luminance sensitivity is on but no colour (Combined) pass was given")
    depth = depth.astype(F32, copy=False)
    valid = K.is_valid_depth(depth)
    n_valid = int(valid.sum())
    ao_raw = np.ones((h, w), F32)
    total_samples = 0
    prepass_samples = 0
    t0 = lap("prepare", t0)

    with ThreadPoolExecutor(max_workers=_workers()) as pool:
        if n_valid and s.intensity > 0:
            flat = np.flatnonzero(valid)
            rows, cols = np.divmod(flat, w)
            depth_flat = depth.ravel()
            normal_flat = normal.reshape(-1, 3) if normal is not None else None
            rec_lock = threading.Lock()
            rec_cache: list[np.ndarray] = []

            def reconstruct_all() -> np.ndarray:
                with rec_lock:  # computed once, only if some chunk needs it
                    if not rec_cache:
                        # Invalid depths become a finite stand-in; reconstruct_normals masks them.
                        full = view_positions(np.where(valid, depth, F32(1)), camera)
                        rec = K.reconstruct_normals(full, valid, camera.is_ortho)
                        rec_cache.append(rec.reshape(-1, 3)[flat])
                    return rec_cache[0]

            fx, fy, _, _ = camera.intrinsics(w, h)
            max_px = s.max_radius_fraction * h
            min_px = s.adaptive_min_fraction * h

            def prepare(lo: int, hi: int):
                f = flat[lo:hi]
                p = view_positions_at(depth_flat[f], rows[lo:hi], cols[lo:hi], w, h, camera)
                nv = normals_to_view(normal_flat[f], camera) if normal_flat is not None else None
                nrm, bad = K.prepare_normals(nv, p, camera.is_ortho,
                                             lambda: reconstruct_all()[lo:hi])
                c, rs = K.tangent_sphere(p, nrm, s.radius, fy, max_px, camera.is_ortho)
                r_px = K.projected_radius_px(c[:, 2], rs, min(fx, fy), camera.is_ortho)
                cnt = (K.adaptive_sample_count(r_px, s.quality, min_px) if s.adaptive
                       else np.full(len(f), s.quality, np.int32))
                return c, rs, r_px, cnt, bad

            parts = _parallel_ranges(pool, n_valid, prepare)
            c_all, rs_all, r_px, counts = (np.concatenate([q[i] for q in parts])
                                           for i in range(4))
            n_rec = sum(q[4] for q in parts)
            del parts
            stages["normals_reconstructed"] = n_rec > 0
            decisions["normals"] = ("reconstructed from depth" if normal is None else
                                    f"from the Normal pass ({n_rec} pixels reconstructed)")
            t0 = lap("normals", t0)

            index_of = np.full((h, w), -1, np.int64)
            index_of.ravel()[flat] = np.arange(n_valid)
            fr = _make_frame(depth, valid, c_all, rs_all, camera, s)
            del c_all, rs_all
            cutoff = max(s.min_radius_px, K.MIN_RADIUS_FLOOR_PX)
            active = r_px >= cutoff
            decisions["subpixel_cutoff"] = f"{int((~active).sum())} pixels below {cutoff:g} px"
            t0 = lap("prepare", t0)

            # Culling pre-pass.
            culling = s.culling
            if culling == "AUTO":
                if w * h >= AUTO_CULL_MIN_PIXELS:
                    culling = "CAREFUL"
                    decisions["culling"] = f"careful (auto: {w}x{h} >= {AUTO_CULL_MIN_PIXELS} px)"
                else:
                    culling = "OFF"
                    decisions["culling"] = (f"off (auto: {w}x{h} is below {AUTO_CULL_MIN_PIXELS}"
                                            " px, too small for the pre-pass to pay off)")
            else:
                decisions["culling"] = culling.lower()
            culled_c = np.zeros(n_valid, bool)
            stages["culling"] = culling != "OFF"
            if culling != "OFF":
                culled, share = cull_prepass(fr, valid, index_of, pool)
                prepass_samples = int(valid[CULL_BLOCK // 2::CULL_BLOCK,
                                            CULL_BLOCK // 2::CULL_BLOCK].sum()) * CULL_SAMPLES
                culled_c = culled[valid]
                decisions["culled_share"] = f"{share:.3f}"
                t0 = lap("cull", t0)

            # Sample counts: adaptive from the projected disc, careful culling's small set.
            stages["adaptive"] = bool(s.adaptive)
            if culling == "CAREFUL":
                counts = np.where(culled_c, np.minimum(counts, s.culling_samples), counts)
            run = active & ~culled_c if culling == "GREEDY" else active
            items = np.flatnonzero(run)
            classes = ((rows[items] % 3) * 3 + (cols[items] % 3)).astype(np.int16)
            cnt = counts[items].astype(np.int16)
            total_samples = int(cnt.sum())
            vis = _run_groups(fr, items, classes, cnt, pool, progress, (0.0, 0.9))
            raw_c = np.ones(n_valid, F32)
            raw_c[items] = vis
            ao_raw[valid] = raw_c
            stages["vao"] = True
            t0 = lap("vao", t0)
        else:
            stages["vao"] = False
            decisions["vao"] = ("skipped (no valid pixels)" if not n_valid
                                else "skipped (intensity 0)")

        # Low-pass filter matched to the 3x3 interleave, in row bands on the pool.
        stages["blur"] = s.blur != "OFF" and stages.get("vao", False)
        if stages["blur"]:
            src = ao_raw

            def blur_band(r0: int, r1: int, lo: int, hi: int) -> np.ndarray:
                a, d, v = src[r0:r1], depth[r0:r1], valid[r0:r1]
                if s.blur == "BASIC":
                    out = K.blur_basic(a, d, v, s.radius)
                else:
                    out = K.blur_enhanced(a, d, v, s.radius, s.blur_size, s.blur_sharpness)
                return out[lo - r0:hi - r0]

            halo = 1 if s.blur == "BASIC" else s.blur_size // 2
            ao_raw = _parallel_bands(pool, h, halo, blur_band)
            t0 = lap("blur", t0)


    ao = K.final_mapping(ao_raw, s.presence, s.power, s.intensity) if stages["vao"] else ao_raw
    ao = np.where(valid, ao, F32(1)).astype(F32)
    # Luminance sensitivity: the colour is read only here, and only when asked for.
    use_lum = False
    if lum == "ON":
        use_lum = True
        decisions["luminance"] = "on"
    elif lum == "AUTO":
        if color is None:
            decisions["luminance"] = "off (auto: no colour pass)"
        else:
            y = K.luminance(color, s.luminance_mode)
            start = s.luminance_threshold - s.luminance_width
            bright = int((valid & (y > start)).sum())
            use_lum = bright > 0
            decisions["luminance"] = (f"{'on' if use_lum else 'off'} (auto: {bright} pixels "
                                      f"brighter than {start:g})")
    else:
        decisions["luminance"] = "off"
    stages["luminance"] = use_lum
    if use_lum and stages["vao"]:
        y = K.luminance(color, s.luminance_mode)
        ao = K.luminance_sensitivity(ao, y, s.luminance_threshold, s.luminance_width,
                                     s.luminance_softness)
    ao = np.clip(ao, F32(0), F32(1)).astype(F32)
    lap("composite", t0)
    if progress is not None:
        progress(1.0)
    seconds["total"] = time.perf_counter() - t_start
    stats = make_stats("numpy", w, h, seconds, total_samples, prepass_samples, n_valid, stages,
                       decisions)
    return VaoResult(ao, stats)


def make_stats(backend: str, w: int, h: int, seconds: dict, total_samples: int,
               prepass_samples: int, n_valid: int, stages: dict, decisions: dict,
               **extra: Any) -> dict[str, Any]:
    """The stats dictionary both backends return (docs/DESIGN.md)."""
    return {
        "backend": backend,
        **extra,
        "width": w,
        "height": h,
        "seconds": seconds,
        "samples_per_pixel": total_samples / float(w * h),
        "samples_per_valid_pixel": total_samples / float(max(n_valid, 1)),
        "prepass_samples_per_pixel": prepass_samples / float(w * h),
        "valid_pixels": n_valid,
        "stages": stages,
        "decisions": decisions,
    }


def apply_vao(color: Any, ao: np.ndarray, settings: Settings | None = None) -> np.ndarray:
    """The image with VAO++ applied: color * (ao + tint * (1 - ao)); alpha unchanged."""
    s = settings or Settings()
    c = as_float_image(color, "color", (3, 4))
    a = np.asarray(ao, F32)
    if a.shape != c.shape[:2]:
        raise InputError(f"AO is {a.shape[1]}x{a.shape[0]} but the image is "
                         f"{c.shape[1]}x{c.shape[0]}")
    return K.apply_ao(c, a, s.tint)
