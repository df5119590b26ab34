"""VAO++ as a render-layer post process: render handlers that compute AO from the passes and
write each frame with VAO++ applied.

Why this design (checked on bpy 5.3.1 and 4.2.23, background and ``ops.render.render``):
- Python has no hook between "passes exist" and "compositor runs". The handler order per frame
  is render_pre -> engine -> compositor -> file saved -> render_post -> render_write (render_write
  only when a file is written: -f/-a, write_still, animation), render_complete once at the end.
- So ``render_post`` saves the Render Result with ``Image.save_render`` as a multilayer EXR in a
  temporary folder (the scene's image settings are switched for that one call and restored, the
  user's output path is never touched), reads it with ``vaopp_addon.exr`` and computes the AO of
  every view layer with VAO++ on, for every view.
- ``render_write`` then rewrites the frame Blender just saved: a multilayer EXR gets
  ``<layer>.VAO.V`` and ``<layer>.VAOCombined.RGBA``; other image formats get the output layer's
  image with VAO++ applied, encoded by Blender itself (``save_render`` of a float image with the
  scene's settings, so colour management and dithering match the plain render). Always through a
  temporary file + ``os.replace``, and only a file whose mtime shows this render wrote it.
- F12 (no file written): the result goes to the image 'VAO++ Result', and each layer's AO to the
  float image 'VAO++ <layer>' that the compositor node reads.
A failure leaves Blender's own frame untouched and prints / shows one line naming the problem.
"""

from __future__ import annotations

import functools
import os
import queue
import shutil
import sys
import tempfile
import threading
import time
import traceback
from dataclasses import dataclass, field

import bpy
import numpy as np
from bpy.app.handlers import persistent

from .. import exr
from ..core import InputError, SettingsError, apply_vao, compute_vao
from ..core.camera import Camera, CameraError
from .camera_bridge import CameraSetupError, camera_for_view
from .props import settings_from_view_layer

SUPPORTED_ENGINES = ("CYCLES", "BLENDER_EEVEE", "BLENDER_EEVEE_NEXT")
MOVIE_FORMATS = ("FFMPEG", "AVI_JPEG", "AVI_RAW")
RESULT_IMAGE = "VAO++ Result"
AO_IMAGE_PREFIX = "VAO++ "
_KNOWN_ERRORS = (InputError, SettingsError, CameraError, CameraSetupError, exr.ExrError, OSError)


class VaoppError(RuntimeError):
    """A VAO++ problem the artist can fix; the message says what to change."""


@dataclass
class LayerResult:
    layer: str
    view: str  # '' for a mono render
    ao: np.ndarray  # H x W float32, row 0 at the top
    image: np.ndarray  # H x W x 4, Combined with VAO++ applied
    camera: Camera
    stats: dict


@dataclass
class _State:
    t0: float = 0.0
    results: dict = field(default_factory=dict)  # frame -> [LayerResult]
    skipped: set = field(default_factory=set)  # layers that failed their pre-check
    said: set = field(default_factory=set)  # one-time notes already printed this render
    errors: list = field(default_factory=list)
    last_error: str = ""  # shown in the panel
    last_stats: dict = field(default_factory=dict)  # layer -> stats of its last render


STATE = _State()
# Work for the main thread: in the UI Blender runs render handlers in its render job thread,
# where bpy data must not be changed. A timer (registered with the add-on, UI only) drains it.
_deferred: queue.SimpleQueue = queue.SimpleQueue()
_shown_errors = [0]  # how many of STATE.errors the UI has already shown in a popup


# --- reporting ----------------------------------------------------------------------------------
def _say(msg: str) -> None:
    print(f"VAO++: {msg}", flush=True)


def _note_once(key: str, msg: str) -> None:
    if key not in STATE.said:
        STATE.said.add(key)
        _say(msg)


def _error(msg: str) -> None:
    STATE.errors.append(msg)
    STATE.last_error = msg
    print(f"VAO++ error: {msg}", file=sys.stderr, flush=True)


