"""Pipeline behaviour: determinism, symmetry, every stage on/off, only-what-is-needed, errors."""

import itertools

import numpy as np
import pytest

from vaopp_addon.core import Camera, InputError, Settings, apply_vao, compute_vao
from vaopp_addon.core import kernel as K
from vaopp_addon.core.testscenes import Scene, perspective


@pytest.fixture(scope="module")
def room():
    cam = perspective((2.5, -4.0, 1.8), (0.2, 0.5, 0.4), 120, 80, lens=28)
    scene = (Scene().plane((0, 0, 0), (0, 0, 1)).plane((0, 1, 0), (0, -1, 0))
             .plane((-1, 0, 0), (1, 0, 0)).box((-0.5, -0.5, 0), (0.3, 0.2, 0.6))
             .sphere((0.9, -0.6, 0.35), 0.35))
    depth, nrm = scene.render(cam)
    return cam, depth, nrm


def test_deterministic_bit_identical(room):
    cam, depth, nrm = room
    a = compute_vao(depth, cam, Settings(), normal=nrm).ao
    b = compute_vao(depth.copy(), cam, Settings(), normal=nrm.copy()).ao
    assert a.tobytes() == b.tobytes()


def test_mirrored_scene_gives_mirrored_ao():
    # A scene symmetric about the camera's vertical plane; its mirror image is itself, so the
    # AO of the mirrored input must be the mirrored AO (up to the interleave pattern, which the
    # blur removes). Compare against the mirrored input rendered directly.
    cam = perspective((0.0, -4.0, 1.5), (0.0, 0.0, 0.5), 96, 64, lens=30)
    scene = (Scene().plane((0, 0, 0), (0, 0, 1)).plane((0, 1, 0), (0, -1, 0))
             .box((-1.4, -0.4, 0), (-0.6, 0.4, 0.8)).sphere((0.8, -0.3, 0.4), 0.4))
    mirror = (Scene().plane((0, 0, 0), (0, 0, 1)).plane((0, 1, 0), (0, -1, 0))
              .box((0.6, -0.4, 0), (1.4, 0.4, 0.8)).sphere((-0.8, -0.3, 0.4), 0.4))
    d1, n1 = scene.render(cam)
    d2, n2 = mirror.render(cam)
    assert np.allclose(d1[:, ::-1], d2, rtol=1e-5)
    s = Settings(quality=64, blur="ENHANCED", culling="OFF")
    a1 = compute_vao(d1, cam, s, normal=n1).ao
    a2 = compute_vao(d2, cam, s, normal=n2).ao
    diff = np.abs(a1[:, ::-1] - a2)
    assert diff.mean() < 0.01
    assert np.percentile(diff, 99) < 0.08


STAGES = list(itertools.product(["OFF", "GREEDY", "CAREFUL"], ["OFF", "BASIC", "ENHANCED"],
                                [False, True], [False, True]))


@pytest.mark.parametrize("culling,blur,adaptive,drc", STAGES)
def test_every_stage_on_and_off(room, culling, blur, adaptive, drc):
    cam, depth, nrm = room
    s = Settings(culling=culling, blur=blur, adaptive=adaptive, depth_range_check=drc)
    res = compute_vao(depth, cam, s, normal=nrm)
    st = res.stats
    assert st["stages"]["culling"] == (culling != "OFF")
    assert st["stages"]["blur"] == (blur != "OFF")
    assert st["stages"]["adaptive"] == adaptive
    assert ("cull" in st["seconds"]) == (culling != "OFF")  # an off stage costs nothing
    assert ("blur" in st["seconds"]) == (blur != "OFF")
    assert np.all(np.isfinite(res.ao)) and res.ao.min() >= 0 and res.ao.max() <= 1
    assert res.ao.min() < 0.95  # the room has real occlusion
    assert 0 < st["samples_per_pixel"] <= s.quality


