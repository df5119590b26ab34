"""Command-line tool: ``python -m vaopp_addon apply INPUT.exr -o OUTPUT.exr [options]``.

Applies VAO++ to every view layer (and view) of a multilayer EXR that has a Depth pass and writes
OUTPUT.exr with all input channels plus ``<layer>.VAO.V`` and ``<layer>.VAOCombined.RGBA``.
The settings flags are generated from ``core.settings.SCHEMA``.

Errors an artist can cause (bad file, bad camera, bad value) print one line
``vaopp: error: ...`` and exit 2 without writing anything; genuine bugs keep their traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

from .core.camera import Camera, CameraError
from .core.settings import PARAMS, PRESETS, SCHEMA, Param, Settings, SettingsError
from .exr import (
    AO_COMBINED_PASS,
    AO_PASS,
    ExrError,
    check_output_path,
    read_exr,
    same_file,
    write_exr,
)

PROG = "vaopp"


class CliError(Exception):
    """A user-facing error: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    # argparse prints the whole usage block on errors; the contract is one line.
    def error(self, message: str):
        raise CliError(f"{message} (see --help)")


def flag_name(p: Param) -> str:
    return "--" + p.name.replace("_", "-")


def _num(v: float | None) -> str:
    return f"{v:g}" if v is not None else "?"


def _param_help(p: Param) -> str:
    unit = f" {p.unit}" if p.unit and p.unit != "fraction" else ""
    h = f"{p.label}: {p.why}."
    if p.kind in ("float", "int"):
        if p.choices:
            h += f" One of {', '.join(map(str, p.choices))}."
        elif p.min is not None:
            h += f" Range [{_num(p.min)}, {_num(p.max)}]{unit}" + (", odd." if p.odd else ".")
        h += f" Default {p.default}{unit}."
    elif p.kind == "bool":
        h += f" Default {'on' if p.default else 'off'}."
    elif p.kind == "enum":
        h += " " + "; ".join(f"{i[0].lower()}: {i[2]}" for i in p.items)
        h += f". Default {p.default.lower()}."
    elif p.kind == "color":
        h += (f" Three numbers in [{_num(p.min)}, {_num(p.max)}]. "
              f"Default {' '.join(map(str, p.default))}.")
    return h.replace("%", "%%")


def add_schema_arguments(parser: argparse.ArgumentParser) -> None:
    """One flag per schema parameter (default None = "not given", so presets apply)."""
    groups = {"artistic": parser.add_argument_group("artistic settings (View Layer)"),
              "quality": parser.add_argument_group("quality settings (Render)")}
    for p in SCHEMA:
        if not p.cli:
            continue
        g = groups.get(p.group, parser)
        dest = p.name
        if p.kind == "float":
            g.add_argument(flag_name(p), dest=dest, type=float, metavar="X", help=_param_help(p))
        elif p.kind == "int":
            g.add_argument(flag_name(p), dest=dest, type=int, metavar="N",
                           choices=list(p.choices) or None, help=_param_help(p))
        elif p.kind == "bool":
            g.add_argument(flag_name(p), dest=dest, action=argparse.BooleanOptionalAction,
                           default=None, help=_param_help(p))
        elif p.kind == "enum":
            g.add_argument(flag_name(p), dest=dest, type=str.lower,
                           choices=[i[0].lower() for i in p.items], help=_param_help(p))
        elif p.kind == "color":
            g.add_argument(flag_name(p), dest=dest, type=float, nargs=3,
                           metavar=("R", "G", "B"), help=_param_help(p))
        else:  # a new kind in the schema must get a flag here, not silently none
            raise AssertionError(f"schema kind {p.kind!r} of {p.name} has no CLI mapping")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m vaopp_addon",
                     description="VAO++ volumetric ambient occlusion for Blender's EXR passes.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    ap = sub.add_parser(
        "apply", help="apply VAO++ to a multilayer EXR",
        description="Apply VAO++ to every view layer of a multilayer EXR (Depth pass required; "
                    "Normal and Combined used when present). OUTPUT gets the input's channels "
                    "plus <layer>.VAO.V (1 = unoccluded) and <layer>.VAOCombined.RGBA.")
    ap.add_argument("input", metavar="INPUT.exr", help="multilayer EXR as Blender writes it")
    ap.add_argument("-o", "--output", metavar="OUTPUT.exr", required=True,
                    help="output EXR (never the input; written atomically)")
    ap.add_argument("--preset", type=lambda s: s.lower().replace("-", "_").replace(" ", "_"),
                    choices=[k.lower() for k in PRESETS], metavar="PRESET",
                    help=f"quality preset ({', '.join(k.lower() for k in PRESETS)}); explicit "
                         "flags override it")
    ap.add_argument("--view-layer", metavar="NAME",
                    help="only this view layer (default: every layer with a Depth pass)")
    ap.add_argument("--camera", metavar="CAMERA.json",
                    help="camera as JSON of Blender's camera fields (overrides the camera "
                         "stored in the EXR by the add-on)")
    ap.add_argument("--stats", metavar="STATS.json",
                    help="write per-layer timings, samples per pixel, stages and decisions")
    ap.add_argument("--match-cycles", type=float, metavar="DISTANCE",
                    help="adjust the settings to match Cycles' AO pass of this distance "
                         "(overrides the settings it matches)")
    ap.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    add_schema_arguments(ap)
    return parser