def _fail(context: str, exc: BaseException) -> None:
    if isinstance(exc, (VaoppError, *_KNOWN_ERRORS)):
        _error(f"{context}: {exc}")
    else:  # a bug: one line for the artist, the traceback only on request
        _error(f"{context}: internal error ({type(exc).__name__}: {exc}); "
               "set VAOPP_DEBUG=1 for details")
        if os.environ.get("VAOPP_DEBUG"):
            traceback.print_exc()


def _on_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _run_on_main(fn) -> None:
    if _on_main_thread():
        fn()
    else:
        _deferred.put(fn)


def _drain():
    while True:
        try:
            fn = _deferred.get_nowait()
        except queue.Empty:
            break
        try:
            fn()
        except Exception as exc:  # noqa: BLE001  (reported, never raised into Blender's UI)
            _fail("deferred update", exc)
    _popup_errors()
    return DRAIN_INTERVAL


def _popup_errors() -> None:
    """Show errors of the last render in a popup (the UI's counterpart of the stderr line)."""
    new = STATE.errors[_shown_errors[0]:]
    _shown_errors[0] = len(STATE.errors)
    wm = bpy.context.window_manager
    if not new or wm is None or not wm.windows:
        return

    def draw(menu, _context):
        for line in new[-5:]:
            menu.layout.label(text=line, icon="ERROR")

    wm.popup_menu(draw, title="VAO++", icon="ERROR")


# --- which layers, which views ------------------------------------------------------------------
def enabled_layers(scene) -> list:
    return [vl for vl in scene.view_layers if vl.use and vl.vaopp.enabled]


def render_views(scene) -> list[tuple[str, str]]:
    """(view name, file suffix) of each rendered view; [('', '')] for a mono render."""
    rd = scene.render
    if not rd.use_multiview:
        return [("", "")]
    if rd.views_format == "STEREO_3D":
        return [(v.name, v.file_suffix) for v in rd.views
                if v.name in ("left", "right") and v.use]
    return [(v.name, v.file_suffix) for v in rd.views if v.use]


def compositor_active(scene) -> bool:
    """True when Blender's written frame comes from a compositor node tree."""
    if not scene.render.use_compositing:
        return False
    if hasattr(scene, "compositor_effects"):  # 5.3+: a stack of effects (node groups)
        return any(e.enable_for_render and e.node_group is not None and len(e.node_group.nodes)
                   for e in scene.compositor_effects)
    if hasattr(bpy.types.Scene, "compositing_node_group") and bpy.app.version >= (5, 0, 0):
        tree = scene.compositing_node_group  # 5.0-5.2
    else:
        tree = scene.node_tree if scene.use_nodes else None  # 4.x
    return tree is not None and len(tree.nodes) > 0


def precheck(scene, view_layer) -> str | None:
    """Why ``view_layer`` cannot get VAO++ in this render, or None."""
    engine = scene.render.engine
    if engine not in SUPPORTED_ENGINES:
        return (f"render engine {engine} is not supported: use Cycles or EEVEE "
                "(Render properties > Render Engine)")
    if not view_layer.use_pass_z:
        return (f"view layer '{view_layer.name}' has no Depth pass: enable View Layer "
                "properties > Passes > Data > Z (toggling VAO++ off and on does it)")
    try:
        camera_for_view(scene, render_views(scene)[0][0], 4, 4)
    except (CameraSetupError, CameraError) as exc:
        return str(exc)
    return None