def test_features_change_results_the_right_way(room):
    cam, depth, nrm = room
    plain = Settings(adaptive=False, culling="OFF", blur="OFF", quality=32)
    base = compute_vao(depth, cam, plain, normal=nrm)
    # Adaptive sampling spends fewer samples, same picture on average.
    ad = compute_vao(depth, cam, plain.replace(adaptive=True), normal=nrm)
    assert ad.stats["samples_per_pixel"] < base.stats["samples_per_pixel"]
    assert np.abs(ad.ao - base.ao).mean() < 0.03
    # Greedy culling leaves culled pixels exactly white; careful stays close to no culling.
    gr = compute_vao(depth, cam, plain.replace(culling="GREEDY"), normal=nrm)
    ca = compute_vao(depth, cam, plain.replace(culling="CAREFUL"), normal=nrm)
    assert gr.stats["samples_per_pixel"] < ca.stats["samples_per_pixel"]
    assert ca.stats["samples_per_pixel"] < base.stats["samples_per_pixel"]
    assert np.abs(ca.ao - base.ao).mean() < 0.01
    # The depth range check only ever opens up occlusion (it removes halos).
    drc_off = compute_vao(depth, cam, plain.replace(depth_range_check=False), normal=nrm)
    assert np.all(base.ao >= drc_off.ao - 1e-6)
    assert (base.ao - drc_off.ao).max() > 0.05
    # Blur removes the 3x3 interleave pattern: less high-frequency energy.
    bl = compute_vao(depth, cam, plain.replace(blur="BASIC"), normal=nrm)
    hf = lambda a: np.abs(np.diff(a, axis=1)).mean()  # noqa: E731
    assert hf(bl.ao) < hf(base.ao)


def test_reconstructed_normals_close_to_pass(room):
    cam, depth, nrm = room
    s = Settings(culling="OFF")
    a = compute_vao(depth, cam, s, normal=nrm)
    b = compute_vao(depth, cam, s)
    assert b.stats["decisions"]["normals"] == "reconstructed from depth"
    assert np.abs(a.ao - b.ao).mean() < 0.02


def test_bad_normals_are_reconstructed_not_propagated(room):
    cam, depth, nrm = room
    bad = nrm.copy()
    bad[::7, ::5] = np.nan
    bad[1::9] = 0
    res = compute_vao(depth, cam, Settings(), normal=bad)
    assert res.stats["stages"]["normals_reconstructed"]
    assert np.all(np.isfinite(res.ao))


def test_luminance_reads_colour_only_when_on(room):
    cam, depth, nrm = room

    class Untouchable:
        def __array__(self, *a, **k):
            raise AssertionError("colour was read with luminance sensitivity off")

    res = compute_vao(depth, cam, Settings(luminance="OFF"), normal=nrm, color=Untouchable())
    assert res.stats["stages"]["luminance"] is False
    dark = np.full(depth.shape + (4,), 0.2, np.float32)
    res = compute_vao(depth, cam, Settings(luminance="AUTO"), normal=nrm, color=dark)
    assert res.stats["stages"]["luminance"] is False and "auto" in res.stats["decisions"][
        "luminance"]
    bright = dark.copy()
    bright[:40] = 5.0
    on = compute_vao(depth, cam, Settings(luminance="AUTO"), normal=nrm, color=bright)
    off = compute_vao(depth, cam, Settings(), normal=nrm)
    assert on.stats["stages"]["luminance"] is True
    assert np.all(on.ao[:40] == 1)  # bright pixels keep no AO
    assert np.array_equal(on.ao[40:], off.ao[40:])
    with pytest.raises(InputError, match="luminance"):
        compute_vao(depth, cam, Settings(luminance="ON"), normal=nrm)


def test_luminance_falloff_formula():
    y = np.array([0.0, 0.4, 0.7, 1.0, 2.0], np.float32)
    out = K.luminance_sensitivity(np.zeros(5, np.float32), y, 0.7, 0.3, 3.0)
    x = np.clip((y - 0.4) / 0.6, 0, 1)
    assert np.allclose(out, 1 - (1 - x ** 3))
    rgb = np.array([[1.0, 0.0, 0.0]], np.float32)
    assert K.luminance(rgb, "LUMA")[0] == pytest.approx(0.299)
    assert K.luminance(rgb, "VALUE")[0] == 1.0


