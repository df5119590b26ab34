"""Known answers of the numpy core: open surfaces stay at 1, a 90 degree crease matches the free
volume of the tangent sphere (analytic cap and an independent grid integration)."""

import numpy as np
import pytest

from vaopp_addon.core import Camera, Settings, compute_vao
from vaopp_addon.core.testscenes import (
    Scene,
    camera_rays,
    cap_visibility,
    orthographic,
    perspective,
)

PURE = dict(quality=64, adaptive=False, culling="OFF", blur="BASIC", presence=0.0,
            depth_range_check=False, radius=1.0)


def world_points(cam, depth):
    o, d = camera_rays(cam)
    return o + d * depth[..., None].astype(float)


def grid_free_fraction(centre, rs, inside_free, n=81):
    """Independent check: fraction of a grid over the sphere's volume lying in free space."""
    g = (np.arange(n) + 0.5) / n * 2 - 1
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    m = x * x + y * y + z * z <= 1
    pts = np.stack([x[m], y[m], z[m]], -1) * rs + centre
    return float(inside_free(pts).mean())


@pytest.mark.parametrize("tilt_deg", [1.0, 3.0, 10.0, 30.0, 60.0, 89.0])
@pytest.mark.parametrize("kind", ["PERSP", "ORTHO"])
def test_open_floor_stays_unoccluded_at_every_angle(tilt_deg, kind):
    t = np.radians(tilt_deg)
    eye = (0.0, 0.0, 1.5)
    target = (0.0, np.cos(t) * 10, 1.5 - np.sin(t) * 10)
    cam = (perspective(eye, target, 160, 90, lens=28) if kind == "PERSP"
           else orthographic(eye, target, 160, 90, ortho_scale=6))
    depth, nrm = Scene().plane((0, 0, 0), (0, 0, 1)).render(cam)
    assert (depth < 1e9).sum() > 100
    for kw in (PURE, {}, dict(depth_range_check=True, blur="OFF")):
        ao = compute_vao(depth, cam, Settings(**kw), normal=nrm).ao
        assert ao.min() >= 1 - 1e-5, (kw, ao.min())
        # Reconstructed normals must not grey a plane either.
        ao = compute_vao(depth, cam, Settings(**kw)).ao
        assert ao.min() >= 1 - 1e-5, ("reconstructed", kw, ao.min())


def test_open_wall_stays_unoccluded():
    cam = perspective((0.3, -4, 1.2), (1.0, 0, 1.0), 120, 90, lens=20)
    depth, nrm = Scene().plane((0, 0, 0), (0, -1, 0)).render(cam)
    assert compute_vao(depth, cam, Settings(), normal=nrm).ao.min() >= 1 - 1e-5


@pytest.mark.parametrize("kind", ["PERSP", "ORTHO"])
def test_crease_matches_sphere_free_volume(kind):
    scene = Scene().plane((0, 0, 0), (0, 0, 1)).plane((0, 0, 0), (1, 0, 0))
    cam = (perspective((4, -5, 3), (0.6, 0, 0), 320, 240, lens=35) if kind == "PERSP"
           else orthographic((4, -5, 3), (0.6, 0, 0), 320, 240, ortho_scale=3))
    depth, nrm = scene.render(cam)
    ao = compute_vao(depth, cam, Settings(**PURE), normal=nrm).ao
    p = world_points(cam, depth)
    rs = 0.5
    for a in (0.1, 0.25, 0.4, 0.7, 1.5):
        on_floor = (np.abs(p[..., 0] - a) < 0.01) & (np.abs(p[..., 2]) < 1e-4) & (
            np.abs(p[..., 1]) < 0.5)
        assert on_floor.sum() >= 10
        got = float(ao[on_floor].mean())
        grid = grid_free_fraction(np.array([a, 0, rs]), rs, lambda q: q[:, 0] > 0)
        assert abs(grid - cap_visibility(a, rs)) < 0.01  # the two references agree
        assert got == pytest.approx(grid, abs=0.025), (a, got, grid)
    # Occluded near the crease, open far from it.
    near = (p[..., 0] < 0.1) & (np.abs(p[..., 2]) < 1e-4) & (depth < 1e9)
    # Far from the crease (and near enough that the 3x3 blur does not mix in the wall).
    far = (p[..., 0] > 0.6) & (np.abs(p[..., 2]) < 1e-4) & (np.abs(p[..., 1]) < 5)
    assert ao[near].mean() < 0.8
    assert ao[far].min() >= 1 - 1e-5


def test_sphere_on_plane_darkens_contact_only():
    cam = perspective((0, -5, 2), (0, 0, 0.5), 200, 150, lens=40)
    depth, nrm = Scene().plane((0, 0, 0), (0, 0, 1)).sphere((0, 0, 0.5), 0.5).render(cam)
    ao = compute_vao(depth, cam, Settings(**PURE), normal=nrm).ao
    p = world_points(cam, depth)
    floor = np.abs(p[..., 2]) < 1e-4
    r = np.hypot(p[..., 0], p[..., 1])
    assert ao[floor & (r > 0.55) & (r < 0.65)].mean() < 0.97  # contact shadow on the floor
    # Open floor far away (on the camera's side: behind the sphere, plain VAO without the depth
    # range check rightly shows the halo of an infinitely thick occluder).
    assert ao[floor & (r > 2.0) & (p[..., 1] < -1)].min() >= 1 - 1e-5
    top = (p[..., 2] > 0.95) & (depth < 1e9)
    assert ao[top].min() >= 1 - 1e-5  # top of the sphere is open


def test_background_only_is_white_and_costs_no_samples():
    cam = Camera(resolution_x=32, resolution_y=16)
    res = compute_vao(np.full((16, 32), 1e10, np.float32), cam, Settings())
    assert np.all(res.ao == 1)
    assert res.stats["samples_per_pixel"] == 0
    assert res.stats["stages"]["vao"] is False
