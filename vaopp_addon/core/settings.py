"""The one settings schema: every VAO++ parameter with its unit, range, default and why.

Everything else is generated from ``SCHEMA``: the command-line flags (``cli.py``), the Blender
property group (``blender/props.py``), the GLSL constants (``shaders.py``) and the quality presets.
Pure Python, no numpy, no bpy.

Groups follow Blender's conventions (as the Cycles add-on and EEVEE's AO distance do):
``"artistic"`` values live on the View Layer (per shot, animatable); ``"quality"`` values live in
Render properties (per scene, cost/quality trade-offs).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

SAMPLE_COUNTS = (2, 4, 8, 16, 32, 64)
"""Sizes of the generated Poisson sample sets (quality Very Low ... Ultra)."""


@dataclass(frozen=True)
class Param:
    """One parameter of the schema."""

    name: str
    kind: str  # "float", "int", "bool", "enum", "color"
    default: Any
    label: str
    why: str  # one line: what it does and why the default is what it is
    group: str = "artistic"  # "artistic" (view layer) or "quality" (render)
    unit: str = ""  # "" (unitless), "m" (scene units), "px", "fraction"
    min: float | None = None  # hard range: values outside are errors
    max: float | None = None
    soft_min: float | None = None  # UI slider range
    soft_max: float | None = None
    items: tuple[tuple[str, str, str], ...] = ()  # enum: (id, label, description)
    step: float | None = None
    odd: bool = False  # int must be odd (filter sizes)
    choices: tuple[int, ...] = ()  # int restricted to these values
    cli: bool = True  # exposed as a command-line flag


def _e(*items: tuple[str, str, str]) -> tuple[tuple[str, str, str], ...]:
    return tuple(items)


SCHEMA: tuple[Param, ...] = (
    # --- artistic (View Layer) -------------------------------------------------------------
    Param("radius", "float", 1.0, "Radius",
          "Diameter of the tangent sphere in scene units (as shipped, 'Radius' is the diameter); "
          "1 m suits human-scale scenes",
          unit="m", min=1e-6, max=1e6, soft_min=0.01, soft_max=20.0, step=1.0),
    Param("intensity", "float", 1.0, "Intensity",
          "Scales the occlusion (1 - AO) before it is applied; 0 turns the effect off",
          min=0.0, max=4.0, soft_max=2.0),
    Param("power", "float", 1.0, "Power",
          "Raises AO to this power: above 1 deepens contact shadows (shipped default 1)",
          min=0.1, max=10.0, soft_max=4.0),
    Param("presence", "float", 0.1, "Presence",
          "Blends AO toward 1 - sqrt(1 - AO^2), strengthening weak occlusion (shipped default 0.1)",
          min=0.0, max=1.0),
    Param("depth_range_check", "bool", True, "Depth Range Check",
          "Occluders far in front of the sphere fade out (occluders are not infinitely thick): "
          "suppresses halos around depth edges"),
    Param("thickness", "float", 0.125, "Thickness",
          "Depth range check: occluder thickness u as a fraction of Radius; an occluder d in front "
          "of the sphere occludes s = u / max(u, d / Radius) (the talk's s(d)); 0.125 equals "
          "2.0's T*Rs with T = 0.25",
          unit="fraction", min=1e-4, max=1.0),
    Param("luminance", "enum", "OFF", "Luminance Sensitivity",
          "Suppress AO on bright pixels (lights, highlights): AO is applied to the final image. "
          "Auto turns it on only when the image has pixels above the threshold",
          items=_e(("OFF", "Off", "Apply AO everywhere"),
                   ("ON", "On", "Suppress AO on bright pixels"),
                   ("AUTO", "Auto", "On only when some pixel is brighter than the threshold"))),
    Param("luminance_mode", "enum", "LUMA", "Luminance",
          "How brightness is measured for luminance sensitivity",
          items=_e(("LUMA", "Luma", "Y = 0.299 R + 0.587 G + 0.114 B"),
                   ("VALUE", "HSV Value", "max(R, G, B)"))),
    Param("luminance_threshold", "float", 0.7, "Threshold",
          "Brightness at the middle of the falloff (x10 for HDR scene-linear renders of lights)",
          min=0.0, max=1000.0, soft_max=10.0),
    Param("luminance_width", "float", 0.3, "Width",
          "Half width of the brightness falloff around the threshold",
          min=1e-4, max=1000.0, soft_max=5.0),
    Param("luminance_softness", "float", 3.0, "Softness",
          "Exponent k of the falloff n = 1 - x^k: higher keeps AO on mid-bright pixels longer",
          min=1.0, max=10.0),
    Param("tint", "color", (0.0, 0.0, 0.0), "Tint",
          "Colour of the occlusion: image * (AO + tint * (1 - AO)); black is plain darkening",
          min=0.0, max=1.0),
    # --- quality (Render) -------------------------------------------------------------------
    Param("quality", "int", 16, "Quality",
          "Samples per pixel (Poisson set size); the 3x3 interleave multiplies it virtually by 9",
          group="quality", choices=SAMPLE_COUNTS, min=2, max=64),
    Param("adaptive", "bool", True, "Adaptive Sampling",
          "Fewer samples where the kernel disc is small on screen: the count doubles each time "
          "the projected disc area doubles, up to Quality",
          group="quality"),
    Param("adaptive_min_fraction", "float", 0.05, "Adaptive Size",
          "Projected disc radius (fraction of image height) at or below which the fewest samples "
          "(4) are used; 0.05 = 54 px at 1080p (2.0's screen fraction for quality 16)",
          group="quality", unit="fraction", min=1e-4, max=1.0, soft_max=0.2),
    Param("culling", "enum", "CAREFUL", "Culling Pre-pass",
          "A 1/8-resolution pre-pass finds regions with no occlusion at all and skips them",
          group="quality",
          items=_e(("OFF", "Off", "Compute every pixel at full quality"),
                   ("GREEDY", "Greedy", "Culled regions are white (fastest; may lose detail)"),
                   ("CAREFUL", "Careful", "Culled regions get a small fixed sample set"),
                   ("AUTO", "Auto", "Careful where it pays for itself (large images)"))),
    Param("culling_samples", "int", 4, "Careful Samples",
          "Samples for culled pixels in careful mode (the 2.0 code uses 4, the talk says 8)",
          group="quality", choices=(4, 8), min=4, max=8),
    Param("blur", "enum", "ENHANCED", "Blur",
          "Low-pass filter matched to the 3x3 interleave; both skip taps across depth edges",
          group="quality",
          items=_e(("OFF", "Off", "Raw interleaved AO (3x3 pattern visible)"),
                   ("BASIC", "Basic", "Depth-aware 3x3 box"),
                   ("ENHANCED", "Enhanced", "Depth-aware separable Gaussian"))),
    Param("blur_size", "int", 5, "Blur Size",
          "Enhanced blur: taps per axis (odd)", group="quality", min=3, max=17, odd=True),
    Param("blur_sharpness", "float", 1.3, "Blur Sharpness",
          "Enhanced blur: higher is sharper (sigma = size / (2 * sharpness)); 2.0's default 1.3",
          group="quality", min=0.1, max=10.0),
    Param("max_radius_fraction", "float", 0.5, "Max Screen Radius",
          "Cap on the projected sphere radius as a fraction of image height (2.0 uses 0.5): "
          "bounds the cost and the footprint of very near surfaces",
          group="quality", unit="fraction", min=0.01, max=1.0),
    Param("min_radius_px", "float", 1.0, "Min Screen Radius",
          "Sub-pixel cutoff: a sphere projecting smaller than this gets no AO",
          group="quality", unit="px", min=0.0, max=16.0),
    Param("offscreen", "enum", "OPEN", "Off-screen Samples",
          "What a sample that lands outside the image sees",
          group="quality",
          items=_e(("OPEN", "Open", "Unoccluded, as 1.9: no dark screen borders"),
                   ("CLAMP", "Clamp", "Read the nearest edge pixel (extends border geometry)"))),
    Param("backend", "enum", "AUTO", "Backend",
          "Where VAO++ runs: the GPU where a GPU context exists, else numpy",
          group="quality",
          items=_e(("AUTO", "Auto", "GPU where available, numpy otherwise"),
                   ("NUMPY", "CPU (numpy)", "Always the numpy path"),
                   ("GPU", "GPU", "Always the GPU path (error if unavailable)"))),
)

PARAMS: dict[str, Param] = {p.name: p for p in SCHEMA}

PRESETS: dict[str, dict[str, Any]] = {
    # Quality presets are data: the sample set size, as the Unity asset's quality levels.
    "VERY_LOW": {"quality": 2},
    "LOW": {"quality": 4},
    "MEDIUM": {"quality": 8},
    "HIGH": {"quality": 16},
    "VERY_HIGH": {"quality": 32},
    "ULTRA": {"quality": 64},
}
PRESET_LABELS = {"VERY_LOW": "Very Low", "LOW": "Low", "MEDIUM": "Medium", "HIGH": "High",
                 "VERY_HIGH": "Very High", "ULTRA": "Ultra"}


class SettingsError(ValueError):
    """A setting is out of range or of the wrong kind (message names the parameter)."""


def _check(p: Param, v: Any) -> Any:
    if p.kind == "bool":
        if not isinstance(v, (bool, int)) or v not in (0, 1, True, False):
            raise SettingsError(f"{p.name}: expected a boolean, got {v!r}")
        return bool(v)
    if p.kind == "enum":
        ids = [i[0] for i in p.items]
        s = str(v).upper()
        if s not in ids:
            raise SettingsError(f"{p.name}: expected one of {', '.join(ids)}, got {v!r}")
        return s
    if p.kind == "color":
        try:
            c = tuple(float(x) for x in v)
        except TypeError as exc:
            raise SettingsError(f"{p.name}: expected 3 numbers, got {v!r}") from exc
        if len(c) != 3 or not all(math.isfinite(x) and p.min <= x <= p.max for x in c):
            raise SettingsError(f"{p.name}: expected 3 numbers in [{p.min}, {p.max}], got {v!r}")
        return c
    try:
        x = float(v)
    except (TypeError, ValueError) as exc:
        raise SettingsError(f"{p.name}: expected a number, got {v!r}") from exc
    if not math.isfinite(x):
        raise SettingsError(f"{p.name}: must be finite, got {v!r}")
    if p.kind == "int":
        if x != int(x):
            raise SettingsError(f"{p.name}: expected an integer, got {v!r}")
        x = int(x)
        if p.choices and x not in p.choices:
            raise SettingsError(f"{p.name}: expected one of {list(p.choices)}, got {x}")
        if p.odd and x % 2 == 0:
            raise SettingsError(f"{p.name}: must be odd, got {x}")
    if (p.min is not None and x < p.min) or (p.max is not None and x > p.max):
        raise SettingsError(f"{p.name}: {x:g} is outside [{p.min:g}, {p.max:g}] {p.unit}".rstrip())
    return x


def _settings_fields():
    return [(p.name, Any, field(default=p.default)) for p in SCHEMA]


_SettingsBase = dataclasses.make_dataclass("_SettingsBase", _settings_fields(), frozen=True)


class Settings(_SettingsBase):
    """Validated, immutable VAO++ settings. Build with ``Settings(**overrides)`` or
    ``Settings.from_preset("HIGH", radius=2.0)``; unknown names and bad values raise
    ``SettingsError``."""

    def __init__(self, **kwargs: Any) -> None:
        unknown = set(kwargs) - PARAMS.keys()
        if unknown:
            raise SettingsError(f"unknown setting(s): {', '.join(sorted(unknown))}")
        values = {p.name: _check(p, kwargs.get(p.name, p.default)) for p in SCHEMA}
        super().__init__(**values)

    @classmethod
    def from_preset(cls, preset: str, **overrides: Any) -> Settings:
        key = str(preset).upper().replace(" ", "_")
        if key not in PRESETS:
            raise SettingsError(f"preset: expected one of {', '.join(PRESETS)}, got {preset!r}")
        return cls(**{**PRESETS[key], **overrides})

    def replace(self, **changes: Any) -> Settings:
        return Settings(**{**self.as_dict(), **changes})

    def as_dict(self) -> dict[str, Any]:
        return {p.name: getattr(self, p.name) for p in SCHEMA}
