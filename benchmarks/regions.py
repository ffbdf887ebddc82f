"""Region models on real data: does splitting the face help?  (issue 14 item 5; the paper's discussion)

    python benchmarks/regions.py                             # S07-001 and S88-001, l = 10, 20, 40, 5 draws
    python benchmarks/regions.py --draws 2 --labels 10 --takes S07-001 --methods whole,upper_lower
    python benchmarks/regions.py --merge a.json b.json --out all.json   # runs of other takes (same seed) together

The accuracy protocol (benchmarks/accuracy.py, benchmarks/facedata_protocol.py): l labelled frames of alex_rom_3
(nested draws), 100 unlabelled source frames of the test take (never scored), 100 unlabelled target poses of
alex_rom_4, the same draws for every method.  Methods (each one ``Retargeter()``, the default family, per model):
  whole              Retargeter(): one model for the whole face (the reference)
  upper_lower        RegionRetargeter(): markers split at mid height (15% overlap), parameters by correlation
  upper_lower_names  the same marker split, parameters by name: brow* and eye* upper, the rest lower
  auto               RegionRetargeter(markers="motion"): two marker regions from the markers' motion
Scores: RMS over all scored frames × all 52 channels and without the eye channels and tongueOut; and under the
region-burst occlusion (facedata_protocol.occlusion: the quarter of markers that move most hidden in bursts over
~30% of the frames), RMS on the hidden frames.  Each region method is compared with ``whole`` draw by draw (ratio of
means, wins, paired t-test).  Writes benchmarks/results/regions.json and .md; skips cleanly (exit 0) without the
data folder.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import accuracy  # noqa: E402
import facedata_protocol as fp  # noqa: E402

log = logging.getLogger("usdretarget.benchmarks.regions")

METHODS = ("whole", "upper_lower", "upper_lower_names", "auto")
REFERENCE = "whole"
METRICS = ("rms", "rms_noeye", "occluded", "occluded_noeye")


def upper_lower_by_name(names) -> list[list[str]]:
    """[upper, lower] parameter names: brow* and eye* upper, every other parameter lower."""
    upper = [n for n in names if n.startswith(("brow", "eye"))]
    return [upper, [n for n in names if n not in upper]]


def make_method(name: str, seed: int, target_names):
    """A fresh estimator for a method name (module doc)."""
    from usdretarget.model import RegionRetargeter, Retargeter

    if name == "whole":
        return Retargeter(random_state=seed)
    if name == "upper_lower":
        return RegionRetargeter(random_state=seed)
    if name == "upper_lower_names":
        return RegionRetargeter(params=upper_lower_by_name(target_names), random_state=seed)
    if name == "auto":
        return RegionRetargeter(markers="motion", random_state=seed)
    raise ValueError(f"--methods: unknown method {name!r} (known: {', '.join(METHODS)})")


def describe_regions(est, target_names) -> list[dict] | None:
    """Markers and parameters of each fitted region (None for the whole-face model)."""
    regions = getattr(est, "regions_", None)
    if regions is None:
        return None
    return [{"n_markers": int(len(r["markers"])), "params": [str(target_names[j]) for j in r["params"]]}
            for r in regions]


def run_take(args, root, label_take, pose_take, take: str, results: dict):
    T = fp.load_take(root, take)
    n = T.curves.shape[0] if args.max_frames is None else min(args.max_frames, T.curves.shape[0])
    X, times, Y_true = T.markers[:n], T.times_s[:n], T.curves[:n]
    names = T.target_names
    noeye = fp.scored_channels(names, True)
    occl_obs, occl_frames, _ = fp.occlusion(X, seed=args.seed + 1)
    X_occl = np.where(occl_obs, X, np.nan)
    draws = fp.make_draws(args.draws, label_take.curves.shape[0], n, pose_take.curves.shape[0],
                          max_labels=max(args.labels), n_unlabeled=args.n_unlabeled, seed=args.seed)
    res = results["raw"].setdefault(take, {})
    for l in args.labels:
        cells = {m: {k: [] for k in METRICS} for m in args.methods}
        for k, d in enumerate(draws):
            li = d.labels[:l]
            scored = np.ones(n, dtype=bool)
            scored[d.unlabeled_source] = False
            hidden = occl_frames & scored
            for m in args.methods:
                t0 = time.perf_counter()
                est = make_method(m, args.seed + k, names)
                est.fit(label_take.markers[li], label_take.curves[li], X[d.unlabeled_source],
                        pose_take.curves[d.unlabeled_target], target_names=names)
                t1 = time.perf_counter()
                P = est.predict(X, times=times)
                Po = est.predict(X_occl, occl_obs, times=times)
                results["timing_s"].setdefault(m, []).append([t1 - t0, time.perf_counter() - t1])
                c = cells[m]
                c["rms"].append(fp.rms(P[scored], Y_true[scored]))
                c["rms_noeye"].append(fp.rms(P[scored], Y_true[scored], noeye))
                c["occluded"].append(fp.rms(Po[hidden], Y_true[hidden]))
                c["occluded_noeye"].append(fp.rms(Po[hidden], Y_true[hidden], noeye))
                if k == 0:
                    regions = describe_regions(est, names)
                    if regions is not None:
                        results["regions"].setdefault(take, {}).setdefault(m, {})[str(l)] = regions
            log.info("%s l=%d draw %d: %s", take, l, k,
                     "  ".join(f"{m} {cells[m]['rms'][-1]:.4f}/{cells[m]['occluded'][-1]:.4f}" for m in args.methods))
        res[str(l)] = cells
        accuracy.write_json(output(results), Path(args.out))


def summarise(raw: dict) -> dict:
    """Per take, l, method and metric: mean ± SE, and for the region methods the paired comparison with whole."""
    summ = {}
    for take, by_l in raw.items():
        for l, cells in by_l.items():
            for m, metrics in cells.items():
                row = {}
                for metric, v in metrics.items():
                    row[metric] = accuracy.mean_se(v)
                    if m != REFERENCE and REFERENCE in cells:
                        row[metric]["vs_whole"] = accuracy.paired(v, cells[REFERENCE][metric])
                summ.setdefault(take, {}).setdefault(l, {})[m] = row
    return summ


def output(results: dict) -> dict:
    timing = {m: {"fit_s": float(np.mean([t[0] for t in v])), "predict_s": float(np.mean([t[1] for t in v]))}
              for m, v in results["timing_s"].items()}
    return {"protocol": results["protocol"], "raw": results["raw"], "regions": results["regions"],
            "summary": summarise(results["raw"]), "timing": timing}


def merge(paths) -> dict:
    """Runs of different takes (or methods) with the same seed and draws, merged into one output."""
    raw, regions, timing, protocols = {}, {}, {}, []
    for p in paths:
        d = json.loads(Path(p).read_text())
        protocols.append(d.get("protocol"))
        for take, by_l in d.get("raw", {}).items():
            for l, cells in by_l.items():
                raw.setdefault(take, {}).setdefault(l, {}).update(cells)
        for take, by_m in d.get("regions", {}).items():
            for m, by_l in by_m.items():
                regions.setdefault(take, {}).setdefault(m, {}).update(by_l)
        timing.update(d.get("timing", {}))
    return {"protocol": protocols, "raw": raw, "regions": regions, "summary": summarise(raw), "timing": timing}


def markdown(summ: dict) -> str:
    """One table per take: rows l × method, columns the four metrics (mean ± SE; region methods add ×ratio to
    whole, wins/n and p)."""
    out = []
    for take, by_l in summ.items():
        out.append(f"\n**regions · {take}** (RMS, weights; ×ratio to whole, wins/n draws, paired p)\n")
        out.append("| l | method | all channels | no eyes / tongueOut | occluded frames | occluded, no eyes |")
        out.append("|---|---|---|---|---|---|")
        for l in sorted(by_l, key=int):
            for m in sorted(by_l[l], key=lambda x: METHODS.index(x) if x in METHODS else len(METHODS)):
                row = by_l[l][m]
                cells = []
                for metric in METRICS:
                    c = row[metric]
                    txt = f"{c['mean']:.4f} ± {c['se']:.4f}"
                    vw = c.get("vs_whole")
                    if vw:
                        txt += f" (×{vw['ratio']:.3f} {vw['wins']}/{vw['n']}, p={vw.get('p', float('nan')):.1g})"
                    cells.append(txt)
                out.append(f"| {l} | {m} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--takes", default=",".join(fp.REPORT_TAKES))
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--labels", default="10,20,40")
    ap.add_argument("--draws", type=int, default=5)
    ap.add_argument("--n-unlabeled", type=int, default=100)
    ap.add_argument("--max-frames", type=int, default=None, help="score only the first N frames of each take")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(fp.RESULTS_DIR / "regions.json"))
    ap.add_argument("--merge", nargs="+", metavar="JSON", help="merge earlier runs' JSON into --out; runs nothing")
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    args.labels = [int(x) for x in args.labels.split(",") if x]
    args.methods = [m for m in args.methods.split(",") if m]
    for m in args.methods:
        if m not in METHODS:
            ap.error(f"--methods: unknown method {m!r} (known: {', '.join(METHODS)})")
    if args.draws < 1 or not args.labels or min(args.labels) < 2:
        ap.error("--draws must be >= 1 and --labels a list of l >= 2")
    if args.merge:
        out = merge(args.merge)
        accuracy.write_json(out, Path(args.out))
        md = markdown(out["summary"])
        Path(args.out).with_suffix(".md").write_text(md)
        print(md)
        return 0
    root = fp.facedata_root()
    if root is None:
        print("../shared/facedata not found (set USDRETARGET_FACEDATA): regions benchmark skipped")
        return 0
    label_take, pose_take = fp.load_take(root, fp.LABEL_TAKE), fp.load_take(root, fp.UNLABELED_TARGET_TAKE)
    results = {"protocol": {"label_take": fp.LABEL_TAKE, "unlabeled_target_take": fp.UNLABELED_TARGET_TAKE,
                            "takes": args.takes, "labels": args.labels, "draws": args.draws, "seed": args.seed,
                            "n_unlabeled": args.n_unlabeled, "max_frames": args.max_frames, "methods": args.methods,
                            "occlusion": "facedata_protocol.occlusion(X, seed=seed + 1), RMS on the hidden frames"},
               "raw": {}, "regions": {}, "timing_s": {}}
    t0 = time.perf_counter()
    for take in [t for t in args.takes.split(",") if t]:
        run_take(args, root, label_take, pose_take, take, results)
    out = output(results)
    accuracy.write_json(out, Path(args.out))
    md = markdown(out["summary"])
    Path(args.out).with_suffix(".md").write_text(md)
    print(md)
    print("seconds per fit / predict:", {m: (round(v["fit_s"], 2), round(v["predict_s"], 2))
                                         for m, v in out["timing"].items()})
    print(f"total {time.perf_counter() - t0:.0f} s; JSON: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
