"""Blender test fixtures: build the extension zip with Blender's own tool, install and enable it
once per session in a throw-away extension repository, and give each test a fresh scene.

Blender's user folders point at a temporary directory (set before bpy is first imported) so the
tests never touch a real Blender configuration.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_USER = tempfile.mkdtemp(prefix="vaopp-blender-user-")
if "bpy" not in sys.modules:
    os.environ["BLENDER_USER_RESOURCES"] = _USER

bpy = pytest.importorskip("bpy")

REPO = "vaopp_test"
MODULE = f"bl_ext.{REPO}.vaopp"
EEVEE = "BLENDER_EEVEE" if bpy.app.version >= (5, 0, 0) else "BLENDER_EEVEE_NEXT"


def ext_tool() -> Path:
    tool = Path(bpy.utils.system_resource("SCRIPTS")) / "addons_core/bl_pkg/cli/blender_ext.py"
    assert tool.is_file(), f"Blender's extension tool is missing: {tool}"
    return tool


def build_zip(out_dir: Path) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([sys.executable, str(ext_tool()), "build", "--source-dir", str(ROOT),
                           "--output-dir", str(out_dir)], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    zips = list(out_dir.glob("vaopp-*.zip"))
    assert len(zips) == 1, proc.stdout
    return zips[0]


@pytest.fixture(scope="session")
def ext_zip(tmp_path_factory) -> Path:
    return build_zip(tmp_path_factory.mktemp("dist"))


@pytest.fixture(scope="session")
def addon(ext_zip, tmp_path_factory):
    """The installed, enabled extension's package (``bl_ext.vaopp_test.vaopp``)."""
    import addon_utils

    repo_dir = tmp_path_factory.mktemp("ext_repo")
    repos = bpy.context.preferences.extensions.repos
    repo = repos.get(REPO) if hasattr(repos, "get") else None
    if repo is None:
        repo = repos.new(name=REPO, module=REPO, custom_directory=str(repo_dir), source="USER")
    res = bpy.ops.extensions.package_install_files(filepath=str(ext_zip), repo=REPO,
                                                   enable_on_install=True)
    assert res == {"FINISHED"}, res
    mod = sys.modules.get(MODULE)
    assert mod is not None, f"{MODULE} not imported after install"
    assert addon_utils.check(MODULE)[1], "extension installed but not enabled"
    yield mod
    addon_utils.disable(MODULE)


@pytest.fixture
def scene(addon):
    """A fresh, empty file with the extension enabled; returns its scene."""
    bpy.ops.wm.read_homefile(use_empty=True)
    return bpy.context.scene


def build_corner(scene, *, engine: str = "CYCLES", size=(48, 32), ortho: bool = False,
                 out_dir: Path | None = None, fmt: str = "OPEN_EXR_MULTILAYER"):
    """A room corner (floor + two walls) with a box and a sphere, seen by a camera."""
    import math

    import bmesh

    def add_mesh(name, build):
        me = bpy.data.meshes.new(name)
        bm = bmesh.new()
        build(bm)
        bm.to_mesh(me)
        bm.free()
        ob = bpy.data.objects.new(name, me)
        scene.collection.objects.link(ob)
        return ob

    def plane(bm, size_xy, z=0.0):
        bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=size_xy)
        for v in bm.verts:
            v.co.z += z

    add_mesh("Floor", lambda bm: plane(bm, 4.0))
    wall = add_mesh("WallX", lambda bm: plane(bm, 4.0))
    wall.rotation_euler = (math.pi / 2, 0, 0)
    wall.location = (0, 2.0, 2.0)
    wall2 = add_mesh("WallY", lambda bm: plane(bm, 4.0))
    wall2.rotation_euler = (0, math.pi / 2, 0)
    wall2.location = (-2.0, 0, 2.0)
    box = add_mesh("Box", lambda bm: bmesh.ops.create_cube(bm, size=1.0))
    box.location = (-0.6, 0.8, 0.5)
    ball = add_mesh("Ball", lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=16,
                                                                 v_segments=8, radius=0.5))
    ball.location = (0.8, 0.2, 0.5)
    cam_data = bpy.data.cameras.new("Camera")
    if ortho:
        cam_data.type = "ORTHO"
        cam_data.ortho_scale = 6.0
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = (4.5, -5.0, 3.5)
    cam.rotation_euler = (math.radians(66), 0, math.radians(42))
    scene.camera = cam
    light = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    scene.collection.objects.link(light)
    light.rotation_euler = (0.6, 0.2, 0.4)
    if scene.world is None:
        scene.world = bpy.data.worlds.new("World")
    r = scene.render
    r.engine = engine
    r.resolution_x, r.resolution_y = size
    r.resolution_percentage = 100
    if engine == "CYCLES":
        scene.cycles.samples = 2
        scene.cycles.use_denoising = False
        scene.cycles.device = "CPU"
    else:
        scene.eevee.taa_render_samples = 1
    ims = r.image_settings
    if hasattr(ims, "media_type"):
        ims.media_type = "MULTI_LAYER_IMAGE" if fmt == "OPEN_EXR_MULTILAYER" else "IMAGE"
    ims.file_format = fmt
    if fmt.startswith("OPEN_EXR"):
        ims.color_depth = "32"
    if out_dir is not None:
        r.filepath = str(out_dir / "frame_")
    return scene
