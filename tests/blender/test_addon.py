"""The extension inside real headless Blender: packaging, properties, presets, panels, and
enable -> disable -> enable. No renders here (see test_render.py)."""

import zipfile

import pytest

bpy = pytest.importorskip("bpy")

from vaopp_addon.core.settings import PRESETS, SCHEMA, Settings  # noqa: E402

pytestmark = pytest.mark.blender


def test_zip_holds_the_addon_and_no_dev_files(ext_zip):
    names = zipfile.ZipFile(ext_zip).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert "vaopp_addon/blender/render.py" in names
    assert "vaopp_addon/core/pipeline.py" in names
    assert any(n.startswith("shaders/") for n in names)
    for bad in ("tests/", "tools/", "docs/", "demo_scenes/", ".venv", ".git", "__pycache__",
                "dist/", "out/"):
        assert not any(n.startswith(bad) or f"/{bad}" in n for n in names), bad


def test_properties_are_generated_from_the_schema(scene):
    vl = scene.view_layers[0]
    for p in SCHEMA:
        owner = vl.vaopp if p.group == "artistic" else scene.vaopp
        rna = owner.bl_rna.properties[p.name]
        assert rna.description == p.why
        if p.kind == "float":
            assert rna.hard_min == pytest.approx(p.min) and rna.hard_max == pytest.approx(p.max)
            assert rna.default == pytest.approx(p.default)
            if p.unit == "m":
                assert rna.unit == "LENGTH"
        if p.kind == "int" and p.choices:
            assert [i.identifier for i in rna.enum_items] == [str(c) for c in p.choices]
        if p.kind == "color":
            assert rna.subtype == "COLOR"
        assert rna.is_animatable
    # Quality on the scene, artistic on the view layer: nothing in both places.
    assert "quality" not in vl.vaopp.bl_rna.properties
    assert "radius" not in scene.vaopp.bl_rna.properties


def test_settings_from_view_layer_is_the_one_conversion(scene, addon):
    vl = scene.view_layers[0]
    conv = addon.vaopp_addon.blender.props.settings_from_view_layer
    got, want = conv(vl).as_dict(), Settings().as_dict()
    assert got.keys() == want.keys()
    for k, v in want.items():  # Blender stores floats as float32
        assert got[k] == (pytest.approx(v, rel=1e-6) if isinstance(v, (float, tuple)) else v), k
    vl.vaopp.radius = 2.5
    vl.vaopp.tint = (0.2, 0.1, 0.0)
    scene.vaopp.quality = "32"
    scene.vaopp.culling = "GREEDY"
    s = conv(vl)
    assert (s.radius, s.quality, s.culling) == (2.5, 32, "GREEDY")
    assert s.tint == pytest.approx((0.2, 0.1, 0.0))


def test_settings_animate_per_frame(scene, addon):
    vl = scene.view_layers[0]
    # Blender cannot build this path from the nested group (path_from_id refuses), but
    # animation through the scene's path works, as for Cycles' own view layer settings.
    path = f'view_layers["{vl.name}"].vaopp.radius'
    vl.vaopp.radius = 1.0
    scene.keyframe_insert(path, frame=1)
    vl.vaopp.radius = 3.0
    scene.keyframe_insert(path, frame=10)
    conv = addon.vaopp_addon.blender.props.settings_from_view_layer
    scene.frame_set(1)
    assert conv(vl).radius == pytest.approx(1.0)
    scene.frame_set(10)
    assert conv(vl).radius == pytest.approx(3.0)


def test_switching_on_enables_exactly_the_needed_passes(scene):
    vl = scene.view_layers[0]
    vl.use_pass_z = vl.use_pass_normal = False
    assert not vl.use_pass_ambient_occlusion
    bpy.ops.vaopp.toggle()
    assert vl.vaopp.enabled and vl.use_pass_z and vl.use_pass_normal
    assert not vl.use_pass_ambient_occlusion and not vl.use_pass_mist
    bpy.ops.vaopp.toggle()
    assert not vl.vaopp.enabled
    # Scripts use the property directly: the passes follow there too.
    vl.use_pass_z = False
    vl.vaopp.enabled = True
    assert vl.use_pass_z


def test_factory_and_user_presets(scene, tmp_path):
    for key, values in PRESETS.items():
        bpy.ops.vaopp.factory_preset(preset=key)
        assert int(scene.vaopp.quality) == values["quality"]
    scene.vaopp.quality = "8"
    scene.view_layers[0].vaopp.radius = 4.0
    assert bpy.ops.vaopp.add_preset(name="MyLook") == {"FINISHED"}
    path = bpy.utils.preset_find("MyLook", "vaopp")
    assert path, "the user preset file was not written"
    scene.vaopp.quality = "64"
    scene.view_layers[0].vaopp.radius = 1.0
    bpy.ops.script.execute_preset(filepath=path, menu_idname="VAOPP_MT_presets")
    assert scene.vaopp.quality == "8"
    assert scene.view_layers[0].vaopp.radius == pytest.approx(4.0)


def test_panels_and_node_are_registered(addon):
    for name in ("VAOPP_PT_view_layer", "VAOPP_PT_render", "VAOPP_MT_presets"):
        assert hasattr(bpy.types, name), name
    assert bpy.types.VAOPP_PT_view_layer.bl_context == "view_layer"
    assert bpy.types.VAOPP_PT_render.bl_context == "render"
    assert bpy.types.Node.bl_rna_get_subclass_py("CompositorNodeVAOPP") is not None


