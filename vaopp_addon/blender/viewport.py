"""VAO++ live in the 3D viewport: a sidebar toggle (N panel, tab "VAO++") and a draw handler.

Each redraw the handler reads the depth the viewport just drew (``read_depth`` of the active
framebuffer: the gpu module has no handle to the depth texture, so this is a GPU -> CPU -> GPU
round trip), uploads it into a persistent storage buffer, linearises it with the view's window
matrix, runs the GPU passes (normals reconstructed from depth: the viewport has no normal
buffer) and draws the tint (black by default) with alpha 1 - AO over the overlay layer.
Shaders, textures, buffers and batches are kept between redraws and re-made only when the
region's size changes; everything is freed when the toggle goes off.
"""

from __future__ import annotations

import numpy as np

from ..core.pipeline import AUTO_CULL_MIN_PIXELS
from ..core.settings import Settings
from ..gpu.context import GPUUnavailableError, get_gpu
from ..gpu.pipeline import F32, MODE, PARAMS, GpuVao, core_constants
from ..gpu.shaders import PassSpec, ShaderError, read_source

PANEL_CATEGORY = "VAO++"
BACKGROUND = 1e10  # what the linearised depth holds where nothing was drawn (Blender's value)


class ViewportError(RuntimeError):
    """The viewport cannot show VAO++ right now (the message says why, for the panel)."""


def intrinsics_from_projection(p, w: int, h: int) -> tuple[tuple[float, float, float, float],
                                                             bool]:
    """((fx, fy, cx, cy), ortho) in the core's conventions (rows top-down) from an OpenGL
    projection matrix (Blender's window matrix; camera.Camera.projection_matrix builds the same)."""
    p = np.asarray(p, np.float64)
    ortho = abs(p[3, 3] - 1.0) < 1e-9 and abs(p[3, 2]) < 1e-12
    fx, fy = 0.5 * w * p[0, 0], 0.5 * h * p[1, 1]
    if ortho:
        cx, cy = 0.5 * w * (1 + p[0, 3]), 0.5 * h * (1 - p[1, 3])
    else:
        cx, cy = 0.5 * w * (1 - p[0, 2]), 0.5 * h * (1 + p[1, 2])
    return (fx, fy, cx, cy), ortho


def linearise_depth(raw: np.ndarray, p) -> np.ndarray:
    """numpy twin of shaders/vaopp_view_depth.glsl (used by the tests): bottom-up window depth
    -> top-down view depth, BACKGROUND where nothing was drawn."""
    p = np.asarray(p, np.float64)
    _, ortho = intrinsics_from_projection(p, 1, 1)
    z = np.asarray(raw, F32)[::-1]
    ndc = F32(2) * z - F32(1)
    p22, p23 = F32(p[2, 2]), F32(p[2, 3])
    with np.errstate(divide="ignore", invalid="ignore"):
        d = (p23 - ndc) / p22 if ortho else p23 / (ndc + p22)
    return np.where(z >= 1, F32(BACKGROUND), d).astype(F32)


def resolve_culling(s: Settings, w: int, h: int) -> str:
    if s.culling != "AUTO":
        return s.culling
    return "CAREFUL" if w * h >= AUTO_CULL_MIN_PIXELS else "OFF"


_DRAW_VERT = """
void main() {
  gl_Position = vec4(pos, 0.0, 1.0);
}
"""