# --- backend ------------------------------------------------------------------------------------
def _gpu_compute():
    """(compute_vao_gpu, None) when the GPU path should run here, else (None, reason)."""
    if not _on_main_thread():
        return None, ("a GPU context exists only on Blender's main thread (this render runs "
                      "in a job thread)")
    if bpy.app.background and bpy.app.version < (5, 0, 0):
        # 4.x background has no gpu.init; the context an EEVEE render leaves behind runs the
        # shaders but gave wrong AO in a test (bpy 4.2.23, up to 0.44 off numpy): never use it.
        return None, "Blender 4.x has no usable GPU context in background mode"
    try:
        from ..gpu import auto_gpu, compute_vao_gpu
    except ImportError as exc:
        return None, f"the GPU path is not available in this build ({exc})"
    ok, info = auto_gpu()  # the one Auto policy (software OpenGL included: measured faster)
    if not ok:
        return None, info
    return compute_vao_gpu, None


def compute(depth, camera, settings, normal, color, progress=None):
    """AO through the backend the settings ask for (Render > VAO++ > Backend)."""
    if settings.backend in ("AUTO", "GPU"):
        auto = settings.backend == "AUTO"
        fn, why = _gpu_compute()
        if fn is not None:
            try:
                return fn(depth, camera, settings, normal=normal, color=color,
                          progress=progress)
            except InputError:
                raise
            except RuntimeError as exc:  # no context / shader failure: said, never hidden
                if not auto:
                    raise VaoppError(f"backend GPU failed: {exc}") from exc
                why = f"the GPU path failed ({exc})"
        elif not auto:
            raise VaoppError(f"backend GPU is unavailable: {why}; set Render > VAO++ > Backend "
                             "to Auto or CPU")
        _note_once("backend", f"using the numpy backend: {why}")
    return compute_vao(depth, camera, settings, normal=normal, color=color, progress=progress)


# --- saving and reading the passes --------------------------------------------------------------
def _snapshot(ims) -> dict:
    return {p.identifier: getattr(ims, p.identifier) for p in ims.bl_rna.properties
            if not p.is_readonly and p.type != "POINTER"}


def save_passes(scene, folder: str) -> dict[str, str]:
    """Save every pass of the Render Result as float multilayer EXR(s) in ``folder``; returns
    {view name: path} ('' for mono)."""
    img = bpy.data.images.get("Render Result")
    if img is None:
        raise VaoppError("no Render Result to read the passes from")
    ims = scene.render.image_settings
    before = _snapshot(ims)
    base = os.path.join(folder, "passes.exr")
    views = render_views(scene)
    try:
        if hasattr(ims, "media_type"):  # 5.x: media type first, or the format is refused
            ims.media_type = "MULTI_LAYER_IMAGE"
        ims.file_format = "OPEN_EXR_MULTILAYER"
        ims.color_depth = "32"
        ims.exr_codec = "NONE"  # a temporary file: speed over size (ZIP cost 1.8 s at 1080p)
        if hasattr(ims, "views_format"):
            ims.views_format = "INDIVIDUAL"
        try:
            img.save_render(base)
        except RuntimeError:
            # Multiview: Blender writes passes_L.exr / passes_R.exr and then reports the plain
            # name as unsaved (4.2 and 5.3). Only that case is accepted, checked just below.
            if views == [("", "")]:
                raise
    finally:
        for k, v in before.items():
            try:
                setattr(ims, k, v)
            except (TypeError, AttributeError):
                pass  # settings that the restored format greys out (read-only for it)
    out = {}
    for name, suffix in views:
        path = base if not name else os.path.join(folder, f"passes{suffix}.exr")
        if not os.path.isfile(path):
            raise VaoppError(f"Blender did not save the passes of view '{name or 'mono'}'")
        out[name] = path
    return out


