"""EXR I/O: Blender's single-part (4.x) and multi-part (5.x) layouts, multiview, cameras, errors."""

import os

import numpy as np
import pytest

from vaopp_addon import exr
from vaopp_addon.core.camera import Camera

oiio = pytest.importorskip("OpenImageIO")

W, H = 8, 6


def ramp(k: float) -> np.ndarray:
    """H x W float32 whose value encodes (row, col): catches flips and transposes."""
    r, c = np.mgrid[0:H, 0:W]
    return (k + r * 10 + c * 0.1).astype(np.float32)


LAYER_PASSES = {"Combined": "RGBA", "Depth": "Z", "Normal": "XYZ"}


def write_blender_like(path, layers=("ViewLayer",), multipart=False, views=(), fmt="float",
                       passes=LAYER_PASSES):
    """A synthetic EXR laid out as Blender writes it (see the module docstring of exr.py)."""
    parts = []  # (part name, view, [channel names], [arrays])
    k = 0.0
    for layer in layers:
        for pname, chans in passes.items():
            for view in views or (None,):
                names, arrays = [], []
                for ch in chans:
                    if view is not None and not multipart:
                        names.append(f"{layer}.{pname}.{view}.{ch}")
                    else:
                        names.append(f"{layer}.{pname}.{ch}")
                    k += 1.0
                    arrays.append(ramp(k))
                parts.append((f"{layer}.{pname}" + (f"-{view}" if view else ""), view, names,
                              arrays))
    expected = {(n, view): a for _, view, names, arrays in parts
                for n, a in zip(names, arrays, strict=True)}
    if not multipart:
        parts = [("", None, sum((p[2] for p in parts), []), sum((p[3] for p in parts), []))]
    specs = []
    for name, view, names, _ in parts:
        s = oiio.ImageSpec(W, H, len(names), fmt)
        s.channelnames = tuple(names)
        if multipart:
            s.attribute("name", name)
            if view:
                s.attribute("view", view)
        elif views:
            s.attribute("multiView", oiio.TypeDesc(f"string[{len(views)}]"), tuple(views))
        s.attribute("BlenderMultiChannel", "Blender V2.55.1 and newer")
        specs.append(s)
    out = oiio.ImageOutput.create("openexr")
    assert out.open(str(path), tuple(specs)) if len(specs) > 1 else out.open(str(path), specs[0])
    for i, (_, _, _, arrays) in enumerate(parts):
        if i:
            assert out.open(str(path), specs[i], "AppendSubimage")
        assert out.write_image(np.stack(arrays, axis=-1))
    assert out.close()
    return expected


@pytest.mark.parametrize("multipart", [False, True], ids=["single-part", "multi-part"])
@pytest.mark.parametrize("views", [(), ("left", "right")], ids=["mono", "stereo"])
def test_read_round_trip(tmp_path, multipart, views):
    src = tmp_path / "in.exr"
    expected = write_blender_like(src, layers=("ViewLayer", "Fore.ground"),
                                  multipart=multipart, views=views)
    im = exr.read_exr(src)
    assert (im.width, im.height, im.multipart, im.views) == (W, H, multipart, views)
    # Dots in layer names survive (single-part EXRs store channels sorted by name).
    assert sorted(im.layer_names()) == ["Fore.ground", "ViewLayer"]
    labels = [(ly.name, ly.view) for ly in im.layers()]
    assert len(labels) == 2 * max(1, len(views))
    got = {(c.name, c.view): c for c in im.channels}
    assert set(got) == set(expected)
    for key, a in expected.items():
        assert got[key].data.dtype == np.float32
        np.testing.assert_array_equal(got[key].data, a)
    for ly in im.layers():
        assert set(ly.passes) == set(LAYER_PASSES)
        assert ly.depth().shape == (H, W) and ly.depth().dtype == np.float32
        assert ly.normal().shape == (H, W, 3) and ly.combined().shape == (H, W, 4)
        # Row 0 stays at the top, columns are not transposed (values encode row*10 + col*0.1).
        d = ly.depth()
        np.testing.assert_allclose(d[1, 0] - d[0, 0], 10.0)
        np.testing.assert_allclose(d[0, 1] - d[0, 0], 0.1, rtol=1e-4)
    # Each view reads its own data.
    if views:
        ly = {(x.name, x.view): x for x in im.layers()}
        assert not np.array_equal(ly["ViewLayer", "left"].depth(),
                                  ly["ViewLayer", "right"].depth())


