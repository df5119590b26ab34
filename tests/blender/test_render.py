"""Renders through the installed extension in real headless Blender (tiny Cycles scenes, one
EEVEE render): the frame's AO equals the core's AO on the same passes, the image equals the plain
render times the AO, per view layer, per stereo eye, orthographic, and the failure paths."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from vaopp_test_scenes import EEVEE, build_corner  # noqa: E402

from vaopp_addon import exr  # noqa: E402
from vaopp_addon.core import Settings, apply_vao, compute_vao, view_positions  # noqa: E402

pytestmark = pytest.mark.blender
ROOT = Path(__file__).resolve().parents[2]
GPU_ATOL = 2e-3  # GLSL vs numpy float32 ordering differences (the GPU part's own tolerance)


def _settings(addon, vl) -> Settings:
    # The extension has its own copy of the core: cross over through plain values.
    return Settings(**addon.vaopp_addon.blender.props.settings_from_view_layer(vl).as_dict())


def _render(scene, animation=False):
    scene.vaopp.backend = scene.vaopp.backend  # settings stay as the test set them
    if animation:
        bpy.ops.render.render(animation=True)
    else:
        bpy.ops.render.render(write_still=True)


def _check_layer(ly, settings, camera, atol=1e-5):
    """The layer's VAO.V is the core's AO of its passes; VAOCombined = Combined * AO."""
    ao = ly.passes["VAO"]["V"]
    want = compute_vao(ly.depth(), camera, settings, normal=ly.normal(),
                       color=ly.combined()).ao
    np.testing.assert_allclose(ao, want, atol=atol)
    got = np.stack([ly.passes["VAOCombined"][c] for c in "RGBA"], axis=-1)
    # The image is the plain render times the AO the file holds (whichever backend made it).
    np.testing.assert_allclose(got, apply_vao(ly.combined(), ao, settings), atol=1e-4)
    if settings.luminance == "OFF" and settings.tint == (0.0, 0.0, 0.0):
        np.testing.assert_allclose(got[..., :3], ly.combined()[..., :3] * ao[..., None],
                                   atol=1e-4)
    valid = (ly.depth() > 0) & (ly.depth() < 1e9)
    assert valid.mean() > 0.5, "the test scene should fill most of the frame"
    assert (ao[valid] < 0.9).any(), "the corner should be occluded somewhere"
    return ao


def _check_positions(ly, camera):
    """View positions from Depth and the stored camera land on Cycles' Position pass."""
    pos = ly.passes.get("Position")
    assert pos is not None
    world = np.stack([pos[c] for c in "XYZ"], axis=-1)
    v = view_positions(ly.depth(), camera).astype(np.float64)
    cam_space = np.stack([v[..., 0], v[..., 1], -v[..., 2], np.ones_like(v[..., 0])], axis=-1)
    got = cam_space @ np.asarray(camera.matrix_world).T
    valid = (ly.depth() < 1e9) & (np.linalg.norm(ly.normal(), axis=-1) > 0.999)
    err = np.abs(got[..., :3] - world)[valid].max()
    assert err < 2e-3, f"positions off by {err}"


def _corner(scene, tmp_path, **kw):
    build_corner(scene, out_dir=tmp_path, **kw)
    scene.vaopp.backend = "NUMPY"  # exact comparison with the numpy core
    scene.cycles.filter_width = 0.01  # pixel-centre samples: Position pass vs pixel centres
    vl = scene.view_layers[0]
    vl.vaopp.enabled = True
    return vl


