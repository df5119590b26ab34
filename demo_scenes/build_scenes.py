"""Demo scenes for VAO++, built by script (bpy 5.3 and 4.2) so they stay small and reviewable.

Each scene exercises something ambient occlusion must get right (see ``SCENES``). A scene carries
its AO distance twice, as Blender reads it: ``world.light_settings.distance`` (Cycles' AO pass)
and ``view_layer.eevee.ambient_occlusion_distance`` (EEVEE's), plus the custom properties
``vaopp_ao_distance``, ``vaopp_size_test`` and ``vaopp_size_full`` (width, height) on the scene.

Use from Python (plain bpy, e.g. ``tools/render_demo.py``)::

    sys.path.insert(0, "<repo>/demo_scenes")
    import build_scenes
    scene = build_scenes.build_scene("interior")          # a new scene in the current file
    build_scenes.set_size(scene, "test")                  # 96 x 54

Command line (saves one .blend per scene into demo_scenes/blend/)::

    .venv/bin/python demo_scenes/build_scenes.py [--scenes a,b] [--out DIR] [--force]

The committed demo_scenes/blend/*.blend were saved by bpy 4.2 (``.venv42``): Blender 5.x opens
4.2 files, but 4.2 cannot read files saved by 5.x.
"""

# ruff: noqa: I001  (bpy must be imported before bmesh and mathutils, which it provides)
from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import bpy  # first: bmesh and mathutils only exist once bpy is imported
import bmesh
from mathutils import Matrix, Vector

PROP_DISTANCE = "vaopp_ao_distance"
PROP_SIZES = {"test": "vaopp_size_test", "full": "vaopp_size_full"}
# Test size keeps the whole suite fast; full size keeps a many-sample Cycles ground truth
# feasible on a 2-core CPU (a few seconds per scene at 480 x 270).
DEFAULT_SIZES = {"test": (96, 54), "full": (480, 270)}


class SceneError(ValueError):
    """Unknown scene name or size (one-line message)."""


def eevee_engine_id() -> str:
    # EEVEE Next kept its own id in 4.2-4.5 and took the old name back in 5.0.
    return "BLENDER_EEVEE" if bpy.app.version >= (5, 0, 0) else "BLENDER_EEVEE_NEXT"


def set_eevee_ao_distance(scene: bpy.types.Scene, distance: float) -> None:
    """EEVEE's AO pass distance: per view layer in 5.x, ``scene.eevee.gtao_distance`` in 4.2."""
    for vl in scene.view_layers:
        if hasattr(vl.eevee, "ambient_occlusion_distance"):
            vl.eevee.ambient_occlusion_distance = distance
    if hasattr(scene.eevee, "gtao_distance"):
        scene.eevee.gtao_distance = distance


# --- small building blocks ------------------------------------------------------------------