def test_final_mapping():
    a = np.array([0.0, 0.5, 1.0], np.float32)
    assert np.allclose(K.final_mapping(a, 0, 1, 1), a)
    assert np.allclose(K.final_mapping(a, 1, 1, 1), 1 - np.sqrt(1 - a * a))
    assert np.allclose(K.final_mapping(a, 0, 2, 1), a ** 2)
    assert np.allclose(K.final_mapping(a, 0, 1, 0.5), 1 - 0.5 * (1 - a))


def test_adaptive_count_doubles_with_area():
    r = np.array([1, 10, 10 * 2 ** 0.5 + 1e-3, 20, 20 * 2 ** 0.5 + 1e-3, 40, 1000], np.float32)
    assert K.adaptive_sample_count(r, 64, 10).tolist() == [4, 4, 8, 16, 32, 64, 64]
    assert K.adaptive_sample_count(r, 16, 10).tolist() == [4, 4, 8, 16, 16, 16, 16]
    assert K.adaptive_sample_count(r, 2, 10).tolist() == [2] * 7


def test_culling_skips_open_regions_and_keeps_creases():
    cam = perspective((0, -6, 3), (0, 0, 0), 256, 192, lens=35)
    depth, nrm = Scene().plane((0, 0, 0), (0, 0, 1)).plane((0, 2, 0), (0, -1, 0)).render(cam)
    s = Settings(culling="GREEDY", blur="OFF", adaptive=False)
    res = compute_vao(depth, cam, s, normal=nrm)
    full = compute_vao(depth, cam, s.replace(culling="OFF"), normal=nrm)
    assert float(res.stats["decisions"]["culled_share"]) > 0.3
    occluded = full.ao < 0.98
    assert occluded.sum() > 100
    # Culling never drops real occlusion here: the crease band is kept.
    assert np.array_equal(res.ao[occluded], full.ao[occluded])


def test_auto_culling_decides_by_size(room):
    cam, depth, nrm = room
    res = compute_vao(depth, cam, Settings(culling="AUTO"), normal=nrm)
    assert res.stats["stages"]["culling"] is False
    assert "auto" in res.stats["decisions"]["culling"]


def test_progress_reaches_one(room):
    cam, depth, nrm = room
    seen = []
    compute_vao(depth, cam, Settings(), normal=nrm, progress=seen.append)
    assert seen[-1] == 1.0 and all(0 <= a <= b <= 1 for a, b in itertools.pairwise(seen))


def test_apply_vao_multiplies_rgb_keeps_alpha():
    c = np.ones((2, 3, 4), np.float32) * 0.5
    ao = np.array([[1, 0.5, 0], [0.25, 1, 1]], np.float32)
    out = apply_vao(c, ao, Settings())
    assert np.allclose(out[..., :3], 0.5 * ao[..., None])
    assert np.all(out[..., 3] == 0.5)
    out = apply_vao(c, ao, Settings(tint=(1, 0, 0)))
    assert np.allclose(out[..., 0], 0.5)


@pytest.mark.parametrize("kwargs,match", [
    (dict(depth=np.zeros((4, 4), np.int32)), "floating-point"),
    (dict(depth=np.zeros((4, 4, 2), np.float32)), "H x W"),
    (dict(normal=np.zeros((3, 4, 3), np.float32)), "normal is"),
    (dict(normal=np.zeros((4, 4, 2), np.float32)), "normal must be"),
    (dict(camera=Camera(resolution_x=100, resolution_y=10)), "aspect"),
    (dict(camera=None), "camera is required"),
    (dict(camera={"type": "PANO"}), "bad camera"),
])
def test_bad_input_errors_name_the_problem(kwargs, match):
    args = dict(depth=np.ones((4, 4), np.float32), camera=Camera(resolution_x=4, resolution_y=4))
    args.update(kwargs)
    with pytest.raises(InputError, match=match):
        compute_vao(args.pop("depth"), args.pop("camera"), Settings(), **args)
