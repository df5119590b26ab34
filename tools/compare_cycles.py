"""Compare VAO++ with Cycles' ray-traced AO pass (and EEVEE's) on the demo scenes or a .blend.

For each scene (and each stereo eye) this renders, in this process with bpy:
- the ground truth: Cycles' AO pass with many samples (fixed seed 0, no denoiser, no adaptive
  sampling), which also gives the Depth, Normal, Position and Combined passes VAO++ reads;
- Cycles' AO pass at 1, 2, 4, ... samples with another seed (a sweep sharing the ground truth's
  seed would share its first samples and look better than it is);
- EEVEE's AO pass at the same distance;
- VAO++ (numpy, and the GPU path where it is importable and a GPU context exists) over the
  quality presets, with adaptive sampling and culling on and off, and with match-cycles;
and scores each on valid pixels (Depth < 1e9, |Normal| > 0.999) with RMSE, MAE and SSIM.

All Cycles renders use 0 light bounces (the AO pass is computed at the first hit only; bounces
only cost time). Pixels whose samples saw two surfaces (|Normal| < 0.999: silhouettes and creases,
10-30% of the surface pixels at 96 x 54) are left out of the scores.
The scene is changed in memory only; a user's .blend is never saved.

    .venv/bin/python tools/compare_cycles.py --size test [--scenes a,b] [--out DIR]
    .venv/bin/python tools/compare_cycles.py --blend shot.blend [--distance 0.5] --out DIR

Writes results.csv, results.json, table.md, and PNGs: error_vs_time_<scene>.png,
grid_<scene>.png (ground truth, Cycles low samples, EEVEE, VAO++), heat_<scene>.png.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import math
import os
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT, ROOT / "demo_scenes"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

from vaopp_addon.core import metrics  # noqa: E402
from vaopp_addon.core.match_cycles import match_cycles  # noqa: E402
from vaopp_addon.core.settings import PRESETS, Settings, SettingsError  # noqa: E402

GT_SEED = 0
SWEEP_SEED = 1
MARKER = "results.json"  # an --out folder holding other files must have come from this tool
EYE_POSITION_TOL = 2e-3  # relative: camera model vs Cycles' Position pass


class CompareError(RuntimeError):
    """Anything that stops the comparison (one-line message for the user)."""


@dataclass
class Row:
    scene: str
    view: str
    method: str  # ground_truth, cycles, eevee, vao_numpy, vao_gpu
    variant: str
    samples: float  # render samples, or VAO++ samples per pixel
    seconds: float
    rmse: float = float("nan")
    mae: float = float("nan")
    ssim: float = float("nan")
    valid_pixels: int = 0
    width: int = 0
    height: int = 0
    distance: float = 0.0
    settings: dict = field(default_factory=dict)
    note: str = ""


# --- rendering ---------------------------------------------------------------------------------
@contextlib.contextmanager
def _quiet(log_path: Path):
    """Send Blender's per-tile chatter (C-level stdout/stderr) to a log file."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with open(log_path, "ab") as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


def _exr_settings(scene) -> None:
    im = scene.render.image_settings
    if hasattr(im, "media_type"):  # 5.x: must come before file_format
        im.media_type = "MULTI_LAYER_IMAGE"
    im.file_format = "OPEN_EXR_MULTILAYER"
    im.color_depth = "32"
    im.exr_codec = "ZIP"
    if scene.render.use_multiview:
        im.views_format = "MULTIVIEW"


def _enable_passes(view_layer) -> None:
    view_layer.use_pass_z = True
    view_layer.use_pass_normal = True
    view_layer.use_pass_ambient_occlusion = True
    if hasattr(view_layer, "use_pass_position"):
        view_layer.use_pass_position = True