@dataclass
class _Ctx:
    scene: bpy.types.Scene
    prefix: str

    def link(self, name: str, bm: bmesh.types.BMesh, mat=None, smooth=False, subsurf=0,
             matrix: Matrix | None = None) -> bpy.types.Object:
        mesh = bpy.data.meshes.new(f"{self.prefix}{name}")
        bm.to_mesh(mesh)
        bm.free()
        if smooth:
            for poly in mesh.polygons:
                poly.use_smooth = True
        if mat is not None:
            mesh.materials.append(mat)
        obj = bpy.data.objects.new(f"{self.prefix}{name}", mesh)
        if matrix is not None:
            obj.matrix_world = matrix
        if subsurf:
            mod = obj.modifiers.new("Subdivision", "SUBSURF")
            mod.levels = subsurf
            mod.render_levels = subsurf
        self.scene.collection.objects.link(obj)
        return obj

    def box(self, name, center, size, mat=None, rot_z=0.0):
        bm = bmesh.new()
        bmesh.ops.create_cube(bm, size=1.0)
        m = (Matrix.Translation(Vector(center)) @ Matrix.Rotation(rot_z, 4, "Z")
             @ Matrix.Diagonal((*size, 1.0)))
        bmesh.ops.transform(bm, matrix=m, verts=bm.verts)
        return self.link(name, bm, mat)

    def cylinder(self, name, center, radius, height, mat=None, segments=24, axis="Z"):
        bm = bmesh.new()
        bmesh.ops.create_cone(bm, cap_ends=True, segments=segments, radius1=radius,
                              radius2=radius, depth=height)
        rot = {"Z": Matrix.Identity(4), "X": Matrix.Rotation(math.pi / 2, 4, "Y"),
               "Y": Matrix.Rotation(math.pi / 2, 4, "X")}[axis]
        bmesh.ops.transform(bm, matrix=Matrix.Translation(Vector(center)) @ rot, verts=bm.verts)
        return self.link(name, bm, mat, smooth=True)

    def sphere(self, name, center, radius, mat=None, segments=48):
        bm = bmesh.new()
        bmesh.ops.create_uvsphere(bm, u_segments=segments, v_segments=segments // 2,
                                  radius=radius)
        bmesh.ops.translate(bm, vec=Vector(center), verts=bm.verts)
        return self.link(name, bm, mat, smooth=True)

    def plane(self, name, center, size, mat=None):
        bm = bmesh.new()
        bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=0.5)
        m = Matrix.Translation(Vector(center)) @ Matrix.Diagonal((size[0], size[1], 1.0, 1.0))
        bmesh.ops.transform(bm, matrix=m, verts=bm.verts)
        return self.link(name, bm, mat)

    def arch(self, name, center, span, thickness, depth, mat=None, segments=12):
        """Semicircular arch ring (voussoirs as one mesh) spanning ``span`` along x."""
        bm = bmesh.new()
        r_in = span / 2.0
        r_out = r_in + thickness
        cx, cy, cz = center
        rings = []
        for i in range(segments + 1):
            a = math.pi * i / segments
            c, s = math.cos(a), math.sin(a)
            ring = [bm.verts.new((cx + r * c, cy + y, cz + r * s))
                    for r in (r_in, r_out) for y in (-depth / 2, depth / 2)]
            rings.append(ring)  # [in-front, in-back, out-front, out-back]
        for a, b in zip(rings[:-1], rings[1:], strict=True):
            bm.faces.new((a[0], b[0], b[1], a[1]))  # intrados
            bm.faces.new((a[2], a[3], b[3], b[2]))  # extrados
            bm.faces.new((a[0], a[2], b[2], b[0]))  # front
            bm.faces.new((a[1], b[1], b[3], a[3]))  # back
        for ring, flip in ((rings[0], False), (rings[-1], True)):
            vs = (ring[0], ring[1], ring[3], ring[2])
            bm.faces.new(vs[::-1] if flip else vs)
        bmesh.ops.recalc_face_normals(bm, faces=bm.faces)
        return self.link(name, bm, mat)

    def monkey(self, name, matrix, mat=None, subsurf=2):
        bm = bmesh.new()
        bmesh.ops.create_monkey(bm)
        return self.link(name, bm, mat, smooth=True, subsurf=subsurf, matrix=matrix)

    def material(self, name, color, roughness=0.6, metallic=0.0, emission=0.0):
        mat = bpy.data.materials.new(f"{self.prefix}{name}")
        if mat.node_tree is None:  # 4.x creates materials without nodes
            mat.use_nodes = True
        bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
        rgba = (*color, 1.0)
        bsdf.inputs["Base Color"].default_value = rgba
        bsdf.inputs["Roughness"].default_value = roughness
        bsdf.inputs["Metallic"].default_value = metallic
        if emission > 0:
            bsdf.inputs["Emission Color"].default_value = rgba
            bsdf.inputs["Emission Strength"].default_value = emission
        mat.diffuse_color = rgba
        return mat

    def camera(self, location, target, lens=35.0, ortho_scale=None, clip_end=200.0):
        cam = bpy.data.cameras.new(f"{self.prefix}Camera")
        cam.lens = lens
        cam.clip_start = 0.05
        cam.clip_end = clip_end
        if ortho_scale is not None:
            cam.type = "ORTHO"
            cam.ortho_scale = ortho_scale
        obj = bpy.data.objects.new(f"{self.prefix}Camera", cam)
        loc = Vector(location)
        rot = (Vector(target) - loc).to_track_quat("-Z", "Y")
        obj.matrix_world = Matrix.Translation(loc) @ rot.to_matrix().to_4x4()
        self.scene.collection.objects.link(obj)
        self.scene.camera = obj
        return obj

    def light(self, kind, location, energy, target=(0, 0, 0), size=1.0):
        data = bpy.data.lights.new(f"{self.prefix}{kind.title()}", kind)
        data.energy = energy
        if kind in ("AREA", "SUN"):
            # area size / sun angle: soft shadows keep the Combined pass calm at low samples
            if kind == "AREA":
                data.size = size
            else:
                data.angle = math.radians(5.0)
        obj = bpy.data.objects.new(data.name, data)
        loc = Vector(location)
        rot = (Vector(target) - loc).to_track_quat("-Z", "Y")
        obj.matrix_world = Matrix.Translation(loc) @ rot.to_matrix().to_4x4()
        self.scene.collection.objects.link(obj)
        return obj