def compute_frame(scene, layers, progress=None) -> list[LayerResult]:
    """AO and the VAO++ image of each (enabled layer, view) of the render that just finished.
    ``progress(fraction)`` (0..1 over all layers and views) drives the window manager's bar."""
    folder = tempfile.mkdtemp(prefix="vaopp-")
    results = []
    try:
        files = save_passes(scene, folder)
        jobs = max(1, len(files) * len(layers))
        done = 0
        for view, path in files.items():
            image = exr.read_exr(path)
            by_name = {ly.name: ly for ly in image.layers()}
            for vl in layers:
                label = vl.name + (f" (view {view})" if view else "")
                ly = by_name.get(vl.name)
                try:
                    if ly is None:
                        raise VaoppError(f"view layer '{vl.name}' is missing from the render")
                    step = None if progress is None else functools.partial(
                        _sub_progress, progress, done, jobs)
                    results.append(_compute_layer(scene, vl, ly, view, image, step))
                except Exception as exc:  # noqa: BLE001  (one layer failing keeps the others)
                    _fail(f"view layer {label}", exc)
                done += 1
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return results


def _sub_progress(progress, done: int, jobs: int, fraction: float) -> None:
    progress((done + fraction) / jobs)


def _wm_progress(wm, fraction: float) -> None:
    wm.progress_update(int(1000 * fraction))


def _compute_layer(scene, vl, ly, view, image, progress=None) -> LayerResult:
    depth = ly.depth()
    if depth is None:
        raise VaoppError(f"view layer '{vl.name}' has no Depth pass: enable View Layer "
                         "properties > Passes > Data > Z")
    normal = ly.normal()
    if normal is None:
        _note_once(f"normal:{vl.name}", f"view layer '{vl.name}' has no Normal pass: normals "
                   "are rebuilt from depth (enable Passes > Data > Normal for exact normals)")
    color = ly.combined()
    if color is None:
        raise VaoppError(f"view layer '{vl.name}' has no Combined pass")
    settings = settings_from_view_layer(vl)
    camera = camera_for_view(scene, view, image.width, image.height,
                             allow_update=_on_main_thread())
    res = compute(depth, camera, settings, normal, color, progress)
    out = apply_vao(color, res.ao, settings)
    return LayerResult(vl.name, view, res.ao, out, camera, res.stats)


# --- Blender images (F12 result, compositor node input) ---------------------------------------
def _to_image(name: str, rgba: np.ndarray, is_data: bool):
    h, w = rgba.shape[:2]
    img = bpy.data.images.get(name)
    if img is not None and (tuple(img.size) != (w, h) or not img.is_float):
        bpy.data.images.remove(img)
        img = None
    if img is None:
        img = bpy.data.images.new(name, w, h, alpha=True, float_buffer=True, is_data=is_data)
    # Blender's pixels are bottom-up; ours are top-down.
    img.pixels.foreach_set(np.ascontiguousarray(rgba[::-1], dtype=np.float32).ravel())
    img.update()
    return img


def ao_rgba(ao: np.ndarray) -> np.ndarray:
    rgba = np.ones(ao.shape + (4,), np.float32)
    rgba[..., :3] = ao[..., None]
    return rgba


def update_images(scene, results: list[LayerResult]) -> None:
    """'VAO++ <layer>' (AO, read by the compositor node) and 'VAO++ Result' (the output layer
    with VAO++ applied, what F12 shows)."""
    first_view = render_views(scene)[0][0]
    mine = [r for r in results if r.view == first_view]
    for r in mine:
        _to_image(AO_IMAGE_PREFIX + r.layer, ao_rgba(r.ao), is_data=True)
        STATE.last_stats[r.layer] = r.stats
    shown = next((r for r in mine if r.layer == _output_layer(scene)), mine[0] if mine else None)
    if shown is not None:
        _to_image(RESULT_IMAGE, shown.image, is_data=False)
    from . import nodes  # the node's inner tint depends on the layer's settings

    nodes.refresh_groups(scene)


def _output_layer(scene) -> str | None:
    """The view layer Blender writes into a single-layer image (the first one rendered)."""
    used = [vl.name for vl in scene.view_layers if vl.use]
    return used[0] if used else None


