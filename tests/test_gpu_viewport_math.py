"""The viewport's camera model from a projection matrix, without Blender: intrinsics recovered
from Camera.projection_matrix match Camera.intrinsics (shift, sensor fit, pixel aspect, ortho),
and the numpy twin of the linearisation shader inverts the projection."""

import numpy as np
import pytest

from vaopp_addon.blender.viewport import intrinsics_from_projection, linearise_depth
from vaopp_addon.core import Camera


@pytest.mark.parametrize("kw", [
    dict(), dict(shift_x=0.2, shift_y=-0.1), dict(sensor_fit="VERTICAL", lens=85),
    dict(pixel_aspect_x=2.0), dict(type="ORTHO", ortho_scale=7.5, shift_x=-0.3),
    dict(type="ORTHO", ortho_scale=0.01, sensor_fit="VERTICAL"),
])
def test_intrinsics_from_projection(kw):
    cam = Camera(resolution_x=160, resolution_y=90, **kw)
    (fx, fy, cx, cy), ortho = intrinsics_from_projection(cam.projection_matrix(160, 90), 160, 90)
    assert ortho == cam.is_ortho
    assert np.allclose((fx, fy, cx, cy), cam.intrinsics(160, 90), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("kind", ["PERSP", "ORTHO"])
def test_linearise_inverts_the_projection(kind):
    cam = Camera(type=kind, resolution_x=8, resolution_y=4, clip_start=0.1, clip_end=100.0)
    p = cam.projection_matrix(8, 4)
    depth = np.linspace(0.2, 90, 32).reshape(4, 8)
    clip = p @ np.stack([np.zeros(32), np.zeros(32), -depth.ravel(), np.ones(32)])
    window = (clip[2] / clip[3] * 0.5 + 0.5).reshape(4, 8)[::-1]  # GL rows are bottom-up
    window[0, 0] = 1.0  # nothing drawn there
    got = linearise_depth(window.astype(np.float32), p)
    assert got.dtype == np.float32
    assert got[-1, 0] == 1e10
    mask = got < 1e9
    assert np.allclose(got[mask], depth[mask], rtol=2e-4 if kind == "PERSP" else 1e-5)