# --- the scenes -----------------------------------------------------------------------------

def _interior(c: _Ctx) -> None:
    """Room with corners, a flight of steps and a colonnade of arches."""
    wall = c.material("Wall", (0.8, 0.78, 0.72))
    stone = c.material("Stone", (0.6, 0.58, 0.55))
    c.box("Floor", (0, 0, -0.05), (12, 12, 0.1), stone)
    c.box("WallBack", (0, 4.05, 2), (12, 0.1, 4), wall)
    c.box("WallLeft", (-4.05, 0, 2), (0.1, 12, 4), wall)
    c.box("WallRight", (4.05, 0, 2), (0.1, 12, 4), wall)
    for i in range(5):  # steps along the back wall, rising to the left
        c.box(f"Step{i}", (-2.5, 3.4 - 0.35 * i, 0.1 + 0.2 * i),
              (2.5, 0.7 * (5 - i) / 5 + 0.7, 0.2 * (i + 1)), stone)
    # colonnade: columns carrying semicircular arches and an entablature
    for i in range(4):
        x = -1.5 + 1.5 * i
        c.cylinder(f"Column{i}", (x + 0.6, 1.2, 1.0), 0.15, 2.0, stone)
        c.box(f"Plinth{i}", (x + 0.6, 1.2, 0.05), (0.45, 0.45, 0.1), stone)
    for i in range(3):
        x = -1.5 + 1.5 * i + 0.6 + 0.75
        c.arch(f"Arch{i}", (x, 1.2, 2.0), 1.5 - 0.3, 0.2, 0.4, stone)
    c.box("Entablature", (0.6 + 0.75, 1.2, 2.95), (5.2, 0.45, 0.3), stone)
    c.box("Bench", (1.8, -0.8, 0.25), (1.6, 0.5, 0.5), wall)
    c.camera((2.6, -5.0, 1.7), (0.2, 2.0, 1.0), lens=24.0)
    c.light("SUN", (3, -3, 8), 3.0)
    c.light("AREA", (0, 0, 3.8), 60.0, target=(0, 0, 0), size=3.0)


def _tabletop(c: _Ctx) -> None:
    """Cluttered tabletop: a subdivided Suzanne nestled in crevices between boxes and cups."""
    wood = c.material("Wood", (0.45, 0.3, 0.18), roughness=0.5)
    clay = c.material("Clay", (0.75, 0.7, 0.65))
    red = c.material("Red", (0.7, 0.15, 0.1))
    blue = c.material("Blue", (0.15, 0.25, 0.7))
    c.box("Table", (0, 0, -0.025), (1.6, 1.0, 0.05), wood)
    c.box("Backdrop", (0, 0.5, 0.5), (1.6, 0.02, 1.0), clay)
    c.box("BoxA", (-0.2, 0.05, 0.08), (0.2, 0.25, 0.16), red, rot_z=0.2)
    c.box("BoxB", (0.22, 0.08, 0.06), (0.18, 0.18, 0.12), blue, rot_z=-0.3)
    c.box("BoxC", (0.05, 0.3, 0.12), (0.5, 0.12, 0.24), clay)
    c.monkey("Suzanne", Matrix.Translation((0.02, 0.08, 0.085)) @ Matrix.Rotation(-0.3, 4, "X")
             @ Matrix.Diagonal((0.1, 0.1, 0.1, 1.0)), clay)
    c.cylinder("Cup", (-0.45, -0.1, 0.06), 0.05, 0.12, blue)
    c.cylinder("Pencil", (0.15, -0.18, 0.008), 0.008, 0.25, red, segments=8, axis="X")
    for i in range(5):  # a stack of books leaning together
        c.box(f"Book{i}", (0.5 + 0.035 * i, 0.2, 0.11), (0.03, 0.18, 0.22),
              [red, blue, clay][i % 3], rot_z=0.05 * i)
    c.sphere("Ball", (-0.35, 0.2, 0.05), 0.05, red)
    c.camera((0.15, -1.0, 0.6), (0.0, 0.12, 0.05), lens=32.0, clip_end=20.0)
    c.light("AREA", (0.3, -0.6, 1.2), 40.0, target=(0, 0, 0), size=0.8)


