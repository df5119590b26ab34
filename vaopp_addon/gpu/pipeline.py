"""VAO++ on the GPU: the numpy pipeline (core/pipeline.py) pass by pass in GLSL.

``compute_vao_gpu`` has compute_vao's signature, validation and stats (plus ``gpu_renderer``).
``GpuVao`` runs the passes on GPU textures and is shared with the viewport, which feeds it the
viewport's own depth.

Passes (fragment shaders into float textures by default, compute shaders as the alternative: the
same entry files either way; docs/gpu.md has the measurement behind the choice):
cull cells -> cull blocks -> vao (normals inline) -> blur (1 or 2 passes) -> stats; the composite
stage (final mapping, luminance) is fused into the last of vao/blur.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..core import kernel as K
from ..core import pipeline as CP
from ..core.samples import rotated_sets
from ..core.settings import SAMPLE_COUNTS, Settings
from .context import get_gpu, renderer
from .runner import Runner
from .shaders import Field, ParamBlock, PassSpec, enum_index

F32 = np.float32
MODE = "fragment"  # measured faster than compute on llvmpipe (docs/gpu.md); both are tested
STATS_TILE = 16  # statistics reduction tile (pixels per side)

_FLOATS = ("fx", "fy", "cx1", "cy1", "f_min", "half_radius", "max_radius_px", "ortho_rs_cap",
           "cutoff_px", "adaptive_min_px", "thickness", "radius", "presence", "power",
           "intensity", "lum_lo", "lum_two_w", "lum_softness",
           "r00", "r01", "r02", "r10", "r11", "r12", "r20", "r21", "r22",
           "view_p22", "view_p23",  # the viewport's depth linearisation
           "ray_ifx", "ray_rx0", "ray_ify", "ray_ry0")
_INTS = ("width", "height", "quality", "culling_samples", "lum_mode")
PARAMS = ParamBlock(tuple(Field(n, "int") for n in _INTS) + tuple(Field(n, "float")
                                                                   for n in _FLOATS))


def core_constants() -> tuple[tuple[str, float | int], ...]:
    """Numeric constants of the numpy core, generated into the GLSL (never copied by hand)."""
    return (("DEPTH_MIN", float(K.DEPTH_MIN)), ("DEPTH_BACKGROUND", float(K.DEPTH_BACKGROUND)),
            ("OPEN_DEPTH", float(K.OPEN_DEPTH)),
            # kernel.depth_tolerance's two terms, rounded to float32 as numpy does.
            ("DEPTH_TOL_EPS", float(F32(8 * K.EPS32))), ("DEPTH_TOL_ABS", float(F32(1e-3))),
            ("CULL_BLOCK", int(CP.CULL_BLOCK)),
            ("CULL_SAMPLES", int(CP.CULL_SAMPLES)), ("CULL_OPEN", float(CP.CULL_OPEN)))


def sample_table() -> np.ndarray:
    """(9 * len(SAMPLE_COUNTS)) x 64 x 2 float32: row 9k + class holds rotated_sets(n_k)[class]."""
    nmax = max(SAMPLE_COUNTS)
    tab = np.zeros((9 * len(SAMPLE_COUNTS), nmax, 2), F32)
    for k, n in enumerate(SAMPLE_COUNTS):
        tab[9 * k:9 * k + 9, :n] = rotated_sets(n)
    return tab


def ray_table(w: int, h: int, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """1 x (max(W, H) + 2) x 2: r = rxpad (padded columns), g = rypad (padded rows), computed
    exactly as camera.view_positions(_at) do (float64, rounded once)."""
    n = max(w, h) + 2
    out = np.zeros((1, n, 2), F32)
    j = np.arange(w + 2, dtype=np.float64)
    i = np.arange(h + 2, dtype=np.float64)
    out[0, :w + 2, 0] = ((j - 0.5 - cx) / fx).astype(F32)
    out[0, :h + 2, 1] = ((cy - (i - 0.5)) / fy).astype(F32)
    return out


class GpuVao:
    """The GPU passes over textures; keeps shaders, textures and tables between calls."""

    def __init__(self, mode: str = MODE, group: tuple[int, int] = (8, 8)) -> None:
        self.mode = mode
        self.group = group
        self.runner = Runner()
        self._samples = self.runner.upload("samples", sample_table())
        self._ray_key = None
        self._taps_key = None
        self.sync = False  # per-stage timing: drain the GPU after each pass

    def _spec(self, entry, samplers, fmt, defines, includes=()) -> PassSpec:
        return PassSpec(entry, tuple(samplers), includes=tuple(includes), out_format=fmt,
                        defines=tuple(defines), mode=self.mode, group=self.group, params=PARAMS,
                        extra_constants=core_constants())

    def params(self, s: Settings, w: int, h: int, intr, ortho: bool, rot) -> dict:
        fx, fy, cx, cy = intr
        max_px = s.max_radius_fraction * h
        r = np.asarray(rot, F32)
        vals = {
            "width": w, "height": h, "fx": F32(fx), "fy": F32(fy), "cx1": F32(cx + 1),
            "cy1": F32(cy + 1), "f_min": F32(min(fx, fy)), "half_radius": F32(0.5 * s.radius),
            "max_radius_px": F32(max_px), "ortho_rs_cap": F32(max_px / fy),
            "cutoff_px": F32(max(s.min_radius_px, K.MIN_RADIUS_FLOOR_PX)),
            "adaptive_min_px": F32(max(s.adaptive_min_fraction * h, 1e-6)),
            "quality": s.quality, "culling_samples": s.culling_samples,
            "thickness": F32(s.thickness), "radius": F32(s.radius), "presence": s.presence,
            "power": s.power, "intensity": s.intensity,
            "lum_lo": F32(s.luminance_threshold - s.luminance_width),
            "lum_two_w": F32(2 * s.luminance_width), "lum_softness": F32(s.luminance_softness),
            "lum_mode": enum_index("luminance_mode", s.luminance_mode),
            "view_p22": F32(0), "view_p23": F32(0),
            # kernel.pixel_ray's constants, as pipeline.vao_visibility rounds them.
            "ray_ifx": F32(1 / fx), "ray_rx0": F32(-(0.5 + cx) / fx), "ray_ify": F32(1 / fy),
            "ray_ry0": F32((cy + 0.5) / fy),
        }
        for a in range(3):
            for b in range(3):
                vals[f"r{a}{b}"] = r[a, b]
        return vals

    def _tables(self, w, h, intr, s: Settings):
        key = (w, h, tuple(float(x) for x in intr))
        if key != self._ray_key:
            self._ray = self.runner.upload("ray", ray_table(w, h, *intr))
            self._ray_key = key
        tkey = (s.blur_size, s.blur_sharpness)
        if s.blur == "ENHANCED" and tkey != self._taps_key:
            self._taps = self.runner.upload("taps", K.gaussian_taps(s.blur_size,
                                                                    s.blur_sharpness)[None, :])
            self._taps_key = tkey

    def _lap(self, seconds, name, t0, tex):
        if self.sync:
            self.runner.sync(tex)
        t1 = time.perf_counter()
        seconds[name] = seconds.get(name, 0.0) + (t1 - t0)
        return t1

    def run(self, depth_tex, size, s: Settings, culling: str, intr, ortho: bool,
            normal_tex=None, rot=None, color_tex=None, seconds=None, want_stats=True):
        """All passes; returns (ao texture, stats texture or None). ``culling`` is resolved
        (OFF/GREEDY/CAREFUL). Textures follow the numpy layout (row 0 at the top)."""
        seconds = {} if seconds is None else seconds
        w, h = size
        run = self.runner
        self._tables(w, h, intr, s)
        rot = np.eye(3) if rot is None else rot
        par = self.params(s, w, h, intr, ortho, rot)
        base = [("OFFSCREEN", f"OFFSCREEN_{s.offscreen}")]
        if ortho:
            base.append(("ORTHO", "1"))
        t0 = time.perf_counter()

        # Normals are computed where a pixel's sphere is needed (cull, vao: vaopp_normals.glsl);
        # the composite stage runs in whichever pass is last (FUSE_COMPOSITE).
        sph_samp = ["depth_tx", "ray_tx", "samples_tx"]
        sph_ins = {"depth_tx": depth_tex, "ray_tx": self._ray, "samples_tx": self._samples}
        sph_defs = list(base)
        if normal_tex is not None:
            sph_samp.append("normal_tx")
            sph_ins["normal_tx"] = normal_tex
            sph_defs.append(("HAS_NORMAL", "1"))
        if s.depth_range_check:
            sph_defs.append(("DEPTH_RANGE_CHECK", "1"))
        comp_samp, comp_ins, comp_defs = [], {}, [("FUSE_COMPOSITE", "1")]
        if color_tex is not None:
            comp_samp, comp_ins = ["color_tx"], {"color_tx": color_tex}
            comp_defs.append(("LUMINANCE", "1"))
        vsamp, vins = list(sph_samp), dict(sph_ins)
        vdefs = sph_defs + [("CULLING", f"CULLING_{culling}")]
        if s.adaptive:
            vdefs.append(("ADAPTIVE", "1"))
        if culling != "OFF":
            cb = CP.CULL_BLOCK
            cw, ch = -(-w // cb), -(-h // cb)
            cells = run.run(self._spec("vaopp_cull.glsl", sph_samp, "R32F", sph_defs,
                                       ["vaopp_normals.glsl"]), "cells", (cw, ch), sph_ins, par)
            blocks = run.run(self._spec("vaopp_cull_reduce.glsl", ["cell_tx"], "R32F", []),
                             "blocks", (-(-cw // 2), -(-ch // 2)), {"cell_tx": cells}, par)
            vsamp.append("block_tx")
            vins["block_tx"] = blocks
            t0 = self._lap(seconds, "cull", t0, blocks)
        inc = ["vaopp_normals.glsl"]
        if s.blur == "OFF":
            vsamp += comp_samp
            vins.update(comp_ins)
            vdefs += comp_defs
            inc.append("vaopp_composite.glsl")
        vao = run.run(self._spec("vaopp_vao.glsl", vsamp, "RGBA32F", vdefs, inc), "vao", size,
                      vins, par)
        t0 = self._lap(seconds, "vao", t0, vao)

        final = vao
        if s.blur != "OFF":
            if s.blur == "BASIC":
                steps = [("blur", [("BLUR", "BLUR_BASIC")], [])]
            else:
                steps = [("blur_h", [("BLUR", "BLUR_ENHANCED"), ("BLUR_AXIS", "0")], ["taps_tx"]),
                         ("blur_v", [("BLUR", "BLUR_ENHANCED"), ("BLUR_AXIS", "1")], ["taps_tx"])]
            for i, (key, defs, extra) in enumerate(steps):
                bsamp = ["depth_tx", "ao_tx", *extra]
                bins = {"depth_tx": depth_tex, "ao_tx": final}
                if extra:
                    bins["taps_tx"] = self._taps
                binc = []
                if i == len(steps) - 1:
                    bsamp += comp_samp
                    bins.update(comp_ins)
                    defs = defs + comp_defs
                    binc = ["vaopp_composite.glsl"]
                final = run.run(self._spec("vaopp_blur.glsl", bsamp, "R32F", defs, binc), key,
                                size, bins, par)
            t0 = self._lap(seconds, "blur", t0, final)

        stats = None
        if want_stats:
            ssamp = ["depth_tx", "vao_tx"]
            sins = {"depth_tx": depth_tex, "vao_tx": vao}
            sdefs = [("STATS_TILE", str(STATS_TILE))]
            if normal_tex is not None:
                ssamp.append("normal_tx")
                sins["normal_tx"] = normal_tex
                sdefs.append(("HAS_NORMAL", "1"))
            stats = run.run(self._spec("vaopp_stats.glsl", ssamp, "RGBA32F", sdefs), "stats",
                            (-(-w // STATS_TILE), -(-h // STATS_TILE)), sins, par)
            self._lap(seconds, "stats", t0, stats)
        return final, stats

    def read_ao(self, tex) -> np.ndarray:
        """H x W float32 AO from run()'s output (the VAO pass's RGBA when no blur ran: r)."""
        ao = self.runner.read(tex)
        return np.ascontiguousarray(ao[..., 0]) if ao.ndim == 3 else ao

    def free(self) -> None:
        self.runner.free()


_SHARED: dict[str, GpuVao] = {}


def _shared(mode: str = MODE) -> GpuVao:
    if mode not in _SHARED:
        _SHARED[mode] = GpuVao(mode)
    return _SHARED[mode]


def compute_vao_gpu(depth: Any, camera: Any, settings: Settings | dict | None = None,
                    normal: Any = None, color: Any = None,
                    progress: Callable[[float], None] | None = None, *,
                    mode: str = MODE, sync: bool = True) -> CP.VaoResult:
    """VAO++ on the GPU, same contract as ``vaopp_addon.core.compute_vao``.

    Raises ``InputError`` for bad input (the core's own checks) and ``GPUUnavailableError``
    when no GPU context can be made. ``sync`` drains the GPU after each pass so the per-stage
    seconds are true (costs a one-pixel readback per pass).
    """
    t_start = time.perf_counter()
    seconds: dict[str, float] = {}
    if settings is None:
        settings = Settings()
    elif isinstance(settings, dict):
        settings = Settings(**settings)
    s = settings
    depth = CP.as_float_image(depth, "depth", None)
    h, w = depth.shape
    camera = CP.check_camera(camera, w, h)
    if normal is not None:
        normal = CP.as_float_image(normal, "normal", (3, 4))[..., :3]
        if normal.shape[:2] != (h, w):
            raise CP.InputError(f"normal is {normal.shape[1]}x{normal.shape[0]} but depth is "
                                f"{w}x{h}")
    if s.luminance == "OFF":
        color = None  # never read (or even checked) when luminance sensitivity is off, as numpy
    if color is not None:
        color = CP.as_float_image(color, "color", (3, 4))
        if color.shape[:2] != (h, w):
            raise CP.InputError(f"color is {color.shape[1]}x{color.shape[0]} but depth is "
                                f"{w}x{h}")
    if s.luminance == "ON" and color is None:
        raise CP.InputError("luminance sensitivity is on but no colour (Combined) pass was given")
    stages: dict[str, bool] = {}
    decisions: dict[str, str] = {}
    depth = depth.astype(F32, copy=False)

    # Decisions made on the host, from the same rules as the numpy core.
    culling = s.culling
    if culling == "AUTO":
        if w * h >= CP.AUTO_CULL_MIN_PIXELS:
            culling = "CAREFUL"
            cull_decision = f"careful (auto: {w}x{h} >= {CP.AUTO_CULL_MIN_PIXELS} px)"
        else:
            culling = "OFF"
            cull_decision = (f"off (auto: {w}x{h} is below {CP.AUTO_CULL_MIN_PIXELS}"
                             " px, too small for the pre-pass to pay off)")
    else:
        cull_decision = culling.lower()
    use_lum = False
    if s.luminance == "ON":
        use_lum = True
        decisions["luminance"] = "on"
    elif s.luminance == "AUTO":
        if color is None:
            decisions["luminance"] = "off (auto: no colour pass)"
        else:
            y = K.luminance(color, s.luminance_mode)
            start = s.luminance_threshold - s.luminance_width
            bright = int((K.is_valid_depth(depth) & (y > start)).sum())
            use_lum = bright > 0
            decisions["luminance"] = (f"{'on' if use_lum else 'off'} (auto: {bright} pixels "
                                      f"brighter than {start:g})")
    else:
        decisions["luminance"] = "off"
    seconds["prepare"] = time.perf_counter() - t_start

    t0 = time.perf_counter()
    gpu = get_gpu()  # first call: gpu.init() (headless) and the shared pipeline's tables
    limit = int(gpu.capabilities.max_texture_size_get()) - 2  # the ray table is max(W, H) + 2
    if max(w, h) > limit:
        raise CP.InputError(f"image {w}x{h} is larger than this GPU's textures allow ({limit} px "
                            "per side); use the numpy backend")
    g = _shared(mode)
    seconds["gpu_init"] = time.perf_counter() - t0
    g.sync = sync
    run = g.runner
    t0 = time.perf_counter()
    depth_tex = run.upload("in_depth", depth)
    normal_tex = None
    if normal is not None:
        n4 = np.zeros((h, w, 4), F32)  # no RGB32F textures: pad to RGBA
        n4[..., :3] = normal
        normal_tex = run.upload("in_normal", n4)
    color_tex = None
    if use_lum:
        c4 = np.zeros((h, w, 4), F32)
        c4[..., :color.shape[2]] = color
        color_tex = run.upload("in_color", c4)
    seconds["upload"] = time.perf_counter() - t0
    if progress is not None:
        progress(0.05)

    intr = camera.intrinsics(w, h)
    n_valid = total_samples = n_culled = n_rec = 0
    ran = s.intensity > 0
    if ran:
        final, stats_tex = g.run(depth_tex, (w, h), s, culling, intr, camera.is_ortho,
                                 normal_tex=normal_tex, rot=camera.rotation(),
                                 color_tex=color_tex, seconds=seconds)
        t1 = time.perf_counter()
        ao = g.read_ao(final)
        st = run.read(stats_tex).astype(np.float64).sum(axis=(0, 1))
        total_samples, n_valid, n_culled, n_rec = (int(round(x)) for x in st)
        seconds["readback"] = time.perf_counter() - t1
        if n_valid == 0:
            ran = False
            ao = np.ones((h, w), F32)
    if not ran:
        ao = np.ones((h, w), F32)
        n_valid = int(K.is_valid_depth(depth).sum())
        decisions["vao"] = "skipped (no valid pixels)" if not n_valid else "skipped (intensity 0)"
    # The same stage keys as the numpy core: per-stage keys only where the VAO ran.
    stages["vao"] = ran
    prepass_samples = 0
    if ran:
        stages["normals_reconstructed"] = n_rec > 0
        decisions["normals"] = ("reconstructed from depth" if normal is None else
                                f"from the Normal pass ({n_rec} pixels reconstructed)")
        stages["culling"] = culling != "OFF"
        stages["adaptive"] = bool(s.adaptive)
        decisions["culling"] = cull_decision
    if ran and culling != "OFF":
        cb = CP.CULL_BLOCK
        rows = np.minimum(np.arange(-(-h // cb)) * cb + cb // 2, h - 1)
        cols = np.minimum(np.arange(-(-w // cb)) * cb + cb // 2, w - 1)
        rep_valid = int(K.is_valid_depth(depth[np.ix_(rows, cols)]).sum())
        prepass_samples = rep_valid * CP.CULL_SAMPLES
        decisions["culled_share"] = f"{n_culled / max(n_valid, 1):.3f}"
    stages["blur"] = ran and s.blur != "OFF"
    stages["luminance"] = use_lum
    if progress is not None:
        progress(1.0)
    seconds["total"] = time.perf_counter() - t_start
    stats = CP.make_stats("gpu", w, h, seconds, total_samples, prepass_samples, n_valid, stages,
                          decisions, gpu_renderer=renderer(), gpu_mode=mode)
    return CP.VaoResult(np.ascontiguousarray(ao, dtype=F32), stats)
