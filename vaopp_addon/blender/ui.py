"""Panels, the header toggle and presets.

View Layer properties: "VAO++" with the on switch in its header and the artistic values.
Render properties: "VAO++" with the quality values, the backend and the preset menu (factory
presets Very Low ... Ultra from the core's PRESETS, plus user presets through AddPresetBase).
The property lists are generated from the schema, so a new parameter shows up on its own.
"""

# No "from __future__ import annotations": bpy evaluates property annotations itself.
import bpy
from bl_operators.presets import AddPresetBase
from bpy.props import EnumProperty, FloatProperty
from bpy.types import Menu, Operator, Panel

from ..core.match_cycles import match_cycles
from ..core.settings import PRESET_LABELS, PRESETS, SCHEMA, SettingsError
from . import render
from .props import ARTISTIC, QUALITY, ensure_passes

PRESET_SUBDIR = "vaopp"
_LUMINANCE_DETAIL = ("luminance_mode", "luminance_threshold", "luminance_width",
                     "luminance_softness")
_DEPENDS = {"thickness": "depth_range_check", "culling_samples": "culling",
            "adaptive_min_fraction": "adaptive", "blur_size": "blur", "blur_sharpness": "blur"}


def _active(owner, name: str) -> bool:
    dep = _DEPENDS.get(name)
    if dep is None:
        return True
    v = getattr(owner, dep)
    if name == "culling_samples":
        return v in ("CAREFUL", "AUTO")
    if name.startswith("blur_"):
        return v == "ENHANCED"
    return bool(v) and v != "OFF"


class VAOPP_OT_toggle(Operator):
    """Turn VAO++ on or off for this view layer (on also enables the Depth and Normal passes)"""

    bl_idname = "vaopp.toggle"
    bl_label = "VAO++"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        vl = context.view_layer
        if vl.vaopp.enabled:
            vl.vaopp.enabled = False
            self.report({"INFO"}, f"VAO++ off for view layer '{vl.name}'")
            return {"FINISHED"}
        added = ensure_passes(vl)
        vl.vaopp.enabled = True
        msg = f"VAO++ on for view layer '{vl.name}'"
        if added:
            msg += f"; enabled the {', '.join(added)} pass(es) it reads"
        self.report({"INFO"}, msg)
        return {"FINISHED"}


class VAOPP_PT_view_layer(Panel):
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "view_layer"
    bl_label = "VAO++"

    def draw_header(self, context):
        # An operator, not the bare property, so switching on can enable passes and report it.
        on = context.view_layer.vaopp.enabled
        self.layout.operator("vaopp.toggle", text="", emboss=False,
                             icon="CHECKBOX_HLT" if on else "CHECKBOX_DEHLT")

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = True  # keyframe buttons: these values animate per shot
        vl = context.view_layer
        s = vl.vaopp
        layout.active = s.enabled
        missing = [label for attr, label in (("use_pass_z", "Depth"),
                                             ("use_pass_normal", "Normal"))
                   if not getattr(vl, attr)]
        if s.enabled and missing:
            layout.label(text=f"Missing pass: {', '.join(missing)}", icon="ERROR")
            layout.operator("vaopp.enable_passes", icon="RENDERLAYERS")
        layout.operator("vaopp.match_cycles", icon="SHADING_RENDERED")
        for name in ARTISTIC:
            if name in _LUMINANCE_DETAIL:
                continue
            row = layout.row()
            row.active = _active(s, name)
            row.prop(s, name)
            if name == "luminance" and s.luminance != "OFF":
                col = layout.column()
                for detail in _LUMINANCE_DETAIL:
                    col.prop(s, detail)
        if render.STATE.last_error:
            layout.label(text=render.STATE.last_error, icon="ERROR")
        st = render.STATE.last_stats.get(vl.name)
        if st:
            layout.label(text=f"Last render: {st['seconds']['total']:.2f} s, {st['backend']}, "
                              f"{st['samples_per_pixel']:.1f} samples/px", icon="INFO")