def _thin(c: _Ctx) -> None:
    """Thin geometry (fence slats, fins, chair legs) well in front of distant walls: halo test."""
    grey = c.material("Grey", (0.7, 0.7, 0.7))
    wood = c.material("Wood", (0.5, 0.35, 0.2))
    c.box("Ground", (0, 6, -0.05), (30, 30, 0.1), grey)
    c.box("FarWall", (0, 14, 3), (30, 0.3, 6), grey)
    for i in range(13):  # fence: 3 cm slats, 12 cm apart
        c.box(f"Slat{i}", (-1.8 + 0.3 * i, 1.0, 0.6), (0.03, 0.03, 1.2), wood)
    c.box("Rail", (0, 1.0, 1.0), (4.0, 0.03, 0.05), wood)
    for i in range(6):  # fins: thin plates edge-on to each other
        c.box(f"Fin{i}", (2.6 + 0.25 * i, 3.0, 0.9), (0.02, 0.8, 1.8), grey)
    # chair: seat on four thin legs
    c.box("Seat", (-2.4, 2.5, 0.45), (0.45, 0.45, 0.04), wood)
    for i, (dx, dy) in enumerate(((-1, -1), (1, -1), (-1, 1), (1, 1))):
        c.box(f"Leg{i}", (-2.4 + 0.2 * dx, 2.5 + 0.2 * dy, 0.22), (0.025, 0.025, 0.44), wood)
    c.box("Back", (-2.4, 2.7, 0.75), (0.45, 0.03, 0.6), wood)
    c.camera((0.2, -3.5, 1.3), (0.2, 4.0, 0.8), lens=30.0)
    c.light("SUN", (2, -4, 6), 3.0)


def _sphere_plane(c: _Ctx) -> None:
    """A sphere resting on a plane: the classic contact-shadow test with a known shape."""
    grey = c.material("Grey", (0.8, 0.8, 0.8))
    c.plane("Plane", (0, 0, 0), (20, 20), grey)
    c.sphere("Sphere", (0, 0, 1.0), 1.0, grey, segments=64)
    c.camera((0.0, -5.5, 2.6), (0, 0, 0.7), lens=40.0)
    c.light("SUN", (2, -3, 6), 3.0)


def _ortho(c: _Ctx) -> None:
    """Orthographic architectural (axonometric) view of building masses, steps and a courtyard."""
    concrete = c.material("Concrete", (0.75, 0.74, 0.7))
    c.box("Site", (0, 0, -0.1), (40, 40, 0.2), concrete)
    c.box("TowerA", (-4, 2, 5), (4, 4, 10), concrete)
    c.box("SlabB", (3, 3, 2), (8, 3, 4), concrete)
    c.box("BlockC", (3, -3, 1.5), (3, 5, 3), concrete)
    c.box("Canopy", (-1, -2, 3.0), (4, 3, 0.2), concrete)
    for i in range(4):
        c.box(f"Pillar{i}", (-2.6 + 1.05 * i, -3.2, 1.45), (0.3, 0.3, 2.9), concrete)
    for i in range(6):
        c.box(f"Step{i}", (-6.5, -3 - 0.4 * i, 0.15 * (6 - i) / 2), (3, 0.4, 0.15 * (6 - i)),
              concrete)
    c.camera((18, -18, 16), (0, 0, 1.5), ortho_scale=28.0, clip_end=300.0)
    c.light("SUN", (10, -5, 20), 3.0)


