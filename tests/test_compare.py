"""The Cycles comparison: the cost-ratio interpolation, and one tiny end-to-end run in Blender."""

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TOOL = ROOT / "tools" / "compare_cycles.py"


def _tool():
    spec = importlib.util.spec_from_file_location("compare_cycles", TOOL)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["compare_cycles"] = mod  # dataclasses look their module up by name
    spec.loader.exec_module(mod)
    return mod


def _rows(mod, pts):
    return [mod.Row(scene="s", view="", method="cycles", variant="", samples=s, seconds=t,
                    rmse=e) for s, e, t in pts]


def test_cycles_to_reach_interpolates_in_log_log():
    mod = _tool()
    rows = _rows(mod, [(1, 0.4, 0.1), (4, 0.2, 0.3), (16, 0.1, 1.1)])
    r = mod.cycles_to_reach(rows, 0.2 / math.sqrt(2))  # halfway (in log) between 4 and 16
    assert r["bound"] == "="
    assert r["samples"] == pytest.approx(8.0)
    assert r["seconds"] == pytest.approx(0.3 + 0.8 * 4 / 12)
    assert mod.cycles_to_reach(rows, 0.5) == {"samples": 1, "seconds": 0.1, "bound": "<="}
    assert mod.cycles_to_reach(rows, 0.01)["bound"] == ">"


def _run(*args, timeout=300):
    return subprocess.run([sys.executable, str(TOOL), *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


@pytest.mark.blender
def test_compare_end_to_end_on_a_tiny_scene(tmp_path):
    pytest.importorskip("bpy")
    pytest.importorskip("matplotlib")
    out = tmp_path / "cmp"
    p = _run("--size", "tiny", "--scenes", "sphere_plane", "--no-eevee", "--no-gpu", "--quick",
             "--gt-samples", "64", "--cycles-samples", "1,4", "--out", str(out))
    assert p.returncode == 0, p.stderr[-2000:]
    for name in ("results.csv", "results.json", "table.md", "error_vs_time.png",
                 "error_vs_time_sphere_plane.png", "grid_sphere_plane.png",
                 "heat_sphere_plane.png", "inputs/sphere_plane.npz"):
        assert (out / name).stat().st_size > 0, name
    doc = json.loads((out / "results.json").read_text())
    rows = doc["rows"]
    methods = {r["method"] for r in rows}
    assert methods == {"ground_truth", "cycles", "vao_numpy"}
    cyc = {r["samples"]: r["rmse"] for r in rows if r["method"] == "cycles"}
    assert cyc[4] < cyc[1]  # more samples, less noise
    s = doc["summary"]["sphere_plane"]
    # A sphere on a plane: VAO++ must be in the right range, not a constant image.
    assert 0.0 < s["vao_rmse"] < 0.25
    assert s["camera_check"] < 1e-3
    vao = [r for r in rows if r["method"] == "vao_numpy"]
    assert all(r["valid_pixels"] > 300 for r in vao)
    assert "| sphere_plane | 32x18 |" in (out / "table.md").read_text()


@pytest.mark.blender
def test_compare_bad_input_is_one_line_and_touches_nothing(tmp_path):
    pytest.importorskip("bpy")
    p = _run("--scenes", "nope", "--out", str(tmp_path / "a"))
    assert p.returncode == 2
    assert p.stderr.strip().splitlines()[-1].startswith("compare_cycles: error: unknown demo")
    assert "Traceback" not in p.stderr
    user = tmp_path / "mine"
    user.mkdir()
    (user / "notes.txt").write_text("keep")
    p = _run("--size", "tiny", "--scenes", "sphere_plane", "--no-plots", "--out", str(user))
    assert p.returncode == 2 and "holds other files" in p.stderr
    assert sorted(x.name for x in user.iterdir()) == ["notes.txt"]
    p = _run("--blend", str(tmp_path / "missing.blend"), "--out", str(tmp_path / "b"))
    assert p.returncode == 2 and "no such file" in p.stderr


def test_match_cycles_maps_distance_and_keeps_the_base_quality():
    from vaopp_addon.core import Settings
    from vaopp_addon.core.match_cycles import RADIUS_PER_DISTANCE, match_cycles
    from vaopp_addon.core.settings import SettingsError

    base = Settings(quality=4, adaptive=False, culling="OFF", radius=7.0)
    s = match_cycles(0.5, base)
    assert s.radius == pytest.approx(0.5 * RADIUS_PER_DISTANCE)
    assert match_cycles(2.0, base).radius == pytest.approx(4 * s.radius)
    assert (s.quality, s.adaptive, s.culling) == (4, False, "OFF")
    for bad in (0.0, -1.0, float("nan"), "x"):
        with pytest.raises(SettingsError, match="match-cycles distance"):
            match_cycles(bad, base)


@pytest.mark.blender
def test_compare_takes_a_users_blend(tmp_path):
    """A saved .blend (its own camera and World AO distance), as a TD would pass one."""
    pytest.importorskip("bpy")
    out = tmp_path / "cmp"
    p = _run("--blend", str(ROOT / "demo_scenes" / "blend" / "sphere_plane.blend"), "--size",
             "tiny", "--no-eevee", "--no-gpu", "--quick", "--gt-samples", "16",
             "--cycles-samples", "1", "--no-plots", "--out", str(out))
    assert p.returncode == 0, p.stderr[-2000:]
    assert not list(out.glob("*.png"))
    doc = json.loads((out / "results.json").read_text())
    gt = next(r for r in doc["rows"] if r["method"] == "ground_truth")
    assert (gt["width"], gt["height"], gt["distance"]) == (32, 18, 1.0)


BUILD_CHECK = """
import sys
sys.path.insert(0, sys.argv[1])
import bpy, build_scenes
for name, spec in build_scenes.SCENES.items():
    s = build_scenes.build_scene(name)
    d = s["vaopp_ao_distance"]
    assert abs(d - spec.distance) < 1e-6, name
    assert abs(s.world.light_settings.distance - d) < 1e-6, name  # stored as float32
    assert s.camera is not None and s.camera.type == "CAMERA", name
    meshes = [o for o in s.objects if o.type == "MESH"]
    assert len(meshes) >= 2 and all(o.data.materials for o in meshes), name
    assert build_scenes.set_size(s, "test") == tuple(s["vaopp_size_test"]), name
    assert (s.render.resolution_x, s.render.resolution_y) == tuple(s["vaopp_size_test"])
assert bpy.data.scenes["ortho"].camera.data.type == "ORTHO"
assert bpy.data.scenes["stereo"].render.use_multiview
try:
    build_scenes.build_scene("nope")
except build_scenes.SceneError as exc:
    assert "unknown demo scene" in str(exc)
else:
    raise AssertionError("no error for an unknown scene")
print("BUILT", len(build_scenes.SCENES))
"""


@pytest.mark.blender
def test_every_demo_scene_builds_with_distance_camera_and_materials():
    pytest.importorskip("bpy")
    p = subprocess.run([sys.executable, "-c", BUILD_CHECK, str(ROOT / "demo_scenes")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "BUILT 8" in p.stdout
