"""Tiny scenes for the Blender tests (built in code, a few objects, rendered at 48 x 32)."""

from pathlib import Path

import bpy

EEVEE = "BLENDER_EEVEE" if bpy.app.version >= (5, 0, 0) else "BLENDER_EEVEE_NEXT"


def build_corner(scene, *, engine: str = "CYCLES", size=(48, 32), ortho: bool = False,
                 out_dir: Path | None = None, fmt: str = "OPEN_EXR_MULTILAYER"):
    """A room corner (floor + two walls) with a box and a sphere, seen by a camera."""
    import math

    import bmesh

    def add_mesh(name, build):
        me = bpy.data.meshes.new(name)
        bm = bmesh.new()
        build(bm)
        bm.to_mesh(me)
        bm.free()
        ob = bpy.data.objects.new(name, me)
        scene.collection.objects.link(ob)
        return ob

    def plane(bm, size_xy, z=0.0):
        bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=size_xy)
        for v in bm.verts:
            v.co.z += z

    add_mesh("Floor", lambda bm: plane(bm, 4.0))
    wall = add_mesh("WallX", lambda bm: plane(bm, 4.0))
    wall.rotation_euler = (math.pi / 2, 0, 0)
    wall.location = (0, 2.0, 2.0)
    wall2 = add_mesh("WallY", lambda bm: plane(bm, 4.0))
    wall2.rotation_euler = (0, math.pi / 2, 0)
    wall2.location = (-2.0, 0, 2.0)
    box = add_mesh("Box", lambda bm: bmesh.ops.create_cube(bm, size=1.0))
    box.location = (-0.6, 0.8, 0.5)
    ball = add_mesh("Ball", lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=16,
                                                                 v_segments=8, radius=0.5))
    ball.location = (0.8, 0.2, 0.5)
    cam_data = bpy.data.cameras.new("Camera")
    if ortho:
        cam_data.type = "ORTHO"
        cam_data.ortho_scale = 6.0
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = (4.5, -5.0, 3.5)
    cam.rotation_euler = (math.radians(66), 0, math.radians(42))
    scene.camera = cam
    light = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    scene.collection.objects.link(light)
    light.rotation_euler = (0.6, 0.2, 0.4)
    if scene.world is None:
        scene.world = bpy.data.worlds.new("World")
    r = scene.render
    r.engine = engine
    r.resolution_x, r.resolution_y = size
    r.resolution_percentage = 100
    if engine == "CYCLES":
        scene.cycles.samples = 2
        scene.cycles.use_denoising = False
        scene.cycles.device = "CPU"
    else:
        scene.eevee.taa_render_samples = 1
    ims = r.image_settings
    if hasattr(ims, "media_type"):
        ims.media_type = "MULTI_LAYER_IMAGE" if fmt == "OPEN_EXR_MULTILAYER" else "IMAGE"
    ims.file_format = fmt
    if fmt.startswith("OPEN_EXR"):
        ims.color_depth = "32"
    if out_dir is not None:
        r.filepath = str(out_dir / "frame_")
    return scene
