"""Fit the match-cycles constants (vaopp_addon/core/match_cycles.py) against Cycles' AO pass.

Reads the inputs that ``tools/compare_cycles.py`` saves (``<out>/inputs/*.npz``: Depth, Normal,
the Cycles ground truth, the valid mask and EEVEE's AO pass per scene and eye), so fitting never
re-renders. The mapping is radius = k * distance with fixed thickness, power and presence; it is
fitted at the default quality (Settings(), numpy) by an exhaustive search over the grids below.

Objective (the issue's goal): the worst ratio VAO++ RMSE / EEVEE RMSE over the scenes, and the
mean RMSE to break ties (scenes without an EEVEE reference count by RMSE only).

    .venv/bin/python tools/fit_match_cycles.py out/compare_test [out/compare_full] [--near] [--cv]

The committed constants came from ``--near`` on a test-size and a full-size comparison folder.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from vaopp_addon.core import Camera, Settings, compute_vao  # noqa: E402
from vaopp_addon.core import kernel as K  # noqa: E402
from vaopp_addon.core import match_cycles as mc  # noqa: E402
from vaopp_addon.core.metrics import rmse  # noqa: E402

GRIDS = {
    "k": [0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4, 1.6, 1.8, 2.0],
    "thickness": [0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.25, 0.5, 1.0],
    "power": [round(0.8 + 0.1 * i, 2) for i in range(19)],  # 0.8 ... 2.6
    "presence": [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0],
}

# --near: a finer grid around the committed constants, for refits on larger images.
GRIDS_NEAR = {
    "k": [0.9, 1.0, 1.1, 1.2, 1.3, 1.4],
    "thickness": [0.005, 0.01, 0.02, 0.03, 0.05, 0.1],
    "power": [0.8, 0.9, 1.0, 1.1, 1.2, 1.4],
    "presence": [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9],
}


def load(folders: list[Path]) -> list[dict]:
    files = [f for folder in folders for f in sorted((folder / "inputs").glob("*.npz"))]
    for folder in folders:
        if not list((folder / "inputs").glob("*.npz")):
            raise SystemExit(f"fit_match_cycles: error: no {folder}/inputs/*.npz "
                             "(run tools/compare_cycles.py first)")
    cases = []
    for f in files:
        z = np.load(f)
        ev = z["eevee"]
        gt, mask = z["gt"], z["mask"]
        size = f"{gt.shape[1]}x{gt.shape[0]}"
        cases.append({"key": f"{size}:{z['key']}", "depth": z["depth"], "normal": z["normal"],
                      "gt": gt, "mask": mask, "gt_v": gt[mask], "distance": float(z["distance"]),
                      "camera": Camera.from_dict(json.loads(str(z["camera"]))),
                      "eevee_rmse": rmse(ev, gt, mask) if ev.shape == gt.shape else None})
    return cases


def settings_for(p: dict, distance: float, base: Settings) -> Settings:
    return base.replace(radius=p["k"] * distance, thickness=p["thickness"], power=p["power"],
                        presence=p["presence"])


def raw_table(cases: list[dict], base: Settings) -> dict:
    """AO before presence and power for every (k, thickness) and case.

    Presence and power are the pipeline's last step (kernel.final_mapping on the blurred AO), so
    the grid over them reuses one compute_vao per (k, thickness); ``check`` confirms this."""
    table = {}
    n = len(GRIDS["k"]) * len(GRIDS["thickness"])
    for i, (k, t) in enumerate(itertools.product(GRIDS["k"], GRIDS["thickness"])):
        p = {"k": k, "thickness": t, "power": 1.0, "presence": 0.0}
        # Only the scored pixels: the grid search maps and scores these vectors.
        table[k, t] = [compute_vao(c["depth"], c["camera"], settings_for(p, c["distance"], base),
                                   normal=c["normal"]).ao[c["mask"]] for c in cases]
        if i % 16 == 15:
            print(f"  raw AO {i + 1}/{n}", flush=True)
    return table


def _ratios(errs, cases):
    return [e / c["eevee_rmse"] for e, c in zip(errs, cases, strict=True) if c["eevee_rmse"]]


def search(table: dict, cases: list[dict], idx: list[int]) -> tuple[dict, float, float]:
    """Exhaustive grid over all four constants, scored on cases ``idx``: minimise the worst
    ratio to EEVEE's RMSE, then the mean RMSE."""
    best = None
    sub = [cases[i] for i in idx]
    for (k, t), aos in table.items():
        for pw, pr in itertools.product(GRIDS["power"], GRIDS["presence"]):
            errs = [rmse(K.final_mapping(aos[i], pr, pw, 1.0)[None], cases[i]["gt_v"][None])
                    for i in idx]
            ratios = _ratios(errs, sub)
            mean = float(np.mean(errs))
            key = (max(ratios) if ratios else mean, mean)
            if best is None or key < best[0]:
                best = (key, {"k": k, "thickness": t, "power": pw, "presence": pr})
    return best[1], best[0][0], best[0][1]


