"""The viewport overlay's draw code, headless: geometry drawn with a depth attachment into a
GPUOffScreen stands in for the 3D viewport; the same ViewportVao.compute/draw the draw handler
runs reads that depth, and must equal the numpy core's AO of the same depth.
Skips (with the reason) where no GPU context exists (bpy 4.2 in background mode)."""

import numpy as np
import pytest

from vaopp_addon.core import Settings, compute_vao
from vaopp_addon.core.testscenes import orthographic, perspective
from vaopp_addon.gpu import gpu_available

OK, REASON = gpu_available()
pytestmark = pytest.mark.blender
needs_gpu = pytest.mark.skipif(not OK, reason=f"no GPU path: {REASON}")

W, H = 96, 64
GREY = 0.5


def box_tris(lo, hi):
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    c = [(x, y, z) for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return [c[i] for q in quads for i in (q[0], q[1], q[2], q[0], q[2], q[3])]


def scene_tris():
    floor = [(-4, -4, 0), (4, -4, 0), (4, 4, 0), (-4, -4, 0), (4, 4, 0), (-4, 4, 0)]
    return floor + box_tris((-0.5, -0.5, 0), (0.5, 0.5, 1.0)) + box_tris((0.8, -1, 0),
                                                                          (1.2, 1.5, 0.4))


def draw_stand_in(cam, tris):
    """Render tris into an offscreen (grey scene, depth) as the viewport would; returns
    (offscreen, projection matrix)."""
    import gpu
    from gpu_extras.batch import batch_for_shader
    from mathutils import Matrix

    off = gpu.types.GPUOffScreen(W, H, format="RGBA32F")
    proj = cam.projection_matrix(W, H)
    view = np.linalg.inv(np.asarray(cam.matrix_world, float))
    shader = gpu.shader.from_builtin("UNIFORM_COLOR")
    batch = batch_for_shader(shader, "TRIS", {"pos": tris})
    with off.bind():
        fb = gpu.state.active_framebuffer_get()
        fb.clear(color=(GREY, GREY, GREY, 1), depth=1.0)
        gpu.state.depth_test_set("LESS_EQUAL")
        gpu.state.depth_mask_set(True)
        with gpu.matrix.push_pop(), gpu.matrix.push_pop_projection():
            gpu.matrix.load_matrix(Matrix(view.tolist()))
            gpu.matrix.load_projection_matrix(Matrix(proj.tolist()))
            shader.bind()
            shader.uniform_float("color", (GREY, GREY, GREY, 1))
            batch.draw(shader)
        gpu.state.depth_test_set("NONE")
    return off, proj


def run_overlay(renderer, off, proj, settings):
    import gpu

    with off.bind():
        fb = gpu.state.active_framebuffer_get()
        vp = gpu.state.viewport_get()
        raw = np.asarray(fb.read_depth(0, 0, W, H), np.float32).reshape(H, W)
        gpu.state.blend_set("ADDITIVE")  # the host's draw state must survive our passes
        gpu.state.depth_test_set("LESS_EQUAL")
        ao_tex = renderer.compute(fb, vp, proj, settings)
        renderer.draw(ao_tex, vp, settings.tint)
        assert gpu.state.blend_get() == "ADDITIVE"
        assert gpu.state.depth_test_get() == "LESS_EQUAL"
        assert tuple(gpu.state.viewport_get()) == tuple(vp)
        assert gpu.state.active_framebuffer_get() == fb
        gpu.state.blend_set("NONE")
        gpu.state.depth_test_set("NONE")
    ao = renderer.vao.read_ao(ao_tex)
    shown = np.asarray(off.texture_color.read(), np.float32).reshape(H, W, 4)[::-1]
    return raw, ao, shown


def assert_close(got, ref):
    d = np.abs(got.astype(np.float64) - ref)
    assert np.isfinite(got).all()
    assert d.mean() <= 1e-4 and np.percentile(d, 99.9) <= 2e-3, (d.mean(), d.max())


CAMERAS = {
    "persp": lambda: perspective((3.5, -4.0, 2.5), (0, 0, 0.3), W, H, lens=30, clip_start=0.1,
                                 clip_end=50.0),
    "ortho": lambda: orthographic((3.5, -4.0, 2.5), (0, 0, 0.3), W, H, ortho_scale=5,
                                  clip_start=0.1, clip_end=50.0),
}


@pytest.mark.gpu
@needs_gpu
@pytest.mark.parametrize("kind", list(CAMERAS))
@pytest.mark.parametrize("feat", [{}, dict(blur="OFF", adaptive=False, culling="GREEDY"),
                                  dict(tint=(0.2, 0.4, 0.8), blur="BASIC")])
@pytest.mark.parametrize("storage", [True, False], ids=["ssbo", "texture_upload"])
def test_overlay_matches_numpy_on_the_drawn_depth(kind, feat, storage):
    from vaopp_addon.blender.viewport import ViewportVao, linearise_depth

    cam = CAMERAS[kind]()
    off, proj = draw_stand_in(cam, scene_tris())
    s = Settings(radius=0.8, **feat)
    r = ViewportVao(use_storage=storage)  # False: Blender 4.2's path (no storage buffers)
    assert r.use_storage is storage
    try:
        raw, ao, shown = run_overlay(r, off, proj, s)
        depth = linearise_depth(raw, proj)
        valid = depth < 1e9
        assert valid.mean() > 0.5
        ref = compute_vao(depth, cam, s).ao  # normals reconstructed from depth, as the viewport
        assert ref.min() < 0.8  # the scene has real occlusion
        assert_close(ao, ref)
        # What was drawn: scene * AO + tint * (1 - AO), opaque. This differs from the renders'
        # scene * (AO + tint * (1 - AO)) for a non-black tint on purpose: the viewport's overlay
        # layer is composited over the scene, so it can darken (alpha) but not multiply it.
        tint = np.asarray(s.tint, np.float32)
        want = GREY * ref[..., None] + tint * (1 - ref[..., None])
        assert_close(shown[..., :3], want)
        assert np.allclose(shown[..., 3], 1.0)
    finally:
        r.free()
        off.free()


@pytest.mark.gpu
@needs_gpu
def test_linearised_depth_is_the_view_depth():
    from vaopp_addon.blender.viewport import linearise_depth
    from vaopp_addon.core.testscenes import Scene

    for kind in CAMERAS:
        cam = CAMERAS[kind]()
        off, proj = draw_stand_in(cam, [(-4, -4, 0), (4, -4, 0), (4, 4, 0), (-4, -4, 0),
                                        (4, 4, 0), (-4, 4, 0)])
        import gpu

        with off.bind():
            raw = np.asarray(gpu.state.active_framebuffer_get().read_depth(0, 0, W, H),
                             np.float32).reshape(H, W)
        off.free()
        exact, _ = Scene().plane((0, 0, 0), (0, 0, 1)).render(cam)  # infinite: mask below
        d = linearise_depth(raw, proj)
        inside = (exact < 1e9) & (d < 1e9)
        assert inside.mean() > 0.3
        # 24-bit depth quantisation: relative error grows with depth; small at these ranges.
        assert np.abs(d[inside] - exact[inside]).max() < 2e-3 * exact[inside].max(), kind


@pytest.mark.gpu
@needs_gpu
def test_resources_are_kept_between_redraws_and_remade_on_resize():
    from vaopp_addon.blender.viewport import ViewportVao
    from vaopp_addon.gpu import shaders

    cam = CAMERAS["persp"]()
    off, proj = draw_stand_in(cam, scene_tris())
    r = ViewportVao()
    try:
        s = Settings()
        run_overlay(r, off, proj, s)
        allocs, compiled, ssbo = r.runner.allocations, len(shaders._CACHE), r._ssbo
        for _ in range(3):
            _, ao, _ = run_overlay(r, off, proj, s)
        assert r.runner.allocations == allocs  # no texture allocated per redraw
        assert len(shaders._CACHE) == compiled  # no shader compiled per redraw
        assert r._ssbo is ssbo and r.redraws == 4
    finally:
        r.free()
        off.free()
    assert r._ssbo is None and r.runner._pool == {}


@pytest.mark.gpu
@needs_gpu
def test_empty_view_says_why():
    import gpu

    from vaopp_addon.blender.viewport import ViewportError, ViewportVao

    cam = CAMERAS["persp"]()
    off, proj = draw_stand_in(cam, [])
    r = ViewportVao()
    try:
        with off.bind(), pytest.raises(ViewportError, match="no depth"):
            r.compute(gpu.state.active_framebuffer_get(), gpu.state.viewport_get(), proj,
                      Settings())
    finally:
        r.free()
        off.free()


def test_toggle_adds_and_removes_the_draw_handler(scene, addon):
    # No GPU needed: the handler is added and removed; drawing happens only in a real viewport.
    import bpy

    vp = __import__(f"{addon.__name__}.vaopp_addon.blender.viewport", fromlist=["_STATE"])
    wm = bpy.context.window_manager
    assert wm.vaopp_viewport is False and vp._STATE["handler"] is None
    wm.vaopp_viewport = True
    assert vp._STATE["handler"] is not None
    wm.vaopp_viewport = False
    assert vp._STATE["handler"] is None and vp._STATE["renderers"] == {}
    assert hasattr(bpy.types, "VAOPP_PT_viewport")



@pytest.mark.gpu
@needs_gpu
def test_draw_handler_body_on_the_stand_in(scene, addon):
    """draw_view (the handler's body) with the stand-in bound and a context shaped like the
    viewport's: draws the AO, reports its status, and says why it does not draw in X-ray."""
    from types import SimpleNamespace

    import gpu
    from mathutils import Matrix

    from vaopp_addon.blender import viewport as vp

    cam = CAMERAS["persp"]()
    off, proj = draw_stand_in(cam, scene_tris())
    shading = SimpleNamespace(type="SOLID", show_xray=False)
    ctx = SimpleNamespace(space_data=SimpleNamespace(type="VIEW_3D", shading=shading),
                          region_data=SimpleNamespace(window_matrix=Matrix(proj.tolist()),
                                                      is_perspective=True),
                          view_layer=scene.view_layers[0])
    try:
        with off.bind():
            raw = np.asarray(gpu.state.active_framebuffer_get().read_depth(0, 0, W, H),
                             np.float32).reshape(H, W)
            vp.draw_view(ctx)
        assert vp.status() == f"drawing at {W}x{H} (perspective)", vp.status()
        assert len(vp._STATE["renderers"]) == 1
        from vaopp_addon.blender.props import settings_from_view_layer

        s = settings_from_view_layer(scene.view_layers[0])
        ref = compute_vao(vp.linearise_depth(raw, proj), cam, s).ao
        shown = np.asarray(off.texture_color.read(), np.float32).reshape(H, W, 4)[::-1]
        assert_close(shown[..., 0], GREY * ref)
        shading.show_xray = True
        vp.draw_view(ctx)
        assert "X-ray" in vp.status()
        shading.type = "WIREFRAME"
        vp.draw_view(ctx)
        assert "wireframe" in vp.status()
    finally:
        vp.disable()
        off.free()
    assert vp._STATE["renderers"] == {}