class VAOPP_OT_match_cycles(Operator):
    """Set this view layer's look (radius, thickness, power, presence) to approximate Cycles' AO
    pass at the World's AO distance (fitted on the demo scenes; see the README)"""

    bl_idname = "vaopp.match_cycles"
    bl_label = "Match Cycles AO Distance"
    bl_options = {"REGISTER", "UNDO"}

    distance: FloatProperty(name="AO Distance", description="Cycles' AO distance (World > "
                            "Ambient Occlusion > Distance); 0 reads it from the scene's World",
                            default=0.0, min=0.0, unit="LENGTH")

    def execute(self, context):
        from .props import settings_from_view_layer

        d = self.distance
        if d <= 0:
            world = context.scene.world
            if world is None:
                self.report({"ERROR"}, "VAO++: the scene has no World to read the AO distance "
                            "from; give a distance")
                return {"CANCELLED"}
            d = world.light_settings.distance
        vl = context.view_layer
        try:
            matched = match_cycles(d, settings_from_view_layer(vl))
        except SettingsError as exc:
            self.report({"ERROR"}, f"VAO++: {exc}")
            return {"CANCELLED"}
        for name in ARTISTIC:  # match_cycles changes only artistic (view layer) values
            setattr(vl.vaopp, name, getattr(matched, name))
        self.report({"INFO"}, f"VAO++: matched Cycles AO distance {d:g} (radius "
                    f"{matched.radius:g}, thickness {matched.thickness:g})")
        return {"FINISHED"}


class VAOPP_OT_enable_passes(Operator):
    """Enable the passes VAO++ reads (Depth and Normal) on this view layer"""

    bl_idname = "vaopp.enable_passes"
    bl_label = "Enable VAO++ Passes"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        added = ensure_passes(context.view_layer)
        self.report({"INFO"}, f"VAO++: enabled {', '.join(added) or 'no new'} pass(es)")
        return {"FINISHED"}


class VAOPP_MT_presets(Menu):
    bl_label = "VAO++ Presets"
    preset_subdir = PRESET_SUBDIR
    preset_operator = "script.execute_preset"

    def draw(self, context):
        layout = self.layout
        for key in PRESETS:
            layout.operator("vaopp.factory_preset", text=PRESET_LABELS[key]).preset = key
        layout.separator()
        Menu.draw_preset(self, context)


_PRESET_ITEMS = [(k, PRESET_LABELS[k], f"Quality {v.get('quality')}") for k, v in PRESETS.items()]


class VAOPP_OT_factory_preset(Operator):
    """Apply a factory VAO++ quality preset (sample count)"""

    bl_idname = "vaopp.factory_preset"
    bl_label = "VAO++ Factory Preset"
    bl_options = {"REGISTER", "UNDO"}

    preset: EnumProperty(items=_PRESET_ITEMS)

    def execute(self, context):
        _apply_preset(context.scene, context.view_layer, PRESETS[self.preset])
        return {"FINISHED"}


def _apply_preset(scene, view_layer, values: dict) -> None:
    by_name = {p.name: p for p in SCHEMA}
    for name, v in values.items():
        p = by_name[name]
        owner = scene.vaopp if p.group == "quality" else view_layer.vaopp
        setattr(owner, name, str(v) if (p.kind == "int" and p.choices) else v)


class VAOPP_OT_add_preset(AddPresetBase, Operator):
    """Save the current VAO++ settings (render quality and this view layer's look) as a preset"""

    bl_idname = "vaopp.add_preset"
    bl_label = "Add VAO++ Preset"
    preset_menu = "VAOPP_MT_presets"
    preset_subdir = PRESET_SUBDIR
    preset_defines = ["scene = bpy.context.scene", "view_layer = bpy.context.view_layer"]
    preset_values = [f"scene.vaopp.{n}" for n in QUALITY] + \
                    [f"view_layer.vaopp.{n}" for n in ARTISTIC]


class VAOPP_PT_render(Panel):
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"
    bl_label = "VAO++"
    bl_options = {"DEFAULT_CLOSED"}

    def draw_header_preset(self, context):
        row = self.layout.row(align=True)
        row.menu("VAOPP_MT_presets", text="", icon="PRESET")
        row.operator("vaopp.add_preset", text="", icon="ADD")
        row.operator("vaopp.add_preset", text="", icon="REMOVE").remove_active = True

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        s = context.scene.vaopp
        for name in QUALITY:
            row = layout.row()
            row.active = _active(s, name)
            row.prop(s, name)
        layout.prop(s, "save_ao_file")
        on = [vl.name for vl in context.scene.view_layers if vl.vaopp.enabled]
        layout.label(text=f"On for: {', '.join(on)}" if on else
                     "Off on every view layer (View Layer properties > VAO++)")


CLASSES = (VAOPP_OT_toggle, VAOPP_OT_match_cycles, VAOPP_OT_enable_passes, VAOPP_OT_factory_preset,
           VAOPP_MT_presets, VAOPP_OT_add_preset, VAOPP_PT_view_layer, VAOPP_PT_render)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