@pytest.mark.parametrize("multipart", [False, True], ids=["single-part", "multi-part"])
@pytest.mark.parametrize("views", [(), ("left", "right")], ids=["mono", "stereo"])
def test_write_keeps_everything_and_adds_passes(tmp_path, multipart, views):
    src, dst = tmp_path / "in.exr", tmp_path / "out.exr"
    write_blender_like(src, multipart=multipart, views=views, fmt="half")
    im = exr.read_exr(src)
    before = {(c.name, c.view): c.data.copy() for c in im.channels}
    for ly in im.depth_layers():
        im.set_pass(ly.name, exr.AO_PASS, {"V": np.full((H, W), 0.25, np.float32)}, view=ly.view)
        im.set_pass(ly.name, exr.AO_COMBINED_PASS,
                    {c: ly.combined()[..., i] * 0.5 for i, c in enumerate("RGBA")}, view=ly.view)
    exr.write_exr(im, dst)
    back = exr.read_exr(dst)
    assert (back.multipart, back.views) == (multipart, views)
    after = {(c.name, c.view): c for c in back.channels}
    for key, a in before.items():
        np.testing.assert_array_equal(after[key].data, a)
        assert after[key].fmt == "half"  # the input's pixel type is kept
    for ly in back.depth_layers():
        np.testing.assert_array_equal(ly.passes["VAO"]["V"], 0.25)
        assert set(ly.passes["VAOCombined"]) == set("RGBA")
    # Replacing a pass does not duplicate it.
    ly0 = back.depth_layers()[0]
    back.set_pass(ly0.name, "VAO", {"V": np.ones((H, W), np.float32)}, view=ly0.view)
    assert sum(c.pass_name == "VAO" for c in back.channels) == max(1, len(views))
    assert not list(tmp_path.glob(".*tmp*")), "temporary file left behind"


def test_camera_attribute_and_world_to_camera(tmp_path):
    src, dst = tmp_path / "in.exr", tmp_path / "out.exr"
    write_blender_like(src)
    im = exr.read_exr(src)
    assert im.camera() is None and exr.read_camera(src) is None
    # A camera at (1, 2, 3) rotated 90 degrees about z: its -z axis looks along world -z.
    m = [[0.0, -1.0, 0.0, 1.0], [1.0, 0.0, 0.0, 2.0], [0.0, 0.0, 1.0, 3.0], [0, 0, 0, 1.0]]
    cam = Camera(lens=35.0, matrix_world=m, resolution_x=W, resolution_y=H)
    im.set_camera(cam)
    exr.write_exr(im, dst)
    assert exr.read_camera(dst) == cam
    assert exr.read_exr(dst).camera() == cam
    w2c = exr.read_world_to_camera(dst)
    # Imath convention: row vector times matrix. The camera's position maps to the origin and
    # a point 5 units ahead (world -z) to camera (0, 0, -5).
    for p, q in (((1, 2, 3), (0, 0, 0)), ((1, 2, -2), (0, 0, -5))):
        got = np.array([*p, 1.0], np.float32) @ w2c
        np.testing.assert_allclose(got[:3], q, atol=1e-5)


@pytest.mark.parametrize("multipart", [False, True], ids=["single-part", "multi-part"])
def test_camera_per_view(tmp_path, multipart):
    src, dst = tmp_path / "in.exr", tmp_path / "out.exr"
    write_blender_like(src, multipart=multipart, views=("left", "right"))
    im = exr.read_exr(src)
    left = Camera(shift_x=-0.1, resolution_x=W, resolution_y=H)
    right = Camera(shift_x=0.1, resolution_x=W, resolution_y=H)
    im.set_camera(left, "left")
    im.set_camera(right, "right")
    exr.write_exr(im, dst)
    back = exr.read_exr(dst)
    assert back.camera("left") == left and back.camera("right") == right
    assert exr.read_camera(dst, "right") == right


