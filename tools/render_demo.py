"""Render a bundled demo scene in the background with the VAO++ extension and write, into out/:

- ``<scene>.exr``: Blender's multilayer EXR with the add-on's ``<layer>.VAO.V`` (the AO) and
  ``<layer>.VAOCombined.RGBA`` (the image with VAO++ applied) beside the plain passes;
- ``<scene>_triptych.png``: image with VAO++ | AO | plain render, side by side (sRGB).

    .venv/bin/python tools/render_demo.py [--scene interior] [--size full|test] [--samples 16]

The extension is built with Blender's own tool and installed into a throw-away user folder, as
an artist would install the zip: the demo exercises the shipped add-on, not a shortcut.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REPO = "vaopp_demo"


class DemoError(RuntimeError):
    """A one-line reason the demo cannot run."""


def _args(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="interior", help="demo scene (demo_scenes/build_scenes.py)")
    ap.add_argument("--size", default="full", choices=("full", "test"),
                    help="full = 480x270, test = 96x54")
    ap.add_argument("--samples", type=int, default=16, help="Cycles samples (default 16)")
    ap.add_argument("--quality", type=int, default=16, choices=(2, 4, 8, 16, 32, 64),
                    help="VAO++ quality (samples per pixel)")
    ap.add_argument("--out", default=str(ROOT / "out"), help="output folder (default out/)")
    ap.add_argument("--no-match-cycles", dest="match_cycles", action="store_false",
                    help="keep the schema's default look instead of matching the scene's Cycles "
                         "AO distance (the add-on's Match Cycles button)")
    return ap.parse_args(argv)


def _install(bpy, tmp: Path) -> str:
    """Build the zip with Blender's extension tool and install + enable it; returns the module."""
    tool = Path(bpy.utils.system_resource("SCRIPTS")) / "addons_core/bl_pkg/cli/blender_ext.py"
    dist = tmp / "dist"
    dist.mkdir()
    proc = subprocess.run([sys.executable, str(tool), "build", "--source-dir", str(ROOT),
                           "--output-dir", str(dist)], capture_output=True, text=True,
                          check=False)
    zips = list(dist.glob("*.zip"))
    if proc.returncode != 0 or len(zips) != 1:
        last = (proc.stderr or proc.stdout).strip().splitlines()
        raise DemoError(f"building the extension failed: {last[-1] if last else 'no output'}")
    repo_dir = tmp / "repo"
    repo_dir.mkdir()
    bpy.context.preferences.extensions.repos.new(name=REPO, module=REPO, source="USER",
                                                 custom_directory=str(repo_dir))
    res = bpy.ops.extensions.package_install_files(filepath=str(zips[0]), repo=REPO,
                                                   enable_on_install=True)
    module = f"bl_ext.{REPO}.vaopp"
    if res != {"FINISHED"} or module not in sys.modules:
        raise DemoError("installing the extension zip failed")
    return module


def _srgb(x):
    import numpy as np

    x = np.clip(np.nan_to_num(x, nan=0.0), 0.0, 1.0).astype(np.float32)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def _triptych(exr_path: Path, layer: str, png: Path) -> None:
    import numpy as np
    import OpenImageIO as oiio

    sys.path.insert(0, str(ROOT))
    from vaopp_addon import exr

    ly = next((x for x in exr.read_exr(exr_path).layers() if x.name == layer), None)
    if ly is None or "VAO" not in ly.passes:
        raise DemoError(f"{exr_path} has no {layer}.VAO pass: VAO++ did not run (see above)")
    plain = ly.combined()[..., :3]
    shaded = np.stack([ly.passes["VAOCombined"][c] for c in "RGB"], axis=-1)
    ao = np.repeat(ly.passes["VAO"]["V"][..., None], 3, axis=-1)
    h = plain.shape[0]
    gap = np.ones((h, 4, 3), np.float32)
    # AO is a factor, shown as is (1 = white); the images through sRGB.
    row = np.concatenate([_srgb(shaded), gap, ao.astype(np.float32), gap, _srgb(plain)], axis=1)
    spec = oiio.ImageSpec(row.shape[1], h, 3, oiio.UINT8)
    tmp = png.with_name(f".{png.name}.tmp.png")
    out = oiio.ImageOutput.create(str(tmp))
    if out is None or not out.open(str(tmp), spec):
        raise DemoError(f"cannot write {png}: {oiio.geterror()}")
    ok = out.write_image(np.ascontiguousarray(row, dtype=np.float32))
    out.close()
    if not ok:
        tmp.unlink(missing_ok=True)
        raise DemoError(f"cannot write {png}")
    os.replace(tmp, png)