def test_cycles_still_multilayer_exr(scene, tmp_path, addon, capsys):
    vl = _corner(scene, tmp_path)
    vl.use_pass_position = True
    _render(scene)
    out = tmp_path / "frame_.exr"
    image = exr.read_exr(out)
    ly = next(x for x in image.layers() if x.name == vl.name)
    cam = image.camera()
    assert cam is not None and (cam.resolution_x, cam.resolution_y) == (48, 32)
    _check_layer(ly, _settings(addon, vl), cam)
    _check_positions(ly, cam)
    assert "frame 1 layer 'ViewLayer'" in capsys.readouterr().out
    assert not [p for p in os.listdir(tmp_path) if "tmp" in p], "temporary file left behind"
    # The stored camera lets the command-line tool recompute the same AO from the saved passes.
    again = tmp_path / "again.exr"
    proc = subprocess.run([sys.executable, "-m", "vaopp_addon", "apply", str(out), "-o",
                           str(again), "--backend", "numpy"], cwd=ROOT, capture_output=True,
                          text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    ly2 = next(x for x in exr.read_exr(again).layers() if x.name == vl.name)
    np.testing.assert_array_equal(ly2.passes["VAO"]["V"], ly.passes["VAO"]["V"])


def test_two_view_layers_use_their_own_settings(scene, tmp_path, addon):
    vl = _corner(scene, tmp_path)
    vl.vaopp.radius = 0.5
    second = scene.view_layers.new("Second")
    second.vaopp.enabled = True
    second.vaopp.radius = 2.0
    second.vaopp.power = 2.0
    third = scene.view_layers.new("Off")  # VAO++ off: no VAO pass for it
    third.use_pass_z = True
    _render(scene)
    image = exr.read_exr(tmp_path / "frame_.exr")
    layers = {x.name: x for x in image.layers()}
    a = _check_layer(layers["ViewLayer"], _settings(addon, vl), image.camera())
    b = _check_layer(layers["Second"], _settings(addon, second), image.camera())
    assert np.abs(a - b).max() > 0.05
    assert "VAO" not in layers["Off"].passes


def test_orthographic_camera(scene, tmp_path, addon):
    vl = _corner(scene, tmp_path, ortho=True)
    vl.use_pass_position = True
    _render(scene)
    image = exr.read_exr(tmp_path / "frame_.exr")
    ly = next(x for x in image.layers() if x.name == vl.name)
    assert image.camera().type == "ORTHO"
    _check_layer(ly, _settings(addon, vl), image.camera())
    _check_positions(ly, image.camera())


@pytest.mark.parametrize("mode", ["OFFAXIS", "TOE"])
def test_stereo_each_eye_has_its_own_camera(scene, tmp_path, addon, mode):
    vl = _corner(scene, tmp_path)
    vl.use_pass_position = True
    scene.render.use_multiview = True
    scene.render.views_format = "STEREO_3D"
    st = scene.camera.data.stereo
    st.convergence_mode = mode
    st.interocular_distance = 0.3  # exaggerated so a wrong eye matrix cannot pass
    st.convergence_distance = 4.0
    scene.render.image_settings.views_format = "INDIVIDUAL"
    _render(scene)
    cams = []
    for suffix in ("_L", "_R"):
        image = exr.read_exr(tmp_path / f"frame_{suffix}.exr")
        ly = next(x for x in image.layers() if x.name == vl.name)
        cam = image.camera(ly.view) or image.camera()
        _check_layer(ly, _settings(addon, vl), cam)
        _check_positions(ly, cam)
        cams.append(cam)
    assert cams[0].matrix_world != cams[1].matrix_world


def test_stereo_into_one_multiview_exr(scene, tmp_path, addon):
    vl = _corner(scene, tmp_path)
    scene.render.use_multiview = True
    scene.render.views_format = "STEREO_3D"
    scene.camera.data.stereo.interocular_distance = 0.3
    scene.render.image_settings.views_format = "MULTIVIEW"
    _render(scene)
    image = exr.read_exr(tmp_path / "frame_.exr")
    assert set(image.views) == {"left", "right"}
    got = {ly.view: ly for ly in image.layers() if ly.name == vl.name}
    for view in ("left", "right"):
        _check_layer(got[view], _settings(addon, vl), image.camera(view))
    assert image.camera("left").matrix_world != image.camera("right").matrix_world


def test_png_output_is_plain_times_ao(scene, tmp_path, addon):
    vl = _corner(scene, tmp_path, fmt="PNG")
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.exposure = -2.0  # nothing clips, so PNG = sRGB(linear) exactly
    scene.render.dither_intensity = 0.0
    scene.render.image_settings.color_depth = "16"
    scene.vaopp.save_ao_file = True
    vl.vaopp.enabled = False
    _render(scene)
    import OpenImageIO as oiio

    def lin(path):
        px = oiio.ImageBuf(str(path)).get_pixels(oiio.FLOAT)[..., :3]
        return np.where(px <= 0.04045, px / 12.92, ((px + 0.055) / 1.055) ** 2.4)

    plain = lin(tmp_path / "frame_.png")
    vl.vaopp.enabled = True
    _render(scene)
    shaded = lin(tmp_path / "frame_.png")
    ims = scene.render.image_settings  # switched for saving the passes, then restored
    assert (ims.file_format, ims.color_depth, ims.color_mode) == ("PNG", "16", "RGBA")
    ao = exr.read_exr(tmp_path / "frame_.VAO.exr").layers()[0].passes["VAO"]["V"]
    assert ao.min() < 0.9
    # Clipped pixels (specular fireflies at 2 samples) hide their linear value: skip them.
    ok = (plain < 0.99).all(axis=-1)
    assert ok.mean() > 0.9
    np.testing.assert_allclose(shaded[ok], (plain * ao[..., None])[ok], atol=2e-4)


def test_animation_frames_each_processed_with_animated_settings(scene, tmp_path, addon):
    vl = _corner(scene, tmp_path)
    vl.use_pass_position = True
    path = f'view_layers["{vl.name}"].vaopp.radius'
    vl.vaopp.radius = 0.3
    scene.keyframe_insert(path, frame=1)
    vl.vaopp.radius = 2.0
    scene.keyframe_insert(path, frame=2)
    cam = scene.camera  # a moving camera: each frame must store that frame's camera
    cam.keyframe_insert("location", frame=1)
    cam.location.x += 0.7
    cam.keyframe_insert("location", frame=2)
    scene.frame_set(1)  # as in a saved file: the camera sits where its keys put it
    scene.frame_start, scene.frame_end = 1, 2
    _render(scene, animation=True)
    aos = []
    for f in (1, 2):
        scene.frame_set(f)
        image = exr.read_exr(tmp_path / f"frame_{f:04d}.exr")
        ly = next(x for x in image.layers() if x.name == vl.name)
        aos.append(_check_layer(ly, _settings(addon, vl), image.camera()))
        _check_positions(ly, image.camera())
    assert np.abs(aos[0] - aos[1]).max() > 0.05


def _ao_image(name):
    img = bpy.data.images[name]
    w, h = img.size
    px = np.empty(w * h * 4, np.float32)
    img.pixels.foreach_get(px)
    return px.reshape(h, w, 4)[::-1]  # Blender's pixels are bottom-up


def test_f12_fills_the_result_images(scene, tmp_path, addon):
    vl = _corner(scene, tmp_path)
    bpy.ops.render.render()  # F12: no file written
    assert not list(tmp_path.iterdir())
    assert scene.render.image_settings.file_format == "OPEN_EXR_MULTILAYER"
    ao = _ao_image(f"VAO++ {vl.name}")[..., 0]
    assert ao.shape == (32, 48) and ao.min() < 0.9
    result = _ao_image("VAO++ Result")
    passes = addon.vaopp_addon.blender.render.save_passes(scene, str(tmp_path))[""]
    plain = next(x for x in exr.read_exr(passes).layers() if x.name == vl.name).combined()
    np.testing.assert_allclose(result[..., :3], plain[..., :3] * ao[..., None], atol=1e-4)
    assert addon.vaopp_addon.blender.render.STATE.last_stats[vl.name]["backend"] == "numpy"


def _compositor_with_node(scene, layer):
    if bpy.app.version >= (5, 0, 0):
        tree = bpy.data.node_groups.new("Comp", "CompositorNodeTree")
        if hasattr(scene, "compositor_effects"):  # 5.3: a stack of effects
            scene.compositor_effects.new("Comp").node_group = tree
        else:
            scene.compositing_node_group = tree
        tree.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
        out = tree.nodes.new("NodeGroupOutput")
    else:  # 4.x
        scene.use_nodes = True
        tree = scene.node_tree
        tree.nodes.clear()
        out = tree.nodes.new("CompositorNodeComposite")
    rl = tree.nodes.new("CompositorNodeRLayers")
    node = tree.nodes.new("CompositorNodeVAOPP")
    assert node.view_layer == layer and node.node_tree is not None
    tree.links.new(rl.outputs["Image"], node.inputs[0])
    tree.links.new(node.outputs["Image"], out.inputs[0])
    return node


def test_compositor_node_uses_the_last_renders_ao(scene, tmp_path, addon):
    vl = _corner(scene, tmp_path)
    _compositor_with_node(scene, vl.name)
    _render(scene)  # no AO stored yet: the node passes the image through (white AO)
    layers = {x.name: x for x in exr.read_exr(tmp_path / "frame_.exr").layers()}
    plain = layers[vl.name].combined()
    np.testing.assert_allclose(layers["Composite"].combined()[..., :3], plain[..., :3],
                               atol=1e-5)
    first_ao = layers[vl.name].passes["VAO"]["V"]
    _render(scene)  # the node now reads the AO of the first render (same scene: same AO)
    layers = {x.name: x for x in exr.read_exr(tmp_path / "frame_.exr").layers()}
    np.testing.assert_allclose(layers["Composite"].combined()[..., :3],
                               plain[..., :3] * first_ao[..., None], atol=1e-4)


def test_eevee_render(scene, tmp_path, addon):
    vl = _corner(scene, tmp_path, engine=EEVEE)
    _render(scene)
    image = exr.read_exr(tmp_path / "frame_.exr")
    ly = next(x for x in image.layers() if x.name == vl.name)
    _check_layer(ly, _settings(addon, vl), image.camera())


# --- failures: a clear line, the plain render intact ------------------------------------------
def _plain_layers(path):
    return {x.name: set(x.passes) for x in exr.read_exr(path).layers()}


def test_missing_depth_pass_is_reported_and_frame_kept(scene, tmp_path, capfd):
    vl = _corner(scene, tmp_path)
    vl.use_pass_z = False
    _render(scene)
    err = capfd.readouterr().err
    assert "VAO++ error" in err and "Depth pass" in err and "Z" in err
    assert "Traceback" not in err
    assert "VAO" not in _plain_layers(tmp_path / "frame_.exr")[vl.name]


def test_panoramic_camera_is_reported(scene, tmp_path, capfd):
    _corner(scene, tmp_path)
    cam = scene.camera.data
    cam.type = "PANO"
    if hasattr(cam, "panorama_type"):
        cam.panorama_type = "EQUIRECTANGULAR"
    else:
        cam.cycles.panorama_type = "EQUIRECTANGULAR"
    _render(scene)
    err = capfd.readouterr().err
    assert "perspective or orthographic" in err and "Traceback" not in err
    assert "VAO" not in _plain_layers(tmp_path / "frame_.exr")["ViewLayer"]


def test_unsupported_engine_is_reported(scene, tmp_path, capfd):
    _corner(scene, tmp_path)
    scene.render.engine = "BLENDER_WORKBENCH"
    _render(scene)
    err = capfd.readouterr().err
    assert "BLENDER_WORKBENCH is not supported" in err and "Cycles or EEVEE" in err


def test_forced_gpu_without_gpu_keeps_the_plain_frame(scene, tmp_path, capfd, addon):
    if addon.vaopp_addon.blender.render._gpu_compute()[0] is not None:
        pytest.skip("a GPU context exists here (bpy 5.x): test_gpu_backend covers it")
    vl = _corner(scene, tmp_path)
    scene.vaopp.backend = "GPU"
    _render(scene)
    err = capfd.readouterr().err
    assert "backend GPU is unavailable" in err and "Traceback" not in err
    assert "VAO" not in _plain_layers(tmp_path / "frame_.exr")[vl.name]


def test_gpu_backend(scene, tmp_path, addon, capsys):
    if addon.vaopp_addon.blender.render._gpu_compute()[0] is None:
        pytest.skip("no GPU context here (bpy 4.2 in background mode)")
    vl = _corner(scene, tmp_path)
    scene.vaopp.backend = "GPU"
    _render(scene)
    assert "(gpu," in capsys.readouterr().out
    image = exr.read_exr(tmp_path / "frame_.exr")
    ly = next(x for x in image.layers() if x.name == vl.name)
    _check_layer(ly, _settings(addon, vl), image.camera(), atol=GPU_ATOL)


def test_never_touches_a_file_this_render_did_not_write(scene, tmp_path, addon):
    render_mod = addon.vaopp_addon.blender.render
    _corner(scene, tmp_path)
    old = tmp_path / "frame_.exr"
    old.write_bytes(b"not ours")
    os.utime(old, (1e9, 1e9))
    render_mod.STATE.t0 = 2e9
    assert render_mod.produced_path(scene, 1, "", "") is None
    assert old.read_bytes() == b"not ours"


def test_auto_backend_uses_the_gpu_where_a_context_exists(scene, tmp_path, addon, capsys):
    render_mod = addon.vaopp_addon.blender.render
    gpu_here = render_mod._gpu_compute()[0] is not None
    vl = _corner(scene, tmp_path)
    scene.vaopp.backend = "AUTO"
    _render(scene)
    assert render_mod.STATE.last_stats[vl.name]["backend"] == ("gpu" if gpu_here else "numpy")
    assert gpu_here == (bpy.app.version >= (5, 0, 0))  # bpy 5.x headless: gpu.init (llvmpipe)
