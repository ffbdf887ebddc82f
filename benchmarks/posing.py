"""Posing-completion benchmark on ``../shared/facedata`` (issue 14 item 1).

The model is trained as the accuracy protocol trains ``Retargeter()`` (benchmarks/facedata_protocol.py, draw 0):
``--labels`` labelled pairs from the range-of-motion label take, 100 unlabelled source frames of the scored take,
100 unlabelled target poses of the range-of-motion pose take. The scored poses are the target poses (the
MakeHuman/ARKit weights) of each report take (S07-001, S88-001; at most ``--max-frames`` frames, evenly spaced),
with the take's (noisy) markers at the same frames. For each pose k = 3 and 6 parameters are given, chosen two
ways: ``largest``, the k largest weights of that pose (what an animator sets first), and ``random``, seeded random
among the pose's active weights (> 0.05; all weights when fewer are active). The error is the RMS over the free
parameters of every pose (weight units) of

* (a) ``mean``: the mean of the training target poses;
* (b) ``ridge``: ridge regression from the given parameters to each free one, fitted on the same target poses
  (labelled + unlabelled), penalty by 5-fold cross-validation, one fit per given set;
* (c) ``ridge_cap``: ridge from the markers at the frame plus the given parameters to the free ones, fitted on
  the labelled pairs (the only training data with both), 5-fold CV penalty: the fair baseline of the capture mode;
* (d) ``ours``: ``Retargeter().complete_pose(y, known)``, from the given values alone (``pose --no-capture``);
* (e) ``ours_cap``: ``Retargeter().complete_pose(y, known, markers=x)``, the frame's bounded MAP with the given
  channels fixed (``pose``'s default);

and, measured for the no-capture mode: ``shrunk``, (d) shrunk toward the training mean, m + λ (ours − m), λ in
[0, 1] chosen by leave-one-out on the training poses (each completed, with the same given-set rule, by the
Gaussian conditional of the other poses, the prior's shrinkage 0.05); ``kernel`` (Nadaraya-Watson over the
training poses, for reference); with ``--gplvm`` also ``Retargeter(config="sgplvm").complete_pose``.

Targets (issue 14): ours at least 20% below ridge (b); the capture mode is compared with (c).

    python benchmarks/posing.py [--labels 20] [--max-frames 300] [--facedata DIR] [--gplvm]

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
    if Z.shape[1] <= Z.shape[0]:
        W = np.linalg.solve(Z.T @ Z + alpha * np.eye(Z.shape[1]), Z.T @ (B - mu_b))
    else:  # more inputs than rows (markers): the same solution from the n x n (dual) system
        W = Z.T @ np.linalg.solve(Z @ Z.T + alpha * np.eye(Z.shape[0]), B - mu_b)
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


def gaussian_conditional(Y_train: np.ndarray, y: np.ndarray, known: np.ndarray, shrinkage: float = 0.05):
    """The free entries of y (P,) as the mean of the Gaussian of Y_train (n, P) (standardised, covariance shrunk
    to the identity by ``shrinkage``, as the pose prior) conditioned on the known entries; returns y completed."""
    mu, sd = Y_train.mean(0), Y_train.std(0) + 1e-9
    Z = (Y_train - mu) / sd
    C = (1 - shrinkage) * (Z.T @ Z) / len(Z) + shrinkage * np.eye(Z.shape[1])
    k, u = known, ~known
    z = (y - mu) / sd
    out = y.copy()
    out[u] = mu[u] + sd[u] * (C[np.ix_(u, k)] @ np.linalg.solve(C[np.ix_(k, k)], z[k]))
    return out


def loo_shrinkage(Y_train: np.ndarray, k: int, how: str, seed: int = 0) -> float:
    """λ in [0, 1] minimising the leave-one-out error of m + λ (c − m) on the training poses: c the Gaussian
    conditional of the other poses given each pose's k parameters (``given_sets`` rule), m their mean."""
    return loo_lambda(Y_train, given_sets(Y_train, k, how, seed=seed + 1))


def loo_shrinkage_for_set(Y_train: np.ndarray, known: np.ndarray) -> float:
    """As :func:`loo_shrinkage` with every training pose given the same parameters ``known`` (P,) bool: the λ a
    completion can compute for the animator's given set from the training poses alone."""
    return loo_lambda(Y_train, np.broadcast_to(known, Y_train.shape))