def settings_from_args(args: argparse.Namespace) -> Settings:
    overrides: dict[str, Any] = {}
    for p in SCHEMA:
        v = getattr(args, p.name, None)
        if v is not None:
            overrides[p.name] = v.upper() if p.kind == "enum" else v
    try:
        s = Settings.from_preset(args.preset, **overrides) if args.preset else Settings(
            **overrides)
        if args.match_cycles is not None:
            try:
                from .core.match_cycles import match_cycles
            except ImportError as exc:
                raise CliError("--match-cycles is not available in this build "
                               f"(vaopp_addon.core.match_cycles: {exc})") from exc
            s = match_cycles(args.match_cycles, s)
    except SettingsError as exc:
        raise CliError(_flagify(str(exc))) from exc
    return s


def _flagify(msg: str) -> str:
    """'blur_size: must be odd' -> '--blur-size: must be odd' (the name the user typed)."""
    name = msg.split(":", 1)[0]
    return flag_name(PARAMS[name]) + msg[len(name):] if name in PARAMS else msg


# --- progress --------------------------------------------------------------------------------
class Progress:
    """A text bar on stderr, redrawn only when it moves; nothing when quiet or not a TTY."""

    WIDTH = 30

    def __init__(self, quiet: bool, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = not quiet and getattr(self.stream, "isatty", lambda: False)()
        self.label = ""
        self._last = -1

    def start(self, label: str) -> None:
        self.label, self._last = label, -1
        self(0.0)

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        n = int(max(0.0, min(1.0, float(fraction))) * 100)
        if n == self._last:
            return
        self._last = n
        fill = n * self.WIDTH // 100
        self.stream.write(f"\r{PROG}: {self.label} [{'#' * fill}{'.' * (self.WIDTH - fill)}]"
                          f" {n:3d}%")
        self.stream.flush()

    def done(self) -> None:
        if self.enabled:
            self.stream.write("\r\033[K")
            self.stream.flush()


# --- backends --------------------------------------------------------------------------------
def _core_api():
    """(compute_vao, apply_vao, InputError) from the numpy core, or a clear CliError."""
    try:
        from .core import InputError, apply_vao, compute_vao
    except ImportError as exc:
        raise CliError(f"the numpy VAO++ core is not available ({exc})") from exc
    return compute_vao, apply_vao, InputError


def _gpu_backend():
    """compute_vao_gpu, or raise ImportError with the reason it is unavailable."""
    from .gpu import compute_vao_gpu

    return compute_vao_gpu


def _gpu_auto_veto() -> str | None:
    """Why auto should not use the GPU here, or None (the policy is vaopp_addon.gpu.auto_gpu)."""
    try:
        from .gpu import auto_gpu
    except ImportError as exc:
        return f"gpu not available: {exc}"
    ok, info = auto_gpu()
    return None if ok else f"gpu not available: {info}"


def run_layer(layer, camera: Camera, settings: Settings, progress: Progress, state: dict):
    """compute_vao for one layer on the chosen backend. ``state['gpu_failed']`` remembers
    why the GPU did not run in auto mode, so later layers don't retry it."""
    compute_vao, _, input_error = _core_api()
    depth = layer.depth()
    normal = layer.normal()
    combined = layer.combined()
    color = None if combined is None else combined[..., :3]
    kw = dict(normal=normal, color=color, progress=progress)
    backend = settings.backend
    note = None
    if backend == "AUTO" and "gpu_failed" not in state:
        veto = _gpu_auto_veto()
        if veto:
            state["gpu_failed"] = veto
    if backend in ("GPU", "AUTO") and "gpu_failed" not in state:
        try:
            fn = _gpu_backend()
        except ImportError as exc:
            if backend == "GPU":
                raise CliError(f"--backend gpu: the GPU path is not available ({exc})") from exc
            state["gpu_failed"] = f"gpu not available: {exc}"
        else:
            try:
                return fn(depth, camera, settings, **kw), None
            except input_error:
                raise
            except RuntimeError as exc:  # no GPU context / shader failure: reported, not hidden
                if backend == "GPU":
                    raise CliError(f"--backend gpu failed: {exc}") from exc
                state["gpu_failed"] = f"gpu failed: {str(exc).splitlines()[0]}"
    if backend == "AUTO":
        note = state["gpu_failed"]
    return compute_vao(depth, camera, settings, **kw), note


def _layer_camera(args, image, layer, cli_camera: Camera | None) -> Camera:
    cam = cli_camera or image.camera(layer.view)
    if cam is None:
        raise CliError(f"{args.input}: no camera stored in the EXR for layer {layer.label}; "
                       "pass --camera CAMERA.json (Blender's camera fields)")
    rx, ry, w, h = cam.resolution_x, cam.resolution_y, image.width, image.height
    if (rx, ry) == (w, h):
        return cam
    # A render at a resolution percentage: the image is the camera's resolution scaled by one
    # factor p (Blender rounds each side), so some p puts both sides within a pixel.
    lo = max((w - 1) / rx, (h - 1) / ry)
    hi = min((w + 1) / rx, (h + 1) / ry)
    if lo > hi:
        raise CliError(f"camera resolution {rx}x{ry} does not match the image {w}x{h} "
                       f"(not the same frame at another resolution percentage) ({args.input})")
    return cam.with_resolution(w, h)


def _mean_spp(layers: list[dict]) -> float:
    px = sum(s.get("width", 0) * s.get("height", 0) for s in layers)
    if not px:
        return 0.0
    return sum(s["samples_per_pixel"] * s.get("width", 0) * s.get("height", 0)
               for s in layers) / px


def cmd_apply(args: argparse.Namespace) -> int:
    _, apply_vao, input_error = _core_api()
    settings = settings_from_args(args)
    check_output_path(args.output, args.input)
    if args.stats:
        if any(same_file(args.stats, p) for p in (args.input, args.output)):
            raise CliError(f"--stats {args.stats}: must differ from the input and output")
        folder = os.path.dirname(os.path.abspath(args.stats))
        if not os.path.isdir(folder):
            raise CliError(f"--stats {args.stats}: folder {folder} does not exist")
    cli_camera = Camera.from_json(args.camera) if args.camera else None
    image = read_exr(args.input)
    layers = image.depth_layers(args.view_layer)
    cameras = [_layer_camera(args, image, ly, cli_camera) for ly in layers]
    progress = Progress(args.quiet)
    state: dict = {}
    per_layer = []
    for ly, cam in zip(layers, cameras, strict=True):
        progress.start(ly.label)
        try:
            res, note = run_layer(ly, cam, settings, progress, state)
        except input_error as exc:
            raise CliError(f"{args.input}: layer {ly.label}: {exc}") from exc
        finally:
            progress.done()
        image.set_pass(ly.name, AO_PASS, {"V": res.ao}, view=ly.view)
        combined = ly.combined()
        stats = dict(res.stats)
        stats["decisions"] = dict(stats.get("decisions", {}))
        if note:
            stats["decisions"]["backend"] = f"numpy ({note})"
        if combined is not None:
            try:
                out = apply_vao(combined, res.ao, settings)
            except input_error as exc:
                raise CliError(f"{args.input}: layer {ly.label}: {exc}") from exc
            image.set_pass(ly.name, AO_COMBINED_PASS, dict(zip("RGBA", (
                out[..., i] for i in range(4)), strict=True)), view=ly.view)
        else:
            stats["decisions"]["combined"] = "no Combined pass: VAOCombined not written"
        if cli_camera is not None:
            image.set_camera(cam, ly.view if image.views else None)
        per_layer.append({"layer": ly.name, "view": ly.view, **stats})
    backends = sorted({s["backend"] for s in per_layer})
    total = sum(s["seconds"]["total"] for s in per_layer)
    stats_tmp = None
    if args.stats:
        summary = {"input": os.path.abspath(args.input), "output": os.path.abspath(args.output),
                   "backend": backends[0] if len(backends) == 1 else backends,
                   "seconds": {"total": total}, "samples_per_pixel": _mean_spp(per_layer),
                   "settings": settings.as_dict(), "layers": per_layer}
        stats_tmp = _write_json_tmp(args.stats, summary)
    try:
        write_exr(image, args.output)
        if stats_tmp:  # both outputs or neither
            os.replace(stats_tmp, args.stats)
    finally:
        if stats_tmp and os.path.exists(stats_tmp):
            os.remove(stats_tmp)
    if not args.quiet:
        notes = sorted({s["decisions"]["backend"] for s in per_layer
                        if "backend" in s["decisions"]})
        print(f"{PROG}: wrote {args.output}: {len(per_layer)} layer(s), backend "
              f"{'/'.join(notes or backends)}, {total:.2f} s", file=sys.stderr)
    return 0


def _write_json_tmp(path: str, data: dict) -> str:
    """Write JSON next to ``path`` under a temporary name; the caller renames it into place."""
    tmp = os.path.join(os.path.dirname(os.path.abspath(path)),
                       f".{os.path.basename(path)}.tmp{os.getpid()}")
    try:
        with open(tmp, "w") as f:
            json.dump(data, f, indent=2, sort_keys=True, allow_nan=False)
            f.write("\n")
    except (OSError, ValueError) as exc:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise CliError(f"--stats {path}: cannot write: {getattr(exc, 'strerror', None) or exc}"
                       ) from exc
    return tmp


def main(argv: list[str] | None = None) -> int:
    t0 = time.perf_counter()
    try:
        args = build_parser().parse_args(argv)
        if args.command == "apply":
            return cmd_apply(args)
        raise CliError(f"unknown command {args.command}")  # argparse already refuses these
    except (CliError, ExrError, CameraError, SettingsError) as exc:
        msg = " ".join(str(exc).split())  # one line, whatever the message held
        print(f"{PROG}: error: {msg}", file=sys.stderr)
        return 2
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"{PROG}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted after {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        return 130
