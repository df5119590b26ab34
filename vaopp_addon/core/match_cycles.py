"""Match Cycles: map a Cycles AO distance to VAO++ settings (radius, thickness, power, presence).

Cycles' AO pass is the fraction of cosine-weighted hemisphere rays that hit nothing within
``distance``; VAO++ measures the free volume of a tangent sphere of diameter ``radius``. The sphere
reaches ``radius`` above the point, so radius = distance is the geometric starting point; the
constants below were fitted by ``tools/fit_match_cycles.py --near`` (exhaustive grid, default
quality, numpy) on the 8 demo scenes at 96 x 54 (9 views: the stereo scene has two eyes;
ground truth 1024 samples) and 7 of them at 480 x 270 (ground truth 256 samples), against Cycles'
AO pass, minimising the worst ratio of VAO++'s RMSE to EEVEE's (16 samples, same distance), then
the mean RMSE.

Fit (Blender 5.3.1, 2-core CPU; RMSE on valid pixels):

    view                   previous  fitted   EEVEE   fitted/EEVEE  held out/EEVEE
    96x54:depth_range      0.0392    0.0371   0.0463  0.80        0.87
    96x54:emitters         0.0399    0.0437   0.0490  0.89        0.89
    96x54:interior         0.0770    0.0761   0.1087  0.70        0.70
    96x54:ortho            0.0396    0.0385   0.0610  0.63        0.62
    96x54:sphere_plane     0.0411    0.0489   0.0500  0.98        0.98
    96x54:stereo/left      0.0347    0.0384   0.0449  0.86        0.86
    96x54:stereo/right     0.0342    0.0369   0.0451  0.82        0.82
    96x54:tabletop         0.0516    0.0516   0.0682  0.76        0.76
    96x54:thin             0.0421    0.0416   0.0640  0.65        0.67
    480x270:interior       0.1033    0.1015   0.1050  0.97        0.97
    480x270:sphere_plane   0.0566    0.0654   0.1086  0.60        0.60
    480x270:thin           0.0622    0.0580   0.0556  1.04        1.08
    480x270:depth_range    0.0637    0.0609   0.0620  0.98        1.06
    480x270:emitters       0.0563    0.0604   0.0722  0.84        0.84
    480x270:ortho          0.0442    0.0449   0.0435  1.03        1.05
    480x270:tabletop       0.0712    0.0721   0.0726  0.99        0.99

"previous" is the earlier fit on 96 x 54 alone (radius 1.1 d, thickness 0.05, power 0.9,
presence 0.6), which lost to EEVEE at 480 x 270 on thin (1.12), depth_range (1.03) and ortho
(1.02); "held out" refits without the scene (both sizes, both eyes) and scores it. The goal
"no worse than EEVEE on every scene" is met at 96 x 54 but NOT at 480 x 270 for thin (1.04: VAO++
leaves faint halos behind the fence slats) and ortho (1.03). A small thickness (strong depth-range
check) matters most: Cycles sees no occluder behind a thin object, so VAO++ must not count one.
The fit is in-sample for these scenes; re-run the fitting script after changing the kernel.
"""

from __future__ import annotations

import math

from .settings import Settings, SettingsError

# Fitted constants (see the module docstring).
RADIUS_PER_DISTANCE = 1.1
THICKNESS = 0.02
POWER = 1.2
PRESENCE = 0.5

FIT = {
    "status": "fitted by tools/fit_match_cycles.py --near on the demo scenes, 96x54 and 480x270",
    "objective": "min over the grid of max(VAO++ RMSE / EEVEE RMSE), then mean RMSE",
    "worst_ratio_vs_eevee": 1.043,
    "worst_ratio_vs_eevee_held_out": 1.077,
    "mean_rmse": 0.0548,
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