def evaluate(p: dict, cases: list[dict], base: Settings) -> list[float]:
    """RMSE per case from a fresh compute_vao (no reuse): the numbers that get reported."""
    return [rmse(compute_vao(c["depth"], c["camera"], settings_for(p, c["distance"], base),
                             normal=c["normal"]).ao, c["gt"], c["mask"]) for c in cases]


def fit(cases: list[dict], cv: bool = False, base: Settings | None = None) -> dict:
    base = base or Settings()
    start = {"k": mc.RADIUS_PER_DISTANCE, "thickness": mc.THICKNESS, "power": mc.POWER,
             "presence": mc.PRESENCE}
    start_errs = evaluate(start, cases, base)
    table = raw_table(cases, base)
    p, worst, mean = search(table, cases, list(range(len(cases))))
    errs = evaluate(p, cases, base)
    if abs(float(np.mean(errs)) - mean) > 1e-5:
        raise SystemExit("fit_match_cycles: error: presence/power are no longer the pipeline's "
                         "last step (reused AO disagrees with compute_vao); update raw_table")
    keys = [c["key"] for c in cases]
    out = {"params": p, "worst_ratio_vs_eevee": max(_ratios(errs, cases), default=None),
           "mean_rmse": float(np.mean(errs)), "rmse": dict(zip(keys, errs, strict=True)),
           "eevee_rmse": {c["key"]: c["eevee_rmse"] for c in cases},
           "start": {"params": start, "rmse": dict(zip(keys, start_errs, strict=True))},
           "grids": GRIDS}
    if cv:  # leave one scene (both eyes of a stereo scene) out
        def scene_of(key: str) -> str:  # "480x270:stereo/left" -> "stereo" (all sizes, eyes)
            return key.split(":")[-1].split("/")[0]

        scenes = list(dict.fromkeys(scene_of(k) for k in keys))
        out["cross_validation"] = {}
        for s in scenes:
            train = [i for i, k in enumerate(keys) if scene_of(k) != s]
            test = [i for i, k in enumerate(keys) if scene_of(k) == s]
            q, _, _ = search(table, cases, train)
            for i, e in zip(test, evaluate(q, [cases[i] for i in test], base), strict=True):
                out["cross_validation"][keys[i]] = {"params": q, "rmse": e,
                                                    "eevee_rmse": cases[i]["eevee_rmse"]}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", help="tools/compare_cycles.py output folders")
    ap.add_argument("--json", default="", help="write the fit here")
    ap.add_argument("--near", action="store_true",
                    help="search the finer grid around the committed constants")
    ap.add_argument("--cv", action="store_true",
                    help="also leave one scene out: fit on the others, score the held-out one")
    args = ap.parse_args(argv)
    cases = load([Path(f) for f in args.folders])
    print(f"fitting on {len(cases)} views: {', '.join(c['key'] for c in cases)}", flush=True)
    if args.near:
        GRIDS.clear()
        GRIDS.update(GRIDS_NEAR)
    result = fit(cases, cv=args.cv)
    print(json.dumps(result, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