def test_bad_camera_attribute_named(tmp_path):
    src = tmp_path / "in.exr"
    write_blender_like(src)
    im = exr.read_exr(src)
    im.part_attrs[0][exr.CAMERA_ATTR] = (oiio.TypeString, '{"lens": -1}')
    bad = tmp_path / "bad.exr"
    exr.write_exr(im, bad)
    with pytest.raises(exr.ExrError, match=r"bad\.exr.*vaopp/camera.*lens"):
        exr.read_exr(bad)


# --- errors --------------------------------------------------------------------------------------
def test_missing_and_not_exr(tmp_path):
    with pytest.raises(exr.ExrError, match="no such file"):
        exr.read_exr(tmp_path / "nope.exr")
    with pytest.raises(exr.ExrError, match="not a regular file"):
        exr.read_exr(tmp_path)
    png = tmp_path / "image.png"
    out = oiio.ImageOutput.create(str(png))
    assert out.open(str(png), oiio.ImageSpec(4, 4, 3, "uint8"))
    assert out.write_image(np.zeros((4, 4, 3), np.uint8)) and out.close()
    with pytest.raises(exr.ExrError, match=r"image\.png: not an OpenEXR file"):
        exr.read_exr(png)
    txt = tmp_path / "notes.exr"
    txt.write_text("hello")
    with pytest.raises(exr.ExrError, match=r"notes\.exr: cannot read"):
        exr.read_exr(txt)