class ViewportVao:
    """GPU resources for one viewport overlay; ``compute`` + ``draw`` run inside a draw call
    (or any bound framebuffer with a depth attachment: the tests use a GPUOffScreen)."""

    def __init__(self, use_storage: bool | None = None) -> None:
        self.gpu = get_gpu()
        # Blender 4.2's gpu module has no storage buffers: there the raw depth goes up as a new
        # texture each redraw (its Python API cannot update a texture in place).
        has = hasattr(self.gpu.types, "GPUStorageBuf")
        self.use_storage = has if use_storage is None else (use_storage and has)
        self.vao = GpuVao()
        self.runner = self.vao.runner
        self._size = None
        self._buf = None
        self._ssbo = None
        self._flat = None
        self._shader = None
        self._batch = None
        self.redraws = 0

    def _resize(self, w: int, h: int) -> None:
        if self._size == (w, h):
            return
        gpu = self.gpu
        self._flat = np.ones(w * h, F32)  # the Buffer shares this memory
        self._buf = gpu.types.Buffer("FLOAT", w * h, self._flat)
        self._ssbo = gpu.types.GPUStorageBuf(self._buf) if self.use_storage else None
        self._size = (w, h)

    def _depth_spec(self, ortho: bool) -> PassSpec:
        defines = [("VIEW_BACKGROUND", "1e10")] + ([("ORTHO", "1")] if ortho else [])
        if self.use_storage:
            samplers, storage = (), ("raw_depth",)
        else:
            samplers, storage = ("raw_tx",), ()
            defines.append(("RAW_TEXTURE", "1"))
        return PassSpec("vaopp_view_depth.glsl", samplers, storage=storage, out_format="R32F",
                        defines=tuple(defines), mode=MODE, params=PARAMS,
                        extra_constants=core_constants())

    def compute(self, fb, viewport, projection, settings: Settings):
        """AO texture (top-down, R32F) for the depth in ``fb`` at ``viewport`` (x, y, w, h)."""
        x, y, w, h = (int(v) for v in viewport)
        if w < 1 or h < 1:
            raise ViewportError("the viewport has no area")
        self._resize(w, h)
        fb.read_depth(x, y, w, h, data=self._buf)
        if float(self._flat.min()) >= 1.0:
            raise ViewportError("no depth in this view (nothing drawn, or a render engine that "
                                "writes no viewport depth, e.g. Cycles)")
        if self.use_storage:
            self._ssbo.update(self._buf)
            raw_in = {"raw_depth": self._ssbo}
        else:
            raw_in = {"raw_tx": self.runner.upload("view_raw", self._flat.reshape(h, w))}
        intr, ortho = intrinsics_from_projection(projection, w, h)
        par = self.vao.params(settings, w, h, intr, ortho, np.eye(3))
        p = np.asarray(projection, np.float64)
        par["view_p22"], par["view_p23"] = F32(p[2, 2]), F32(p[2, 3])
        lin = self.runner.run(self._depth_spec(ortho), "view_depth", (w, h), raw_in, par)
        ao, _ = self.vao.run(lin, (w, h), settings, resolve_culling(settings, w, h), intr,
                             ortho, want_stats=False)
        self.redraws += 1
        return ao

    def _draw_shader(self):
        if self._shader is None:
            gpu = self.gpu
            info = gpu.types.GPUShaderCreateInfo()
            info.vertex_in(0, "VEC2", "pos")
            info.push_constant("IVEC2", "view_origin")
            info.push_constant("VEC3", "tint")
            info.sampler(0, "FLOAT_2D", "ao_tx")
            info.fragment_out(0, "VEC4", "frag_out")
            info.vertex_source(_DRAW_VERT)
            info.fragment_source(read_source("vaopp_view_draw.glsl"))
            try:
                self._shader = gpu.shader.create_from_info(info)
            except Exception as exc:  # Blender raises a bare Exception and logs the GLSL error
                raise ShaderError("the viewport overlay shader failed to compile; the GL error "
                                  "is in Blender's console output") from exc
            from gpu_extras.batch import batch_for_shader

            self._batch = batch_for_shader(self._shader, "TRIS",
                                           {"pos": [(-1, -1), (3, -1), (-1, 3)]})
        return self._shader

    def draw(self, ao_tex, viewport, tint=(0.0, 0.0, 0.0)) -> None:
        """Blend tint with alpha 1 - AO over the bound framebuffer's viewport."""
        gpu = self.gpu
        shader = self._draw_shader()
        blend, depth_test, depth_mask = (gpu.state.blend_get(), gpu.state.depth_test_get(),
                                         gpu.state.depth_mask_get())
        try:
            gpu.state.blend_set("ALPHA_PREMULT")
            gpu.state.depth_test_set("NONE")
            gpu.state.depth_mask_set(False)
            shader.bind()
            shader.uniform_sampler("ao_tx", ao_tex)
            shader.uniform_int("view_origin", (int(viewport[0]), int(viewport[1])))
            shader.uniform_float("tint", tuple(float(c) for c in tint))
            self._batch.draw(shader)
        finally:
            gpu.state.blend_set(blend)
            gpu.state.depth_test_set(depth_test)
            gpu.state.depth_mask_set(depth_mask)

    def free(self) -> None:
        self.vao.free()
        self._buf = self._ssbo = self._flat = None
        self._shader = self._batch = None
        self._size = None


# --- Blender UI: toggle, panel, draw handler ------------------------------------------------------
# One ViewportVao per viewport region (each keeps resources for its own size).
_STATE: dict = {"handler": None, "renderers": {}, "status": "", "reported": set()}


def unsupported_reason(space) -> str:
    """Why VAO++ cannot be drawn in this 3D view ('' when it can)."""
    shading = space.shading
    if shading.type == "WIREFRAME":
        return "wireframe shading draws no depth"
    if shading.type == "SOLID" and shading.show_xray:
        return "X-ray is on: the depth holds no surfaces to occlude"
    return ""


