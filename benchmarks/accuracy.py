"""Accuracy on real data: the paper's protocol (its Fig. 4 and 5) on ../shared/facedata (issues 6, 11, 14).

    python benchmarks/accuracy.py                       # the reported protocol (both takes, all methods, 20 draws)
    python benchmarks/accuracy.py --quick               # 3 draws, l = 10, 20, 40 (same tables, for development)
    python benchmarks/accuracy.py --draws 3 --takes S07-001 --methods ridge,generative --labels 10,20
    python benchmarks/accuracy.py --experiments labels --methods "generative(prior_shrinkage=0.1)" --takes facial

Protocol (see benchmarks/facedata_protocol.py): markers of the ICT face driven by a take's curves (108 vertices,
0.5 mm noise, metres); target = the 52 ARKit weights; l labelled frames from alex_rom_3 (nested draws), 100
unlabelled source frames from the test take (never scored), 100 unlabelled target poses from alex_rom_4; the same
draws for every method.  RMS is over all scored frames × all 52 channels in weight units ("no eyes": without the 14
eye channels and tongueOut).  Baselines (ridge, gpr, svr, sgplvm) learn from the labelled pairs only, normalised
the paper's way (centre, one scalar per space, statistics over every frame the space has: labelled and unlabelled);
``*_std`` rows are the same baselines with per-column standardisation on the labels.  "Best baseline" is the best
paper-normalised one of each cell.  Experiments:
  labels      RMS vs l on every take (Fig. 4), and the per-draw paired comparison with the best baseline
  unlabeled   RMS vs the number of unlabelled points (both spaces) at l = 20 (Fig. 5)
  nonlinear   generated nonlinear mixed-unit rigs (rig_generator.make_rig, --rigs of them): per-channel relative
              RMS, mean over rigs × draws; "no eyes" without the parameters made of eye channels or tongueOut
  occlusion   two patterns, RMS on the occluded frames with and without the occlusion: "region" (the quarter of
              markers that move most hidden together in bursts, ~30% of frames) and "dropout" (each marker hidden
              independently in bursts of 5–30 frames, 15% of its frames); baselines get last-observed fill
  coverage    for methods with a std (predict(..., return_std=True)): share of true values within ±1σ / ±2σ,
              pooled over scored frames × channels (target 68% / 95%)
Every summary prints the issue's targets beside the numbers (met / missed).  Methods are names with optional
keyword overrides, ``name(key=value, ...)``.  Writes JSON (every number), markdown tables and PNGs (when matplotlib
is installed) under benchmarks/results/; skips cleanly (exit 0) when the data folder is absent.
"""

from __future__ import annotations

import argparse
import ast
import json
import logging
import re
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import facedata_protocol as fp  # noqa: E402
import rig_generator as rg  # noqa: E402

log = logging.getLogger("usdretarget.benchmarks.accuracy")

BASELINES = ("ridge", "gpr", "svr", "sgplvm")  # paper-normalised: the reference of every ratio
STD_BASELINES = tuple(f"{b}_std" for b in BASELINES)  # per-column standardisation on the labels (former form)
ALL_METHODS = ("retargeter", "paper", "generative") + BASELINES + STD_BASELINES + ("mean",)
SEMI_SUPERVISED = ("retargeter", "paper", "generative")
WITH_STD = SEMI_SUPERVISED  # predict(..., return_std=True)
EXPERIMENTS = ("labels", "unlabeled", "nonlinear", "occlusion", "coverage")
QUICK = {"draws": 3, "labels": "10,20,40"}


# ----------------------------------------------------------------------------------------------- methods
def parse_method(spec: str) -> tuple[str, str, dict]:
    """``name`` or ``name(key=value, ...)`` -> (label, name, kwargs)."""
    m = re.fullmatch(r"\s*([A-Za-z_]\w*)\s*(?:\((.*)\))?\s*", spec)
    if not m:
        raise ValueError(f"--methods: cannot parse {spec!r}")
    name, args = m.group(1), m.group(2)
    kwargs = {}
    if args:
        call = ast.parse(f"f({args})", mode="eval").body
        kwargs = {k.arg: ast.literal_eval(k.value) for k in call.keywords}
    return spec.strip(), name, kwargs


def split_methods(text: str) -> list[str]:
    """Split a comma list at top level (commas inside parentheses stay)."""
    out, depth, cur = [], 0, ""
    for ch in text:
        depth += ch == "("
        depth -= ch == ")"
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    if cur.strip():
        out.append(cur)
    return [s.strip() for s in out if s.strip()]