def render_passes(bpy, scene, view_layer: str, work: Path, tag: str, log: Path):
    """Render ``scene`` and return ({view: ExrLayer}, seconds of the render call)."""
    from vaopp_addon import exr

    _exr_settings(scene)
    path = work / f"{tag}.exr"
    with _quiet(log):
        t0 = time.perf_counter()
        if scene.render.use_multiview:
            # save_render writes per-eye files and then reports failure for multiview results
            # (bpy 5.3); the regular output path writes one multiview EXR.
            old = scene.render.filepath, scene.render.use_file_extension
            scene.render.filepath = str(work / tag)
            scene.render.use_file_extension = True
            try:
                bpy.ops.render.render(write_still=True, scene=scene.name)
            finally:
                scene.render.filepath, scene.render.use_file_extension = old
            seconds = time.perf_counter() - t0
        else:
            bpy.ops.render.render(scene=scene.name)
            seconds = time.perf_counter() - t0
            bpy.data.images["Render Result"].save_render(str(path), scene=scene)
    if not path.exists():
        raise CompareError(f"{scene.name}: the render wrote no {path.name} (see {log})")
    img = exr.read_exr(path)
    layers = {ly.view or "": ly for ly in img.layers() if ly.name == view_layer}
    if not layers:
        raise CompareError(f"{scene.name}: view layer {view_layer!r} missing from the render")
    path.unlink()
    return layers, seconds


def ao_of(layer, scene_name: str) -> np.ndarray:
    # 5.x names the pass "Ambient Occlusion", 4.x "AO".
    p = layer.passes.get("Ambient Occlusion", layer.passes.get("AO"))
    if p is None or "R" not in p:
        raise CompareError(f"{scene_name}: the render has no Ambient Occlusion pass (passes: "
                           f"{', '.join(sorted(layer.passes))})")
    return np.asarray(p["R"], np.float32)


def setup_cycles(scene, samples: int, seed: int) -> None:
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.samples = int(samples)
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.seed = seed
    c.use_animated_seed = False
    c.max_bounces = 0
    if hasattr(c, "time_limit"):
        c.time_limit = 0.0


def setup_eevee(scene, samples: int, distance: float) -> None:
    import build_scenes

    scene.render.engine = build_scenes.eevee_engine_id()
    scene.eevee.taa_render_samples = int(samples)
    scene.render.filter_size = 0.0
    build_scenes.set_eevee_ao_distance(scene, distance)


def check_camera(camera, layer, scene_name: str, view: str) -> float:
    """Largest distance between Cycles' Position pass and the camera model's reconstruction,
    relative to depth; raises when the model (e.g. of a stereo eye) does not fit the render."""
    from vaopp_addon.core.camera import view_positions

    pos = layer.passes.get("Position")
    depth = layer.depth()
    if pos is None or not all(c in pos for c in "XYZ"):
        return float("nan")  # EEVEE-only layers or old Blender: nothing to check against
    world = np.stack([pos[c] for c in "XYZ"], -1).astype(np.float32)
    valid = metrics.valid_mask(depth)
    vp = view_positions(depth, camera)
    cam = np.concatenate([vp[..., :2], -vp[..., 2:3], np.ones_like(vp[..., :1])], -1)
    m = np.asarray(camera.matrix_world, np.float32)
    rebuilt = cam @ m.T
    err = np.linalg.norm(rebuilt[..., :3] - world, axis=-1) / np.maximum(depth, 1e-6)
    worst = float(err[valid].max()) if valid.any() else 0.0
    if worst > EYE_POSITION_TOL:
        raise CompareError(f"{scene_name}{'/' + view if view else ''}: the camera model misses "
                           f"Cycles' Position pass by {worst:.2%} of depth (unsupported camera?)")
    return worst


# --- VAO++ --------------------------------------------------------------------------------------
def vao_variants(distance: float, quick: bool) -> list[tuple[str, Settings]]:
    """(label, settings): match-cycles at every preset, HIGH with the speed-ups off, and the
    naive radius = distance mapping for reference."""
    out = [("match-cycles", match_cycles(distance, Settings()))]
    presets = ["LOW", "HIGH"] if quick else list(PRESETS)
    for p in presets:
        out.append((f"{p} match", match_cycles(distance, Settings.from_preset(p))))
    base = match_cycles(distance, Settings())
    if not quick:
        out.append(("HIGH adaptive off", base.replace(adaptive=False)))
        out.append(("HIGH culling off", base.replace(culling="OFF")))
    out.append(("HIGH adaptive+culling off", base.replace(adaptive=False, culling="OFF")))
    out.append(("naive radius=distance", Settings(radius=distance)))
    return out