def main(argv=None) -> int:
    args = _args(argv)
    out_dir = Path(args.out)
    tmp = Path(tempfile.mkdtemp(prefix="vaopp-demo-"))
    # Blender's user folders go to a temporary place: the demo never touches a real config.
    os.environ["BLENDER_USER_RESOURCES"] = str(tmp / "user")
    try:
        import bpy

        sys.path.insert(0, str(ROOT / "demo_scenes"))
        import build_scenes

        module = _install(bpy, tmp)
        bpy.ops.wm.read_homefile(use_empty=True)
        try:
            scene = build_scenes.build_scene(args.scene)
        except build_scenes.SceneError as exc:
            raise DemoError(str(exc)) from exc
        for other in [s for s in bpy.data.scenes if s != scene]:
            bpy.data.scenes.remove(other)
        w, h = build_scenes.set_size(scene, args.size)
        scene.cycles.samples = args.samples
        vl = scene.view_layers[0]
        vl.vaopp.enabled = True  # also turns on the Depth and Normal passes
        scene.vaopp.quality = str(args.quality)
        if args.match_cycles:  # the View Layer panel's "Match Cycles AO Distance" button
            with bpy.context.temp_override(scene=scene, view_layer=vl):
                bpy.ops.vaopp.match_cycles()
        ims = scene.render.image_settings
        if hasattr(ims, "media_type"):
            ims.media_type = "MULTI_LAYER_IMAGE"
        ims.file_format = "OPEN_EXR_MULTILAYER"
        ims.color_depth = "32"
        out_dir.mkdir(parents=True, exist_ok=True)
        exr_path = out_dir / f"{args.scene}.exr"
        scene.render.filepath = str(out_dir / args.scene)
        scene.render.use_file_extension = True
        print(f"render_demo: {args.scene} at {w}x{h}, Cycles {args.samples} samples, "
              f"VAO++ quality {args.quality}, radius {vl.vaopp.radius:.3g} "
              f"(Blender {bpy.app.version_string})", flush=True)
        t0 = time.perf_counter()
        with bpy.context.temp_override(scene=scene):
            bpy.ops.render.render(write_still=True, scene=scene.name)
        t_render = time.perf_counter() - t0
        state = sys.modules[f"{module}.vaopp_addon.blender.render"].STATE
        if state.errors:
            raise DemoError(state.errors[-1])
        stats = state.last_stats.get(vl.name)
        if stats is None or not exr_path.is_file():
            raise DemoError(f"VAO++ produced no result for {args.scene} (see the lines above)")
        png = out_dir / f"{args.scene}_triptych.png"
        _triptych(exr_path, vl.name, png)
        print(f"render_demo: render + VAO++ {t_render:.2f} s, of which VAO++ "
              f"{stats['seconds']['total']:.3f} s ({stats['backend']}, "
              f"{stats['samples_per_pixel']:.1f} samples/px)")
        print(f"render_demo: wrote {exr_path} and {png} (VAO++ | AO | plain)")
        return 0
    except DemoError as exc:
        print(f"render_demo: error: {exc}", file=sys.stderr)
        return 1
    except ImportError as exc:
        print(f"render_demo: error: cannot import {exc.name} (run tools/setup.sh and use "
              ".venv/bin/python)", file=sys.stderr)
        return 1
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
