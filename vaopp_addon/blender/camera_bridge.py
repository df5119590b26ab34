"""The core ``Camera`` for one rendered view, read from Blender's scene camera.

Multiview: Blender renders each stereo eye with its own model matrix and (off-axis) shift. Python
has no API for these (``BKE_camera_multiview_model_matrix`` / ``..._shift_x`` are C-only), so
``_stereo_matrix`` and ``_stereo_shift_x`` transcribe Blender's camera.cc; the tests check the
result against Cycles' Position pass.
"""

from __future__ import annotations

import math

from ..core.camera import Camera

STEREO_LEFT = "left"


class CameraSetupError(ValueError):
    """The scene camera cannot be used by VAO++ (message says what to change)."""


def _mat(m):
    return [[float(m[i][j]) for j in range(4)] for i in range(4)]


def _matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def _normalized_with_scale(m):
    """(rotation+translation with unit axes, diagonal scale matrix) of a 4x4."""
    size = [math.sqrt(sum(m[r][c] ** 2 for r in range(3))) for c in range(3)]
    norm = [row[:] for row in m]
    for c in range(3):
        for r in range(3):
            norm[r][c] = m[r][c] / size[c]
    scale = [[size[i] if i == j and i < 3 else (1.0 if i == j else 0.0) for j in range(4)]
             for i in range(4)]
    return norm, scale


def _unit():
    return [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)]


def _stereo_matrix(world, stereo, is_left: bool):
    """Blender's camera_stereo3d_model_matrix (camera.cc). Column-vector convention: Blender's
    mul_m4_m4m4(R, A, B) = A @ B with its [col][row] storage, so a translation lives in [r][3]."""
    pivot = stereo.pivot
    if (pivot == "LEFT" and is_left) or (pivot == "RIGHT" and not is_left):
        return world
    io = stereo.interocular_distance
    fac = 0.5 if pivot == "CENTER" else 1.0
    fac_signed = fac if is_left else -fac
    norm, scale = _normalized_with_scale(world)
    if stereo.convergence_mode == "TOE":
        if pivot == "CENTER":
            fac = -fac
            fac_signed = -fac_signed
        angle = math.atan((io * 0.5) / stereo.convergence_distance) / fac
        c, s = math.cos(angle * fac_signed), math.sin(angle * fac_signed)
        rot = _unit()
        # Blender's rotmat[0][2] = sin is column 0, row 2 in its storage: row-major [2][0].
        rot[0][0], rot[2][0], rot[0][2], rot[2][2] = c, s, -s, c
        if pivot == "CENTER":
            toe = [row[:] for row in rot]
            toe[0][3] = io * fac_signed
            return _matmul(_matmul(norm, toe), scale)
        toe = _unit()
        toe[0][3] = -io * fac_signed
        m = _matmul(_matmul(_matmul(norm, rot), toe), rot)
        return _matmul(m, scale)
    shift = _unit()
    shift[0][3] = -io * fac_signed
    return _matmul(_matmul(norm, shift), scale)


def _stereo_shift_x(data, is_left: bool) -> float:
    """Blender's camera_stereo3d_shift_x: only off-axis stereo shifts the frustum."""
    st = data.stereo
    shift = data.shift_x
    if st.convergence_mode != "OFFAXIS":
        return shift
    if (st.pivot == "LEFT" and is_left) or (st.pivot == "RIGHT" and not is_left):
        return shift
    fac = 0.5 if st.pivot == "CENTER" else 1.0
    fac_signed = fac if is_left else -fac
    return shift + ((st.interocular_distance / data.sensor_width)
                    * (data.lens / st.convergence_distance)) * fac_signed


def view_camera_object(scene, view_name: str):
    """The camera object Blender renders ``view_name`` with."""
    cam = scene.camera
    if cam is None:
        raise CameraSetupError("the scene has no camera: set Scene > Camera")
    rd = scene.render
    if rd.use_multiview and rd.views_format == "MULTIVIEW" and view_name:
        # Multi-view "camera suffix" mode: Blender looks for <base name><view suffix>.
        suffix = rd.views[view_name].camera_suffix
        base = cam.name
        for v in rd.views:
            if v.camera_suffix and base.endswith(v.camera_suffix):
                base = base[: -len(v.camera_suffix)]
                break
        return scene.objects.get(base + suffix, cam)
    return cam


def _may_move(obj) -> bool:
    """True when the camera's matrix or lens could change with the frame."""
    while obj is not None:
        if obj.animation_data or obj.constraints or getattr(obj.data, "animation_data", None):
            return True
        obj = obj.parent
    return False


def evaluated(obj, allow_update: bool):
    """The camera as rendered at the scene's current frame.

    During an animation render Blender evaluates the frame in its own render depsgraph and
    leaves the original objects (and the view layer's depsgraph) at the frame the render started
    from (checked on 4.2.23 and 5.3.1: an animated camera kept frame 1's matrix). Updating the
    view layer's depsgraph brings it to the frame being rendered; it is only done for cameras
    that can move, and only where Blender allows it (the main thread)."""
    if not allow_update or not _may_move(obj):
        return obj
    import bpy

    depsgraph = bpy.context.evaluated_depsgraph_get()
    depsgraph.update()
    return obj.evaluated_get(depsgraph)


def camera_for_view(scene, view_name: str, width: int, height: int,
                    allow_update: bool = False) -> Camera:
    """Core camera of the rendered view ``view_name`` ('' for a mono render) at width x height.
    ``allow_update``: evaluate an animated camera at the current frame (see ``evaluated``)."""
    obj = view_camera_object(scene, view_name)
    if obj.type != "CAMERA":
        raise CameraSetupError(f"the scene camera '{obj.name}' is not a camera object")
    obj = evaluated(obj, allow_update)
    data = obj.data
    if data.type not in ("PERSP", "ORTHO"):
        raise CameraSetupError(
            f"camera '{obj.name}' is {data.type.lower()}: VAO++ needs a perspective or "
            "orthographic camera (Camera > Lens > Type)")
    rd = scene.render
    world = _mat(obj.matrix_world)
    shift_x = data.shift_x
    stereo = rd.use_multiview and rd.views_format == "STEREO_3D" and view_name
    if stereo:
        is_left = view_name == STEREO_LEFT
        world = _stereo_matrix(world, data.stereo, is_left)
        shift_x = _stereo_shift_x(data, is_left)
    return Camera(
        type=data.type, lens=data.lens, sensor_width=data.sensor_width,
        sensor_height=data.sensor_height, sensor_fit=data.sensor_fit, shift_x=shift_x,
        shift_y=data.shift_y, ortho_scale=data.ortho_scale, clip_start=data.clip_start,
        clip_end=data.clip_end, matrix_world=world, resolution_x=width, resolution_y=height,
        pixel_aspect_x=rd.pixel_aspect_x, pixel_aspect_y=rd.pixel_aspect_y)