def gpu_backend(log: Path):
    """compute_vao_gpu when the GPU path imports and gets a context, else (None, reason)."""
    try:
        from vaopp_addon.gpu import compute_vao_gpu  # noqa: PLC0415
        from vaopp_addon.gpu.context import gpu_available
    except ImportError as exc:
        return None, f"GPU path not importable ({exc})"
    with _quiet(log):
        ok, why = gpu_available()
    return (compute_vao_gpu, "") if ok else (None, why)


# --- scoring and the cost ratio -----------------------------------------------------------------
def cycles_to_reach(rows: list[Row], target: float) -> dict:
    """Cycles sample count and time that reach RMSE ``target`` (log-log interpolation)."""
    pts = sorted((r.samples, r.rmse, r.seconds) for r in rows if math.isfinite(r.rmse))
    if not pts or not math.isfinite(target):
        return {"samples": None, "seconds": None, "bound": "n/a"}
    if pts[0][1] <= target:
        return {"samples": pts[0][0], "seconds": pts[0][2], "bound": "<="}
    for (s0, e0, t0), (s1, e1, t1) in zip(pts[:-1], pts[1:], strict=True):
        if e1 <= target < e0:
            f = (math.log(target) - math.log(e0)) / (math.log(e1) - math.log(e0))
            s = math.exp(math.log(s0) + f * (math.log(s1) - math.log(s0)))
            return {"samples": s, "seconds": t0 + (t1 - t0) * (s - s0) / (s1 - s0), "bound": "="}
    return {"samples": pts[-1][0], "seconds": pts[-1][2], "bound": ">"}


def _score(row: Row, ao: np.ndarray, gt: np.ndarray, mask: np.ndarray) -> Row:
    s = metrics.score(ao, gt, mask)
    row.rmse, row.mae, row.ssim = s["rmse"], s["mae"], s["ssim"]
    row.valid_pixels = s["valid_pixels"]
    return row