def _stereo(c: _Ctx) -> None:
    """A stereo (multiview) camera on a room corner with objects: AO must agree between eyes."""
    wall = c.material("Wall", (0.75, 0.75, 0.78))
    red = c.material("Red", (0.7, 0.2, 0.15))
    c.box("Floor", (0, 0, -0.05), (6, 6, 0.1), wall)
    c.box("WallBack", (0, 2.05, 1.5), (6, 0.1, 3), wall)
    c.box("WallLeft", (-2.05, 0, 1.5), (0.1, 6, 3), wall)
    c.box("Crate", (-1.3, 1.3, 0.3), (0.6, 0.6, 0.6), red, rot_z=0.3)
    c.sphere("Ball", (0.3, 0.8, 0.4), 0.4, red)
    c.cylinder("Pipe", (0.8, 1.9, 1.5), 0.06, 3.0, wall)
    c.camera((1.2, -2.6, 1.4), (-0.3, 1.0, 0.6), lens=28.0, clip_end=50.0)
    cam = c.scene.camera.data
    # Off-axis eyes (Blender's default mode): each eye is moved and its frustum shifted.
    cam.stereo.convergence_mode = "OFFAXIS"
    cam.stereo.interocular_distance = 0.065
    cam.stereo.convergence_distance = 3.0
    c.scene.render.use_multiview = True
    c.scene.render.views_format = "STEREO_3D"
    c.light("SUN", (2, -3, 6), 3.0)


def _emitters(c: _Ctx) -> None:
    """Bright emitters and glossy highlights: AO should not darken lights (luminance test)."""
    grey = c.material("Grey", (0.5, 0.5, 0.5))
    chrome = c.material("Chrome", (0.9, 0.9, 0.9), roughness=0.08, metallic=1.0)
    lamp = c.material("Lamp", (1.0, 0.9, 0.7), emission=25.0)
    c.box("Floor", (0, 0, -0.05), (8, 8, 0.1), grey)
    c.box("WallBack", (0, 2.05, 1.5), (8, 0.1, 3), grey)
    c.box("LightPanel", (0, 1.98, 1.8), (1.6, 0.04, 0.4), lamp)
    c.box("Tube", (-1.5, 1.0, 0.03), (0.06, 1.6, 0.06), lamp)
    for i in range(3):
        c.sphere(f"Chrome{i}", (-0.8 + 0.8 * i, 0.6, 0.35), 0.35, chrome)
    c.box("Cube", (1.6, 1.2, 0.4), (0.8, 0.8, 0.8), grey, rot_z=0.4)
    c.camera((0.0, -3.2, 1.3), (0, 1.0, 0.5), lens=32.0, clip_end=50.0)
    c.light("POINT", (1.0, -0.5, 2.0), 200.0)


def _depth_range(c: _Ctx) -> None:
    """Near objects (0.5 m) and a far background (hundreds of metres) in one view."""
    grey = c.material("Grey", (0.7, 0.7, 0.7))
    green = c.material("Green", (0.3, 0.45, 0.25))
    c.plane("Ground", (0, 200, 0), (800, 800), green)
    c.box("Ledge", (0, 0.9, 0.4), (1.2, 0.6, 0.05), grey)
    c.sphere("NearBall", (-0.15, 0.85, 0.5), 0.06, grey)
    c.box("NearBox", (0.2, 0.95, 0.475), (0.12, 0.12, 0.1), grey)
    c.box("Post", (0.55, 1.2, 0.2), (0.05, 0.05, 0.4), grey)
    for i in range(8):  # far buildings 60-400 m away
        d = 60.0 * 1.3 ** i
        c.box(f"Far{i}", ((-1) ** i * (0.25 * d), d, 4 + i * 3),
              (0.2 * d, 0.1 * d, 8 + i * 6), grey)
    c.camera((0.0, 0.0, 0.75), (0.0, 10.0, 0.1), lens=28.0, clip_end=2000.0)
    c.scene.camera.data.clip_start = 0.01
    c.light("SUN", (2, -3, 6), 3.0)


@dataclass(frozen=True)
class SceneSpec:
    build: object
    distance: float  # AO distance in scene units
    what: str
    sizes: tuple = (DEFAULT_SIZES["test"], DEFAULT_SIZES["full"])


SCENES: dict[str, SceneSpec] = {
    "interior": SceneSpec(_interior, 1.0, "room corners, steps, a colonnade with arches"),
    "tabletop": SceneSpec(_tabletop, 0.15, "clutter and a subdivided Suzanne in crevices"),
    "thin": SceneSpec(_thin, 0.5, "fence, fins and chair legs before distant walls (halos)"),
    "sphere_plane": SceneSpec(_sphere_plane, 1.0, "a sphere resting on a plane"),
    "ortho": SceneSpec(_ortho, 2.0, "orthographic architectural view"),
    "stereo": SceneSpec(_stereo, 0.5, "stereo (multiview) camera on a room corner"),
    "emitters": SceneSpec(_emitters, 0.5, "bright emitters and glossy highlights"),
    "depth_range": SceneSpec(_depth_range, 0.3, "near objects and a far background"),
}


