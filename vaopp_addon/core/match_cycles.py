"""Match Cycles: map a Cycles AO distance to VAO++ settings (radius, thickness, power, presence).

Cycles' AO pass is the fraction of cosine-weighted hemisphere rays that hit nothing within
``distance``; VAO++ measures the free volume of a tangent sphere of diameter ``radius``. The sphere
reaches ``radius`` above the point, so radius = distance is the geometric starting point; the
constants below were fitted by ``tools/fit_match_cycles.py`` (exhaustive grid, default quality,
numpy) on the 8 demo scenes (9 views: the stereo scene has two eyes) at 96 x 54, against Cycles'
AO pass at 1024 samples, minimising the worst ratio of VAO++'s RMSE to EEVEE's (16 samples, same
distance), then the mean RMSE.

Fit (Blender 5.3.1, 2-core CPU; RMSE on valid pixels):

    view          VAO++ start  VAO++ fitted  EEVEE   fitted/EEVEE  held out/EEVEE
    depth_range   0.0538       0.0392        0.0463  0.85          0.90
    emitters      0.0484       0.0399        0.0490  0.81          0.81
    interior      0.1046       0.0770        0.1087  0.71          0.71
    ortho         0.0319       0.0396        0.0610  0.65          0.65
    sphere_plane  0.0576       0.0411        0.0500  0.82          0.87
    stereo/left   0.0587       0.0347        0.0449  0.77          0.77
    stereo/right  0.0578       0.0342        0.0451  0.76          0.76
    tabletop      0.0663       0.0516        0.0682  0.76          0.76
    thin          0.0426       0.0421        0.0640  0.66          0.66

"start" is radius = distance with the schema's defaults (thickness 0.125, power 1, presence 0.1);
"held out" refits on the other scenes (leave one scene out) and scores the left-out one. Small
thickness (strong depth-range check) matters most: Cycles sees no occluder behind a thin object,
so VAO++ must not count one either; presence 0.6 with power 0.9 lifts the weak occlusion of open
corners toward Cycles' cosine-weighted falloff. The fit is in-sample for these scenes and one
resolution; re-run the fitting script after changing the kernel.
"""

from __future__ import annotations

import math

from .settings import Settings, SettingsError

# Fitted constants (see the module docstring).
RADIUS_PER_DISTANCE = 1.1
THICKNESS = 0.05
POWER = 0.9
PRESENCE = 0.6

FIT = {
    "status": "fitted by tools/fit_match_cycles.py on the demo scenes at 96 x 54",
    "objective": "min over the grid of max(VAO++ RMSE / EEVEE RMSE), then mean RMSE",
    "worst_ratio_vs_eevee": 0.847,
    "worst_ratio_vs_eevee_held_out": 0.898,
    "mean_rmse": 0.0444,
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
