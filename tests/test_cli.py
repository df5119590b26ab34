"""The command-line tool: flags generated from the schema, end to end on EXRs, every error path."""

import io
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from vaopp_addon import cli, exr
from vaopp_addon.core import apply_vao
from vaopp_addon.core.camera import Camera
from vaopp_addon.core.settings import PRESETS, SCHEMA, Settings

pytest.importorskip("OpenImageIO")

W, H = 64, 48


def floor_and_wall(camera: Camera):
    """Depth and world normals of a floor (world y = -1) meeting a wall (z = -5) at a 90 degree
    crease, seen by ``camera`` (identity matrix_world: looking down world -z, y up)."""
    fx, fy, cx, cy = camera.intrinsics(W, H)
    v = np.arange(H) + 0.5
    ry = ((cy - v) / fy)[:, None] * np.ones((1, W))
    t_floor = np.where(ry < 0, -1.0 / np.where(ry < 0, ry, -1.0), np.inf)
    depth = np.minimum(t_floor, 5.0).astype(np.float32)
    normal = np.zeros((H, W, 3), np.float32)
    on_floor = t_floor < 5.0
    normal[on_floor] = (0, 1, 0)
    normal[~on_floor] = (0, 0, 1)
    return depth, normal


CAMERA = Camera(lens=20.0, resolution_x=W, resolution_y=H)


def write_scene(path, *, camera=CAMERA, store_camera=True, multipart=False,
                layers=("ViewLayer",), passes=("Combined", "Depth", "Normal"), views=()):
    """A synthetic multilayer EXR (through exr.write_exr, in Blender's channel naming)."""
    depth, normal = floor_and_wall(camera)
    color = np.concatenate([np.full((H, W, 3), 0.5, np.float32),
                            np.ones((H, W, 1), np.float32)], axis=-1)
    img = exr.ExrImage(str(path) + ".src", W, H, multipart, tuple(views), [])
    for layer in layers:
        for view in views or (None,):
            if "Combined" in passes:
                img.set_pass(layer, "Combined", dict(zip("RGBA", np.moveaxis(color, -1, 0),
                                                         strict=True)), view)
            if "Depth" in passes:
                img.set_pass(layer, "Depth", {"Z": depth}, view)
            if "Normal" in passes:
                img.set_pass(layer, "Normal", dict(zip("XYZ", np.moveaxis(normal, -1, 0),
                                                       strict=True)), view)
    if store_camera:
        img.set_camera(camera)
    exr.write_exr(img, path)
    return path


def run(argv, capsys):
    rc = cli.main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def assert_clean_error(rc, out, err, folder, *, match, keep=()):
    assert rc == 2
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("vaopp: error: "), err
    assert match in lines[0], err
    assert "Traceback" not in err
    left = sorted(p.name for p in folder.iterdir())
    assert left == sorted(keep), f"unexpected files: {left}"


# --- flags --------------------------------------------------------------------------------------
def _action(parser, dest):
    sub = next(a for a in parser._actions if a.dest == "command")
    ap = sub.choices["apply"]
    return ap, next(a for a in ap._actions if a.dest == dest)


def _other_value(p):
    """A valid non-default value for p and the flag arguments that set it."""
    flag = cli.flag_name(p)
    if p.kind == "bool":
        return (not p.default), [f"--no-{flag[2:]}" if p.default else flag]
    if p.kind == "enum":
        v = next(i[0] for i in p.items if i[0] != p.default)
        return v, [flag, v.lower()]
    if p.kind == "color":
        return (0.25, 0.5, 0.75), [flag, "0.25", "0.5", "0.75"]
    if p.kind == "int":
        opts = [c for c in p.choices] or [x for x in range(int(p.min), int(p.max) + 1)
                                         if not p.odd or x % 2]
        v = next(x for x in opts if x != p.default)
        return v, [flag, str(v)]
    v = p.min if p.min != p.default else p.max
    return v, [flag, repr(float(v))]


