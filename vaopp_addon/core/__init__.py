"""VAO++ core: pure numpy, no bpy. See docs/DESIGN.md."""

from .camera import Camera, CameraError, normals_to_view, view_positions
from .pipeline import InputError, VaoResult, apply_vao, compute_vao
from .settings import PARAMS, PRESETS, SCHEMA, Param, Settings, SettingsError

__all__ = [
    "PARAMS", "PRESETS", "SCHEMA", "Camera", "CameraError", "InputError", "Param", "Settings",
    "SettingsError", "VaoResult", "apply_vao", "compute_vao", "normals_to_view", "view_positions",
]