# --- writing the frame --------------------------------------------------------------------------
def produced_path(scene, frame: int, view: str, suffix: str) -> str | None:
    """The file Blender saved for this frame and view in this render, or None. A file counts as
    produced only if it was modified after the render started (never touch older files)."""
    rd = scene.render
    candidates = [rd.frame_path(frame=frame, view=view) if view else rd.frame_path(frame=frame)]
    # write_still / F12 + save names the file without a frame number.
    base = bpy.path.abspath(rd.filepath)
    ext = rd.file_extension if rd.use_file_extension else ""
    candidates.append(base + suffix + ext)
    fresh = []
    for c in candidates:
        try:
            mtime = os.path.getmtime(c)
        except OSError:
            continue
        if mtime >= STATE.t0 - 1e-3:
            fresh.append((mtime, c))
    return max(fresh)[1] if fresh else None


def write_frame(scene, frame: int, results: list[LayerResult]) -> None:
    rd = scene.render
    ims = rd.image_settings
    fmt = ims.file_format
    if fmt in MOVIE_FORMATS:
        _note_once("movie", f"movie output ({fmt}) cannot be rewritten: render to an image "
                   "format (e.g. OpenEXR MultiLayer or PNG) and encode afterwards")
        return
    views_format = getattr(ims, "views_format", "INDIVIDUAL")
    if rd.use_multiview and views_format == "STEREO_3D":
        _note_once("stereo3d", "stereo 3D output (anaglyph, side by side ...) cannot be "
                   "rewritten: set Output > Views Format to Individual")
        return
    if rd.use_multiview and views_format == "MULTIVIEW":
        targets = [("", "")]  # one multiview EXR holds every view
    else:
        targets = render_views(scene)
    for view, suffix in targets:
        path = produced_path(scene, frame, view, suffix)
        if path is None:
            raise VaoppError(f"frame {frame}: cannot find the file Blender just saved (looked "
                             f"for {rd.frame_path(frame=frame)}; files older than this render "
                             "are never touched)")
        mine = results if (view == "" and rd.use_multiview) else \
            [r for r in results if r.view == view]
        if fmt == "OPEN_EXR_MULTILAYER":
            _write_multilayer(path, mine)
        else:
            _write_single(scene, path, mine, view)
            if scene.vaopp.save_ao_file:
                _write_ao_file(scene, path, mine)
        _say(f"frame {frame}: wrote {path}")


def _write_multilayer(path: str, results: list[LayerResult]) -> None:
    image = exr.read_exr(path)
    for r in results:
        v = r.view if image.views else None
        if v is not None and v not in image.views:
            raise VaoppError(f"{path} has no view '{v}'")
        image.set_pass(r.layer, exr.AO_PASS, {"V": r.ao}, view=v)
        image.set_pass(r.layer, exr.AO_COMBINED_PASS,
                       {c: r.image[..., i] for i, c in enumerate("RGBA")}, view=v)
        image.set_camera(r.camera, v)
    exr.write_exr(image, path, allow_overwrite_input=True)


def _write_single(scene, path: str, results: list[LayerResult], view: str) -> None:
    if compositor_active(scene):
        _note_once("compositor", "the frame comes from the compositor and is left as it is: "
                   "add the VAO++ node to the node tree (Add > VAO++) to place the AO there")
        return
    layer = _output_layer(scene)
    r = next((r for r in results if r.layer == layer and r.view == view), None)
    if r is None:
        return  # the written layer has VAO++ off
    folder, base = os.path.split(path)
    stem, ext = os.path.splitext(base)
    tmp = os.path.join(folder, f".{stem}.vaopp-tmp{ext}")
    img = None
    try:
        img = _to_image("VAO++ write", r.image, is_data=False)
        img.save_render(tmp, scene=scene)  # Blender encodes it exactly as it did the frame
        os.replace(tmp, path)
    finally:
        if img is not None:
            bpy.data.images.remove(img)
        if os.path.exists(tmp):
            os.remove(tmp)