def status() -> str:
    return _STATE["status"]


def _draw_callback():
    import bpy

    draw_view(bpy.context)


def draw_view(context) -> None:
    """The draw handler's body (POST_VIEW: the viewport's framebuffer, with the depth just drawn,
    is bound). Never raises: what went wrong goes to the panel's status line (and, for
    unexpected errors, once to the console)."""
    import gpu

    space, rv3d = context.space_data, context.region_data
    if space is None or rv3d is None or space.type != "VIEW_3D":
        return
    reason = unsupported_reason(space)
    if reason:
        _STATE["status"] = reason
        return
    try:
        from .props import settings_from_view_layer

        settings = settings_from_view_layer(context.view_layer)
        region = getattr(context, "region", None)
        key = region.as_pointer() if region is not None else 0
        r = _STATE["renderers"].get(key)
        if r is None:
            r = _STATE["renderers"][key] = ViewportVao()
        fb = gpu.state.active_framebuffer_get()
        vp = gpu.state.viewport_get()
        ao = r.compute(fb, vp, np.array(rv3d.window_matrix), settings)
        r.draw(ao, vp, settings.tint)
        view = "perspective" if rv3d.is_perspective else "orthographic"
        _STATE["status"] = f"drawing at {vp[2]}x{vp[3]} ({view})"
    except (ViewportError, GPUUnavailableError, ShaderError, ValueError) as exc:
        _STATE["status"] = str(exc)
    except Exception as exc:  # a draw handler must not raise every redraw: report once, show it
        msg = f"internal error: {type(exc).__name__}: {exc}"
        if msg not in _STATE["reported"]:
            _STATE["reported"].add(msg)
            import traceback

            traceback.print_exc()
        _STATE["status"] = msg


def enable() -> None:
    import bpy

    if _STATE["handler"] is None:
        _STATE["handler"] = bpy.types.SpaceView3D.draw_handler_add(_draw_callback, (), "WINDOW",
                                                                   "POST_VIEW")
    _STATE["status"] = "waiting for a redraw"
    _redraw_all()


def disable() -> None:
    import bpy

    if _STATE["handler"] is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_STATE["handler"], "WINDOW")
        _STATE["handler"] = None
    for r in _STATE["renderers"].values():
        r.free()
    _STATE["renderers"].clear()
    _STATE["status"] = ""
    _redraw_all()


def _redraw_all() -> None:
    import bpy

    wm = getattr(bpy.context, "window_manager", None)
    for window in (wm.windows if wm else ()):
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


def _on_toggle(self, context):
    if self.vaopp_viewport:
        enable()
    else:
        disable()


def _make_classes():
    import bpy

    class VAOPP_PT_viewport(bpy.types.Panel):
        """VAO++ live in this viewport (Solid, Material Preview; Rendered where depth exists)."""

        bl_space_type = "VIEW_3D"
        bl_region_type = "UI"
        bl_category = PANEL_CATEGORY
        bl_label = "VAO++ Viewport"

        def draw_header(self, context):
            self.layout.prop(context.window_manager, "vaopp_viewport", text="")

        def draw(self, context):
            layout = self.layout
            wm = context.window_manager
            if wm.vaopp_viewport:
                reason = unsupported_reason(context.space_data)
                msg = reason or status()
                if msg:
                    layout.label(text=msg, icon="ERROR" if reason or "error" in msg
                                 or "no " in msg else "INFO")
            vl = getattr(context.view_layer, "vaopp", None)
            sc = getattr(context.scene, "vaopp", None)
            if vl is None or sc is None:
                layout.label(text="VAO++ properties are not registered", icon="ERROR")
                return
            col = layout.column()
            col.active = wm.vaopp_viewport
            for name in ("radius", "intensity", "power", "presence", "depth_range_check",
                         "thickness", "tint"):
                col.prop(vl, name)
            for name in ("quality", "adaptive", "culling", "blur"):
                col.prop(sc, name)

    return (VAOPP_PT_viewport,)


CLASSES: tuple = ()


def register():
    import bpy

    global CLASSES
    bpy.types.WindowManager.vaopp_viewport = bpy.props.BoolProperty(
        name="VAO++ in Viewport", default=False, update=_on_toggle,
        description="Draw VAO++ live over this viewport from its depth (normals reconstructed "
                    "from depth; luminance sensitivity is not applied in the viewport)")
    CLASSES = _make_classes()
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    import bpy

    global CLASSES
    disable()
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
    CLASSES = ()
    del bpy.types.WindowManager.vaopp_viewport