@pytest.mark.parametrize("p", [p for p in SCHEMA if p.cli], ids=lambda p: p.name)
def test_every_schema_param_has_a_working_flag(p):
    parser = cli.build_parser()
    ap, action = _action(parser, p.name)
    assert cli.flag_name(p) in action.option_strings
    assert p.label in action.help
    if p.kind in ("float", "int") and not p.choices:
        assert f"Range [{p.min:g}, {p.max:g}]" in action.help
    if p.kind == "enum":
        assert action.choices == [i[0].lower() for i in p.items]
    value, flags = _other_value(p)
    args = parser.parse_args(["apply", "in.exr", "-o", "out.exr", *flags])
    s = cli.settings_from_args(args)
    assert getattr(s, p.name) == value
    # Unset flags leave the defaults alone.
    base = cli.settings_from_args(parser.parse_args(["apply", "in.exr", "-o", "out.exr"]))
    assert base == Settings()


def test_schema_params_all_exposed():
    ap, _ = _action(cli.build_parser(), "input")
    dests = {a.dest for a in ap._actions}
    assert {p.name for p in SCHEMA if p.cli} <= dests


def test_preset_and_override():
    parser = cli.build_parser()
    for name in PRESETS:
        a = parser.parse_args(["apply", "i.exr", "-o", "o.exr", "--preset", name.lower()])
        assert cli.settings_from_args(a).quality == PRESETS[name]["quality"]
    a = parser.parse_args(["apply", "i.exr", "-o", "o.exr", "--preset", "very-low",
                           "--quality", "32"])
    assert cli.settings_from_args(a).quality == 32


