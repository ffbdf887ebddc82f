"""Frames to label next on real data: RMS of ``Retargeter()`` with N suggested labels against N random labels.

    python benchmarks/suggest.py                                  # S07-001, S88-001; N = 5, 10, 20; 10 draws
    python benchmarks/suggest.py --draws 3 --takes S07-001 --methods random,variance,dopt

The accuracy protocol (benchmarks/facedata_protocol.py, as benchmarks/accuracy.py): the pool is the label take's
frames (alex_rom_3); per draw the same 100 unlabelled source frames of the test take and 100 unlabelled target
poses of alex_rom_4 as the accuracy benchmark's default run (``make_draws`` with max_labels 40), the random labels
its nested draw (the first N).  "Suggested" labels are ``usdretarget.suggest_frames(pool, N, X_unlabeled=...,
Y_unlabeled=..., random_state=draw seed)``: the same unlabelled data, only the labelled frames differ.  Methods are
``random`` or a ``suggest_frames`` option set, ``name(key=value, ...)`` with name ``variance`` (the default
criterion) or ``dopt``.  RMS over the scored frames (all but the unlabelled ones) × 52 channels, weight units.
Writes JSON and markdown under benchmarks/results/; skips cleanly (exit 0) without the data.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import facedata_protocol as fp  # noqa: E402
from accuracy import mean_se, paired, parse_method, split_methods, write_json  # noqa: E402

log = logging.getLogger("usdretarget.benchmarks.suggest")

DEFAULT_METHODS = ("random", "variance")
ACCURACY_MAX_LABELS = 40  # the accuracy benchmark's default labels 5,10,20,40: the same random stream per draw


def choose(method: str, kwargs: dict, n_max: int, draw: fp.Draw, pool: np.ndarray, X_u: np.ndarray,
           Y_u: np.ndarray, seed: int) -> np.ndarray:
    """The first ``n_max`` labelled rows of the pool a method picks (nested: the first N for N labels)."""
    if method == "random":
        return draw.labels[:n_max]
    from usdretarget import suggest_frames

    return suggest_frames(pool, n_max, X_unlabeled=X_u, Y_unlabeled=Y_u, random_state=seed, criterion=method,
                          **kwargs)


def run(root: Path, takes, methods, labels, n_draws: int, seed: int, max_frames: int | None = None) -> dict:
    from usdretarget import Retargeter

    label_take = fp.load_take(root, fp.LABEL_TAKE)
    pose_take = fp.load_take(root, fp.UNLABELED_TARGET_TAKE)
    pool, Y_pool = label_take.markers, label_take.curves
    parsed = [parse_method(m) for m in methods]
    out = {"protocol": {"pool": fp.LABEL_TAKE, "unlabeled_target_take": fp.UNLABELED_TARGET_TAKE, "labels": labels,
                        "draws": n_draws, "seed": seed, "n_unlabeled": 100, "model": "Retargeter()",
                        "max_frames": max_frames,
                        "metric": "RMS over scored frames x 52 channels, weight units"},
           "rms": {}, "choose_s": {}}
    for take in takes:
        T = fp.load_take(root, take)
        n = T.curves.shape[0] if max_frames is None else min(max_frames, T.curves.shape[0])
        X, times, Y_true = T.markers[:n], T.times_s[:n], T.curves[:n]
        draws = fp.make_draws(n_draws, pool.shape[0], n, pose_take.curves.shape[0],
                              max_labels=max(labels + [ACCURACY_MAX_LABELS]), n_unlabeled=100, seed=seed)
        res = out["rms"].setdefault(take, {})
        for k, d in enumerate(draws):
            X_u, Y_u = X[d.unlabeled_source], pose_take.curves[d.unlabeled_target]
            scored = np.ones(n, dtype=bool)
            scored[d.unlabeled_source] = False
            for label, name, kw in parsed:
                t0 = time.perf_counter()
                picked = choose(name, kw, max(labels), d, pool, X_u, Y_u, seed + k)
                out["choose_s"].setdefault(label, []).append(time.perf_counter() - t0)
                for l in labels:
                    li = picked[:l]
                    model = Retargeter(random_state=seed + k)
                    model.fit(pool[li], Y_pool[li], X_unlabeled=X_u, Y_unlabeled=Y_u)
                    P = model.predict(X, times=times)
                    res.setdefault(label, {}).setdefault(str(l), []).append(fp.rms(P[scored], Y_true[scored]))
                log.info("%s draw %d %s: %s", take, k, label,
                         {l: round(res[label][str(l)][-1], 4) for l in labels})
    out["summary"] = summarise(out["rms"])
    return out


def summarise(rms: dict) -> dict:
    """Per take, method and N: mean ± SE; each method against random at the same N and against random at 2N."""
    summ = {}
    for take, by_m in rms.items():
        rnd = by_m.get("random", {})
        for m, cells in by_m.items():
            for l, v in cells.items():
                row = mean_se(v)
                if m != "random":
                    if l in rnd and len(rnd[l]) == len(v):
                        row["vs_random"] = paired(v, rnd[l])
                    if str(2 * int(l)) in rnd and len(rnd[str(2 * int(l))]) == len(v):
                        row["vs_random_2n"] = paired(v, rnd[str(2 * int(l))])
                summ.setdefault(take, {}).setdefault(m, {})[l] = row
    return summ


def markdown(summ: dict) -> str:
    """One table per take: N rows, a column per method (mean ± SE; suggested cells add ×ratio to random at N)."""
    out = []
    for take, by_m in summ.items():
        methods = sorted(by_m, key=lambda m: (m != "random", m))
        ls = sorted({int(l) for c in by_m.values() for l in c})
        out.append(f"\n**{take}** (RMS, weights; mean ± SE over draws; ×ratio to random at the same N, wins/n)\n")
        out.append("| N | " + " | ".join(methods) + " |")
        out.append("|---" * (len(methods) + 1) + "|")
        for l in ls:
            cells = []
            for m in methods:
                c = by_m[m].get(str(l))
                if c is None:
                    cells.append("")
                    continue
                txt = f"{c['mean']:.4f} ± {c['se']:.4f}"
                vr = c.get("vs_random")
                if vr:
                    txt += f" (×{vr['ratio']:.2f}, {vr['wins']}/{vr['n']})"
                cells.append(txt)
            out.append(f"| {l} | " + " | ".join(cells) + " |")
        for m in methods:
            c10, r20 = by_m[m].get("10"), by_m.get("random", {}).get("20")
            if m != "random" and c10 and r20:
                verdict = "met" if c10["mean"] <= r20["mean"] else "missed"
                out.append(f"\n{m}: suggested 10 {c10['mean']:.4f} vs random 20 {r20['mean']:.4f} — target {verdict}")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--takes", default=",".join(fp.REPORT_TAKES))
    ap.add_argument("--methods", default=",".join(DEFAULT_METHODS),
                    help="comma list: random, variance, dopt, with name(key=value,...) suggest_frames options")
    ap.add_argument("--labels", default="5,10,20", help="comma list of N")
    ap.add_argument("--draws", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-frames", type=int, default=None, help="score only the first N frames of each take")
    ap.add_argument("--out", default=str(fp.RESULTS_DIR / "suggest.json"))
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore", module="sklearn")
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    labels = [int(x) for x in args.labels.split(",") if x]
    if not labels or min(labels) < 3:
        ap.error("--labels: every N must be >= 3 (the model's leave-one-out needs 3 labels)")
    methods = split_methods(args.methods)
    for m in methods:
        name = parse_method(m)[1]
        if name not in ("random", "variance", "dopt"):
            ap.error(f"--methods: unknown {name!r} (known: random, variance, dopt)")
    root = fp.facedata_root()
    if root is None:
        print("../shared/facedata not found (set USDRETARGET_FACEDATA): suggest benchmark skipped")
        return 0
    t0 = time.perf_counter()
    out = run(root, [t for t in args.takes.split(",") if t], methods, labels, args.draws, args.seed, args.max_frames)
    out["choose_s"] = {m: float(np.mean(v)) for m, v in out["choose_s"].items()}
    path = Path(args.out)
    write_json(out, path)
    md = markdown(out["summary"])
    path.with_suffix(".md").write_text(md)
    print(md)
    print(f"seconds to choose {max(labels)} frames:", {m: round(v, 3) for m, v in out["choose_s"].items()})
    print(f"total {time.perf_counter() - t0:.0f} s; JSON: {path}; markdown: {path.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
