"""Camera model built from Blender's own camera fields (pure numpy, no bpy).

Conventions used by the whole core (numpy and GLSL alike):
- Images are H x W arrays with row 0 at the TOP (OpenImageIO order). Pixel (row r, column c)
  has its centre at u = c + 0.5 (right), v = r + 0.5 (down).
- "View space" here is x right, y up, z = depth forward (Blender's Depth pass: distance along the
  view axis, positive). Blender's camera space has -z forward; ``normals_to_view`` converts.
- A perspective ray through pixel centre (u, v) is t * (rx, ry, 1) with t the depth:
  rx = (u - cx) / fx, ry = (cy - v) / fy. An orthographic ray is (ox, oy) + t * (0, 0, 1) with
  ox = (u - cx) / fx, oy = (cy - v) / fy (fx, fy in pixels per scene unit).

The projection follows Blender's BKE_camera_params_compute_viewplane: sensor fit (AUTO picks the
larger of width*aspect_x and height*aspect_y), shift in units of the fitted dimension, pixel aspect.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

CAMERA_FIELDS = ("type", "lens", "sensor_width", "sensor_height", "sensor_fit", "shift_x",
                 "shift_y", "ortho_scale", "clip_start", "clip_end", "matrix_world",
                 "resolution_x", "resolution_y", "pixel_aspect_x", "pixel_aspect_y")


class CameraError(ValueError):
    """The camera description is missing a field or has an impossible value."""


def _identity() -> list[list[float]]:
    return [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)]


@dataclass(frozen=True)
class Camera:
    """Blender's camera fields. ``matrix_world`` is row-major 4x4, camera to world."""

    type: str = "PERSP"
    lens: float = 50.0
    sensor_width: float = 36.0
    sensor_height: float = 24.0
    sensor_fit: str = "AUTO"
    shift_x: float = 0.0
    shift_y: float = 0.0
    ortho_scale: float = 6.0
    clip_start: float = 0.1
    clip_end: float = 1000.0
    matrix_world: tuple = field(default_factory=lambda: tuple(map(tuple, _identity())))
    resolution_x: int = 1920
    resolution_y: int = 1080
    pixel_aspect_x: float = 1.0
    pixel_aspect_y: float = 1.0

    def __post_init__(self) -> None:
        t = str(self.type).upper()
        if t not in ("PERSP", "ORTHO"):
            raise CameraError(f"camera type {self.type!r} is not supported (PERSP or ORTHO; "
                              "panoramic cameras have no planar projection)")
        object.__setattr__(self, "type", t)
        fit = str(self.sensor_fit).upper()
        if fit not in ("AUTO", "HORIZONTAL", "VERTICAL"):
            raise CameraError(f"camera sensor_fit {self.sensor_fit!r} is not AUTO, HORIZONTAL "
                              "or VERTICAL")
        object.__setattr__(self, "sensor_fit", fit)
        for name in ("lens", "sensor_width", "sensor_height", "ortho_scale", "clip_start",
                     "pixel_aspect_x", "pixel_aspect_y"):
            v = getattr(self, name)
            try:
                v = float(v)
            except (TypeError, ValueError) as exc:
                raise CameraError(f"camera {name} must be a number, got {v!r}") from exc
            if not (math.isfinite(v) and v > 0):
                raise CameraError(f"camera {name} must be a positive finite number, got {v!r}")
            object.__setattr__(self, name, v)
        for name in ("shift_x", "shift_y", "clip_end"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise CameraError(f"camera {name} must be finite, got {v!r}")
            object.__setattr__(self, name, v)
        for name in ("resolution_x", "resolution_y"):
            v = getattr(self, name)
            if int(v) != v or int(v) < 1:
                raise CameraError(f"camera {name} must be a positive integer, got {v!r}")
            object.__setattr__(self, name, int(v))
        m = np.asarray(self.matrix_world, dtype=np.float64)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise CameraError("camera matrix_world must be a finite 4x4 matrix (row-major)")
        r = m[:3, :3]
        scale = np.linalg.norm(r, axis=0)
        if np.any(scale < 1e-12):
            raise CameraError("camera matrix_world has a degenerate rotation")
        object.__setattr__(self, "matrix_world", tuple(map(tuple, m.tolist())))

    # --- construction -------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Camera:
        if not isinstance(d, dict):
            raise CameraError("camera JSON must be an object")
        unknown = set(d) - set(CAMERA_FIELDS)
        if unknown:
            raise CameraError(f"camera has unknown field(s): {', '.join(sorted(unknown))}")
        return cls(**d)

    @classmethod
    def from_json(cls, path: str | Path) -> Camera:
        try:
            d = json.loads(Path(path).read_text())
        except OSError as exc:
            raise CameraError(f"cannot read camera file {path}: {exc.strerror}") from exc
        except json.JSONDecodeError as exc:
            raise CameraError(f"camera file {path} is not valid JSON: {exc.msg} "
                              f"(line {exc.lineno})") from exc
        return cls.from_dict(d)

    def to_dict(self) -> dict[str, Any]:
        return {k: (list(map(list, self.matrix_world)) if k == "matrix_world" else getattr(self, k))
                for k in CAMERA_FIELDS}

    def with_resolution(self, width: int, height: int) -> Camera:
        d = self.to_dict()
        d.update(resolution_x=width, resolution_y=height)
        return Camera.from_dict(d)

    # --- projection -----------------------------------------------------------------------------
    @property
    def is_ortho(self) -> bool:
        return self.type == "ORTHO"

    def intrinsics(self, width: int | None = None, height: int | None = None):
        """(fx, fy, cx, cy) in pixels for an image of width x height (default: the resolution).

        Perspective: u = fx * x / z + cx. Orthographic: u = fx * x + cx (fx in px per unit).
        """
        w = float(width or self.resolution_x)
        h = float(height or self.resolution_y)
        aspx, aspy = self.pixel_aspect_x, self.pixel_aspect_y
        ycor = aspy / aspx
        if self.sensor_fit == "AUTO":
            fit = "HORIZONTAL" if aspx * w >= aspy * h else "VERTICAL"
            sensor = self.sensor_width
        else:
            fit = self.sensor_fit
            sensor = self.sensor_height if fit == "VERTICAL" else self.sensor_width
        viewfac = w if fit == "HORIZONTAL" else ycor * h
        # Size of one pixel (x) on the view plane at depth 1 (perspective) or absolute (ortho).
        pixsize = (self.ortho_scale if self.is_ortho else sensor / self.lens) / viewfac
        fx = 1.0 / pixsize
        fy = 1.0 / (pixsize * ycor)
        # Shift moves the view plane by shift * viewfac pixels (x in pixels, y in ycor-pixels).
        cx = 0.5 * w - self.shift_x * viewfac
        cy = 0.5 * h + self.shift_y * viewfac / ycor
        return fx, fy, cx, cy

    def rotation(self) -> np.ndarray:
        """Camera-to-world rotation (3x3, columns normalised so scaled cameras work)."""
        r = np.asarray(self.matrix_world, dtype=np.float64)[:3, :3]
        return r / np.linalg.norm(r, axis=0, keepdims=True)

    def projection_matrix(self, width: int | None = None, height: int | None = None) -> np.ndarray:
        """OpenGL-style projection matrix (Blender camera space, -z forward), as
        ``camera.calc_matrix_camera`` returns; used by the GPU path and tests."""
        w = float(width or self.resolution_x)
        h = float(height or self.resolution_y)
        fx, fy, cx, cy = self.intrinsics(width, height)
        n, f = self.clip_start, max(self.clip_end, self.clip_start * 1.0001)
        p = np.zeros((4, 4))
        if self.is_ortho:
            p[0, 0] = 2 * fx / w
            p[1, 1] = 2 * fy / h
            p[0, 3] = (2 * cx / w) - 1
            p[1, 3] = 1 - (2 * cy / h)
            p[2, 2] = -2 / (f - n)
            p[2, 3] = -(f + n) / (f - n)
            p[3, 3] = 1
        else:
            p[0, 0] = 2 * fx / w
            p[1, 1] = 2 * fy / h
            p[0, 2] = 1 - 2 * cx / w
            p[1, 2] = 2 * cy / h - 1
            p[2, 2] = -(f + n) / (f - n)
            p[2, 3] = -2 * f * n / (f - n)
            p[3, 2] = -1
        return p


def view_positions(depth: np.ndarray, camera: Camera) -> np.ndarray:
    """H x W x 3 float32 view-space positions (x right, y up, z = depth) from a Depth pass."""
    h, w = depth.shape
    fx, fy, cx, cy = camera.intrinsics(w, h)
    z = depth.astype(np.float32, copy=False)
    ox = ((np.arange(w, dtype=np.float64) + 0.5 - cx) / fx).astype(np.float32)
    oy = ((cy - (np.arange(h, dtype=np.float64) + 0.5)) / fy).astype(np.float32)
    out = np.empty((h, w, 3), np.float32)
    if camera.is_ortho:
        out[..., 0] = ox[None, :]
        out[..., 1] = oy[:, None]
    else:
        out[..., 0] = ox[None, :] * z
        out[..., 1] = oy[:, None] * z
    out[..., 2] = z
    return out


def view_positions_at(depth_c: np.ndarray, rows: np.ndarray, cols: np.ndarray, width: int,
                      height: int, camera: Camera) -> np.ndarray:
    """N x 3 float32 view-space positions of the pixels (rows, cols) with depths depth_c."""
    fx, fy, cx, cy = camera.intrinsics(width, height)
    z = depth_c.astype(np.float32, copy=False)
    ox = ((cols + 0.5 - cx) / fx).astype(np.float32)
    oy = ((cy - (rows + 0.5)) / fy).astype(np.float32)
    if not camera.is_ortho:
        ox = ox * z
        oy = oy * z
    return np.stack([ox, oy, z], axis=-1)


def normals_to_view(normal_world: np.ndarray, camera: Camera) -> np.ndarray:
    """World-space normals (..., 3) to view space (x right, y up, z forward), float32.

    Blender camera space = R^T * world (R the camera rotation), with -z forward; we flip z.
    """
    r = camera.rotation().astype(np.float32)
    n = normal_world.astype(np.float32, copy=False)
    # (R^T n)_j = sum_i n_i R_ij; written out (a BLAS call on N x 3 is slower and threads).
    out = np.empty(n.shape, np.float32)
    for j, sign in ((0, 1.0), (1, 1.0), (2, -1.0)):
        out[..., j] = (n[..., 0] * (sign * r[0, j]) + n[..., 1] * (sign * r[1, j])
                       + n[..., 2] * (sign * r[2, j]))
    return out
