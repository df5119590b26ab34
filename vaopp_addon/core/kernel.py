"""VAO++ math, one function per concept (pure numpy, float32).

``shaders/vaopp_lib.glsl`` mirrors these functions under the same names and with the same math;
change both together. Conventions (view space, rows top-down) are in ``camera.py``.

Numerical policy (the hard cases users hit with screen-space AO):
- A depth is valid when finite and DEPTH_MIN <= z < DEPTH_BACKGROUND. Invalid pixels get AO 1 and,
  when read as occluders, are open (OPEN_DEPTH: far behind every pipe).
- Pipes are computed for the ray through the centre of the pixel the sample lands in, so the pipe
  and the depth read there agree exactly: an open plane stays at 1 even at grazing angles (a
  nearest-pixel lookup with the unsnapped ray greys a grazing floor).
- All pipe arithmetic is relative to the sphere centre in units of the sphere radius, which keeps
  float32 accurate for any radius/depth ratio that projects to at least a pixel.
"""

from __future__ import annotations

import numpy as np

DEPTH_MIN = 1e-7  # below Blender's smallest clip_start (1e-6): such depths are garbage
DEPTH_BACKGROUND = 1e9  # Blender writes 1e10 for background pixels
OPEN_DEPTH = 1e20  # what invalid pixels read as; finite so (D - Cz) / Rs never overflows
MIN_RADIUS_FLOOR_PX = 1e-3  # the sub-pixel cutoff never goes below this (keeps 1/r_px finite)

F32 = np.float32


def dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product over the last axis of (..., 3) arrays (3x faster than np.sum(a * b, -1))."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def is_valid_depth(depth: np.ndarray) -> np.ndarray:
    """Mask of pixels with a usable depth (finite, positive, not background)."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(depth) & (depth >= DEPTH_MIN) & (depth < DEPTH_BACKGROUND)


def read_depth_buffer(depth: np.ndarray, valid: np.ndarray, offscreen: str) -> np.ndarray:
    """(H+2) x (W+2) float32 depth that the sample loop reads, with a 1-pixel border.

    Invalid pixels read as OPEN_DEPTH. The border is what off-screen samples (whose indices are
    clamped onto it) see: OPEN_DEPTH for the OPEN policy, the edge pixels for CLAMP.
    """
    d = np.where(valid, depth, F32(OPEN_DEPTH)).astype(F32, copy=False)
    mode = "edge" if offscreen == "CLAMP" else "constant"
    if mode == "edge":
        return np.pad(d, 1, mode="edge")
    return np.pad(d, 1, mode="constant", constant_values=F32(OPEN_DEPTH))


def reconstruct_normals(pos: np.ndarray, valid: np.ndarray, ortho: bool) -> np.ndarray:
    """View-space normals from view-space positions (H x W x 3), facing the camera.

    For each axis the side (left/right, up/down) whose depth continues the surface best is used:
    the one whose linear extrapolation from two pixels away predicts this pixel's depth best.
    This keeps normals of smooth surfaces smooth (no faceting from one-sided differences) and does
    not mix surfaces across depth edges. Pixels with no usable neighbour face the camera.
    """
    h, w, _ = pos.shape
    z = np.where(valid, pos[..., 2], np.float32(np.inf))
    pp = np.pad(pos, ((2, 2), (2, 2), (0, 0)), mode="edge")
    zp = np.pad(z, 2, mode="constant", constant_values=np.inf)

    def side_diff(axis: int):
        # Differences toward +1 and -1 neighbours along axis, and how well each side continues.
        def sl(off):
            if axis == 1:
                return (slice(2, 2 + h), slice(2 + off, 2 + off + w))
            return (slice(2 + off, 2 + off + h), slice(2, 2 + w))

        z0 = zp[sl(0)]
        zf, zff, zb, zbb = zp[sl(1)], zp[sl(2)], zp[sl(-1)], zp[sl(-2)]
        with np.errstate(invalid="ignore"):
            # Extrapolation error of each side; inf where that side is missing.
            ef = np.abs(2 * zf - zff - z0)
            eb = np.abs(2 * zb - zbb - z0)
            # One-pixel difference as fallback when the second neighbour is missing.
            ef = np.where(np.isfinite(ef), ef, np.abs(zf - z0) * 4)
            eb = np.where(np.isfinite(eb), eb, np.abs(zb - z0) * 4)
        use_f = ef <= eb
        ok = np.isfinite(np.where(use_f, ef, eb))
        df = pp[sl(1)] - pp[sl(0)]
        db = pp[sl(0)] - pp[sl(-1)]
        d = np.where(use_f[..., None], df, db)
        return d, ok

    dx, okx = side_diff(1)  # toward +column (right)
    dy, oky = side_diff(0)  # toward +row (down)
    with np.errstate(over="ignore", invalid="ignore"):
        # Huge depth steps can overflow |n|^2 in float32: such pixels fail `ok` below.
        n = np.cross(dx, dy).astype(np.float32)
        ln = np.sqrt(dot3(n, n))
    ok = okx & oky & valid & (ln > 0) & np.isfinite(ln)
    view = _view_dirs(pos, ortho)
    n = np.where(ok[..., None], n / np.where(ok, ln, 1)[..., None], -view)
    return orient_normals(n, view)


def _view_dirs(pos: np.ndarray, ortho: bool) -> np.ndarray:
    """Unit vectors from the camera toward each point (ortho: +z); any shape (..., 3)."""
    if ortho:
        v = np.zeros_like(pos)
        v[..., 2] = 1
        return v
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        # Valid pixels have z >= DEPTH_MIN, so ln > 0; invalid ones are masked by the callers.
        return (pos * (F32(1) / np.sqrt(dot3(pos, pos)))[..., None]).astype(F32, copy=False)


def orient_normals(n: np.ndarray, view: np.ndarray) -> np.ndarray:
    """Flip normals that face away from the camera (back faces, flipped meshes)."""
    with np.errstate(invalid="ignore"):
        flip = dot3(n, view) > 0
    return np.where(flip[..., None], -n, n).astype(np.float32, copy=False)


def prepare_normals(normal_c: np.ndarray | None, pos_c: np.ndarray, ortho: bool,
                    reconstruct) -> tuple[np.ndarray, int]:
    """Unit view-space normals (N x 3) for the valid pixels: the pass where it is usable,
    reconstructed from depth where it is missing, NaN or (near) zero. ``reconstruct()`` returns
    the reconstructed normals of the same pixels (computed only when needed).
    Returns (normals, number reconstructed).

    Same result as normalising, then orient_normals: the facing test only needs the sign of
    n . p (n . z for ortho), so one scale factor (+-1/|n|) per pixel does both.
    """
    if normal_c is None:
        return reconstruct(), len(pos_c)
    n = normal_c.astype(np.float32, copy=False)
    with np.errstate(invalid="ignore", over="ignore"):
        ln = np.sqrt(dot3(n, n))
        usable = np.isfinite(ln) & (ln > 1e-3)
        facing = n[:, 2] if ortho else dot3(n, pos_c)
        flip = facing > 0
    scale = np.where(usable, F32(1) / np.where(usable, ln, F32(1)), F32(0))
    scale = np.where(flip, -scale, scale)
    n_bad = int(len(usable) - usable.sum())
    if n_bad:  # zero the unusable ones first: inf * 0 would be NaN
        n = np.where(usable[:, None], n, F32(0))
    nn = n * scale[:, None]
    if n_bad:
        nn = np.where(usable[:, None], nn, reconstruct())
    return nn.astype(np.float32, copy=False), n_bad


def tangent_sphere(p: np.ndarray, n: np.ndarray, radius: float, fy: float, max_radius_px: float,
                   ortho: bool):
    """Centre C and radius Rs of the tangent sphere at points p with normals n (N x 3 arrays).

    Rs = radius / 2 (the user's Radius is the diameter, as shipped), reduced where the sphere
    would project larger than max_radius_px: perspective r_px = fy * Rs / Cz with
    Cz = pz + nz * Rs, solved for Rs; the bound also keeps Cz > 0 (sphere in front of the camera).
    """
    rs = np.full(p.shape[0], F32(0.5 * radius), F32)
    if ortho:
        rs = np.minimum(rs, F32(max_radius_px / fy))
    else:
        toward = np.maximum(-n[:, 2], F32(0))
        cap = F32(max_radius_px) * p[:, 2] / (F32(fy) + F32(max_radius_px) * toward)
        rs = np.minimum(rs, cap)
    c = p + n * rs[:, None]
    return c.astype(F32), rs


def projected_radius_px(cz: np.ndarray, rs: np.ndarray, f: float, ortho: bool) -> np.ndarray:
    """Radius in pixels of the sample disc (through C, facing the camera) on screen."""
    if ortho:
        return (F32(f) * rs).astype(F32)
    return (F32(f) * rs / cz).astype(F32)


def adaptive_sample_count(r_px: np.ndarray, quality: int, min_radius_px: float) -> np.ndarray:
    """Samples per pixel from the projected disc area (the talk's rule): the fewest (4) at or
    below min_radius_px, doubling each time the disc area doubles, capped at quality.

    The shipped 2.0 code doubles the count when the radius doubles (area x4); we follow the talk,
    which states the goal (constant sample density on screen), with the size as a setting.
    """
    lo = min(4, quality)
    ratio = (r_px / F32(max(min_radius_px, 1e-6))) ** 2
    with np.errstate(divide="ignore"):
        steps = np.floor(np.log2(np.maximum(ratio, F32(1)))).astype(np.int32)
    count = lo * (2 ** np.minimum(steps, 5))
    return np.minimum(count, quality).astype(np.int32)


EPS32 = float(np.finfo(np.float32).eps)


def depth_tolerance(cz: np.ndarray, inv_rs: np.ndarray) -> np.ndarray:
    """Rounding allowance (in Rs units) added to (D - Cz) / Rs. Without it an open plane seen
    at a grazing angle reads ~1e-6 occluded (float32 rounding of D, Cz and of where the snapped
    ray crosses the disc, magnified by the steep depth gradient), which Presence (slope -> inf at
    AO = 1) turns into ~1e-3. 1e-3 Rs (0.5 mm for a 1 m Radius) is far below visible detail."""
    return F32(8 * EPS32) * cz * inv_rs + F32(1e-3)


def thickness_falloff(t: np.ndarray, thickness: float) -> np.ndarray:
    """Fraction of a pipe still free when the surface is in front of the pipe's entry.

    t = (D - entry) / Rs < 0 there, so the occluder is d = -t * Rs = -t / 2 * Radius in front;
    the talk's s(d) = u / max(u, d / Radius) gives free = 1 - 2u / max(-t, 2u) (0 for t >= 0).
    """
    two_u = F32(2 * thickness)
    return F32(1) - two_u / np.maximum(-t, two_u)


def pipe_free_length(t: np.ndarray, pipe: np.ndarray, depth_range_check: bool,
                     thickness: float) -> np.ndarray:
    """Free length of a pipe (in Rs units): the part in front of the surface, plus, with the
    depth range check, the thickness falloff for surfaces in front of the pipe."""
    free = np.minimum(np.maximum(t, F32(0)), pipe)
    if depth_range_check:
        free += pipe * thickness_falloff(t, thickness)
    return free


def pixel_ray(fu, fv, ifx, rx0, ify, ry0):
    """Unit direction (gx, gy, g) of the perspective ray through padded pixel (fu, fv):
    rx = fu / fx + rx0, ry = ry0 - fv / fy, g = 1 / |(rx, ry, 1)|."""
    rx = fu * ifx + rx0
    ry = ry0 - fv * ify
    g = F32(1) / np.sqrt(F32(1) + rx * rx + ry * ry)
    return rx * g, ry * g, g


def pipe_segment(sx, sy, gx, gy, g, dz, ortho: bool):
    """The pipe of the ray through a pixel centre: (t, pipe) in units of Rs.

    (sx, sy): where the ray crosses the disc plane, relative to C in units of Rs (the snapped
    sample). (gx, gy, g): the ray's unit direction is (gx, gy, g) with g = 1/|(rx, ry, 1)|.
    dz = (D - Cz) / Rs. Perspective: w = sigma . r_hat_xy, half chord sqrt(1 - |s|^2 + w^2);
    orthographic rays are parallel to z (w = 0, g = 1). A ray missing the sphere has pipe 0.
    """
    if ortho:
        k2 = F32(1) - sx * sx - sy * sy
        sk = np.sqrt(np.maximum(k2, F32(0)))
        return dz + sk, sk + sk
    w = sx * gx + sy * gy
    k2 = F32(1) - sx * sx - sy * sy + w * w
    sk = np.sqrt(np.maximum(k2, F32(0)))
    return dz + (w + sk) * g, (sk + sk) * g


def blur_weights_ok(d_tap: np.ndarray, d_centre: np.ndarray, radius: float) -> np.ndarray:
    """Depth-aware filter test: a tap is used when its depth is within Radius of the centre."""
    return np.abs(d_tap - d_centre) <= F32(radius)


def blur_basic(ao: np.ndarray, depth: np.ndarray, valid: np.ndarray, radius: float) -> np.ndarray:
    """Depth-aware 3x3 box: exactly removes the 3x3 interleave pattern on flat regions."""
    h, w = ao.shape
    a = np.pad(ao, 1, mode="edge")
    dc = np.where(valid, depth, F32(OPEN_DEPTH))
    d = np.pad(dc, 1, mode="constant", constant_values=F32(OPEN_DEPTH))
    acc = np.zeros((h, w), F32)
    wsum = np.zeros((h, w), F32)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            m = blur_weights_ok(d[dy:dy + h, dx:dx + w], dc, radius).astype(F32)
            acc += m * a[dy:dy + h, dx:dx + w]
            wsum += m
    out = acc / np.maximum(wsum, F32(1))
    return np.where(valid, out, F32(1)).astype(F32)


def gaussian_taps(size: int, sharpness: float) -> np.ndarray:
    """Normalised 1D Gaussian of `size` taps, sigma = size / (2 * sharpness)."""
    sigma = size / (2.0 * sharpness)
    x = np.arange(size) - size // 2
    k = np.exp(-0.5 * (x / sigma) ** 2)
    return (k / k.sum()).astype(F32)


def _blur_pass(ao, depth, valid, radius, taps, axis):
    h, w = ao.shape
    r = len(taps) // 2
    pad = ((r, r), (0, 0)) if axis == 0 else ((0, 0), (r, r))
    a = np.pad(ao, pad, mode="edge")
    dv = np.where(valid, depth, F32(OPEN_DEPTH))
    d = np.pad(dv, pad, mode="constant", constant_values=F32(OPEN_DEPTH))
    acc = np.zeros((h, w), F32)
    wsum = np.zeros((h, w), F32)
    for i, k in enumerate(taps):
        sl = (slice(i, i + h), slice(None)) if axis == 0 else (slice(None), slice(i, i + w))
        m = blur_weights_ok(d[sl], dv, radius).astype(F32) * k
        acc += m * a[sl]
        wsum += m
    out = acc / np.maximum(wsum, F32(1e-30))
    return np.where(valid, out, F32(1)).astype(F32)


def blur_enhanced(ao: np.ndarray, depth: np.ndarray, valid: np.ndarray, radius: float,
                  size: int, sharpness: float) -> np.ndarray:
    """Depth-aware separable Gaussian (horizontal then vertical)."""
    taps = gaussian_taps(size, sharpness)
    return _blur_pass(_blur_pass(ao, depth, valid, radius, taps, 1), depth, valid, radius, taps, 0)


def final_mapping(ao: np.ndarray, presence: float, power: float, intensity: float) -> np.ndarray:
    """Presence (blend toward 1 - sqrt(1 - a^2)), power, intensity; result clamped to [0, 1]."""
    a = np.clip(ao, F32(0), F32(1))
    if presence > 0:
        a = a + F32(presence) * ((F32(1) - np.sqrt(F32(1) - a * a)) - a)
    if power != 1:
        a = a ** F32(power)
    if intensity != 1:
        a = F32(1) - F32(intensity) * (F32(1) - a)
    return np.clip(a, F32(0), F32(1)).astype(F32)


def luminance(rgb: np.ndarray, mode: str) -> np.ndarray:
    """Luma (0.299, 0.587, 0.114) or HSV value (max of R, G, B); NaN/inf colour reads as 0."""
    c = np.nan_to_num(rgb[..., :3].astype(F32, copy=False), nan=0.0, posinf=0.0, neginf=0.0)
    if mode == "VALUE":
        return np.max(c, axis=-1)
    return (F32(0.299) * c[..., 0] + F32(0.587) * c[..., 1] + F32(0.114) * c[..., 2]).astype(F32)


def luminance_sensitivity(ao: np.ndarray, y: np.ndarray, threshold: float, width: float,
                          softness: float) -> np.ndarray:
    """AO' = lerp(1, AO, n), n = 1 - x^k, x = clamp((Y - (thr - w)) / (2w), 0, 1)."""
    x = np.clip((y - F32(threshold - width)) / F32(2 * width), F32(0), F32(1))
    n = F32(1) - x ** F32(softness)
    # lerp(1, AO, n) written so that n = 1 returns AO bit for bit.
    return (ao + (F32(1) - n) * (F32(1) - ao)).astype(F32)


def apply_ao(color: np.ndarray, ao: np.ndarray, tint) -> np.ndarray:
    """image * (AO + tint * (1 - AO)) on RGB; alpha (if any) unchanged."""
    out = color.astype(F32, copy=True)
    t = np.asarray(tint, F32)
    factor = ao[..., None] + t * (F32(1) - ao[..., None])
    out[..., :3] *= factor
    return out