def loo_lambda(Y_train: np.ndarray, known: np.ndarray) -> float:
    """λ in [0, 1] minimising Σᵢ ‖m₋ᵢ + λ (c₋ᵢ − m₋ᵢ) − yᵢ‖² over the free entries of each training pose i (known
    (n, P) bool): c₋ᵢ the Gaussian conditional of the other poses, m₋ᵢ their mean."""
    num = den = 0.0
    for i in range(len(Y_train)):
        rest = np.delete(Y_train, i, axis=0)
        c = gaussian_conditional(rest, Y_train[i], known[i])
        u = ~known[i]
        d, r = c[u] - rest.mean(0)[u], Y_train[i, u] - rest.mean(0)[u]
        num, den = num + float(d @ r), den + float(d @ d)
    return float(np.clip(num / den, 0.0, 1.0)) if den > 0 else 0.0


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
    gplvm = None
    if args.gplvm:
        gplvm = Retargeter(config="sgplvm")
        gplvm.fit(Xl, Yl, X_unlabeled=Xu, Y_unlabeled=Yu)
    Y_train = np.vstack([Yl, Yu])
    rows = np.linspace(0, n - 1, min(args.max_frames, n)).round().astype(int)
    Y, X = T.curves[rows], T.markers[rows]
    m_train = Y_train.mean(0)
    out = {"frames": int(rows.size), "fit_s": fit_s, "rows": []}
    for k in KS:
        for how in CHOICES:
            known = given_sets(Y, k, how, seed=args.seed)
            pred_mean = np.where(known, Y, m_train)
            pred_ridge, pred_rcap, pred_ours, pred_cap = Y.copy(), Y.copy(), Y.copy(), Y.copy()
            t1 = time.perf_counter()
            for key in {tuple(np.flatnonzero(m)) for m in known}:  # one ridge per distinct given set
                g = np.array(key)
                sel = np.all(known == np.isin(np.arange(Y.shape[1]), g), axis=1)
                free = np.setdiff1d(np.arange(Y.shape[1]), g)
                pred_ridge[np.ix_(sel, free)] = ridge_cv(Y_train[:, g], Y_train[:, free])(Y[sel][:, g])
                A = np.hstack([np.nan_to_num(Xl), Yl[:, g]])
                pred_rcap[np.ix_(sel, free)] = ridge_cv(A, Yl[:, free])(np.hstack([np.nan_to_num(X[sel]),
                                                                                   Y[sel][:, g]]))
            t2 = time.perf_counter()
            for t in range(Y.shape[0]):
                pred_ours[t] = model.complete_pose(Y[t], known[t])
            t3 = time.perf_counter()
            for t in range(Y.shape[0]):
                pred_cap[t] = model.complete_pose(Y[t], known[t], markers=X[t])
            t4 = time.perf_counter()
            lam = loo_shrinkage(Y_train, k, how, seed=args.seed)
            pred_shrunk = np.where(known, Y, m_train + lam * (pred_ours - m_train))
            pred_set = pred_ours.copy()
            for key in {tuple(np.flatnonzero(m)) for m in known}:
                sel = np.all(known == np.isin(np.arange(Y.shape[1]), key), axis=1)
                lam_set = loo_shrinkage_for_set(Y_train, np.isin(np.arange(Y.shape[1]), key))
                pred_set[sel] = m_train + lam_set * (pred_ours[sel] - m_train)
            pred_set = np.where(known, Y, pred_set)
            pred_kernel = np.array([kernel_regression(Y_train, Y[t], known[t]) for t in range(Y.shape[0])])
            r = {"k": k, "given": how, "mean": score(Y, pred_mean, known), "ridge": score(Y, pred_ridge, known),
                 "ridge_cap": score(Y, pred_rcap, known), "ours": score(Y, pred_ours, known),
                 "ours_cap": score(Y, pred_cap, known), "shrunk": score(Y, pred_shrunk, known),
                 "shrunk_set": score(Y, pred_set, known),
                 "shrink_lambda": lam, "kernel": score(Y, pred_kernel, known), "ridge_s": t2 - t1,
                 "ours_ms_per_pose": 1e3 * (t3 - t2) / len(Y), "ours_cap_ms_per_pose": 1e3 * (t4 - t3) / len(Y)}
            if gplvm is not None:
                r["gplvm"] = score(Y, np.array([gplvm.complete_pose(Y[t], known[t]) for t in range(len(Y))]), known)
            r["ours_vs_ridge"] = r["ours"] / r["ridge"] - 1.0
            r["ours_cap_vs_ridge"] = r["ours_cap"] / r["ridge"] - 1.0
            r["ours_cap_vs_ridge_cap"] = r["ours_cap"] / r["ridge_cap"] - 1.0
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
    p.add_argument("--gplvm", action="store_true", help="also the shared GPLVM's latent posing (slow)")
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
    cols = ("mean", "ridge", "ridge_cap", "ours", "ours_cap", "shrunk", "shrunk_set", "kernel") + (("gplvm",) if args.gplvm else ())
    print(f"{'take':<9} {'k':>2} {'given':<8} " + " ".join(f"{c:>9}" for c in cols)
          + f" {'ours/ridge':>11} {'cap/ridge':>10} {'cap/ridge_cap':>14}")
    for take in args.takes:
        res = run_take(take, root, args, label_take, pose_take)
        results["takes"][take] = res
        for r in res["rows"]:
            print(f"{take:<9} {r['k']:>2} {r['given']:<8} " + " ".join(f"{r[c]:9.4f}" for c in cols)
                  + f" {100 * r['ours_vs_ridge']:+10.1f}% {100 * r['ours_cap_vs_ridge']:+9.1f}%"
                  f" {100 * r['ours_cap_vs_ridge_cap']:+13.1f}%")
    rows = [r for res in results["takes"].values() for r in res["rows"]]
    results["target_met"] = {"no_capture_vs_ridge": all(r["ours_vs_ridge"] <= -0.2 for r in rows),
                             "capture_vs_ridge": all(r["ours_cap_vs_ridge"] <= -0.2 for r in rows),
                             "capture_vs_ridge_cap": all(r["ours_cap_vs_ridge_cap"] <= -0.2 for r in rows)}
    for key, met in results["target_met"].items():
        print(f"target (at least 20% below in every row), {key}: {'met' if met else 'MISSED'}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
