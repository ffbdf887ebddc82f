"""Posing-completion benchmark on ``../shared/facedata`` (issue 14 item 1).

The model is trained as the accuracy protocol trains ``Retargeter()`` (benchmarks/facedata_protocol.py, draw 0):
``--labels`` labelled pairs from the range-of-motion label take, 100 unlabelled source frames of the scored take,
100 unlabelled target poses of the range-of-motion pose take. The scored poses are the target poses (the
MakeHuman/ARKit weights) of each report take (S07-001, S88-001; at most ``--max-frames`` frames, evenly spaced).
For each pose k = 3 and 6 parameters are given, chosen two ways: ``largest``, the k largest weights of that pose
(what an animator sets first), and ``random``, seeded random among the pose's active weights (> 0.05; all weights
when fewer are active). The error is the RMS over the free parameters of every pose (weight units) of

* ``mean``: the mean of the training target poses;
* ``ridge``: ridge regression from the given parameters to each free one, fitted on the same target poses
  (labelled + unlabelled), penalty by 5-fold cross-validation, one fit per given set;
* ``ours``: ``Retargeter().complete_pose`` (the default family's posing completion);

and, for reference (not the target), two nonlinear completions measured while looking for one that beats ridge:

* ``kernel``: Nadaraya-Watson regression over the same target poses (Gaussian weights on the given parameters,
  each scaled by its std, bandwidth 1);
* ``gplvm``: ``Retargeter(config="sgplvm").complete_pose`` (the shared GPLVM's latent posing, the paper's).

Target (issue 14): ours at least 20% below ridge.

    python benchmarks/posing.py [--labels 20] [--max-frames 300] [--facedata DIR]

Prints the table and writes ``benchmarks/results/posing.json``; without the data it says so and exits 0.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import facedata_protocol as fp  # noqa: E402

KS = (3, 6)
CHOICES = ("largest", "random")
ACTIVE = 0.05
ALPHAS = np.logspace(-4, 3, 15)


def given_sets(Y: np.ndarray, k: int, how: str, seed: int = 0) -> np.ndarray:
    """(T, P) bool: the k given parameters of each pose (see the module docstring)."""
    rng = np.random.default_rng(seed)
    known = np.zeros(Y.shape, dtype=bool)
    for t, y in enumerate(Y):
        if how == "largest":
            idx = np.argsort(-y, kind="stable")[:k]
        else:
            pool = np.flatnonzero(y > ACTIVE)
            pool = pool if pool.size >= k else np.arange(y.size)
            idx = rng.choice(pool, k, replace=False)
        known[t, idx] = True
    return known


def _ridge_fit(A: np.ndarray, B: np.ndarray, alpha: float):
    mu_a, mu_b = A.mean(0), B.mean(0)
    sd = A.std(0)
    sd[sd < 1e-12] = 1.0
    Z = (A - mu_a) / sd
    W = np.linalg.solve(Z.T @ Z + alpha * np.eye(Z.shape[1]), Z.T @ (B - mu_b))
    return lambda Q: ((Q - mu_a) / sd) @ W + mu_b


def ridge_cv(A: np.ndarray, B: np.ndarray, folds: int = 5, seed: int = 0):
    """Ridge from A (n, k) to B (n, m), penalty chosen by ``folds``-fold CV over ALPHAS; returns the predictor."""
    n = A.shape[0]
    fold = np.random.default_rng(seed).permutation(n) % folds
    errs = []
    for alpha in ALPHAS:
        e = 0.0
        for f in range(folds):
            tr, te = fold != f, fold == f
            e += float(((_ridge_fit(A[tr], B[tr], alpha)(A[te]) - B[te]) ** 2).sum())
        errs.append(e)
    return _ridge_fit(A, B, float(ALPHAS[int(np.argmin(errs))]))


def kernel_regression(Y_train: np.ndarray, y: np.ndarray, known: np.ndarray, h: float = 1.0) -> np.ndarray:
    """y (P,) with its free entries the Gaussian-weighted mean of Y_train (n, P) by distance on the known ones."""
    sd = Y_train.std(0) + 1e-3
    d2 = (((Y_train[:, known] - y[known]) / sd[known]) ** 2).sum(1)
    w = np.exp(-0.5 * (d2 - d2.min()) / h ** 2)
    out = y.copy()
    out[~known] = (w / w.sum()) @ Y_train[:, ~known]
    return out


def score(Y_true: np.ndarray, Y_pred: np.ndarray, known: np.ndarray) -> float:
    free = ~known
    return float(np.sqrt(np.mean((Y_pred[free] - Y_true[free]) ** 2)))


def run_take(take: str, root: Path, args, label_take, pose_take) -> dict:
    from usdretarget.model.retargeter import Retargeter

    T = fp.load_take(root, take)
    n = T.curves.shape[0]
    draw = fp.make_draws(1, label_take.curves.shape[0], n, pose_take.curves.shape[0],
                         max_labels=max(args.labels, 20), n_unlabeled=100, seed=args.seed)[0]
    lab = draw.labels[: args.labels]
    Xl, Yl = label_take.markers[lab], label_take.curves[lab]
    Xu, Yu = T.markers[draw.unlabeled_source], pose_take.curves[draw.unlabeled_target]
    t0 = time.perf_counter()
    model = Retargeter()
    model.fit(Xl, Yl, X_unlabeled=Xu, Y_unlabeled=Yu)
    fit_s = time.perf_counter() - t0
    gplvm = Retargeter(config="sgplvm")
    gplvm.fit(Xl, Yl, X_unlabeled=Xu, Y_unlabeled=Yu)
    Y_train = np.vstack([Yl, Yu])
    rows = np.linspace(0, n - 1, min(args.max_frames, n)).round().astype(int)
    Y = T.curves[rows]
    out = {"frames": int(rows.size), "fit_s": fit_s, "rows": []}
    for k in KS:
        for how in CHOICES:
            known = given_sets(Y, k, how, seed=args.seed)
            pred_mean = np.where(known, Y, Y_train.mean(0))
            pred_ridge, pred_ours = Y.copy(), Y.copy()
            t1 = time.perf_counter()
            for key in {tuple(np.flatnonzero(m)) for m in known}:  # one ridge per distinct given set
                g = np.array(key)
                sel = np.all(known == np.isin(np.arange(Y.shape[1]), g), axis=1)
                free = np.setdiff1d(np.arange(Y.shape[1]), g)
                pred_ridge[np.ix_(sel, free)] = ridge_cv(Y_train[:, g], Y_train[:, free])(Y[sel][:, g])
            t2 = time.perf_counter()
            for t in range(Y.shape[0]):
                pred_ours[t] = model.complete_pose(Y[t], known[t])
            t3 = time.perf_counter()
            pred_kernel = np.array([kernel_regression(Y_train, Y[t], known[t]) for t in range(Y.shape[0])])
            pred_gplvm = np.array([gplvm.complete_pose(Y[t], known[t]) for t in range(Y.shape[0])])
            r = {"k": k, "given": how, "mean": score(Y, pred_mean, known), "ridge": score(Y, pred_ridge, known),
                 "ours": score(Y, pred_ours, known), "kernel": score(Y, pred_kernel, known),
                 "gplvm": score(Y, pred_gplvm, known), "ridge_s": t2 - t1,
                 "ours_ms_per_pose": 1e3 * (t3 - t2) / len(Y)}
            r["ours_vs_ridge"] = r["ours"] / r["ridge"] - 1.0
            out["rows"].append(r)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--facedata", type=Path, default=None)
    p.add_argument("--labels", type=int, default=20)
    p.add_argument("--max-frames", type=int, default=300)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--takes", nargs="*", default=list(fp.REPORT_TAKES))
    p.add_argument("--out", type=Path, default=fp.RESULTS_DIR / "posing.json")
    args = p.parse_args(argv)
    root = args.facedata or fp.facedata_root()
    if root is None or not Path(root).is_dir():
        print("posing benchmark: no facedata (../shared/facedata or $USDRETARGET_FACEDATA); skipped")
        return 0
    root = Path(root)
    label_take, pose_take = fp.load_take(root, fp.LABEL_TAKE), fp.load_take(root, fp.UNLABELED_TARGET_TAKE)
    results = {"protocol": {"label_take": fp.LABEL_TAKE, "pose_take": fp.UNLABELED_TARGET_TAKE,
                            "labels": args.labels, "n_unlabeled": 100, "max_frames": args.max_frames,
                            "seed": args.seed, "active": ACTIVE, "metric": "RMS over free parameters, weight units",
                            "model": "Retargeter()"}, "takes": {}}
    print(f"{'take':<9} {'k':>2} {'given':<8} {'mean':>8} {'ridge':>8} {'ours':>8} {'ours/ridge-1':>13} "
          f"{'kernel':>8} {'gplvm':>8}")
    for take in args.takes:
        res = run_take(take, root, args, label_take, pose_take)
        results["takes"][take] = res
        for r in res["rows"]:
            print(f"{take:<9} {r['k']:>2} {r['given']:<8} {r['mean']:8.4f} {r['ridge']:8.4f} {r['ours']:8.4f} "
                  f"{100 * r['ours_vs_ridge']:+12.1f}% {r['kernel']:8.4f} {r['gplvm']:8.4f}")
    met = all(r["ours_vs_ridge"] <= -0.2 for res in results["takes"].values() for r in res["rows"])
    results["target_met"] = met
    print(f"target (ours at least 20% below ridge in every row): {'met' if met else 'MISSED'}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