def _write_ao_file(scene, path: str, mine: list[LayerResult]) -> None:
    if not mine:
        return
    stem = os.path.splitext(path)[0]
    out = stem + ".VAO.exr"
    if os.path.exists(out) and not scene.render.use_overwrite:
        _note_once("ao-overwrite", f"{out} exists and Output > Overwrite is off: not written")
        return
    h, w = mine[0].ao.shape
    image = exr.ExrImage("", w, h, False, (), [])  # built here: no input file to protect
    for r in mine:
        image.set_pass(r.layer, exr.AO_PASS, {"V": r.ao})
    image.set_camera(mine[0].camera)
    exr.write_exr(image, out)


# --- handlers -----------------------------------------------------------------------------------
@persistent
def on_render_init(scene, *_args):
    STATE.t0 = time.time()
    _shown_errors[0] = 0
    STATE.results.clear()
    STATE.skipped.clear()
    STATE.said.clear()
    STATE.errors.clear()
    STATE.last_error = ""
    for vl in enabled_layers(scene):
        why = precheck(scene, vl)
        if why:
            STATE.skipped.add(vl.name)
            _error(f"view layer '{vl.name}' skipped: {why}")


@persistent
def on_render_post(scene, *_args):
    layers = [vl for vl in enabled_layers(scene) if vl.name not in STATE.skipped]
    if not layers:
        return
    frame = scene.frame_current
    t = time.perf_counter()
    # The window manager's progress bar exists only in the UI and only on the main thread.
    wm = bpy.context.window_manager if _on_main_thread() and not bpy.app.background else None
    progress = None
    if wm is not None:
        wm.progress_begin(0, 1000)
        progress = functools.partial(_wm_progress, wm)
    try:
        results = compute_frame(scene, layers, progress)
    except Exception as exc:  # noqa: BLE001  (the plain render must survive any failure)
        _fail(f"frame {frame}", exc)
        return
    finally:
        if wm is not None:
            wm.progress_end()
    STATE.results[frame] = results
    for r in results:
        st = r.stats
        view = f" view {r.view}" if r.view else ""
        _say(f"frame {frame} layer '{r.layer}'{view}: {st['seconds']['total']:.2f} s "
             f"({st['backend']}, {st['samples_per_pixel']:.1f} samples/px)")
    _say(f"frame {frame}: {len(results)} layer view(s) in {time.perf_counter() - t:.2f} s")

    def _images():
        try:
            update_images(scene, results)
        except Exception as exc:  # noqa: BLE001
            _fail("updating the VAO++ images", exc)

    _run_on_main(_images)


@persistent
def on_render_write(scene, *_args):
    frame = scene.frame_current
    results = STATE.results.pop(frame, None)
    if not results:
        return

    def _write():
        try:
            write_frame(scene, frame, results)
        except Exception as exc:  # noqa: BLE001  (Blender's own frame stays as it was saved)
            _fail(f"frame {frame}: VAO++ not applied to the saved file, the plain render is "
                  "kept", exc)

    _run_on_main(_write)


@persistent
def on_render_end(scene, *_args):
    STATE.results.clear()


HANDLERS = (
    ("render_init", on_render_init),
    ("render_post", on_render_post),
    ("render_write", on_render_write),
    ("render_complete", on_render_end),
    ("render_cancel", on_render_end),
)


DRAIN_INTERVAL = 0.25  # seconds; the timer only exists in the UI (background has no event loop)


def register():
    for name, fn in HANDLERS:
        lst = getattr(bpy.app.handlers, name)
        if fn not in lst:
            lst.append(fn)
    if not bpy.app.background:
        bpy.app.timers.register(_drain, first_interval=DRAIN_INTERVAL, persistent=True)


def unregister():
    for name, fn in HANDLERS:
        lst = getattr(bpy.app.handlers, name)
        while fn in lst:
            lst.remove(fn)
    if bpy.app.timers.is_registered(_drain):
        bpy.app.timers.unregister(_drain)
    while not _deferred.empty():
        _deferred.get_nowait()