def _setup_render(scene: bpy.types.Scene, spec: SceneSpec, world_color) -> None:
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 64
    scene.cycles.use_denoising = False
    scene.cycles.max_bounces = 2
    scene.render.resolution_percentage = 100
    w, h = spec.sizes[1]
    scene.render.resolution_x, scene.render.resolution_y = w, h
    for size, key in PROP_SIZES.items():
        scene[key] = list(spec.sizes[0] if size == "test" else spec.sizes[1])
    scene[PROP_DISTANCE] = spec.distance
    world = bpy.data.worlds.new(f"{scene.name}_World")
    if world.node_tree is None:
        world.use_nodes = True
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    bg.inputs["Color"].default_value = (*world_color, 1.0)
    world.light_settings.distance = spec.distance
    scene.world = world
    vl = scene.view_layers[0]
    vl.use_pass_z = True
    vl.use_pass_normal = True
    vl.use_pass_ambient_occlusion = True
    set_eevee_ao_distance(scene, spec.distance)


def build_scene(name: str) -> bpy.types.Scene:
    """Build demo scene ``name`` as a new scene (named ``name``) in the current file."""
    if name not in SCENES:
        raise SceneError(f"unknown demo scene {name!r}; choose from {', '.join(SCENES)}")
    spec = SCENES[name]
    scene_name = name
    if scene_name in bpy.data.scenes:
        raise SceneError(f"a scene named {scene_name!r} already exists in this file")
    scene = bpy.data.scenes.new(scene_name)
    _setup_render(scene, spec, (0.05, 0.06, 0.08))
    spec.build(_Ctx(scene, f"{name}_"))
    scene["vaopp_demo"] = spec.what
    return scene


def set_size(scene: bpy.types.Scene, size: str) -> tuple[int, int]:
    """Set the render resolution to the scene's ``test`` or ``full`` size; returns (w, h)."""
    if size not in PROP_SIZES:
        raise SceneError(f"size must be one of {', '.join(PROP_SIZES)}, got {size!r}")
    key = PROP_SIZES[size]
    if key in scene:
        w, h = (int(v) for v in scene[key])
    else:  # a user's file: scale its own resolution down for the test size
        w = scene.render.resolution_x * scene.render.resolution_percentage // 100
        h = scene.render.resolution_y * scene.render.resolution_percentage // 100
        if size == "test":
            f = 96.0 / max(w, 1)
            w, h = 96, max(1, round(h * f))
    scene.render.resolution_x, scene.render.resolution_y = w, h
    scene.render.resolution_percentage = 100
    return w, h


def save_blend(name: str, out_dir: Path, force: bool = False) -> Path:
    """Build ``name`` alone in an empty file and save it as ``out_dir/<name>.blend``."""
    path = out_dir / f"{name}.blend"
    if path.exists() and not force:
        raise SceneError(f"{path} exists; pass --force to overwrite it")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = build_scene(name)
    if bpy.context.window is not None:
        bpy.context.window.scene = scene
    for other in list(bpy.data.scenes):
        if other != scene:
            bpy.data.scenes.remove(other)
    bpy.data.orphans_purge(do_recursive=True)
    out_dir.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.blend")
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp), compress=True)
    tmp.replace(path)  # never leave a half-written .blend under the final name
    return path


def main(argv: list[str] | None = None) -> int:
    if argv is None:  # "blender -b -P build_scenes.py -- args" passes args after "--"
        argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    ap = argparse.ArgumentParser(description="Build the VAO++ demo scenes as .blend files.")
    ap.add_argument("--scenes", default=",".join(SCENES), help="comma-separated scene names")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "blend"))
    ap.add_argument("--force", action="store_true", help="overwrite existing .blend files")
    args = ap.parse_args(argv)
    try:
        names = [n.strip() for n in args.scenes.split(",") if n.strip()]
        for n in names:
            if n not in SCENES:
                raise SceneError(f"unknown demo scene {n!r}; choose from {', '.join(SCENES)}")
        for n in names:
            p = save_blend(n, Path(args.out), args.force)
            print(f"{n}: {p} ({p.stat().st_size / 1024:.0f} KiB)")
    except (SceneError, OSError, RuntimeError) as exc:
        print(f"build_scenes: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
