"""The "VAO++" compositor node: Image in; Image (with VAO++ applied) and AO out.

Where its AO comes from: the compositor runs before any Python hook sees the passes (see
render.py), so the node cannot compute AO itself. It reads the float image 'VAO++ <layer>' that
the render handlers fill after every render of that view layer with VAO++ on. It is therefore up
to date for the render after the one that produced the AO: re-render (F12) once after changing
the scene or VAO++ settings, or press "Refresh" on the node to recomposite with the stored AO.
A custom group node (CompositorNodeCustomGroup) with one inner node group per view layer, built
for the 5.x compositor (node groups, ShaderNodeMix) and the 4.x one (CompositorNodeMixRGB).
"""

# No "from __future__ import annotations": bpy evaluates property annotations itself.
import bpy
import numpy as np
from bpy.props import StringProperty

AO_IMAGE_PREFIX = "VAO++ "
GROUP_PREFIX = "VAO++ Node "


def _mix(tree, blend: str):
    """A colour mix node in either compositor: (node, factor, A, B, result)."""
    if hasattr(bpy.types, "CompositorNodeMixRGB"):  # 4.x
        n = tree.nodes.new("CompositorNodeMixRGB")
        n.blend_type = blend
        return n, n.inputs[0], n.inputs[1], n.inputs[2], n.outputs[0]
    n = tree.nodes.new("ShaderNodeMix")  # 5.x
    n.data_type = "RGBA"
    n.blend_type = blend
    ins = [s for s in n.inputs if s.enabled] if hasattr(n.inputs[0], "enabled") else n.inputs
    fac = next(s for s in ins if s.name == "Factor" and s.type == "VALUE")
    a = next(s for s in ins if s.name == "A" and s.type == "RGBA")
    b = next(s for s in ins if s.name == "B" and s.type == "RGBA")
    out = next(s for s in n.outputs if s.type == "RGBA")
    return n, fac, a, b, out


def ao_image(layer: str, scene=None):
    """The layer's AO image, created white (no occlusion) when no render has filled it yet, at
    the render size: the compositor treats the area outside a smaller image as black."""
    name = AO_IMAGE_PREFIX + layer
    img = bpy.data.images.get(name)
    if img is None:
        scene = scene or bpy.context.scene
        r = scene.render
        w = max(1, r.resolution_x * r.resolution_percentage // 100)
        h = max(1, r.resolution_y * r.resolution_percentage // 100)
        img = bpy.data.images.new(name, w, h, alpha=True, float_buffer=True, is_data=True)
        img.pixels.foreach_set(np.ones(w * h * 4, np.float32))
    return img


def group_for(layer: str):
    """The inner node group of the VAO++ node for view layer ``layer`` (built once)."""
    name = GROUP_PREFIX + layer
    tree = bpy.data.node_groups.get(name)
    if tree is not None:
        return tree
    tree = bpy.data.node_groups.new(name, "CompositorNodeTree")
    tree.interface.new_socket("Image", in_out="INPUT", socket_type="NodeSocketColor")
    tree.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
    tree.interface.new_socket("AO", in_out="OUTPUT", socket_type="NodeSocketFloat")
    gin = tree.nodes.new("NodeGroupInput")
    gout = tree.nodes.new("NodeGroupOutput")
    img = tree.nodes.new("CompositorNodeImage")
    img.name = "VAO++ AO"
    img.image = ao_image(layer)
    # factor = AO + tint * (1 - AO) = mix(tint, white, AO); image_out = image * factor.
    tint, t_fac, t_a, t_b, t_out = _mix(tree, "MIX")
    tint.name = "VAO++ Tint"
    t_a.default_value = (0.0, 0.0, 0.0, 1.0)
    t_b.default_value = (1.0, 1.0, 1.0, 1.0)
    mul, m_fac, m_a, m_b, m_out = _mix(tree, "MULTIPLY")
    m_fac.default_value = 1.0
    links = tree.links
    links.new(img.outputs["Image"], t_fac)
    links.new(gin.outputs[0], m_a)
    links.new(t_out, m_b)
    links.new(m_out, gout.inputs[0])
    links.new(img.outputs["Image"], gout.inputs[1])
    gin.location, img.location = (-400, 100), (-400, -100)
    tint.location, mul.location, gout.location = (-150, -100), (50, 100), (250, 0)
    return tree


def refresh_groups(scene) -> None:
    """Point every VAO++ node group at its layer's current AO image and tint."""
    for vl in scene.view_layers:
        tree = bpy.data.node_groups.get(GROUP_PREFIX + vl.name)
        if tree is None:
            continue
        img = tree.nodes.get("VAO++ AO")
        if img is not None:
            img.image = ao_image(vl.name, scene)
        tint = tree.nodes.get("VAO++ Tint")
        if tint is not None:
            sock = next(s for s in tint.inputs if s.type == "RGBA" and s.name in ("A", "Image"))
            sock.default_value = (*vl.vaopp.tint, 1.0)


def _on_layer(self, context):
    if self.view_layer:
        self.node_tree = group_for(self.view_layer)


class VAOPP_CompositorNode(bpy.types.CompositorNodeCustomGroup):
    """VAO++ ambient occlusion of a view layer's last render, applied to the image"""

    bl_idname = "CompositorNodeVAOPP"
    bl_label = "VAO++"

    view_layer: StringProperty(
        name="View Layer", description="View layer whose last VAO++ render gives the AO",
        update=_on_layer)

    def init(self, context):
        ctx = context or bpy.context  # None when a script adds the node
        vl = getattr(ctx, "view_layer", None)
        if vl is None and getattr(ctx, "scene", None) is not None:
            vl = ctx.scene.view_layers[0]
        if vl is not None:
            self.view_layer = vl.name  # the update builds and assigns the inner group

    def draw_buttons(self, context, layout):
        layout.prop_search(self, "view_layer", context.scene, "view_layers", text="")
        layout.operator("vaopp.refresh_node", icon="FILE_REFRESH")

    def draw_label(self):
        return f"VAO++ ({self.view_layer})" if self.view_layer else "VAO++"


class VAOPP_OT_refresh_node(bpy.types.Operator):
    """Point the VAO++ nodes at the latest AO (recomputed by the next render with VAO++ on)"""

    bl_idname = "vaopp.refresh_node"
    bl_label = "Refresh"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        refresh_groups(context.scene)
        missing = [vl.name for vl in context.scene.view_layers if vl.vaopp.enabled
                   and (AO_IMAGE_PREFIX + vl.name) not in bpy.data.images]
        if missing:
            self.report({"WARNING"}, f"VAO++: no AO yet for {', '.join(missing)}: render once "
                        "(F12) with VAO++ on")
        else:
            self.report({"INFO"}, "VAO++: nodes use the AO of the last render")
        return {"FINISHED"}


def _add_menu(self, context):
    space = context.space_data
    if getattr(space, "tree_type", "") != "CompositorNodeTree":
        return
    self.layout.separator()
    op = self.layout.operator("node.add_node", text="VAO++", icon="SHADING_RENDERED")
    op.type = VAOPP_CompositorNode.bl_idname
    op.use_transform = True


CLASSES = (VAOPP_CompositorNode, VAOPP_OT_refresh_node)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.NODE_MT_add.append(_add_menu)


def unregister():
    bpy.types.NODE_MT_add.remove(_add_menu)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
