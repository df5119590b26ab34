"""Blender properties generated from the core's settings schema (``core.settings.SCHEMA``).

Artistic values (group "artistic") live on each view layer (``view_layer.vaopp``: per shot,
animatable, like EEVEE's AO distance); quality values (group "quality") live on the scene
(``scene.vaopp``), shown in Render properties, as the Cycles add-on does. Nothing is written by
hand here: a new schema entry appears in Blender without touching this file.
"""

from __future__ import annotations

import bpy
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
)

from ..core.settings import SCHEMA, Settings

PASSES_NEEDED = (("use_pass_z", "Depth"), ("use_pass_normal", "Normal"))


def ensure_passes(view_layer) -> list[str]:
    """Turn on the passes VAO++ reads (Combined always exists); returns the ones it turned on."""
    turned_on = []
    for attr, label in PASSES_NEEDED:
        if not getattr(view_layer, attr):
            setattr(view_layer, attr, True)
            turned_on.append(label)
    return turned_on


def _on_enabled(self, context):
    # Scripts set view_layer.vaopp.enabled directly: the passes follow the switch there too.
    if not self.enabled:
        return
    ptr = self.as_pointer()
    for view_layer in self.id_data.view_layers:
        if view_layer.vaopp.as_pointer() != ptr:
            continue
        added = ensure_passes(view_layer)
        if added:
            print(f"VAO++: enabled the {', '.join(added)} pass(es) on view layer "
                  f"'{view_layer.name}'")
        return


def _float(p):
    kw = {"name": p.label, "description": p.why, "default": float(p.default)}
    for attr in ("min", "max", "soft_min", "soft_max"):
        v = getattr(p, attr)
        if v is not None:
            kw[attr] = float(v)
    if p.step is not None:
        kw["step"] = p.step
    if p.unit == "m":
        kw["unit"] = "LENGTH"
        kw["subtype"] = "DISTANCE"
    elif p.unit == "fraction":
        kw["subtype"] = "FACTOR"
    elif p.unit == "px":
        kw["subtype"] = "PIXEL"
    kw["precision"] = 3
    return FloatProperty(**kw)


def _property(p):
    """One bpy property for one schema parameter."""
    if p.kind == "float":
        return _float(p)
    if p.kind == "bool":
        return BoolProperty(name=p.label, description=p.why, default=bool(p.default))
    if p.kind == "enum":
        return EnumProperty(name=p.label, description=p.why, items=list(p.items),
                            default=p.default)
    if p.kind == "color":
        return FloatVectorProperty(name=p.label, description=p.why, subtype="COLOR", size=3,
                                   default=tuple(p.default), min=p.min, max=p.max)
    if p.kind == "int":
        if p.choices:
            # Only these values are valid (sample-set sizes): an enum makes others impossible.
            items = [(str(v), str(v), f"{p.label} {v}") for v in p.choices]
            return EnumProperty(name=p.label, description=p.why, items=items,
                                default=str(p.default))
        kw = {"name": p.label, "description": p.why, "default": int(p.default)}
        if p.min is not None:
            kw["min"] = int(p.min)
        if p.max is not None:
            kw["max"] = int(p.max)
        if p.odd:
            kw["step"] = 2
        return IntProperty(**kw)
    raise ValueError(f"schema parameter {p.name}: unknown kind {p.kind!r}")


def _annotations(group: str) -> dict:
    return {p.name: _property(p) for p in SCHEMA if p.group == group}


_layer_ann = _annotations("artistic")
_layer_ann["enabled"] = BoolProperty(
    name="VAO++", description="Apply VAO++ ambient occlusion to this view layer's renders",
    default=False, update=_on_enabled)

_scene_ann = _annotations("quality")
_scene_ann["save_ao_file"] = BoolProperty(
    name="AO File Beside Frames",
    description="For non-multilayer output formats also write <frame>.VAO.exr with each "
                "view layer's AO and camera (multilayer EXR output gets <layer>.VAO.V instead)",
    default=False)

VAOPP_PG_view_layer = type("VAOPP_PG_view_layer", (bpy.types.PropertyGroup,),
                           {"__annotations__": _layer_ann, "__doc__": "VAO++ artistic settings"})
VAOPP_PG_scene = type("VAOPP_PG_scene", (bpy.types.PropertyGroup,),
                      {"__annotations__": _scene_ann, "__doc__": "VAO++ quality settings"})

ARTISTIC = tuple(p.name for p in SCHEMA if p.group == "artistic")
QUALITY = tuple(p.name for p in SCHEMA if p.group == "quality")


def _value(p, raw):
    if p.kind == "color":
        return tuple(float(c) for c in raw)
    if p.kind == "int" and p.choices:
        return int(raw)
    return raw


def settings_from_view_layer(view_layer) -> Settings:
    """The single conversion from Blender properties to core ``Settings`` (raises
    ``SettingsError`` with the parameter's name on a bad value)."""
    scene = view_layer.id_data
    values = {}
    for p in SCHEMA:
        owner = view_layer.vaopp if p.group == "artistic" else scene.vaopp
        values[p.name] = _value(p, getattr(owner, p.name))
    return Settings(**values)


CLASSES = (VAOPP_PG_view_layer, VAOPP_PG_scene)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.ViewLayer.vaopp = PointerProperty(type=VAOPP_PG_view_layer)
    bpy.types.Scene.vaopp = PointerProperty(type=VAOPP_PG_scene)


def unregister():
    del bpy.types.Scene.vaopp
    del bpy.types.ViewLayer.vaopp
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