# --- end to end ---------------------------------------------------------------------------------
@pytest.mark.parametrize("multipart", [False, True], ids=["single-part", "multi-part"])
def test_apply_end_to_end(tmp_path, capsys, multipart):
    src = write_scene(tmp_path / "in.exr", multipart=multipart)
    dst, stats = tmp_path / "out.exr", tmp_path / "stats.json"
    rc, out, err = run(["apply", src, "-o", dst, "--stats", stats, "--backend", "numpy"], capsys)
    assert rc == 0, err
    assert out == "" and len(err.splitlines()) == 1 and "wrote" in err and "numpy" in err
    before, after = exr.read_exr(src), exr.read_exr(dst)
    assert after.multipart == multipart and after.camera() == CAMERA
    ly = after.depth_layers()[0]
    ao = ly.passes["VAO"]["V"]
    assert ao.dtype == np.float32 and np.all((ao >= 0) & (ao <= 1))
    depth = ly.depth()
    # The crease (floor meets wall, bottom rows of the wall) is occluded, the open floor close
    # to the camera and the middle of the wall far above the crease are not.
    wall = depth == np.float32(5.0)
    crease_row = np.argmax(~wall[:, W // 2])  # first floor row below the wall
    assert ao[crease_row - 2:crease_row + 2, W // 2].min() < 0.9
    assert ao[-1, W // 2] > 0.97
    assert ao[2, W // 2] > 0.97
    np.testing.assert_allclose(
        np.stack([ly.passes["VAOCombined"][c] for c in "RGBA"], -1),
        apply_vao(ly.combined(), ao, Settings(backend="NUMPY")), rtol=1e-6)
    kept = {(c.name, c.view): c.data for c in before.channels}
    for c in after.channels:
        if (c.name, c.view) in kept:
            np.testing.assert_array_equal(c.data, kept.pop((c.name, c.view)))
    assert not kept, "input channels lost"
    s = json.loads(stats.read_text())
    assert s["backend"] == "numpy" and s["seconds"]["total"] > 0
    (layer,) = s["layers"]
    assert layer["layer"] == "ViewLayer" and layer["view"] is None
    for key in ("seconds", "samples_per_pixel", "stages", "decisions", "backend"):
        assert key in layer
    assert layer["seconds"]["total"] == pytest.approx(s["seconds"]["total"])
    assert s["settings"]["backend"] == "NUMPY"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.exr", "out.exr", "stats.json"]
    umask = os.umask(0)
    os.umask(umask)
    assert dst.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600


def test_camera_json_view_layer_and_quiet(tmp_path, capsys):
    src = write_scene(tmp_path / "in.exr", store_camera=False, layers=("A", "B"))
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps(CAMERA.to_dict()))
    dst = tmp_path / "out.exr"
    rc, out, err = run(["apply", src, "-o", dst, "--camera", cam, "--view-layer", "B", "-q",
                        "--backend", "numpy"], capsys)
    assert (rc, out, err) == (0, "", "")
    back = exr.read_exr(dst)
    passes = {ly.name: set(ly.passes) for ly in back.layers()}
    assert "VAO" in passes["B"] and "VAO" not in passes["A"]
    assert back.camera() == CAMERA  # --camera is stored in the output


def test_stereo_uses_each_views_camera(tmp_path, capsys):
    src = tmp_path / "in.exr"
    write_scene(src, views=("left", "right"), multipart=True, store_camera=False)
    im = exr.read_exr(src)
    im.set_camera(CAMERA, "left")
    im.set_camera(Camera(lens=20.0, resolution_x=W, resolution_y=H, shift_x=0.05), "right")
    src2 = tmp_path / "in2.exr"
    exr.write_exr(im, src2)
    dst = tmp_path / "out.exr"
    rc, _, err = run(["apply", src2, "-o", dst, "--backend", "numpy"], capsys)
    assert rc == 0, err
    ao = {ly.view: ly.passes["VAO"]["V"] for ly in exr.read_exr(dst).depth_layers()}
    assert set(ao) == {"left", "right"}
    assert not np.array_equal(ao["left"], ao["right"])  # the shifted camera sees other geometry


def test_match_cycles(tmp_path, capsys):
    from vaopp_addon.core.match_cycles import match_cycles

    src = write_scene(tmp_path / "in.exr")
    stats = tmp_path / "s.json"
    rc, _, err = run(["apply", src, "-o", tmp_path / "o.exr", "--match-cycles", "2.5",
                      "--stats", stats, "--backend", "numpy", "-q"], capsys)
    assert rc == 0, err
    expect = match_cycles(2.5, Settings(backend="NUMPY")).as_dict()
    got = json.loads(stats.read_text())["settings"]
    assert got["radius"] == pytest.approx(expect["radius"])


def test_auto_backend_reports_gpu_failure(tmp_path, capsys, monkeypatch):
    def broken_gpu(*a, **k):
        raise RuntimeError("no GPU context in background mode")

    monkeypatch.setattr(cli, "_gpu_backend", lambda: broken_gpu)
    monkeypatch.setattr(cli, "_gpu_auto_veto", lambda: None)
    src = write_scene(tmp_path / "in.exr")
    stats = tmp_path / "s.json"
    rc, _, err = run(["apply", src, "-o", tmp_path / "o.exr", "--stats", stats], capsys)
    assert rc == 0, err
    assert "numpy (gpu failed: no GPU context" in err
    layer = json.loads(stats.read_text())["layers"][0]
    assert layer["backend"] == "numpy" and "gpu failed" in layer["decisions"]["backend"]
    rc, out, err = run(["apply", src, "-o", tmp_path / "o2.exr", "--backend", "gpu"], capsys)
    assert_clean_error(rc, out, err, tmp_path, match="--backend gpu failed",
                       keep=["in.exr", "o.exr", "s.json"])


def test_gpu_backend_used_when_it_works(tmp_path, capsys, monkeypatch):
    from vaopp_addon.core import compute_vao

    calls = []

    def fake_gpu(depth, camera, settings, **kw):  # the CLI's plumbing only, not the GPU path
        calls.append(depth.shape)
        res = compute_vao(depth, camera, settings, **kw)
        res.stats["backend"] = "gpu"
        return res

    monkeypatch.setattr(cli, "_gpu_backend", lambda: fake_gpu)
    monkeypatch.setattr(cli, "_gpu_auto_veto", lambda: None)  # as on a hardware GPU
    src = write_scene(tmp_path / "in.exr")
    rc, _, err = run(["apply", src, "-o", tmp_path / "o.exr"], capsys)
    assert rc == 0 and calls == [(H, W)] and "backend gpu" in err


def test_auto_uses_a_software_gpu(tmp_path, capsys, monkeypatch):
    # llvmpipe runs the GLSL path faster than numpy with identical AO: auto takes it.
    import vaopp_addon.gpu as gpu_pkg
    from vaopp_addon.core import compute_vao

    monkeypatch.setattr(gpu_pkg, "auto_gpu",
                        lambda: (True, "llvmpipe (LLVM 15.0.6, 256 bits)"), raising=False)
    calls = []

    def fake_gpu(depth, camera, settings, **kw):
        calls.append(1)
        res = compute_vao(depth, camera, settings, **kw)
        res.stats["backend"] = "gpu"
        return res

    monkeypatch.setattr(cli, "_gpu_backend", lambda: fake_gpu)
    src = write_scene(tmp_path / "in.exr")
    rc, _, err = run(["apply", src, "-o", tmp_path / "o.exr"], capsys)
    assert rc == 0 and calls and "backend gpu" in err


def test_auto_says_why_it_used_numpy(tmp_path, capsys, monkeypatch):
    import vaopp_addon.gpu as gpu_pkg

    monkeypatch.setattr(gpu_pkg, "auto_gpu", lambda: (False, "no GPU context"), raising=False)
    monkeypatch.setattr(cli, "_gpu_backend", lambda: pytest.fail("auto ran without a GPU"))
    src = write_scene(tmp_path / "in.exr")
    rc, _, err = run(["apply", src, "-o", tmp_path / "o.exr"], capsys)
    assert rc == 0 and "backend numpy (gpu not available: no GPU context" in err


def test_progress_bar_only_on_a_tty():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty, pipe = Tty(), io.StringIO()
    for stream in (tty, pipe):
        p = cli.Progress(quiet=False, stream=stream)
        p.start("ViewLayer")
        for f in (0.1, 0.5, 0.5, 1.0):
            p(f)
        p.done()
    assert "[" + "#" * 15 + "." * 15 + "]  50%" in tty.getvalue()
    assert tty.getvalue().count(" 50%") == 1  # redrawn only when it moves
    assert pipe.getvalue() == ""
    q = Tty()
    p = cli.Progress(quiet=True, stream=q)
    p.start("x")
    p(1.0)
    assert q.getvalue() == ""


@pytest.mark.blender
def test_real_blender_render(blender_render, tmp_path, capsys):
    path, cam = blender_render("5.3")
    dst = tmp_path / "out.exr"
    rc, _, err = run(["apply", path, "-o", dst, "--camera", cam, "--backend", "numpy"], capsys)
    assert rc == 0, err
    ly = exr.read_exr(dst).depth_layers()[0]
    ao, depth = ly.passes["VAO"]["V"], ly.depth()
    assert np.all(ao[depth >= 1e9] == 1.0)  # background stays open
    assert ao[depth < 1e9].min() < 0.9  # the cube sits on the floor: contact occlusion


def test_camera_at_another_resolution_percentage_is_scaled(tmp_path, capsys):
    # A 50 % render: the stored camera says 128x96, the image is 64x48 -> same frame.
    src = write_scene(tmp_path / "half.exr")
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps({**CAMERA.to_dict(), "resolution_x": W * 2, "resolution_y": H * 2}))
    full = tmp_path / "full.json"
    full.write_text(json.dumps(CAMERA.to_dict()))
    outs = []
    for c in (cam, full):
        dst = tmp_path / f"out_{c.stem}.exr"
        rc, _, err = run(["apply", src, "-o", dst, "--camera", c, "--backend", "numpy"], capsys)
        assert rc == 0, err
        outs.append(exr.read_exr(dst).depth_layers()[0].passes["VAO"]["V"])
    assert np.array_equal(outs[0], outs[1])


# --- errors -------------------------------------------------------------------------------------
def test_error_paths(tmp_path, capsys):
    good = write_scene(tmp_path / "good.exr")
    nodepth = write_scene(tmp_path / "nodepth.exr", passes=("Combined", "Normal"))
    nocam = write_scene(tmp_path / "nocam.exr", store_camera=False)
    wrongres = write_scene(tmp_path / "wrongres.exr",
                           camera=Camera(lens=20.0, resolution_x=W * 2, resolution_y=H))
    corrupt = tmp_path / "corrupt.exr"
    data = good.read_bytes()
    corrupt.write_bytes(data[: len(data) // 2])
    badjson = tmp_path / "bad.json"
    badjson.write_text("{lens: 50")
    badfield = tmp_path / "field.json"
    badfield.write_text(json.dumps({**CAMERA.to_dict(), "focal": 50}))
    badlens = tmp_path / "lens.json"
    badlens.write_text(json.dumps({**CAMERA.to_dict(), "lens": -1}))
    inputs = sorted(p.name for p in tmp_path.iterdir())
    out = tmp_path / "out.exr"
    cases = [
        ([nodepth], "no Depth pass"),
        ([nocam], "pass --camera"),
        ([nocam, "--camera", badjson], "not valid JSON"),
        ([nocam, "--camera", badfield], "unknown field(s): focal"),
        ([nocam, "--camera", badlens], "lens"),
        ([nocam, "--camera", tmp_path / "none.json"], "none.json"),
        ([wrongres], "camera resolution 128x48 does not match the image 64x48"),
        ([corrupt], "corrupt"),
        ([tmp_path / "missing.exr"], "missing.exr: no such file"),
        ([good, "--view-layer", "Nope"], "no view layer 'Nope'"),
        ([good, "--quality", "3"], "--quality"),
        ([good, "--blur-size", "4"], "--blur-size: must be odd"),
        ([good, "--radius", "-1"], "--radius"),
        ([good, "--radius", "abc"], "--radius"),
        ([good, "--culling", "sometimes"], "--culling"),
        ([good, "--preset", "insane"], "--preset"),
        ([good, "--match-cycles", "-2"], "distance must be positive"),
    ]
    for args, match in cases:
        rc, o, e = run(["apply", *args, "-o", out], capsys)
        assert_clean_error(rc, o, e, tmp_path, match=match, keep=inputs)
    # Output problems.
    for target, match in ((good, "output is the input"),
                          (tmp_path / "." / "good.exr", "output is the input"),
                          (tmp_path / "nodir" / "o.exr", "does not exist"),
                          (tmp_path / "o.png", "must end in .exr")):
        rc, o, e = run(["apply", good, "-o", target], capsys)
        assert_clean_error(rc, o, e, tmp_path, match=match, keep=inputs)
    assert good.read_bytes() == data
    rc, o, e = run(["apply", good], capsys)  # argparse errors are one line too
    assert_clean_error(rc, o, e, tmp_path, match="-o/--output", keep=inputs)


def test_stats_unwritable_leaves_no_output(tmp_path, capsys):
    src = write_scene(tmp_path / "in.exr")
    rc, o, e = run(["apply", src, "-o", tmp_path / "out.exr", "--stats",
                    tmp_path / "no" / "s.json", "--backend", "numpy"], capsys)
    assert_clean_error(rc, o, e, tmp_path, match="--stats", keep=["in.exr"])


def test_module_entry_point_exit_codes(tmp_path):
    """The real ``python -m vaopp_addon``: exit 2 and one line, no traceback."""
    src = write_scene(tmp_path / "in.exr", store_camera=False)
    p = subprocess.run([sys.executable, "-m", "vaopp_addon", "apply", str(src), "-o",
                        str(tmp_path / "o.exr")], capture_output=True, text=True,
                       cwd=cli.__file__.rsplit("/vaopp_addon/", 1)[0], timeout=120)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "pass --camera" in p.stderr
    p = subprocess.run([sys.executable, "-m", "vaopp_addon", "apply", "--help"],
                       capture_output=True, text=True,
                       cwd=cli.__file__.rsplit("/vaopp_addon/", 1)[0], timeout=120)
    assert p.returncode == 0 and "--no-adaptive" in p.stdout and "--backend" in p.stdout


def test_probe_noise_silenced_then_restored(capfd):
    from vaopp_addon.gpu import silenced_fds

    with silenced_fds():
        os.write(1, b"EGL noise\n")
        os.write(2, b"Vulkan noise\n")
    os.write(2, b"after\n")
    out, err = capfd.readouterr()
    assert (out, err) == ("", "after\n")


def test_rerun_on_own_output_replaces_passes(tmp_path, capsys):
    src = write_scene(tmp_path / "in.exr", multipart=True)
    one, two = tmp_path / "one.exr", tmp_path / "two.exr"
    assert run(["apply", src, "-o", one, "--backend", "numpy", "-q"], capsys)[0] == 0
    assert run(["apply", one, "-o", two, "--backend", "numpy", "-q", "--radius", "3"],
               capsys)[0] == 0
    a, b = exr.read_exr(one), exr.read_exr(two)
    assert [c.name for c in a.channels] == [c.name for c in b.channels]
    assert not np.array_equal(a.layers()[0].passes["VAO"]["V"], b.layers()[0].passes["VAO"]["V"])