# --- one scene ----------------------------------------------------------------------------------
def compare_scene(bpy, scene, label: str, distance: float, args, work: Path, out: Path,
                  log: Path, gpu) -> tuple[list[Row], dict]:
    from vaopp_addon.blender.camera_bridge import camera_for_view
    from vaopp_addon.core import compute_vao

    scene.world.light_settings.distance = distance
    vl = scene.view_layers[args.view_layer] if args.view_layer else scene.view_layers[0]
    for other in scene.view_layers:
        other.use = other == vl
    _enable_passes(vl)
    w = scene.render.resolution_x * scene.render.resolution_percentage // 100
    h = scene.render.resolution_y * scene.render.resolution_percentage // 100
    common = {"scene": label, "width": w, "height": h, "distance": distance}
    rows: list[Row] = []
    images: dict[str, dict[str, np.ndarray]] = {}

    setup_cycles(scene, args.gt_samples, GT_SEED)
    gt_layers, gt_time = render_passes(bpy, scene, vl.name, work, f"{label}_gt", log)
    _say(f"{label}: ground truth {args.gt_samples} spp in {gt_time:.1f} s")
    views = list(gt_layers)
    per_view = {}
    for view in views:
        ly = gt_layers[view]
        depth = ly.depth()
        normal = ly.normal()
        if depth is None or normal is None:
            raise CompareError(f"{label}: the render lacks Depth or Normal passes")
        gt = ao_of(ly, label)
        mask = metrics.valid_mask(depth, normal)
        if not mask.any():
            raise CompareError(f"{label}: no valid pixels (the camera sees only background)")
        camera = camera_for_view(scene, view, w, h)
        cam_err = check_camera(camera, ly, label, view)
        # Bernoulli bound on the ground truth's own per-pixel noise (one binary ray per sample).
        gt_noise = math.sqrt(float(np.mean(gt[mask] * (1 - gt[mask]))) / args.gt_samples)
        per_view[view] = dict(depth=depth, normal=normal, gt=gt, mask=mask, camera=camera,
                              color=ly.combined(), cam_err=cam_err, gt_noise=gt_noise)
        rows.append(Row(view=view, method="ground_truth", variant=f"{args.gt_samples} spp",
                        samples=args.gt_samples, seconds=gt_time / len(views),
                        valid_pixels=int(mask.sum()), note=f"noise<={gt_noise:.4f}", **common))
        images.setdefault(view, {})["ground truth"] = gt

    setup_cycles(scene, 1, SWEEP_SEED)
    for spp in args.cycles_samples:
        scene.cycles.samples = spp
        layers, secs = render_passes(bpy, scene, vl.name, work, f"{label}_c{spp}", log)
        for view in views:
            pv = per_view[view]
            ao = ao_of(layers[view], label)
            rows.append(_score(Row(view=view, method="cycles", variant=f"{spp} spp", samples=spp,
                                   seconds=secs / len(views), **common), ao, pv["gt"],
                               pv["mask"]))
            if spp == args.grid_cycles_samples:
                images[view][f"Cycles {spp} spp"] = ao
        _say(f"{label}: Cycles {spp} spp {secs:.2f} s")

    if args.eevee:
        setup_eevee(scene, args.eevee_samples, distance)
        try:
            if not _EEVEE_WARM:  # the first EEVEE render compiles shaders (~25 s on llvmpipe)
                render_passes(bpy, scene, vl.name, work, f"{label}_eevee_warm", log)
                _EEVEE_WARM.append(True)
            layers, secs = render_passes(bpy, scene, vl.name, work, f"{label}_eevee", log)
        except (RuntimeError, CompareError) as exc:
            note = f"EEVEE failed: {str(exc).splitlines()[0]}"
            _say(f"{label}: {note}")
            rows.append(Row(view="", method="eevee", variant="failed", samples=0, seconds=0,
                            note=note, **common))
        else:
            for view in views:
                pv = per_view[view]
                ao = ao_of(layers[view], label)
                rows.append(_score(Row(view=view, method="eevee",
                                       variant=f"{args.eevee_samples} samples",
                                       samples=args.eevee_samples, seconds=secs / len(views),
                                       **common), ao, pv["gt"], pv["mask"]))
                images[view]["EEVEE"] = ao
            _say(f"{label}: EEVEE {secs:.2f} s")

    backends = [("vao_numpy", compute_vao)]
    if gpu[0] is not None:
        backends.append(("vao_gpu", gpu[0]))
    for view in views:
        pv = per_view[view]
        key = label + (f"/{view}" if view else "")
        inputs = out / "inputs"
        inputs.mkdir(exist_ok=True)
        # Inputs and references for tools/fit_match_cycles.py (no re-rendering while fitting).
        np.savez_compressed(
            inputs / f"{_safe(key)}.npz", depth=pv["depth"], normal=pv["normal"], gt=pv["gt"],
            mask=pv["mask"], eevee=images[view].get("EEVEE", np.zeros(0, np.float32)),
            camera=json.dumps(pv["camera"].to_dict()), distance=distance, key=key)
        for method, fn in backends:
            for name, st in vao_variants(distance, args.quick):
                args_ = (pv["depth"], pv["camera"], st)
                kw = {"normal": pv["normal"], "color": pv["color"]}
                if method == "vao_gpu":
                    try:  # untimed first call: shader compilation is a one-off cost
                        fn(*args_, **kw)
                    except RuntimeError as exc:
                        note = f"GPU path failed: {str(exc).splitlines()[0]}"
                        _say(f"{key}: {note}")
                        rows.append(Row(view=view, method=method, variant=name, samples=0,
                                        seconds=0, note=note, **common))
                        continue
                t0 = time.perf_counter()
                res = fn(*args_, **kw)
                secs = time.perf_counter() - t0
                spp = float(res.stats.get("samples_per_pixel", st.quality))
                rows.append(_score(Row(view=view, method=method, variant=name, samples=spp,
                                       seconds=secs, settings=st.as_dict(), **common), res.ao,
                                   pv["gt"], pv["mask"]))
                if name == "match-cycles":
                    images[view][f"VAO++ {'GPU' if method == 'vao_gpu' else 'numpy'}"] = res.ao
            _say(f"{label}{'/' + view if view else ''}: {method} done")

    summary = {}
    for view in views:
        vrows = [r for r in rows if r.view == view]
        cyc = [r for r in vrows if r.method == "cycles"]
        match = next(r for r in vrows if r.method == "vao_numpy" and r.variant == "match-cycles")
        eevee = next((r for r in vrows if r.method == "eevee" and math.isfinite(r.rmse)), None)
        reach = cycles_to_reach(cyc, match.rmse)
        key = label + (f"/{view}" if view else "")
        summary[key] = {
            "gt_samples": args.gt_samples, "gt_seconds": gt_time / len(views),
            "gt_noise_bound": per_view[view]["gt_noise"],
            "camera_check": per_view[view]["cam_err"],
            "vao_rmse": match.rmse, "vao_ssim": match.ssim, "vao_seconds": match.seconds,
            "eevee_rmse": eevee.rmse if eevee else None,
            "eevee_seconds": eevee.seconds if eevee else None,
            "vao_beats_eevee": (match.rmse <= eevee.rmse) if eevee else None,
            "cycles_equal_samples": reach["samples"], "cycles_equal_seconds": reach["seconds"],
            "cycles_equal_bound": reach["bound"],
            "cost_ratio": (reach["seconds"] / match.seconds
                           if reach["seconds"] and match.seconds > 0 else None),
        }
        if args.plots:
            _plots(out, key, vrows, images[view], per_view[view]["mask"])
    return rows, summary


