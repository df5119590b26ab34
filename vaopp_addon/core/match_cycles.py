"""Match Cycles: map a Cycles AO distance to VAO++ settings (radius, thickness, power, presence).

Cycles' AO pass is the fraction of the hemisphere (cosine-weighted) that sees no geometry within
``distance``; VAO++ measures the free volume of a tangent sphere of diameter ``radius``. The
tangent sphere reaches ``radius`` above the point, so radius = distance is the geometric starting
point; the constants below are fitted on the demo scenes against Cycles' ground truth by
``tools/fit_match_cycles.py`` (see FIT below for the data and numbers).
"""

from __future__ import annotations

import math

from .settings import Settings, SettingsError

# Fitted constants (see FIT). Initial geometric guess until the fit is run: radius = distance.
RADIUS_PER_DISTANCE = 1.0
THICKNESS = 0.25
POWER = 1.0
PRESENCE = 0.1

FIT = {
    "status": "initial geometric guess (radius = distance); not yet fitted",
}


def match_cycles(distance: float, base: Settings | None = None) -> Settings:
    """VAO++ settings that approximate Cycles' AO pass at AO distance ``distance``.

    Only radius, thickness, power and presence change; everything else (quality, adaptive,
    culling, blur, luminance, ...) comes from ``base`` (default ``Settings()``).
    """
    try:
        d = float(distance)
    except (TypeError, ValueError) as exc:
        raise SettingsError(f"match-cycles distance must be a number, got {distance!r}") from exc
    if not (math.isfinite(d) and d > 0):
        raise SettingsError(f"match-cycles distance must be positive and finite, got {distance!r}")
    base = Settings() if base is None else base
    return base.replace(radius=RADIUS_PER_DISTANCE * d, thickness=THICKNESS, power=POWER,
                        presence=PRESENCE)