def _footprint():
    """Everything the add-on puts into Blender: handlers, classes, properties, menu callbacks."""
    handlers = sorted(
        (name, f.__module__) for name in ("render_init", "render_post", "render_write",
                                          "render_complete", "render_cancel", "load_post",
                                          "frame_change_post", "depsgraph_update_post")
        for f in getattr(bpy.app.handlers, name) if "vaopp" in (f.__module__ or ""))
    classes = sorted(n for n in dir(bpy.types) if n.startswith("VAOPP"))
    if bpy.types.Node.bl_rna_get_subclass_py("CompositorNodeVAOPP") is not None:
        classes.append("CompositorNodeVAOPP")
    props = (hasattr(bpy.types.ViewLayer, "vaopp"), hasattr(bpy.types.Scene, "vaopp"))
    menu = [f for f in getattr(bpy.types.NODE_MT_add, "_dyn_ui_initialize", lambda: [])()
            if "vaopp" in (getattr(f, "__module__", "") or "")]
    return handlers, classes, props, len(menu)


def test_enable_disable_enable_leaves_nothing_behind(addon):
    import addon_utils

    on = _footprint()
    assert on[0] and on[1] and on[2] == (True, True) and on[3] == 1
    name = addon.__name__
    addon_utils.disable(name)
    assert not addon_utils.check(name)[1]
    assert _footprint() == ([], [], (False, False), 0)
    addon_utils.enable(name)
    assert addon_utils.check(name)[1]
    assert _footprint() == on
    addon_utils.disable(name)
    addon_utils.enable(name)
    assert _footprint() == on


class _Layout:
    """Stands in for bpy's UILayout headless: records the calls and checks each property."""

    def __init__(self, log):
        self.log = log
        self.use_property_split = self.use_property_decorate = self.active = True

    def prop(self, owner, name, **kw):
        assert name in owner.bl_rna.properties, f"{type(owner).__name__} has no {name}"
        self.log.append(("prop", name))

    def operator(self, idname, **kw):
        mod, op = idname.split(".")
        assert hasattr(getattr(bpy.ops, mod), op), idname
        self.log.append(("operator", idname))
        return type("Props", (), {})()

    def menu(self, idname, **kw):
        assert hasattr(bpy.types, idname), idname
        self.log.append(("menu", idname))

    def label(self, **kw):
        self.log.append(("label", kw.get("text", "")))

    def row(self, **kw):
        return self

    column = row

    def separator(self):
        pass


def test_panels_draw_every_schema_value(scene):
    from types import SimpleNamespace

    vl = scene.view_layers[0]
    vl.vaopp.enabled = True
    vl.vaopp.luminance = "ON"  # the luminance details show only when it is on
    vl.use_pass_normal = False  # the panel then offers to enable the pass
    ctx = SimpleNamespace(view_layer=vl, scene=scene)
    log = []
    for cls in (bpy.types.VAOPP_PT_view_layer, bpy.types.VAOPP_PT_render):
        fake = SimpleNamespace(layout=_Layout(log))
        cls.draw(fake, ctx)
        if hasattr(cls, "draw_header"):
            cls.draw_header(fake, ctx)
        if hasattr(cls, "draw_header_preset"):
            cls.draw_header_preset(fake, ctx)
    drawn = {name for kind, name in log if kind == "prop"}
    assert {p.name for p in SCHEMA} <= drawn
    assert ("operator", "vaopp.enable_passes") in log
    assert ("operator", "vaopp.toggle") in log and ("menu", "VAOPP_MT_presets") in log
    assert any(kind == "label" and "Normal" in text for kind, text in log)


def test_work_from_the_render_thread_waits_for_the_main_thread(addon):
    """UI renders call the handlers in a job thread: bpy changes are queued, not run there."""
    import threading

    render_mod = addon.vaopp_addon.blender.render
    ran = []
    seen = {}

    def job():
        render_mod._run_on_main(lambda: ran.append(threading.current_thread().name))
        seen["gpu"] = render_mod._gpu_compute()

    t = threading.Thread(target=job, name="render-job")
    t.start()
    t.join()
    assert ran == []
    assert seen["gpu"][0] is None and "main thread" in seen["gpu"][1]
    render_mod._drain()
    assert ran == [threading.main_thread().name]


def test_match_cycles_operator_sets_the_look_from_the_world_distance(scene):
    from vaopp_addon.core.match_cycles import match_cycles

    if scene.world is None:
        scene.world = bpy.data.worlds.new("World")
    scene.world.light_settings.distance = 2.5
    vl = scene.view_layers[0]
    vl.vaopp.intensity = 0.7  # not part of the match: must stay
    with bpy.context.temp_override(scene=scene, view_layer=vl):
        assert bpy.ops.vaopp.match_cycles() == {"FINISHED"}
    want = match_cycles(2.5, Settings(intensity=0.7))
    assert vl.vaopp.radius == pytest.approx(want.radius)
    assert vl.vaopp.thickness == pytest.approx(want.thickness)
    assert vl.vaopp.power == pytest.approx(want.power)
    assert vl.vaopp.intensity == pytest.approx(0.7)
    with bpy.context.temp_override(scene=scene, view_layer=vl):
        assert bpy.ops.vaopp.match_cycles(distance=0.5) == {"FINISHED"}
    assert vl.vaopp.radius == pytest.approx(match_cycles(0.5).radius)