class Method:
    """Uniform wrapper: fit(X_l, Y_l, X_u, Y_u) / predict(X, observed, times, return_std).  Baselines are trained on
    the labelled pairs only (the unlabelled frames enter their normalisation statistics, nothing else) and get
    last-observed fill for hidden markers."""

    def __init__(self, name: str, kwargs: dict, seed: int):
        self.name, self.kwargs, self.seed = name, dict(kwargs), seed
        self.semi = name in SEMI_SUPERVISED

    def _make(self):
        n, kw = self.name, self.kwargs
        if n == "generative":
            from usdretarget.model.generative import GenerativeRetargeter

            return GenerativeRetargeter(**kw)
        if n in ("retargeter", "paper"):
            from usdretarget.model.retargeter import Retargeter

            if n == "paper":
                kw = {"config": "paper", **kw}
            return Retargeter(random_state=self.seed, **kw)
        if n in BASELINES or n in STD_BASELINES:
            from usdretarget.model import baselines

            if n in STD_BASELINES:
                n, kw = n[:-4], {"normalization": "standardize", **kw}
            cls = {"ridge": "RidgeBaseline", "gpr": "GPRBaseline", "svr": "SVRBaseline",
                   "sgplvm": "SupervisedSGPLVM"}[n]
            try:
                return getattr(baselines, cls)(random_state=self.seed, **kw)
            except TypeError:
                return getattr(baselines, cls)(**kw)
        if n == "mean":
            return None
        raise ValueError(f"--methods: unknown method {n!r} (known: {', '.join(ALL_METHODS)})")

    def fit(self, X_l, Y_l, X_u, Y_u):
        self.model = self._make()
        if self.name == "mean":
            self.mean_ = np.vstack([Y_l] + ([Y_u] if Y_u is not None else [])).mean(axis=0)
        else:  # baselines: the unlabelled frames only for their normalisation statistics
            self.model.fit(X_l, Y_l, X_unlabeled=X_u, Y_unlabeled=Y_u)
        return self

    @property
    def gives_std(self) -> bool:
        """The fitted model's predict takes ``return_std`` (WITH_STD methods whose model has it)."""
        import inspect

        if self.name not in WITH_STD:
            return False
        return "return_std" in inspect.signature(self.model.predict).parameters

    def predict(self, X, observed=None, times=None, return_std=False):
        """Y (T, dy), or (Y, std) with ``return_std`` (only when :attr:`gives_std`)."""
        if return_std and not self.gives_std:
            raise ValueError(f"method {self.name!r} gives no std")
        if self.name == "mean":
            return np.tile(self.mean_, (X.shape[0], 1))
        if self.semi:
            extra = {"return_std": True} if return_std else {}
            if self.name == "generative":
                return self.model.predict(X, observed=observed, times=times, **extra)
            Xm = X if observed is None else np.where(observed, X, np.nan)
            return self.model.predict(Xm, observed=observed, times=times, **extra)
        if observed is not None:
            X = fp.last_observed_fill(X, observed)
        return self.model.predict(X)


def available(name: str) -> str | None:
    """None when the method can run here, else the reason."""
    try:
        if name in ("retargeter", "paper"):
            from usdretarget.model.retargeter import Retargeter  # noqa: F401
        elif name in BASELINES or name in STD_BASELINES:
            from usdretarget.model import baselines  # noqa: F401
    except ImportError as exc:
        return str(exc)
    return None


# ----------------------------------------------------------------------------------------------- statistics
def mean_se(v) -> dict:
    v = np.asarray(v, dtype=np.float64)
    return {"mean": float(v.mean()), "se": float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else 0.0,
            "n": int(v.size)}