_EEVEE_WARM: list[bool] = []


def _say(msg: str) -> None:
    print(msg, flush=True)


# --- pictures -----------------------------------------------------------------------------------
def _safe(key: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in key)


def _plots(out: Path, key: str, rows: list[Row], images: dict[str, np.ndarray],
           mask: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    _error_time_axes(ax, rows, key)
    fig.tight_layout()
    fig.savefig(out / f"error_vs_time_{_safe(key)}.png", dpi=90)
    plt.close(fig)

    gt = images["ground truth"]
    names = list(images)
    fig, axs = plt.subplots(1, len(names), figsize=(3.2 * len(names), 2.4), squeeze=False)
    for a, n in zip(axs[0], names, strict=True):
        a.imshow(np.where(mask, images[n], 1.0), cmap="gray", vmin=0, vmax=1)
        a.set_title(n, fontsize=9)
        a.axis("off")
    fig.tight_layout()
    fig.savefig(out / f"grid_{_safe(key)}.png", dpi=90)
    plt.close(fig)

    others = [n for n in names if n != "ground truth"]
    if others:
        fig, axs = plt.subplots(1, len(others), figsize=(3.2 * len(others), 2.6), squeeze=False)
        for a, n in zip(axs[0], others, strict=True):
            err = np.where(mask, images[n] - gt, 0.0)
            im = a.imshow(err, cmap="RdBu", vmin=-0.5, vmax=0.5)
            a.set_title(f"{n} - truth", fontsize=9)
            a.axis("off")
        fig.colorbar(im, ax=axs[0].tolist(), shrink=0.8)
        fig.savefig(out / f"heat_{_safe(key)}.png", dpi=90, bbox_inches="tight")
        plt.close(fig)


def _error_time_axes(ax, rows: list[Row], title: str) -> None:
    cyc = sorted((r for r in rows if r.method == "cycles"), key=lambda r: r.samples)
    if cyc:
        ax.plot([r.seconds for r in cyc], [r.rmse for r in cyc], "o-", color="tab:blue",
                label="Cycles AO (1, 2, 4, ... spp)")
        for r in cyc:
            ax.annotate(f"{r.samples:g}", (r.seconds, r.rmse), fontsize=6, xytext=(2, 2),
                        textcoords="offset points")
    for method, color, marker in (("eevee", "tab:green", "s"), ("vao_numpy", "tab:red", "^"),
                                  ("vao_gpu", "tab:purple", "v")):
        pts = [r for r in rows if r.method == method and math.isfinite(r.rmse)]
        if pts:
            ax.scatter([r.seconds for r in pts], [r.rmse for r in pts], color=color,
                       marker=marker, label=method.replace("_", " "), zorder=3)
            for r in pts:
                if r.variant == "match-cycles":
                    ax.scatter([r.seconds], [r.rmse], s=120, facecolors="none",
                               edgecolors="k", zorder=4)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("seconds (2-core CPU)")
    ax.set_ylabel("RMSE vs ground truth")
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)


