"""Shared pytest set-up.

- The repo root goes on sys.path (not tests/) so ``import vaopp_addon`` works from any working
  directory; the root's own ``__init__.py`` is the extension entry point and imports bpy, so it
  is never imported as a package by the tests (pyproject uses --import-mode=importlib).
- ``blender_render``: real multilayer EXRs rendered by Blender itself (Cycles, 32x24, 1 sample)
  in a subprocess, so the EXR reader is tested on Blender's real layouts: bpy 5.3 writes
  multi-part files, bpy 4.2 single-part ones.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

BLENDER_PYTHONS = {"5.3": ROOT / ".venv" / "bin" / "python",
                   "4.2": ROOT / ".venv42" / "bin" / "python"}

# A cube resting on a floor, seen by the default camera; writes OUT and OUT.camera.json
# (Blender's camera fields, as vaopp_addon.core.camera.Camera expects).
RENDER_SCRIPT = r'''
import json, sys
import bpy
out, stereo = sys.argv[1], sys.argv[2] == "1"
bpy.ops.wm.read_factory_settings(use_empty=False)
sc = bpy.context.scene
bpy.ops.mesh.primitive_plane_add(size=20, location=(0, 0, -1))
sc.render.engine = "CYCLES"
sc.cycles.samples = 1
sc.cycles.device = "CPU"
sc.render.resolution_x, sc.render.resolution_y, sc.render.resolution_percentage = 32, 24, 100
vl = sc.view_layers[0]
vl.use_pass_z = vl.use_pass_normal = True
if stereo:
    sc.render.use_multiview = True
    sc.render.views_format = "STEREO_3D"
isf = sc.render.image_settings
if bpy.app.version >= (5, 0, 0):
    isf.media_type = "MULTI_LAYER_IMAGE"  # 5.x: must precede file_format
isf.file_format = "OPEN_EXR_MULTILAYER"
isf.color_depth = "32"
if stereo:
    isf.views_format = "MULTIVIEW"
sc.render.filepath = out
bpy.ops.render.render(write_still=True)
cam, cd, r = sc.camera, sc.camera.data, sc.render
fields = dict(type=cd.type, lens=cd.lens, sensor_width=cd.sensor_width,
              sensor_height=cd.sensor_height, sensor_fit=cd.sensor_fit, shift_x=cd.shift_x,
              shift_y=cd.shift_y, ortho_scale=cd.ortho_scale, clip_start=cd.clip_start,
              clip_end=cd.clip_end, matrix_world=[list(row) for row in cam.matrix_world],
              resolution_x=r.resolution_x, resolution_y=r.resolution_y,
              pixel_aspect_x=r.pixel_aspect_x, pixel_aspect_y=r.pixel_aspect_y)
with open(out + ".camera.json", "w") as f:
    json.dump(fields, f)
'''


@pytest.fixture(scope="session")
def blender_render(tmp_path_factory):
    """``blender_render(version, stereo=False)`` -> (exr_path, camera_json_path); cached."""
    cache: dict = {}

    def render(version: str, stereo: bool = False):
        key = (version, stereo)
        if key not in cache:
            py = BLENDER_PYTHONS[version]
            if not py.exists():
                pytest.skip(f"{py} missing: run tools/setup.sh")
            d = tmp_path_factory.mktemp(f"render{version.replace('.', '')}{'s' if stereo else ''}")
            script = d / "render.py"
            script.write_text(RENDER_SCRIPT)
            out = d / "render.exr"
            p = subprocess.run([str(py), str(script), str(out), "1" if stereo else "0"],
                               capture_output=True, text=True, timeout=300)
            assert p.returncode == 0 and out.exists(), p.stdout[-2000:] + p.stderr[-2000:]
            cam = Path(str(out) + ".camera.json")
            json.loads(cam.read_text())
            cache[key] = (out, cam)
        return cache[key]

    return render