def paired(a, b) -> dict:
    """Paired comparison of per-draw RMS a (method) vs b (reference): ratio of means, mean difference ± SE,
    wins (a < b), two-sided paired t-test p-value."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    d = a - b
    out = {"ratio": float(a.mean() / b.mean()), "diff": mean_se(d), "wins": int(np.sum(d < 0)), "n": int(d.size)}
    if d.size > 1 and np.std(d) > 0:
        from scipy.stats import ttest_rel

        out["p"] = float(ttest_rel(a, b).pvalue)
    return out


# ----------------------------------------------------------------------------------------------- runner
class Runner:
    def __init__(self, args, root: Path):
        self.args, self.root = args, root
        self.label_take = fp.load_take(root, fp.LABEL_TAKE)
        self.pose_take = fp.load_take(root, fp.UNLABELED_TARGET_TAKE)
        self.methods = []
        for spec in split_methods(args.methods):
            label, name, kw = parse_method(spec)
            why = available(name)
            if why:
                log.warning("method %s skipped: %s", label, why)
                continue
            self.methods.append((label, name, kw))
        self.results = {"protocol": self.protocol(), "timing_s": {}, **{e: {} for e in EXPERIMENTS}}

    def protocol(self):
        a = self.args
        return {"label_take": fp.LABEL_TAKE, "unlabeled_target_take": fp.UNLABELED_TARGET_TAKE,
                "markers": "68 landmarks + 40 farthest-point face vertices, metres", "noise_m": fp.NOISE_M,
                "n_unlabeled": a.n_unlabeled, "draws": a.draws, "labels": a.labels, "seed": a.seed,
                "max_frames": a.max_frames, "metric": "RMS over all scored frames x channels, weight units",
                "baseline_normalization": "paper: centre, one scalar per space over labelled + unlabelled frames",
                "rigs": a.rigs, "rig_seed": a.rig_seed, "nonlinear_labels": a.nonlinear_labels, "occlusion_patterns": list(fp.OCCLUSION_PATTERNS),
                "occlusion_labels": a.occlusion_labels, "methods": [m[0] for m in self.methods]}

    def test_data(self, take):
        T = fp.load_take(self.root, take)
        n = T.curves.shape[0] if self.args.max_frames is None else min(self.args.max_frames, T.curves.shape[0])
        return T, n

    def draws(self, n_test):
        """The paired draws: nested labels of at least 40 (so runs with other --labels share their draws and merge),
        unlabelled rows of each space."""
        a = self.args
        return fp.make_draws(a.draws, self.label_take.curves.shape[0], n_test, self.pose_take.curves.shape[0],
                             max_labels=max(a.labels + a.nonlinear_labels + [40]), n_unlabeled=a.n_unlabeled,
                             seed=a.seed)

    def fit_predict(self, label, name, kw, seed, Xl, Yl, Xu, Yu, X, times, observed_list, want_std=False):
        """Predictions for each entry of observed_list (None = complete); with ``want_std`` the first is (Y, std),
        std None when the method gives none."""
        m = Method(name, kw, seed)
        t0 = time.perf_counter()
        m.fit(Xl, Yl, Xu, Yu)
        t1 = time.perf_counter()
        std = want_std and m.gives_std
        preds = [m.predict(X, observed=o, times=times, return_std=std and i == 0) for i, o in enumerate(observed_list)]
        if want_std and not std:
            preds[0] = (preds[0], None)
        t2 = time.perf_counter()
        self.results["timing_s"].setdefault(label, []).append([t1 - t0, t2 - t1])
        return preds

    def run_labels(self, take):
        """The labels experiment on ``take``, with the occlusion patterns and coverage when those are asked."""
        a = self.args
        T, n = self.test_data(take)
        X, times = T.markers[:n], T.times_s[:n]
        Y_lab, Y_pose, Y_true = self.label_take.curves, self.pose_take.curves, T.curves[:n]
        noeye = fp.scored_channels(T.target_names, True)
        patterns = {}
        if "occlusion" in a.experiments:
            patterns = {p: fp.occlusion_pattern(X, p, seed=a.seed + 1 + i)
                        for i, p in enumerate(fp.OCCLUSION_PATTERNS)}
        res = self.results["labels"].setdefault(take, {})
        ores = self.results["occlusion"].setdefault(take, {}) if patterns else None
        want_cov = "coverage" in a.experiments
        draws = self.draws(n)
        for l in a.labels:
            for label, name, kw in self.methods:
                cell = {"rms": [], "rms_noeye": []}
                cov = want_cov and name in WITH_STD
                if cov:
                    cell.update(cov1=[], cov2=[], cov1_noeye=[], cov2_noeye=[])
                do_occl = bool(patterns) and l in a.occlusion_labels
                ocell = {p: {"complete": [], "occluded": [], "complete_noeye": [], "occluded_noeye": []}
                         for p in (patterns if do_occl else ())}
                for k, d in enumerate(draws):
                    li = d.labels[:l]
                    scored = np.ones(n, dtype=bool)
                    scored[d.unlabeled_source] = False
                    obs_list = [None] + [patterns[p][0] for p in ocell]
                    preds = self.fit_predict(label, name, kw, a.seed + k, self.label_take.markers[li], Y_lab[li],
                                             X[d.unlabeled_source], Y_pose[d.unlabeled_target], X, times, obs_list,
                                             want_std=cov)
                    P = preds[0]
                    if cov:
                        P, S = P
                    if cov and S is None:
                        log.info("%s gives no std: no coverage", label)
                        for key in ("cov1", "cov2", "cov1_noeye", "cov2_noeye"):
                            cell.pop(key, None)
                        cov = False
                    if cov:
                        for kk in (1, 2):
                            cell[f"cov{kk}"].append(fp.coverage(P[scored], S[scored], Y_true[scored], kk))
                            cell[f"cov{kk}_noeye"].append(fp.coverage(P[scored][:, noeye], S[scored][:, noeye],
                                                                      Y_true[scored][:, noeye], kk))
                    cell["rms"].append(fp.rms(P[scored], Y_true[scored]))
                    cell["rms_noeye"].append(fp.rms(P[scored], Y_true[scored], noeye))
                    for p, Po in zip(ocell, preds[1:]):
                        hf = patterns[p][1] & scored
                        oc = ocell[p]
                        oc["complete"].append(fp.rms(P[hf], Y_true[hf]))
                        oc["occluded"].append(fp.rms(Po[hf], Y_true[hf]))
                        oc["complete_noeye"].append(fp.rms(P[hf], Y_true[hf], noeye))
                        oc["occluded_noeye"].append(fp.rms(Po[hf], Y_true[hf], noeye))
                res.setdefault(label, {})[str(l)] = cell
                if ocell:
                    ores.setdefault(label, {})[str(l)] = ocell
                log.info("labels %s l=%d %s: rms %.4f ± %.4f (no eyes %.4f)", take, l, label, np.mean(cell["rms"]),
                         mean_se(cell["rms"])["se"], np.mean(cell["rms_noeye"]))
                self.save()

    def run_nonlinear(self, take):
        """Generated nonlinear rigs (``--rigs`` of them, seeds rig_seed + i) × the draws: per-channel relative RMS,
        the spread of each parameter from the range-of-motion takes; "no eyes" drops the eye-derived parameters."""
        a = self.args
        T, n = self.test_data(take)
        X, times = T.markers[:n], T.times_s[:n]
        names = T.target_names
        rigs = []
        for i in range(a.rigs):
            rig = rg.make_rig(a.rig_seed + i)
            lab, pose, true = (rig(C, names) for C in (self.label_take.curves, self.pose_take.curves, T.curves[:n]))
            spread = rig(np.vstack([self.label_take.curves, self.pose_take.curves]), names).spread
            rigs.append((lab.Y, pose.Y, true.Y, spread, ~true.eye_derived))
        res = self.results["nonlinear"].setdefault(take, {})
        draws = self.draws(n)
        for l in a.nonlinear_labels:
            for label, name, kw in self.methods:
                cell = {"rel": [], "rel_noeye": []}
                for Y_lab, Y_pose, Y_true, spread, keep in rigs:
                    for k, d in enumerate(draws):
                        li = d.labels[:l]
                        scored = np.ones(n, dtype=bool)
                        scored[d.unlabeled_source] = False
                        P = self.fit_predict(label, name, kw, a.seed + k, self.label_take.markers[li], Y_lab[li],
                                             X[d.unlabeled_source], Y_pose[d.unlabeled_target], X, times, [None])[0]
                        cell["rel"].append(fp.relative_rms(P[scored], Y_true[scored], spread))
                        cell["rel_noeye"].append(fp.relative_rms(P[scored][:, keep], Y_true[scored][:, keep],
                                                                 spread[keep]))
                res.setdefault(label, {})[str(l)] = cell
                log.info("nonlinear %s l=%d %s: rel %.4f (no eyes %.4f)", take, l, label, np.mean(cell["rel"]),
                         np.mean(cell["rel_noeye"]))
                self.save()

    def run_unlabeled(self, take, l=20):
        T, n = self.test_data(take)
        X, times, Y_true = T.markers[:n], T.times_s[:n], T.curves[:n]
        noeye = fp.scored_channels(T.target_names, True)
        res = self.results["unlabeled"].setdefault(take, {})
        draws = self.draws(n)
        for label, name, kw in self.methods:
            if name not in SEMI_SUPERVISED:
                continue
            for count in self.args.unlabeled_counts:
                cell = {"rms": [], "rms_noeye": []}
                for k, d in enumerate(draws):
                    li = d.labels[:l]
                    scored = np.ones(n, dtype=bool)
                    scored[d.unlabeled_source] = False
                    Xu = X[d.unlabeled_source[:count]] if count else None
                    Yu = self.pose_take.curves[d.unlabeled_target[:count]] if count else None
                    P = self.fit_predict(label, name, kw, self.args.seed + k, self.label_take.markers[li],
                                         self.label_take.curves[li], Xu, Yu, X, times, [None])[0]
                    cell["rms"].append(fp.rms(P[scored], Y_true[scored]))
                    cell["rms_noeye"].append(fp.rms(P[scored], Y_true[scored], noeye))
                res.setdefault(label, {})[str(count)] = cell
                log.info("unlabeled %s l=%d n_u=%d %s: rms %.4f", take, l, count, label, np.mean(cell["rms"]))
                self.save()

    def summarise(self):
        return summarise(self.results)

    def save(self):
        summ, timing = self.summarise()
        out = {**self.results, "summary": summ, "timing": timing}
        out.pop("timing_s", None)
        write_json(out, Path(self.args.out))


def write_json(out: dict, path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(out, indent=1))
    tmp.replace(path)


def merge_results(paths) -> dict:
    """Raw results of several runs (same protocol and seed, so the same draws) merged method by method."""
    merged = {e: {} for e in EXPERIMENTS}
    merged["runs"] = []
    timing = {}
    for p in paths:
        d = json.loads(Path(p).read_text())
        merged["runs"].append({"file": Path(p).name, "protocol": d.get("protocol")})
        for e in EXPERIMENTS:
            for take, by_m in d.get(e, {}).items():
                for m, cells in by_m.items():
                    merged[e].setdefault(take, {}).setdefault(m, {}).update(cells)
        timing.update(d.get("timing", {}))
    merged["timing_merged"] = timing
    return merged


def _base(m: str) -> str:
    return m.split("(")[0]


def summarise(results):
    """Per cell mean ± SE and the paired comparison of each semi-supervised method with the best paper-normalised
    baseline of that cell; occlusion per pattern; coverage per method and l.  Returns (summary, timing)."""
    summ = {}
    for exp, metric_keys in (("labels", ("rms", "rms_noeye")), ("nonlinear", ("rel", "rel_noeye"))):
        for take, by_method in results.get(exp, {}).items():
            for metric in metric_keys:
                ls = sorted({int(x) for cells in by_method.values() for x in cells})
                for l in ls:
                    cells = {m: c[str(l)][metric] for m, c in by_method.items() if str(l) in c}
                    base = {m: v for m, v in cells.items() if _base(m) in BASELINES}
                    best = min(base, key=lambda m: np.mean(base[m])) if base else None
                    row = {m: mean_se(v) for m, v in cells.items()}
                    for m, v in cells.items():
                        if best and _base(m) in SEMI_SUPERVISED and len(v) == len(base[best]):
                            row[m]["vs_best_baseline"] = {"baseline": best, **paired(v, base[best])}
                    summ.setdefault(exp, {}).setdefault(take, {}).setdefault(metric, {})[str(l)] = row
    for take, by_method in results.get("labels", {}).items():
        for m, cells in by_method.items():
            for l, c in cells.items():
                if c.get("cov1"):
                    summ.setdefault("coverage", {}).setdefault(take, {}).setdefault(m, {})[l] = {
                        k: mean_se(c[k]) for k in ("cov1", "cov2", "cov1_noeye", "cov2_noeye")}
    for take, by_method in results.get("occlusion", {}).items():
        for m, cells in by_method.items():
            for l, by_p in cells.items():
                for p, c in by_p.items():
                    if c["complete"]:
                        summ.setdefault("occlusion", {}).setdefault(take, {}).setdefault(p, {}).setdefault(m, {})[l] = {
                            "complete": mean_se(c["complete"]), "occluded": mean_se(c["occluded"]),
                            "ratio": float(np.mean(c["occluded"]) / np.mean(c["complete"])),
                            "ratio_noeye": float(np.mean(c["occluded_noeye"]) / np.mean(c["complete_noeye"]))}
    for take, by_method in results.get("unlabeled", {}).items():
        for m, cells in by_method.items():
            for c, v in cells.items():
                summ.setdefault("unlabeled", {}).setdefault(take, {}).setdefault(m, {})[c] = mean_se(v["rms"])
    summ["targets"] = targets(summ)
    timing = {m: {"fit_s": float(np.mean([t[0] for t in v])), "predict_s": float(np.mean([t[1] for t in v]))}
              for m, v in results.get("timing_s", {}).items()}
    timing.update(results.get("timing_merged", {}))
    return summ, timing


# ----------------------------------------------------------------------------------------------- targets (issue 11/14)
def targets(summ: dict) -> list[dict]:
    """The issues' targets for every semi-supervised method, each {"target", "take", "method", "value", "goal",
    "met"} (value None when the cell was not run).  Ratios are against the best paper-normalised baseline."""
    out = []

    def add(target, take, method, value, goal, met):
        out.append({"target": target, "take": take, "method": method,
                    "value": None if value is None else float(value), "goal": goal,
                    "met": None if value is None else bool(met)})

    def vb(exp, take, metric, l, m):
        return summ.get(exp, {}).get(take, {}).get(metric, {}).get(str(l), {}).get(m, {}).get("vs_best_baseline")

    for take, metrics in summ.get("labels", {}).items():
        methods = sorted({m for row in metrics.get("rms", {}).values() for m in row if _base(m) in SEMI_SUPERVISED},
                         key=_order)
        for m in methods:
            for l in (10, 20):
                v = vb("labels", take, "rms", l, m)
                if v:
                    add(f"ARKit RMS l={l} <= 0.80 of best baseline, p < 0.05", take, m, v["ratio"], "<= 0.80",
                        v["ratio"] <= 0.80 and v.get("p", 1.0) < 0.05)
                v = vb("labels", take, "rms_noeye", l, m)
                if v:
                    add(f"ARKit RMS no eyes l={l} <= 0.90 of best baseline", take, m, v["ratio"], "<= 0.90",
                        v["ratio"] <= 0.90)
    for take, metrics in summ.get("nonlinear", {}).items():
        rel = metrics.get("rel", {})
        methods = sorted({m for row in rel.values() for m in row if _base(m) in SEMI_SUPERVISED}, key=_order)
        for m in methods:
            r20, r40 = rel.get("20", {}), rel.get("40", {})
            b40 = [v["mean"] for k, v in r40.items() if _base(k) in BASELINES]
            if m in r20 and b40:
                add("nonlinear rel l=20 <= best baseline at l=40", take, m, r20[m]["mean"] / min(b40), "<= 1.00",
                    r20[m]["mean"] <= min(b40))
            v = vb("nonlinear", take, "rel", 20, m)
            if v:
                add("nonlinear rel l=20 <= 0.88 of best baseline", take, m, v["ratio"], "<= 0.88", v["ratio"] <= 0.88)
            for l, goal in ((10, 1.00), (20, 0.90)):
                v = vb("nonlinear", take, "rel_noeye", l, m)
                if v:
                    add(f"nonlinear rel no eyes l={l} <= {goal:.2f} of best baseline", take, m, v["ratio"],
                        f"<= {goal:.2f}", v["ratio"] <= goal)
    for take, by_p in summ.get("occlusion", {}).items():
        for p, by_m in by_p.items():
            for m in sorted(by_m, key=_order):
                if _base(m) not in SEMI_SUPERVISED:
                    continue
                for l, c in by_m[m].items():
                    add(f"occlusion ({p}) l={l}: occluded / complete <= 1.08", take, m, c["ratio"], "<= 1.08",
                        c["ratio"] <= 1.08)
    for take, by_m in summ.get("coverage", {}).items():
        for m in sorted(by_m, key=_order):
            for l, c in sorted(by_m[m].items(), key=lambda x: int(x[0])):
                for k, goal in (("cov1", 0.68), ("cov2", 0.95)):
                    v = c[k]["mean"]
                    add(f"coverage ±{k[-1]}σ l={l} within 5 points of {goal:.0%}", take, m, v,
                        f"{goal - 0.05:.2f}–{goal + 0.05:.2f}", abs(v - goal) <= 0.05)
    return out


def _met(t) -> str:
    return "not run" if t["met"] is None else ("met" if t["met"] else "MISSED")


# ----------------------------------------------------------------------------------------------- reporting
_METRIC_TITLES = {"rms": "RMS (weights), all channels", "rms_noeye": "RMS (weights), without eye channels and tongueOut",
                  "rel": "relative RMS, all parameters", "rel_noeye": "relative RMS, without eye-derived parameters"}


def table_blocks(summ: dict) -> list[tuple[str, list[str], list[list[str]]]]:
    """Every table as (title, header, rows of cells): labels / nonlinear per take and metric (mean ± SE over draws
    (× rigs); semi-supervised cells add "×ratio wins/n p=" against the best paper-normalised baseline), occlusion
    per take and pattern, coverage, unlabelled counts, and the targets with met / missed."""
    blocks = []
    for exp in ("labels", "nonlinear"):
        for take, metrics in summ.get(exp, {}).items():
            for metric in ("rms", "rms_noeye") if exp == "labels" else ("rel", "rel_noeye"):
                by_l = metrics.get(metric, {})
                if not by_l:
                    continue
                methods = sorted({m for row in by_l.values() for m in row}, key=_order)
                rows = []
                for l in sorted(by_l, key=int):
                    row = [l]
                    for m in methods:
                        c = by_l[l].get(m)
                        if c is None:
                            row.append("")
                            continue
                        txt = f"{c['mean']:.4f} ± {c['se']:.4f}"
                        v = c.get("vs_best_baseline")
                        if v:
                            txt += f" (×{v['ratio']:.3f} {v['wins']}/{v['n']}, p={v.get('p', float('nan')):.1g})"
                        row.append(txt)
                    best = {k: c for k, c in by_l[l].items() if _base(k) in BASELINES}
                    row.append(min(best, key=lambda k: best[k]["mean"]) if best else "")
                    rows.append(row)
                blocks.append((f"{exp} · {take} · {_METRIC_TITLES[metric]}", ["l"] + methods + ["best baseline"],
                               rows))
    for take, by_p in summ.get("occlusion", {}).items():
        for p, by_m in by_p.items():
            rows = [[m, l, f"{c['complete']['mean']:.4f}", f"{c['occluded']['mean']:.4f}", f"{c['ratio']:.3f}",
                     f"{c['ratio_noeye']:.3f}"]
                    for m in sorted(by_m, key=_order) for l, c in sorted(by_m[m].items(), key=lambda x: int(x[0]))]
            blocks.append((f"occlusion · {take} · {p} (RMS on the occluded frames)",
                           ["method", "l", "every marker", "occluded", "ratio", "ratio, no eyes"], rows))
    for take, by_m in summ.get("coverage", {}).items():
        rows = [[m, l] + [f"{c[k]['mean']:.1%}" for k in ("cov1", "cov2", "cov1_noeye", "cov2_noeye")]
                for m in sorted(by_m, key=_order) for l, c in sorted(by_m[m].items(), key=lambda x: int(x[0]))]
        blocks.append((f"coverage · {take} (share of true values inside ±kσ; target 68% / 95%)",
                       ["method", "l", "±1σ", "±2σ", "±1σ no eyes", "±2σ no eyes"], rows))
    for take, by_m in summ.get("unlabeled", {}).items():
        counts = sorted({int(c) for v in by_m.values() for c in v})
        rows = [[m] + [f"{by_m[m][str(c)]['mean']:.4f} ± {by_m[m][str(c)]['se']:.4f}" if str(c) in by_m[m] else ""
                       for c in counts] for m in sorted(by_m, key=_order)]
        blocks.append((f"unlabelled points per space · {take} · l = 20 (RMS)", ["method"] + [str(c) for c in counts],
                       rows))
    if summ.get("targets"):
        rows = [[t["target"], t["take"], t["method"], "" if t["value"] is None else f"{t['value']:.3f}", t["goal"],
                 _met(t)] for t in summ["targets"]]
        blocks.append(("targets (issues 11 and 14; ratios against the best paper-normalised baseline)",
                       ["target", "take", "method", "value", "goal", "status"], rows))
    return blocks


def print_tables(summ: dict, file=None):
    file = sys.stdout if file is None else file
    for title, header, rows in table_blocks(summ):
        widths = [max(len(str(x)) for x in col) for col in zip(header, *rows)]
        print(f"\n{title}", file=file)
        for r in [header] + rows:
            print("  " + "  ".join(f"{str(x):>{w}}" for x, w in zip(r, widths)), file=file)


def markdown_tables(summ: dict) -> str:
    """Every table of :func:`table_blocks` as markdown."""
    out = []
    for title, header, rows in table_blocks(summ):
        out.append(f"\n**{title}**\n")
        out.append("| " + " | ".join(header) + " |")
        out.append("|---" * len(header) + "|")
        out.extend("| " + " | ".join(str(x) for x in r) + " |" for r in rows)
    return "\n".join(out) + "\n"


def _order(m: str) -> int:
    base = m.split("(")[0]
    return ALL_METHODS.index(base) if base in ALL_METHODS else len(ALL_METHODS)


def plot_or_skip(summ: dict, out_dir: Path, stem: str, file=None) -> list[Path]:
    """The PNGs, or a message and no PNGs when matplotlib is not installed (the numbers are in JSON/markdown)."""
    file = sys.stdout if file is None else file
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        print("matplotlib is not installed: PNGs skipped (pip install matplotlib to draw them)", file=file)
        return []
    return plot(summ, out_dir, stem)


def plot(summ: dict, out_dir: Path, stem: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    takes = list(summ.get("labels", {}))
    if takes:
        fig, axes = plt.subplots(1, len(takes), figsize=(5 * len(takes), 4), squeeze=False)
        for ax, take in zip(axes[0], takes):
            by_l = summ["labels"][take]["rms"]
            methods = sorted({m for row in by_l.values() for m in row}, key=_order)
            for m in methods:
                ls = sorted((int(l) for l in by_l if m in by_l[l]))
                ax.errorbar(ls, [by_l[str(l)][m]["mean"] for l in ls], [by_l[str(l)][m]["se"] for l in ls],
                            marker="o", capsize=3, label=m)
            ax.set_xlabel("labelled poses l")
            ax.set_ylabel("RMS (weights)")
            ax.set_title(f"{take}: RMS vs labels (Fig. 4)")
            ax.grid(alpha=0.3)
        axes[0][0].legend(fontsize=7)
        fig.tight_layout()
        p = out_dir / f"{stem}_fig4_labels.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    takes = list(summ.get("unlabeled", {}))
    if takes:
        fig, axes = plt.subplots(1, len(takes), figsize=(5 * len(takes), 4), squeeze=False)
        for ax, take in zip(axes[0], takes):
            for m, cells in sorted(summ["unlabeled"][take].items(), key=lambda x: _order(x[0])):
                cs = sorted(int(c) for c in cells)
                ax.errorbar(cs, [cells[str(c)]["mean"] for c in cs], [cells[str(c)]["se"] for c in cs], marker="o",
                            capsize=3, label=f"{m}, l=20")
            lab = summ.get("labels", {}).get(take, {}).get("rms", {})
            for l, style in (("20", "--"), ("40", ":")):
                for m, v in lab.get(l, {}).items():
                    if m.split("(")[0] in BASELINES:
                        ax.axhline(v["mean"], ls=style, lw=0.8, color="gray")
                        ax.annotate(f"{m} l={l}", (0, v["mean"]), fontsize=6, color="gray")
            ax.set_xlabel("unlabelled points per space")
            ax.set_ylabel("RMS (weights)")
            ax.set_title(f"{take}: RMS vs unlabelled (Fig. 5)")
            ax.grid(alpha=0.3)
        axes[0][0].legend(fontsize=7)
        fig.tight_layout()
        p = out_dir / f"{stem}_fig5_unlabeled.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def parse_args(argv=None) -> argparse.Namespace:
    """The command line, with --quick applied and the lists parsed."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--takes", default=",".join(fp.REPORT_TAKES),
                    help="test takes (tune only on 'facial'; report on S07-001,S88-001)")
    ap.add_argument("--methods", default=",".join(ALL_METHODS), help="comma list; name(key=value,...) overrides")
    ap.add_argument("--labels", default="5,10,20,40", help="comma list of l")
    ap.add_argument("--draws", type=int, default=20, help="paired draws (20: the reported protocol)")
    ap.add_argument("--quick", action="store_true",
                    help=f"development preset: --draws {QUICK['draws']} --labels {QUICK['labels']} (explicit "
                         "--draws / --labels still win)")
    ap.add_argument("--rigs", type=int, default=5, help="generated nonlinear rigs (nonlinear experiment)")
    ap.add_argument("--rig-seed", type=int, default=0, help="seed of the first generated rig (rig i: seed + i)")
    ap.add_argument("--experiments", default=",".join(EXPERIMENTS))
    ap.add_argument("--occlusion-labels", default="20", help="l values at which the occlusion is scored")
    ap.add_argument("--nonlinear-labels", default="10,20,40", help="l values of the nonlinear experiment")
    ap.add_argument("--unlabeled-counts", default="0,10,25,50,100")
    ap.add_argument("--n-unlabeled", type=int, default=100)
    ap.add_argument("--max-frames", type=int, default=None, help="score only the first N frames of each take")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(fp.RESULTS_DIR / "accuracy.json"))
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--merge", nargs="+", metavar="JSON", help="merge earlier runs' JSON (same seed/draws) into "
                    "--out, print the tables and plot; runs nothing")
    ap.add_argument("-v", "--verbose", action="store_true")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = ap.parse_args(argv)
    if args.quick:
        given = {a.split("=")[0] for a in argv}
        if "--draws" not in given:
            args.draws = QUICK["draws"]
        if "--labels" not in given:
            args.labels = QUICK["labels"]
    args.labels = [int(x) for x in args.labels.split(",") if x]
    args.occlusion_labels = [int(x) for x in args.occlusion_labels.split(",") if x]
    args.nonlinear_labels = [int(x) for x in args.nonlinear_labels.split(",") if x]
    args.unlabeled_counts = [int(x) for x in args.unlabeled_counts.split(",") if x]
    args.experiments = [e for e in args.experiments.split(",") if e]
    for e in args.experiments:
        if e not in EXPERIMENTS:
            ap.error(f"--experiments: unknown {e!r} (known: {', '.join(EXPERIMENTS)})")
    if args.rigs < 1:
        ap.error("--rigs must be at least 1")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    warnings.filterwarnings("ignore", module="sklearn")
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if args.merge:
        merged = merge_results(args.merge)
        summ, timing = summarise(merged)
        write_json({**merged, "summary": summ, "timing": timing}, Path(args.out))
        print_tables(summ)
        print("\nseconds per fit / predict:", {m: (round(v["fit_s"], 2), round(v["predict_s"], 2))
                                               for m, v in timing.items()})
        Path(args.out).with_suffix(".md").write_text(markdown_tables(summ))
        print("markdown:", Path(args.out).with_suffix(".md"))
        if not args.no_plots:
            for p in plot_or_skip(summ, Path(args.out).parent, Path(args.out).stem):
                print("PNG:", p)
        return 0
    root = fp.facedata_root()
    if root is None:
        print("../shared/facedata not found (set USDRETARGET_FACEDATA): accuracy benchmark skipped")
        return 0
    runner = Runner(args, root)
    t0 = time.perf_counter()
    for take in [t for t in args.takes.split(",") if t]:
        if {"labels", "occlusion", "coverage"} & set(args.experiments):
            runner.run_labels(take)
        if "nonlinear" in args.experiments:
            runner.run_nonlinear(take)
        if "unlabeled" in args.experiments:
            runner.run_unlabeled(take)
    runner.save()
    summ, timing = runner.summarise()
    print_tables(summ)
    print("\nseconds per fit / predict:", {m: (round(v["fit_s"], 2), round(v["predict_s"], 2))
                                           for m, v in timing.items()})
    print(f"total {time.perf_counter() - t0:.0f} s; JSON: {args.out}")
    Path(args.out).with_suffix(".md").write_text(markdown_tables(summ))
    if not args.no_plots:
        out = Path(args.out)
        for p in plot_or_skip(summ, out.parent, out.stem):
            print("PNG:", p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