def summary_plot(out: Path, rows: list[Row]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(dict.fromkeys((r.scene, r.view) for r in rows))
    n = len(keys)
    cols = min(4, n)
    nrows = -(-n // cols)
    fig, axs = plt.subplots(nrows, cols, figsize=(4 * cols, 3.2 * nrows), squeeze=False)
    for a, (s, v) in zip(axs.flat, keys, strict=False):
        _error_time_axes(a, [r for r in rows if r.scene == s and r.view == v],
                         s + (f"/{v}" if v else ""))
    for a in list(axs.flat)[n:]:
        a.axis("off")
    fig.tight_layout()
    path = out / "error_vs_time.png"
    fig.savefig(path, dpi=70)
    plt.close(fig)
    return path


# --- reports ------------------------------------------------------------------------------------
def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(fd, "w", newline="") as f:
        f.write(text)
    os.replace(tmp, path)


def _fmt(x, spec=".4f"):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def markdown(summary: dict, rows: list[Row], meta: dict) -> str:
    lines = [f"Machine: {meta['machine']}. Blender {meta['blender']}, size {meta['size']}, "
             f"ground truth {meta['gt_samples']} spp. VAO++ = match-cycles at default quality "
             "(numpy).", "",
             "| scene | px | AO dist | GT s | Cycles RMSE @1 spp | EEVEE RMSE | EEVEE s | "
             "VAO++ RMSE | VAO++ SSIM | VAO++ s | VAO++ ≤ EEVEE | Cycles spp for VAO++ RMSE | "
             "Cycles s | time ratio |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for key, s in summary.items():
        scene, _, view = key.partition("/")
        r1 = next((r for r in rows if r.scene == scene and r.view == view
                   and r.method == "cycles" and r.samples == 1), None)
        px = next(f"{r.width}x{r.height}" for r in rows if r.scene == scene)
        dist = next(r.distance for r in rows if r.scene == scene)
        beats = {None: "—", True: "yes", False: "**no**"}[s["vao_beats_eevee"]]
        spp = s["cycles_equal_samples"]
        spp_txt = "—" if spp is None else (
            {"<=": "≤ ", ">": "> ", "=": ""}[s["cycles_equal_bound"]] + f"{spp:.1f}")
        ratio = s["cost_ratio"]
        ratio_txt = "—" if ratio is None else (
            {"<=": "≤ ", ">": "> ", "=": ""}[s["cycles_equal_bound"]] + f"{ratio:.2g}×")
        lines.append(
            f"| {key} | {px} | {dist:g} | {s['gt_seconds']:.1f} | "
            f"{_fmt(r1.rmse if r1 else None)} | {_fmt(s['eevee_rmse'])} | "
            f"{_fmt(s['eevee_seconds'], '.2f')} | {_fmt(s['vao_rmse'])} | "
            f"{_fmt(s['vao_ssim'], '.3f')} | {_fmt(s['vao_seconds'], '.2f')} | {beats} | "
            f"{spp_txt} | {_fmt(s['cycles_equal_seconds'], '.2f')} | {ratio_txt} |")
    lines += ["", "All rows (RMSE / MAE / SSIM on valid pixels; seconds of the render or "
              "compute call):", "",
              "| scene | view | method | variant | spp | s | RMSE | MAE | SSIM |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r.scene} | {r.view} | {r.method} | {r.variant} | {r.samples:.3g} | "
                     f"{r.seconds:.3f} | {_fmt(r.rmse)} | {_fmt(r.mae)} | "
                     f"{_fmt(r.ssim, '.3f')} |")
    return "\n".join(lines) + "\n"


def write_reports(out: Path, rows: list[Row], summary: dict, meta: dict) -> None:
    fields = [f for f in Row.__dataclass_fields__ if f != "settings"]
    with tempfile.NamedTemporaryFile("w", dir=out, delete=False, newline="",
                                     prefix=".results.csv.") as f:
        wr = csv.DictWriter(f, fieldnames=fields)
        wr.writeheader()
        for r in rows:
            d = asdict(r)
            d.pop("settings")
            wr.writerow(d)
    os.replace(f.name, out / "results.csv")
    _atomic_write(out / "table.md", markdown(summary, rows, meta))
    doc = {"meta": meta, "summary": summary, "rows": [asdict(r) for r in rows]}
    _atomic_write(out / MARKER, json.dumps(doc, indent=1, default=float, allow_nan=True))


# --- main ---------------------------------------------------------------------------------------
def _int_list(text: str) -> list[int]:
    try:
        vals = [int(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") \
            from exc
    if not vals or any(v < 1 for v in vals):
        raise argparse.ArgumentTypeError(f"sample counts must be >= 1, got {text!r}")
    return sorted(set(vals))


def parse_args(argv):
    ap = argparse.ArgumentParser(description="Compare VAO++ and EEVEE with Cycles' AO pass.")
    ap.add_argument("--size", choices=("test", "full", "tiny"), default="test",
                    help="scene size: test (96 x 54), full (480 x 270), tiny (32 px wide, for the "
                         "test suite); a user's --blend keeps its own resolution at full")
    ap.add_argument("--scenes", default="", help="comma-separated demo scene names (default all)")
    ap.add_argument("--blend", action="append", default=[],
                    help="a user's .blend to compare instead (its scene camera and AO distance)")
    ap.add_argument("--scene-name", default="", help="scene in --blend (default: the active one)")
    ap.add_argument("--view-layer", default="", help="view layer (default: the first)")
    ap.add_argument("--distance", type=float, default=None,
                    help="AO distance (default: the scene's World > AO distance)")
    ap.add_argument("--out", default="out/compare", help="output folder")
    ap.add_argument("--gt-samples", type=int, default=None,
                    help="ground-truth samples (default 1024 test, 512 full)")
    ap.add_argument("--cycles-samples", type=_int_list, default=None,
                    help="Cycles sweep (default 1,2,4,...,128)")
    ap.add_argument("--grid-cycles-samples", type=int, default=4,
                    help="which Cycles sample count the picture grid shows")
    ap.add_argument("--no-eevee", dest="eevee", action="store_false")
    ap.add_argument("--eevee-samples", type=int, default=16,
                    help="EEVEE render samples (each costs ~1.5 s at 96 x 54 on llvmpipe)")
    ap.add_argument("--no-gpu", dest="gpu", action="store_false")
    ap.add_argument("--quick", action="store_true", help="fewer VAO++ variants")
    ap.add_argument("--no-plots", dest="plots", action="store_false",
                    help="skip the pictures (no matplotlib needed)")
    args = ap.parse_args(argv)
    if args.gt_samples is None:
        args.gt_samples = 512 if args.size == "full" else 1024
    if args.gt_samples < 1:
        ap.error("--gt-samples must be >= 1")
    if args.cycles_samples is None:
        args.cycles_samples = [2 ** i for i in range(8)]
    if args.distance is not None and not (math.isfinite(args.distance) and args.distance > 0):
        ap.error(f"--distance must be a positive number, got {args.distance}")
    return args


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise CompareError(f"--out {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).exists():
        raise CompareError(f"--out {out} holds other files; choose an empty or new folder")
    out.mkdir(parents=True, exist_ok=True)


def run(argv=None) -> int:
    args = parse_args(argv)
    import bpy
    import build_scenes

    out = Path(args.out)
    _check_out(out)
    log = out / "render.log"
    rows: list[Row] = []
    summary: dict = {}
    gpu = gpu_backend(log) if args.gpu else (None, "--no-gpu")
    if gpu[0] is None:
        _say(f"VAO++ GPU path skipped: {gpu[1]}")
    jobs: list[tuple[str, Any]] = []
    if args.blend:
        for b in args.blend:
            if not Path(b).is_file():
                raise CompareError(f"--blend {b}: no such file")
            jobs.append((Path(b).stem, b))
    else:
        names = [n.strip() for n in args.scenes.split(",") if n.strip()] or list(
            build_scenes.SCENES)
        for n in names:
            if n not in build_scenes.SCENES:
                raise CompareError(f"unknown demo scene {n!r}; choose from "
                                   f"{', '.join(build_scenes.SCENES)}")
        jobs = [(n, None) for n in names]
    if args.plots:
        try:
            import matplotlib  # noqa: F401
        except ImportError as exc:
            raise CompareError("matplotlib is needed for the pictures: pip install matplotlib, "
                               "or pass --no-plots") from exc
    with tempfile.TemporaryDirectory(prefix="vaopp_compare_") as tmp:
        for label, blend in jobs:
            with _quiet(log):
                if blend is None:
                    bpy.ops.wm.read_factory_settings(use_empty=True)
                else:
                    bpy.ops.wm.open_mainfile(filepath=str(blend), load_ui=False)
            if blend is None:
                scene = build_scenes.build_scene(label)
                if args.size == "tiny":
                    scene.render.resolution_x, scene.render.resolution_y = 32, 18
                    scene.render.resolution_percentage = 100
                else:
                    build_scenes.set_size(scene, args.size)
            else:
                scene = (bpy.data.scenes.get(args.scene_name) if args.scene_name
                         else bpy.context.scene)
                if scene is None:
                    raise CompareError(f"{blend}: no scene named {args.scene_name!r}")
                if scene.world is None:
                    raise CompareError(f"{blend}: scene {scene.name!r} has no World "
                                       "(the AO distance lives there)")
                if args.size == "test":
                    build_scenes.set_size(scene, "test")
                elif args.size == "tiny":
                    w0, h0 = scene.render.resolution_x, scene.render.resolution_y
                    scene.render.resolution_x = 32
                    scene.render.resolution_y = max(1, round(32 * h0 / max(w0, 1)))
                    scene.render.resolution_percentage = 100
            if args.view_layer and args.view_layer not in scene.view_layers:
                raise CompareError(f"{label}: no view layer {args.view_layer!r}")
            if scene.camera is None:
                raise CompareError(f"{label}: the scene has no camera")
            distance = args.distance or float(scene.world.light_settings.distance)
            r, s = compare_scene(bpy, scene, label, distance, args, Path(tmp), out, log, gpu)
            rows += r
            summary.update(s)
    renderer = ""
    if gpu[0] is not None:
        from vaopp_addon.gpu.context import renderer as gpu_renderer

        renderer = gpu_renderer()
    machine = _machine() + (f"; GPU path on {renderer}" if renderer else "")
    meta = {"machine": machine, "blender": bpy.app.version_string, "size": args.size,
            "gt_samples": args.gt_samples, "cycles_samples": args.cycles_samples,
            "eevee_samples": args.eevee_samples if args.eevee else None,
            "gpu": gpu[1] or "used"}
    write_reports(out, rows, summary, meta)
    plot = f", {summary_plot(out, rows)}" if args.plots else ""
    _say(f"wrote {out / 'table.md'}, {out / 'results.csv'}, {out / MARKER}{plot}")
    return 0


def _machine() -> str:
    cpu = "unknown CPU"
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return f"{cpu}, {os.cpu_count()} cores (Cycles on the CPU)"


def main(argv=None) -> int:
    from vaopp_addon.core import InputError
    from vaopp_addon.exr import ExrError

    try:
        return run(argv)
    except (CompareError, SettingsError, InputError, ExrError, metrics.MetricsError,
            OSError) as exc:
        print(f"compare_cycles: error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # bpy operators report failures as RuntimeError
        print(f"compare_cycles: error: {str(exc).strip().splitlines()[0]}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
