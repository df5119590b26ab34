"""Hard cases stay numerically stable: output finite and in [0, 1] with numpy warnings as errors
(pytest's filterwarnings=error turns every RuntimeWarning into a failure)."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vaopp_addon.core import Camera, Settings, compute_vao
from vaopp_addon.core.testscenes import look_at

SPECIAL = [np.nan, np.inf, -np.inf, 0.0, -1.0, 1e30, 1e-30, 1e10, 1e-6, 1e9, 3.0, 3.0001, 2.5,
           0.1, 50.0]


@st.composite
def hard_inputs(draw):
    h = draw(st.integers(1, 9))
    w = draw(st.integers(1, 11))
    dtype = draw(st.sampled_from([np.float16, np.float32, np.float64]))
    base = draw(st.sampled_from([1.0, 3.0, 40.0]))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    depth = base * (1 + 0.3 * rng.random((h, w)))
    k = draw(st.integers(0, h * w))
    idx = rng.choice(h * w, size=k, replace=True)
    depth.ravel()[idx] = rng.choice(SPECIAL, size=k)
    normal = rng.normal(size=(h, w, 3))
    kn = draw(st.integers(0, h * w))
    idx = rng.choice(h * w, size=kn, replace=True)
    normal.reshape(-1, 3)[idx] = rng.choice(
        np.array([[np.nan, 0, 0], [0, 0, 0], [1e-20, 0, 0], [0, 0, 1], [0, 0, -1], [np.inf, 1, 0],
                  [1, 0, 0.01]]), size=kn)
    with np.errstate(over="ignore", invalid="ignore"):
        depth = depth.astype(dtype)
        normal = normal.astype(dtype)
    use_normal = draw(st.booleans())
    ortho = draw(st.booleans())
    cam = Camera(type="ORTHO" if ortho else "PERSP", resolution_x=w, resolution_y=h,
                 lens=draw(st.sampled_from([8.0, 50.0, 300.0])),
                 ortho_scale=draw(st.sampled_from([0.01, 5.0, 1000.0])),
                 matrix_world=look_at((1, 2, 3), (0, 0, 0)))
    s = Settings(
        radius=draw(st.sampled_from([1e-6, 1e-3, 1.0, 1e3, 1e6])),
        quality=draw(st.sampled_from([2, 4, 8, 16, 32, 64])),
        adaptive=draw(st.booleans()),
        culling=draw(st.sampled_from(["OFF", "GREEDY", "CAREFUL", "AUTO"])),
        blur=draw(st.sampled_from(["OFF", "BASIC", "ENHANCED"])),
        depth_range_check=draw(st.booleans()),
        offscreen=draw(st.sampled_from(["OPEN", "CLAMP"])),
        luminance=draw(st.sampled_from(["OFF", "ON", "AUTO"])),
        min_radius_px=draw(st.sampled_from([0.0, 1.0])),
        presence=draw(st.sampled_from([0.0, 0.1, 1.0])),
        power=draw(st.sampled_from([0.1, 1.0, 10.0])),
    )
    color = rng.choice([0.0, 0.5, 2.0, np.nan, np.inf], size=(h, w, 4)).astype(np.float32)
    return depth, (normal if use_normal else None), cam, s, color


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(hard_inputs())
def test_hard_inputs_give_finite_ao_in_unit_range(case):
    depth, normal, cam, s, color = case
    res = compute_vao(depth, cam, s, normal=normal, color=color)
    assert res.ao.shape == depth.shape
    assert res.ao.dtype == np.float32
    assert np.all(np.isfinite(res.ao))
    assert res.ao.min() >= 0 and res.ao.max() <= 1
    d64 = depth.astype(np.float64)
    invalid = ~(np.isfinite(d64) & (d64 >= 1e-7) & (d64 < 1e9))
    assert np.all(res.ao[invalid] == 1)  # invalid pixels are left alone


def _grazing_scene(w, h, radius_scale):
    # A wedge of two planes at a grazing angle with near-plane depths.
    cam = Camera(resolution_x=w, resolution_y=h, lens=20, clip_start=1e-6)
    fx, fy, cx, cy = cam.intrinsics()
    v = (cy - (np.arange(h) + 0.5)) / fy
    depth = np.where(v[:, None] < 0, -1e-3 / np.minimum(v[:, None], -1e-12), 1e10)
    depth = np.broadcast_to(depth, (h, w)).astype(np.float32)
    return cam, depth


def test_near_plane_and_radius_extremes():
    cam, depth = _grazing_scene(33, 21, 1)
    for radius in (1e-6, 1e-4, 1.0, 1e6):
        for q in (2, 64):
            res = compute_vao(depth, cam, Settings(radius=radius, quality=q))
            assert np.all(np.isfinite(res.ao)) and res.ao.min() >= 0 and res.ao.max() <= 1


def test_one_pixel_image():
    cam = Camera(resolution_x=1, resolution_y=1)
    res = compute_vao(np.array([[2.0]], np.float32), cam, Settings())
    assert res.ao.shape == (1, 1) and res.ao[0, 0] == 1  # a lone pixel sees only itself
