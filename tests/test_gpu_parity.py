"""GPU path (GLSL through Blender's gpu module) against the numpy core, on synthetic scenes and the
hard cases, at several qualities with every feature on and off.

Tolerance from the brief: mean |delta| <= 1e-4 and 99.9th percentile <= 2e-3. On llvmpipe the two
agree bit for bit today; the tolerance leaves room for GPUs that fuse multiply-adds (a fused
floor(uc + ru * s) can move a sample to the neighbouring pixel for a few pixels).
Skips (with the reason) where no GPU context can be made, e.g. bpy 4.2 in background mode.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given
from hypothesis import settings as hsettings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from vaopp_addon.core import Camera, Settings, compute_vao
from vaopp_addon.core.testscenes import Scene, orthographic, perspective
from vaopp_addon.gpu import gpu_available

OK, REASON = gpu_available()
pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not OK, reason=f"no GPU path: {REASON}")]

W, H = 96, 64


def compute_gpu(*a, **k):
    from vaopp_addon.gpu import compute_vao_gpu

    return compute_vao_gpu(*a, **k)


def assert_parity(depth, cam, s, normal=None, color=None):
    ref = compute_vao(depth, cam, s, normal=normal, color=color)
    got = compute_gpu(depth, cam, s, normal=normal, color=color)
    assert got.ao.dtype == np.float32 and got.ao.shape == ref.ao.shape
    assert np.isfinite(got.ao).all()
    assert got.ao.min() >= 0 and got.ao.max() <= 1
    d = np.abs(got.ao.astype(np.float64) - ref.ao)
    assert d.mean() <= 1e-4, (s, d.mean())
    assert np.percentile(d, 99.9) <= 2e-3, (s, np.percentile(d, 99.9))
    # The statistics come from the GPU's own counts and must say the same.
    assert got.stats["backend"] == "gpu" and got.stats["gpu_renderer"]
    assert got.stats["stages"] == ref.stats["stages"]
    assert got.stats["samples_per_pixel"] == pytest.approx(ref.stats["samples_per_pixel"],
                                                           rel=1e-3, abs=1e-3)
    assert got.stats["valid_pixels"] == ref.stats["valid_pixels"]
    for k in ("culling", "luminance", "culled_share", "normals"):
        assert got.stats["decisions"].get(k) == ref.stats["decisions"].get(k), k
    return ref, got


def crease(kind="PERSP"):
    scene = Scene().plane((0, 0, 0), (0, 0, 1)).plane((0, 0, 0), (1, 0, 0))
    if kind == "ORTHO":
        return scene, orthographic((4, -5, 3), (0.6, 0, 0), W, H, ortho_scale=3)
    return scene, perspective((4, -5, 3), (0.6, 0, 0), W, H, lens=35)


def sphere_on_plane():
    scene = Scene().plane((0, 0, 0), (0, 0, 1)).sphere((0, 0, 0.7), 0.7)
    return scene, perspective((2.5, -3.0, 1.8), (0, 0, 0.4), W, H, lens=40)


def boxes(seed=3):
    rng = np.random.default_rng(seed)
    scene = Scene().plane((0, 0, 0), (0, 0, 1))
    for _ in range(7):
        lo = rng.uniform(-2, 2, 3) * (1, 1, 0)
        scene.box(tuple(lo), tuple(lo + rng.uniform(0.2, 1.0, 3)))
    return scene, perspective((4, -4, 3), (0, 0, 0.3), W, H, lens=30)


FEATURES = {
    "default": {},
    "plain": dict(adaptive=False, culling="OFF", blur="OFF", depth_range_check=False),
    "greedy_basic": dict(culling="GREEDY", blur="BASIC"),
    "careful8_noadapt": dict(culling="CAREFUL", culling_samples=8, adaptive=False),
    "clamp_power": dict(offscreen="CLAMP", power=2.0, presence=0.5, intensity=0.7,
                        blur_size=9, blur_sharpness=0.5, thickness=0.9),
}


@pytest.mark.parametrize("quality", [2, 8, 16, 64])
@pytest.mark.parametrize("feat", list(FEATURES))
@pytest.mark.parametrize("scene_fn", [crease, sphere_on_plane, boxes])
def test_parity_scenes(scene_fn, feat, quality):
    scene, cam = scene_fn()
    depth, nrm = scene.render(cam)
    s = Settings(quality=quality, radius=0.8, **FEATURES[feat])
    assert_parity(depth, cam, s, normal=nrm)
    if quality == 16:
        assert_parity(depth, cam, s)  # normals reconstructed from depth


@pytest.mark.skipif(not OK or "llvmpipe" not in REASON, reason="exactness holds on llvmpipe")
@pytest.mark.parametrize("feat", list(FEATURES))
def test_llvmpipe_is_bit_identical(feat):
    # On llvmpipe (no fused multiply-adds) the mirrored math must match numpy to the bit: any
    # difference means the GLSL and numpy functions drifted apart.
    for scene_fn in (crease, boxes):
        scene, cam = scene_fn()
        depth, nrm = scene.render(cam)
        s = Settings(radius=0.8, **FEATURES[feat])
        for normal in (nrm, None):
            ref = compute_vao(depth, cam, s, normal=normal)
            got = compute_gpu(depth, cam, s, normal=normal)
            if s.power != 1:
                # GLSL's pow is exp2(y * log2(x)), not correctly rounded as numpy's x ** 2:
                # the one place the two may differ in the last bits.
                assert np.abs(ref.ao - got.ao).max() <= 1e-6
            else:
                assert np.array_equal(ref.ao, got.ao), (feat, np.abs(ref.ao - got.ao).max())


@pytest.mark.parametrize("feat", ["default", "plain", "greedy_basic"])
def test_parity_ortho(feat):
    scene, cam = crease("ORTHO")
    depth, nrm = scene.render(cam)
    for quality in (4, 32):
        s = Settings(quality=quality, **FEATURES[feat])
        assert_parity(depth, cam, s, normal=nrm)
        assert_parity(depth, cam, s)


def test_parity_culling_auto_and_large_area():
    # AUTO culling decides from the size; at 96x64 it is off on both paths.
    scene, cam = boxes()
    depth, nrm = scene.render(cam)
    _, got = assert_parity(depth, cam, Settings(culling="AUTO"), normal=nrm)
    assert got.stats["decisions"]["culling"].startswith("off (auto")


@pytest.mark.parametrize("mode", ["LUMA", "VALUE"])
def test_parity_luminance(mode):
    scene, cam = sphere_on_plane()
    depth, nrm = scene.render(cam)
    rng = np.random.default_rng(5)
    color = rng.uniform(0, 1.5, (H, W, 4)).astype(np.float32)
    color[3, 3, 0] = np.nan
    color[4, 4, 1] = np.inf
    for lum in ("ON", "AUTO", "OFF"):
        s = Settings(luminance=lum, luminance_mode=mode, luminance_softness=2.5)
        assert_parity(depth, cam, s, normal=nrm, color=color)
    # AUTO with nothing bright: off on both paths.
    _, got = assert_parity(depth, cam, Settings(luminance="AUTO"), normal=nrm,
                           color=np.zeros((H, W, 3), np.float32))
    assert got.stats["stages"]["luminance"] is False


def test_parity_hard_depths_and_normals():
    scene, cam = boxes(seed=7)
    depth, nrm = scene.render(cam)
    rng = np.random.default_rng(11)
    depth = depth.copy()
    nrm = nrm.copy()
    bad = [np.nan, np.inf, -np.inf, 0.0, -1.0, 1e30, 1e-30, 1e10, 5e8]
    for i, v in enumerate(bad):
        r, c = rng.integers(0, H, 6), rng.integers(0, W, 6)
        depth[r, c] = v
        nrm[(r + i) % H, (c + 3) % W] = (np.nan, 0, 0) if i % 2 else (0, 0, 0)
    nrm[10:14, 10:30] *= -1  # back-facing normals
    nrm[20:22, 40:60] *= 1e-4  # too short: reconstructed
    for kw in ({}, FEATURES["plain"], FEATURES["greedy_basic"]):
        ref, got = assert_parity(depth, cam, Settings(**kw), normal=nrm)
        assert got.ao[~np.isfinite(depth) | (depth <= 0)].min() == 1.0


@pytest.mark.parametrize("radius", [1e-6, 1e-3, 0.05, 3.0, 1e3, 1e6])
def test_parity_radius_extremes(radius):
    scene, cam = sphere_on_plane()
    depth, nrm = scene.render(cam)
    assert_parity(depth, cam, Settings(radius=radius), normal=nrm)
    assert_parity(depth, cam, Settings(radius=radius, adaptive=False, blur="OFF"))


@pytest.mark.parametrize("tilt_deg", [1.0, 5.0, 89.0])
def test_parity_grazing_floor_stays_open(tilt_deg):
    t = np.radians(tilt_deg)
    cam = perspective((0, 0, 1.5), (0, np.cos(t) * 10, 1.5 - np.sin(t) * 10), W, H, lens=28)
    depth, nrm = Scene().plane((0, 0, 0), (0, 0, 1)).render(cam)
    _, got = assert_parity(depth, cam, Settings(), normal=nrm)
    assert got.ao.min() >= 1 - 1e-5
    _, got = assert_parity(depth, cam, Settings())
    assert got.ao.min() >= 1 - 1e-5


def test_parity_odd_sizes_and_empty_images():
    for w, h in ((1, 1), (7, 5), (33, 17)):
        cam = perspective((4, -5, 3), (0.6, 0, 0), w, h, lens=35)
        depth, nrm = crease()[0].render(cam)
        assert_parity(depth, cam, Settings(), normal=nrm)
    cam = Camera(resolution_x=W, resolution_y=H)
    sky = np.full((H, W), 1e10, np.float32)
    _, got = assert_parity(sky, cam, Settings())
    assert (got.ao == 1).all() and got.stats["stages"]["vao"] is False
    _, got = assert_parity(crease()[0].render(crease()[1])[0], crease()[1],
                           Settings(intensity=0.0))
    assert (got.ao == 1).all()


@pytest.mark.parametrize("mode", ["compute", "fragment"])
def test_parity_both_shader_modes(mode):
    # The default mode is chosen by measurement (docs/gpu.md); both must stay correct.
    scene, cam = sphere_on_plane()
    depth, nrm = scene.render(cam)
    for kw in ({}, FEATURES["plain"], FEATURES["greedy_basic"], dict(culling="CAREFUL")):
        s = Settings(**kw)
        ref = compute_vao(depth, cam, s, normal=nrm).ao
        got = compute_gpu(depth, cam, s, normal=nrm, mode=mode)
        assert got.stats["gpu_mode"] == mode
        d = np.abs(got.ao - ref)
        assert d.mean() <= 1e-4 and np.percentile(d, 99.9) <= 2e-3


def test_input_dtypes_and_errors():
    from vaopp_addon.core import InputError

    scene, cam = crease()
    depth, nrm = scene.render(cam)
    for dt in (np.float16, np.float64):
        assert_parity(depth.astype(dt), cam, Settings(), normal=nrm.astype(dt))
    with pytest.raises(InputError, match="depth must be"):
        compute_gpu(np.zeros((H, W), np.int32), cam)
    with pytest.raises(InputError, match="normal is"):
        compute_gpu(depth, cam, normal=nrm[:10])
    with pytest.raises(InputError, match="no colour"):
        compute_gpu(depth, cam, Settings(luminance="ON"))
    import gpu

    big = int(gpu.capabilities.max_texture_size_get())
    wide = Camera(resolution_x=big, resolution_y=1)
    with pytest.raises(InputError, match="larger than this GPU's textures allow"):
        compute_gpu(np.ones((1, big), np.float32), wide)


def test_deterministic_and_resources_reused():
    from vaopp_addon.gpu.pipeline import _shared

    scene, cam = boxes()
    depth, nrm = scene.render(cam)
    a = compute_gpu(depth, cam, Settings(), normal=nrm).ao
    runner = _shared().runner
    before = runner.allocations
    b = compute_gpu(depth, cam, Settings(), normal=nrm).ao
    assert np.array_equal(a, b)
    # Only the per-call input uploads allocate (depth + normals); pass outputs are pooled.
    assert runner.allocations - before == 2


SPECIAL = (np.nan, np.inf, -np.inf, 0.0, -1.0, 1e30, 1e-30, 1e10, 5e8)


@hsettings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_property_hard_inputs_match_numpy(data):
    h, w = data.draw(st.integers(1, 14)), data.draw(st.integers(1, 14))
    depth = data.draw(hnp.arrays(np.float32, (h, w), elements=st.floats(0.25, 40, width=32)))
    special = data.draw(hnp.arrays(np.int8, (h, w), elements=st.integers(-12, len(SPECIAL) - 1)))
    depth = np.where(special >= 0, np.asarray(SPECIAL, np.float32)[np.maximum(special, 0)], depth)
    ortho = data.draw(st.booleans())
    cam = Camera(type="ORTHO" if ortho else "PERSP", resolution_x=w, resolution_y=h,
                 ortho_scale=data.draw(st.sampled_from([0.01, 3.0, 500.0])))
    normal = None
    if data.draw(st.booleans()):
        normal = data.draw(hnp.arrays(np.float32, (h, w, 3),
                                      elements=st.sampled_from([0.0, 1.0, -1.0, 0.3, np.nan])))
    s = Settings(quality=data.draw(st.sampled_from([2, 4, 16])),
                 radius=data.draw(st.sampled_from([1e-6, 0.01, 1.0, 100.0, 1e6])),
                 adaptive=data.draw(st.booleans()),
                 culling=data.draw(st.sampled_from(["OFF", "GREEDY", "CAREFUL"])),
                 blur=data.draw(st.sampled_from(["OFF", "BASIC", "ENHANCED"])),
                 offscreen=data.draw(st.sampled_from(["OPEN", "CLAMP"])))
    ref, got = assert_parity(depth, cam, s, normal=normal)
    invalid = ~(np.isfinite(depth) & (depth > 0) & (depth < 1e9))
    assert (got.ao[invalid] == 1).all()