@pytest.mark.parametrize("multipart", [False, True], ids=["single-part", "multi-part"])
def test_truncated_and_corrupt(tmp_path, multipart):
    src = tmp_path / "in.exr"
    write_blender_like(src, multipart=multipart)
    data = src.read_bytes()
    cut = tmp_path / "cut.exr"
    cut.write_bytes(data[: len(data) * 2 // 3])
    with pytest.raises(exr.ExrError, match=r"cut\.exr: (corrupt|cannot read)"):
        exr.read_exr(cut)
    garbled = tmp_path / "garbled.exr"
    b = bytearray(data)
    b[len(b) // 2:] = bytes(len(b) - len(b) // 2)  # zero the pixel data and offsets
    garbled.write_bytes(bytes(b))
    with pytest.raises(exr.ExrError, match=r"garbled\.exr: (corrupt|cannot read)"):
        exr.read_exr(garbled)


def test_no_depth_and_unknown_layer(tmp_path):
    src = tmp_path / "in.exr"
    write_blender_like(src, passes={"Combined": "RGBA"})
    im = exr.read_exr(src)
    with pytest.raises(exr.ExrError, match=r"in\.exr: no Depth pass in any layer"):
        im.depth_layers()
    with pytest.raises(exr.ExrError, match="no view layer 'Other'.*'ViewLayer'"):
        im.depth_layers("Other")


def test_wrong_channels(tmp_path):
    src = tmp_path / "in.exr"
    write_blender_like(src, passes={"Depth": "Z", "Normal": "XY", "Combined": "RGB"})
    ly = exr.read_exr(src).depth_layers()[0]
    with pytest.raises(exr.ExrError, match="pass Normal has channels X, Y, expected X, Y, Z"):
        ly.normal()
    np.testing.assert_array_equal(ly.combined()[..., 3], 1.0)  # no alpha: opaque
    im = exr.read_exr(src)
    with pytest.raises(exr.ExrError, match="shape"):
        im.set_pass("ViewLayer", "VAO", {"V": np.ones((H + 1, W), np.float32)})


def test_cropped_data_window_refused(tmp_path):
    p = tmp_path / "crop.exr"
    s = oiio.ImageSpec(W, H, 1, "float")
    s.channelnames = ("ViewLayer.Depth.Z",)
    s.full_width, s.full_height, s.x = W + 4, H, 2
    out = oiio.ImageOutput.create("openexr")
    assert out.open(str(p), s) and out.write_image(np.ones((H, W, 1), np.float32)) and out.close()
    with pytest.raises(exr.ExrError, match="data window"):
        exr.read_exr(p)


def test_never_writes_over_input(tmp_path):
    src = tmp_path / "in.exr"
    write_blender_like(src)
    data = src.read_bytes()
    im = exr.read_exr(src)
    link = tmp_path / "link.exr"
    link.symlink_to(src)
    hard = tmp_path / "hard.exr"
    os.link(src, hard)
    for target in (src, tmp_path / "." / "in.exr", link, hard):
        with pytest.raises(exr.ExrError, match="output is the input"):
            exr.write_exr(im, target)
    assert src.read_bytes() == data
    exr.write_exr(im, src, allow_overwrite_input=True)  # the add-on rewriting its own render
    assert exr.read_exr(src).layer_names() == ["ViewLayer"]


def test_unwritable_destinations(tmp_path):
    src = tmp_path / "in.exr"
    write_blender_like(src)
    im = exr.read_exr(src)
    with pytest.raises(exr.ExrError, match="does not exist"):
        exr.write_exr(im, tmp_path / "no" / "out.exr")
    (tmp_path / "file").write_text("x")
    with pytest.raises(exr.ExrError, match="does not exist"):
        exr.write_exr(im, tmp_path / "file" / "out.exr")
    with pytest.raises(exr.ExrError, match="must end in .exr"):
        exr.write_exr(im, tmp_path / "out.png")
    (tmp_path / "dir.exr").mkdir()
    with pytest.raises(exr.ExrError, match="is a folder"):
        exr.write_exr(im, tmp_path / "dir.exr")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):  # root ignores permissions; /proc refuses new files to all
            target = "/proc/vaopp-test-out.exr"
        else:
            target = ro / "out.exr"
        with pytest.raises(exr.ExrError, match="writ"):
            exr.write_exr(im, target)
    finally:
        ro.chmod(0o700)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.exr", "file", "in.exr", "ro"]


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    src, dst = tmp_path / "in.exr", tmp_path / "out.exr"
    write_blender_like(src)
    im = exr.read_exr(src)
    dst.write_bytes(b"previous output")

    def full_disk(a, b):  # fails after the temporary file is complete
        assert os.path.getsize(a) > 0
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full_disk)
    with pytest.raises(exr.ExrError, match="No space left"):
        exr.write_exr(im, dst)
    assert dst.read_bytes() == b"previous output"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.exr", "out.exr"]


# --- Blender's real files --------------------------------------------------------------------
@pytest.mark.blender
@pytest.mark.parametrize("version", ["5.3", "4.2"])
@pytest.mark.parametrize("stereo", [False, True], ids=["mono", "stereo"])
def test_real_blender_render(blender_render, tmp_path, version, stereo):
    path, cam_json = blender_render(version, stereo)
    im = exr.read_exr(path)
    assert im.multipart == (version == "5.3")  # 5.x: one part per pass; 4.x: one part
    assert im.views == (("left", "right") if stereo else ())
    assert (im.width, im.height) == (32, 24)
    layers = im.depth_layers()
    assert [ly.view for ly in layers] == (["left", "right"] if stereo else [None])
    for ly in layers:
        d = ly.depth()
        assert d.dtype == np.float32
        assert np.any(d == np.float32(1e10)) and np.all(d > 0)  # background and geometry
        assert np.nanmin(d) < 100
        n = ly.normal()
        lengths = np.linalg.norm(n[d < 1e9], axis=-1)
        assert np.median(lengths) == pytest.approx(1.0, abs=1e-3)
        assert ly.combined().shape == (24, 32, 4)
        # Floor in the bottom rows, sky in the top ones: rows are top-down.
        assert np.all(d[-1] < 1e9) and np.any(d[0] >= 1e9)
    cam = Camera.from_json(cam_json)
    im.set_camera(cam)
    out = tmp_path / "out.exr"
    im.set_pass(layers[0].name, "VAO", {"V": np.ones((24, 32), np.float32)}, view=layers[0].view)
    exr.write_exr(im, out)
    back = exr.read_exr(out)
    assert back.camera() == cam and back.multipart == im.multipart
    assert len(back.channels) == len(im.channels)


def test_module_imports_without_openimageio():
    """Inside Blender there may be no OpenImageIO: importing must work, calls fail clearly."""
    import subprocess
    import sys
    from pathlib import Path

    code = ("import sys; sys.modules['OpenImageIO'] = None\n"
            "from vaopp_addon import exr\n"
            "try:\n    exr.read_exr('x.exr')\nexcept exr.ExrError as e:\n    print(e)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=Path(exr.__file__).parent.parent, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().startswith("OpenImageIO is not installed")
