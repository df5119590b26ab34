"""Fit the match-cycles constants (vaopp_addon/core/match_cycles.py) against Cycles' AO pass.

Reads the inputs that ``tools/compare_cycles.py`` saves (``<out>/inputs/*.npz``: Depth, Normal,
the Cycles ground truth, the valid mask and EEVEE's AO pass per scene and eye), so fitting never
re-renders. The mapping is radius = k * distance with fixed thickness, power and presence; it is
fitted at the default quality (Settings(), numpy) by coordinate descent over 1-D grids.

Objective (the issue's goal): the worst ratio VAO++ RMSE / EEVEE RMSE over the scenes, and the
mean RMSE to break ties (scenes without an EEVEE reference count by RMSE only).

    .venv/bin/python tools/fit_match_cycles.py out/compare [--json fit.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from vaopp_addon.core import Camera, Settings, compute_vao  # noqa: E402
from vaopp_addon.core import match_cycles as mc  # noqa: E402
from vaopp_addon.core.metrics import rmse  # noqa: E402

GRIDS = {
    "k": [0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.25, 1.4, 1.6, 1.8, 2.0],
    "thickness": [0.05, 0.1, 0.15, 0.25, 0.35, 0.5, 0.75, 1.0],
    "power": [0.6, 0.8, 1.0, 1.2, 1.4, 1.7, 2.0],
    "presence": [0.0, 0.1, 0.25, 0.4, 0.6, 0.8],
}


def load(folder: Path) -> list[dict]:
    files = sorted((folder / "inputs").glob("*.npz"))
    if not files:
        raise SystemExit(f"fit_match_cycles: error: no {folder}/inputs/*.npz "
                         "(run tools/compare_cycles.py first)")
    cases = []
    for f in files:
        z = np.load(f)
        ev = z["eevee"]
        gt, mask = z["gt"], z["mask"]
        cases.append({"key": str(z["key"]), "depth": z["depth"], "normal": z["normal"],
                      "gt": gt, "mask": mask, "distance": float(z["distance"]),
                      "camera": Camera.from_dict(json.loads(str(z["camera"]))),
                      "eevee_rmse": rmse(ev, gt, mask) if ev.shape == gt.shape else None})
    return cases


def settings_for(p: dict, distance: float, base: Settings) -> Settings:
    return base.replace(radius=p["k"] * distance, thickness=p["thickness"], power=p["power"],
                        presence=p["presence"])


def evaluate(p: dict, cases: list[dict], base: Settings) -> tuple[float, float, list[float]]:
    errs = []
    for c in cases:
        res = compute_vao(c["depth"], c["camera"], settings_for(p, c["distance"], base),
                          normal=c["normal"])
        errs.append(rmse(res.ao, c["gt"], c["mask"]))
    ratios = [e / c["eevee_rmse"] for e, c in zip(errs, cases, strict=True) if c["eevee_rmse"]]
    worst = max(ratios) if ratios else float("nan")
    return worst, float(np.mean(errs)), errs


def _objective(worst: float, mean: float) -> tuple[float, float]:
    return (worst if math.isfinite(worst) else mean, mean)


def fit(cases: list[dict], rounds: int = 2, base: Settings | None = None) -> dict:
    base = base or Settings()
    p = {"k": mc.RADIUS_PER_DISTANCE, "thickness": mc.THICKNESS, "power": mc.POWER,
         "presence": mc.PRESENCE}
    start = evaluate(p, cases, base)
    best = _objective(*start[:2])
    for _ in range(rounds):
        for name, grid in GRIDS.items():
            for v in grid:
                q = {**p, name: v}
                w, m, _ = evaluate(q, cases, base)
                if _objective(w, m) < best:
                    best, p = _objective(w, m), q
            print(f"  {name} -> {p[name]}  (worst ratio {best[0]:.3f}, mean RMSE {best[1]:.4f})",
                  flush=True)
    worst, mean, errs = evaluate(p, cases, base)
    return {"params": p, "start": {"worst_ratio_vs_eevee": start[0], "mean_rmse": start[1],
                                   "rmse": dict(zip([c["key"] for c in cases], start[2],
                                                    strict=True))},
            "worst_ratio_vs_eevee": worst, "mean_rmse": mean,
            "rmse": {c["key"]: e for c, e in zip(cases, errs, strict=True)},
            "eevee_rmse": {c["key"]: c["eevee_rmse"] for c in cases}}


def cross_validate(cases: list[dict], rounds: int) -> dict:
    """Leave one scene (both eyes of a stereo scene) out: how well does the fit generalise?"""
    out = {}
    scenes = list(dict.fromkeys(c["key"].split("/")[0] for c in cases))
    for s in scenes:
        train = [c for c in cases if c["key"].split("/")[0] != s]
        test = [c for c in cases if c["key"].split("/")[0] == s]
        print(f"held out {s}:", flush=True)
        p = fit(train, rounds)["params"]
        _, _, errs = evaluate(p, test, Settings())
        for c, e in zip(test, errs, strict=True):
            out[c["key"]] = {"params": p, "rmse": e, "eevee_rmse": c["eevee_rmse"]}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", help="a tools/compare_cycles.py output folder")
    ap.add_argument("--json", default="", help="write the fit here")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--cv", action="store_true",
                    help="also leave one scene out: fit on the others, score the held-out one")
    args = ap.parse_args(argv)
    cases = load(Path(args.folder))
    print(f"fitting on {len(cases)} views: {', '.join(c['key'] for c in cases)}", flush=True)
    result = fit(cases, args.rounds)
    if args.cv:
        result["cross_validation"] = cross_validate(cases, args.rounds)
    print(json.dumps(result, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
