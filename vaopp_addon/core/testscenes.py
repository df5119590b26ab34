"""Analytic scenes for tests and benchmarks: exact Depth and world Normal passes by ray casting
planes, boxes and spheres through a Camera (pure numpy, float64 inside, float32 out).

Depth is Blender's: distance along the camera's view axis; background 1e10, normal (0, 0, 0).
"""

from __future__ import annotations

import math

import numpy as np

from .camera import Camera

BACKGROUND = 1e10


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> tuple:
    """Row-major camera-to-world matrix of a camera at `eye` looking at `target` (Blender's
    camera looks along its local -z with +y up)."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    if abs(np.dot(f, up)) > 0.999999:
        up = np.array([0.0, 1.0, 0.0])
    x = np.cross(f, up)
    x /= np.linalg.norm(x)
    y = np.cross(x, f)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, -f, eye
    return tuple(map(tuple, m.tolist()))


def camera_rays(camera: Camera, width: int | None = None, height: int | None = None):
    """World-space origins and directions (H x W x 3) of the rays through pixel centres (rows
    top-down), directions scaled so that the distance along the view axis equals t."""
    w = width or camera.resolution_x
    h = height or camera.resolution_y
    fx, fy, cx, cy = camera.intrinsics(w, h)
    m = np.asarray(camera.matrix_world, float)
    r = camera.rotation()
    o = m[:3, 3]
    u = (np.arange(w) + 0.5 - cx) / fx
    v = (cy - (np.arange(h) + 0.5)) / fy
    uu, vv = np.meshgrid(u, v)
    if camera.is_ortho:
        local_o = np.stack([uu, vv, np.zeros_like(uu)], -1)
        local_d = np.broadcast_to(np.array([0.0, 0.0, -1.0]), local_o.shape)
        origins = o + local_o @ r.T
        dirs = np.broadcast_to(local_d @ r.T, local_o.shape).copy()
    else:
        local_d = np.stack([uu, vv, -np.ones_like(uu)], -1)
        origins = np.broadcast_to(o, local_d.shape).copy()
        dirs = local_d @ r.T
    return origins, dirs


class Scene:
    """Collects primitives and renders exact Depth and world Normal passes."""

    def __init__(self) -> None:
        self.prims: list = []

    def plane(self, point, normal, bounds=None) -> Scene:
        """Infinite plane (or clipped to an axis-aligned box `bounds` = (lo, hi))."""
        n = np.asarray(normal, float)
        self.prims.append(("plane", np.asarray(point, float), n / np.linalg.norm(n), bounds))
        return self

    def box(self, lo, hi) -> Scene:
        self.prims.append(("box", np.asarray(lo, float), np.asarray(hi, float)))
        return self

    def sphere(self, centre, radius) -> Scene:
        self.prims.append(("sphere", np.asarray(centre, float), float(radius)))
        return self

    def render(self, camera: Camera, width: int | None = None, height: int | None = None):
        """(depth H x W float32, normal H x W x 3 float32 world space)."""
        o, d = camera_rays(camera, width, height)
        best = np.full(o.shape[:2], np.inf)
        nrm = np.zeros(o.shape)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for prim in self.prims:
                t, n = getattr(self, "_hit_" + prim[0])(o, d, *prim[1:])
                m = np.isfinite(t) & (t > 1e-9) & (t < best)
                best = np.where(m, t, best)
                nrm = np.where(m[..., None], n, nrm)
        hit = np.isfinite(best)
        depth = np.where(hit, best, BACKGROUND)
        nrm = np.where(hit[..., None], nrm, 0.0)
        return depth.astype(np.float32), nrm.astype(np.float32)

    @staticmethod
    def _hit_plane(o, d, p, n, bounds):
        t = ((p - o) @ n) / (d @ n)
        if bounds is not None:
            x = o + d * t[..., None]
            lo, hi = (np.asarray(b, float) for b in bounds)
            inside = np.all((x >= lo - 1e-9) & (x <= hi + 1e-9), -1)
            t = np.where(inside, t, np.inf)
        return t, np.broadcast_to(n, d.shape)

    @staticmethod
    def _hit_box(o, d, lo, hi):
        t1 = (lo - o) / d
        t2 = (hi - o) / d
        tmin = np.minimum(t1, t2)
        tn = np.max(np.where(np.isnan(tmin), -np.inf, tmin), -1)
        tf = np.min(np.where(np.isnan(t1), np.inf, np.maximum(t1, t2)), -1)
        ok = (tn <= tf) & (tn > 0)
        axis = np.argmax(np.where(np.isnan(tmin), -np.inf, tmin), -1)
        n = np.zeros(d.shape)
        sgn = -np.sign(np.take_along_axis(d, axis[..., None], -1))
        np.put_along_axis(n, axis[..., None], sgn, -1)
        return np.where(ok, tn, np.inf), n

    @staticmethod
    def _hit_sphere(o, d, c, r):
        oc = o - c
        a = np.sum(d * d, -1)
        b = np.sum(d * oc, -1)
        disc = b * b - a * (np.sum(oc * oc, -1) - r * r)
        t = (-b - np.sqrt(np.maximum(disc, 0))) / a
        t = np.where(disc > 0, t, np.inf)
        x = o + d * t[..., None]
        return t, (x - c) / r


def perspective(eye, target, width=160, height=120, lens=35.0, **kw) -> Camera:
    return Camera(type="PERSP", lens=lens, resolution_x=width, resolution_y=height,
                  matrix_world=look_at(eye, target), **kw)


def orthographic(eye, target, width=160, height=120, ortho_scale=4.0, **kw) -> Camera:
    return Camera(type="ORTHO", ortho_scale=ortho_scale, resolution_x=width,
                  resolution_y=height, matrix_world=look_at(eye, target), **kw)


def cap_visibility(distance: float, rs: float) -> float:
    """Free volume fraction of a sphere of radius rs whose centre is `distance` from a plane
    that cuts it (analytic spherical cap); 1 when the plane misses the sphere."""
    h = rs - distance
    if h <= 0:
        return 1.0
    h = min(h, 2 * rs)
    cap = math.pi * h * h * (3 * rs - h) / 3
    return 1.0 - cap / (4.0 / 3.0 * math.pi * rs ** 3)
