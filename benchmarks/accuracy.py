"""Accuracy on real data: the paper's protocol (its Fig. 4 and 5) on ../shared/facedata (issue 6).

    python benchmarks/accuracy.py                       # full run (all takes, methods, l, 20 draws)
    python benchmarks/accuracy.py --draws 3 --takes S07-001 --methods ridge,generative --labels 10,20
    python benchmarks/accuracy.py --experiments labels --methods "generative(prior_shrinkage=0.1)" --takes facial

Protocol (see benchmarks/facedata_protocol.py): markers of the ICT face driven by a take's curves (108 vertices,
0.5 mm noise, metres); target = the 52 ARKit weights; l labelled frames from alex_rom_3 (nested draws), 100
unlabelled source frames from the test take (never scored), 100 unlabelled target poses from alex_rom_4; the same
draws for every method.  RMS is over all scored frames × all 52 channels in weight units ("no eyes": without the 14
eye channels and tongueOut).  Experiments:
  labels      RMS vs l on every take (Fig. 4), and the per-draw paired comparison with the best baseline
  unlabeled   RMS vs the number of unlabelled points (both spaces) at l = 20 (Fig. 5)
  nonlinear   a nonlinear mixed-unit rig (facedata_protocol.nonlinear_rig), per-channel relative RMS
  occlusion   the quarter of markers that move most hidden in bursts (~30% of frames); RMS on those frames with
              and without the occlusion (baselines get last-observed fill)
Methods are names with optional keyword overrides, ``name(key=value, ...)``.  Writes JSON (every number) and PNGs
under benchmarks/results/; skips cleanly (exit 0) when the data folder is absent.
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

log = logging.getLogger("usdretarget.benchmarks.accuracy")

BASELINES = ("ridge", "gpr", "svr", "sgplvm")
ALL_METHODS = ("retargeter", "paper", "generative", "ridge", "gpr", "svr", "sgplvm", "mean")
SEMI_SUPERVISED = ("retargeter", "paper", "generative")
EXPERIMENTS = ("labels", "unlabeled", "nonlinear", "occlusion")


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
    """Uniform wrapper: fit(X_l, Y_l, X_u, Y_u) / predict(X, observed, times).  Baselines see no unlabelled data and
    get last-observed fill for hidden markers."""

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
        if n in BASELINES:
            from usdretarget.model import baselines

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
        elif self.semi:
            self.model.fit(X_l, Y_l, X_unlabeled=X_u, Y_unlabeled=Y_u)
        else:
            self.model.fit(X_l, Y_l)
        return self

    def predict(self, X, observed=None, times=None):
        if self.name == "mean":
            return np.tile(self.mean_, (X.shape[0], 1))
        if self.semi:
            if self.name == "generative":
                return self.model.predict(X, observed=observed, times=times)
            Xm = X if observed is None else np.where(observed, X, np.nan)
            return self.model.predict(Xm, observed=observed, times=times)
        if observed is not None:
            X = fp.last_observed_fill(X, observed)
        return self.model.predict(X)


def available(name: str) -> str | None:
    """None when the method can run here, else the reason."""
    try:
        if name in ("retargeter", "paper"):
            from usdretarget.model.retargeter import Retargeter  # noqa: F401
        elif name in BASELINES:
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
                "methods": [m[0] for m in self.methods]}

    def test_data(self, take):
        T = fp.load_take(self.root, take)
        n = T.curves.shape[0] if self.args.max_frames is None else min(self.args.max_frames, T.curves.shape[0])
        return T, n

    def draws(self, n_test):
        a = self.args
        return fp.make_draws(a.draws, self.label_take.curves.shape[0], n_test, self.pose_take.curves.shape[0],
                             max_labels=max(a.labels + [20]), n_unlabeled=a.n_unlabeled, seed=a.seed)

    def fit_predict(self, label, name, kw, seed, Xl, Yl, Xu, Yu, X, times, observed_list):
        m = Method(name, kw, seed)
        t0 = time.perf_counter()
        m.fit(Xl, Yl, Xu, Yu)
        t1 = time.perf_counter()
        preds = [m.predict(X, observed=o, times=times) for o in observed_list]
        t2 = time.perf_counter()
        self.results["timing_s"].setdefault(label, []).append([t1 - t0, t2 - t1])
        return preds

    def run_labels(self, take, nonlinear=False):
        T, n = self.test_data(take)
        X, times = T.markers[:n], T.times_s[:n]
        Y_lab, Y_pose, Y_true = self.label_take.curves, self.pose_take.curves, T.curves[:n]
        names = T.target_names
        if nonlinear:
            Y_lab = fp.nonlinear_rig(Y_lab, names)[0]
            Y_pose = fp.nonlinear_rig(Y_pose, names)[0]
            Y_true, names, _ = fp.nonlinear_rig(Y_true, names)
        noeye = fp.scored_channels(names, True)
        spread = fp.channel_spread(Y_lab, Y_pose)
        occl = None
        if "occlusion" in self.args.experiments and not nonlinear:
            occl = fp.occlusion(X, seed=self.args.seed + 1)
        key = "nonlinear" if nonlinear else "labels"
        res = self.results[key].setdefault(take, {})
        ores = self.results["occlusion"].setdefault(take, {}) if occl is not None else None
        draws = self.draws(n)
        for l in self.args.labels:
            for label, name, kw in self.methods:
                cell = {"rms": [], "rms_noeye": [], "rel": [], "rel_noeye": []}
                ocell = {"complete": [], "occluded": [], "complete_noeye": [], "occluded_noeye": []}
                for k, d in enumerate(draws):
                    li = d.labels[:l]
                    scored = np.ones(n, dtype=bool)
                    scored[d.unlabeled_source] = False
                    do_occl = occl is not None and l in self.args.occlusion_labels
                    obs_list = [None] + ([occl[0]] if do_occl else [])
                    preds = self.fit_predict(label, name, kw, self.args.seed + k, self.label_take.markers[li],
                                             Y_lab[li], X[d.unlabeled_source], Y_pose[d.unlabeled_target], X, times,
                                             obs_list)
                    P = preds[0]
                    cell["rms"].append(fp.rms(P[scored], Y_true[scored]))
                    cell["rms_noeye"].append(fp.rms(P[scored], Y_true[scored], noeye))
                    cell["rel"].append(fp.relative_rms(P[scored], Y_true[scored], spread))
                    cell["rel_noeye"].append(fp.relative_rms(P[scored][:, noeye], Y_true[scored][:, noeye],
                                                             spread[noeye]))
                    if do_occl:
                        hf = occl[1] & scored
                        ocell["complete"].append(fp.rms(P[hf], Y_true[hf]))
                        ocell["occluded"].append(fp.rms(preds[1][hf], Y_true[hf]))
                        ocell["complete_noeye"].append(fp.rms(P[hf], Y_true[hf], noeye))
                        ocell["occluded_noeye"].append(fp.rms(preds[1][hf], Y_true[hf], noeye))
                res.setdefault(label, {})[str(l)] = cell
                if ores is not None and ocell["complete"]:
                    ores.setdefault(label, {})[str(l)] = ocell
                log.info("%s %s l=%d %s: rms %.4f ± %.4f (no eyes %.4f, rel %.3f)", key, take, l, label,
                         np.mean(cell["rms"]), mean_se(cell["rms"])["se"], np.mean(cell["rms_noeye"]),
                         np.mean(cell["rel"]))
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


if True:  # keep the summary code at module level (used by Runner and --merge)
    def summarise(results):
        """Per cell mean ± SE and the paired comparison of each method with the best baseline of that cell."""
        self_results = results
        summ = {}
        for exp, metric_keys in (("labels", ("rms", "rms_noeye")), ("nonlinear", ("rel", "rel_noeye"))):
            for take, by_method in self_results.get(exp, {}).items():
                for metric in metric_keys:
                    ls = sorted({int(x) for cells in by_method.values() for x in cells})
                    for l in ls:
                        cells = {m: c[str(l)][metric] for m, c in by_method.items() if str(l) in c}
                        base = {m: v for m, v in cells.items() if m.split("(")[0] in BASELINES}
                        best = min(base, key=lambda m: np.mean(base[m])) if base else None
                        row = {m: mean_se(v) for m, v in cells.items()}
                        for m, v in cells.items():
                            if best and m.split("(")[0] in SEMI_SUPERVISED and len(v) == len(base[best]):
                                row[m]["vs_best_baseline"] = {"baseline": best, **paired(v, base[best])}
                        summ.setdefault(exp, {}).setdefault(take, {}).setdefault(metric, {})[str(l)] = row
        for take, by_method in self_results.get("occlusion", {}).items():
            for m, cells in by_method.items():
                for l, c in cells.items():
                    if c["complete"]:
                        summ.setdefault("occlusion", {}).setdefault(take, {}).setdefault(m, {})[l] = {
                            "complete": mean_se(c["complete"]), "occluded": mean_se(c["occluded"]),
                            "ratio": float(np.mean(c["occluded"]) / np.mean(c["complete"])),
                            "ratio_noeye": float(np.mean(c["occluded_noeye"]) / np.mean(c["complete_noeye"]))}
        for take, by_method in self_results.get("unlabeled", {}).items():
            for m, cells in by_method.items():
                for c, v in cells.items():
                    summ.setdefault("unlabeled", {}).setdefault(take, {}).setdefault(m, {})[c] = mean_se(v["rms"])
        timing = {m: {"fit_s": float(np.mean([t[0] for t in v])), "predict_s": float(np.mean([t[1] for t in v]))}
                  for m, v in self_results.get("timing_s", {}).items()}
        timing.update(self_results.get("timing_merged", {}))
        return summ, timing



# ----------------------------------------------------------------------------------------------- reporting
def print_tables(summ: dict, file=sys.stdout):
    for exp in ("labels", "nonlinear"):
        for take, metrics in summ.get(exp, {}).items():
            for metric, by_l in metrics.items():
                methods = sorted({m for row in by_l.values() for m in row}, key=_order)
                print(f"\n{exp} · {take} · {metric}  (mean ± SE over draws; ratio = vs best baseline, wins/n, p)",
                      file=file)
                print(f"{'l':>4} " + " ".join(f"{m[:22]:>22}" for m in methods), file=file)
                for l in sorted(by_l, key=int):
                    row = by_l[l]
                    cells = []
                    for m in methods:
                        if m not in row:
                            cells.append(f"{'':>22}")
                            continue
                        s = f"{row[m]['mean']:.4f}±{row[m]['se']:.4f}"
                        vb = row[m].get("vs_best_baseline")
                        if vb:
                            s += f" {vb['ratio']:.2f}"
                        cells.append(f"{s:>22}")
                    print(f"{l:>4} " + " ".join(cells), file=file)
                for l in sorted(by_l, key=int):
                    for m in methods:
                        vb = by_l[l].get(m, {}).get("vs_best_baseline")
                        if vb:
                            print(f"     l={l} {m}: {vb['ratio']:.3f} of {vb['baseline']}, wins {vb['wins']}/{vb['n']},"
                                  f" p={vb.get('p', float('nan')):.2g}", file=file)
    for take, by_m in summ.get("occlusion", {}).items():
        print(f"\nocclusion · {take}  (RMS on the occluded frames: complete → occluded, ratio; no-eyes ratio)", file=file)
        for m in sorted(by_m, key=_order):
            for l, c in sorted(by_m[m].items(), key=lambda x: int(x[0])):
                print(f"  {m[:30]:>30} l={l:>2}: {c['complete']['mean']:.4f} → {c['occluded']['mean']:.4f}"
                      f"  ×{c['ratio']:.3f}  (no eyes ×{c['ratio_noeye']:.3f})", file=file)
    for take, by_m in summ.get("unlabeled", {}).items():
        print(f"\nunlabelled count · {take} · l=20 (RMS)", file=file)
        for m in sorted(by_m, key=_order):
            print(f"  {m[:30]:>30}: " + "  ".join(f"{c}: {v['mean']:.4f}±{v['se']:.4f}"
                                                 for c, v in sorted(by_m[m].items(), key=lambda x: int(x[0]))),
                  file=file)


def markdown_tables(summ: dict) -> str:
    """The labels / nonlinear tables as markdown (mean ± SE; semi-supervised cells add "×ratio wins/n" against the
    best baseline) plus occlusion and unlabelled-count tables."""
    out = []
    for exp, metrics in (("labels", ("rms", "rms_noeye")), ("nonlinear", ("rel", "rel_noeye"))):
        for take, by_metric in summ.get(exp, {}).items():
            for metric in metrics:
                by_l = by_metric.get(metric, {})
                methods = sorted({m for row in by_l.values() for m in row}, key=_order)
                out.append(f"\n**{exp} · {take} · {metric}**\n")
                out.append("| l | " + " | ".join(methods) + " |")
                out.append("|---" * (len(methods) + 1) + "|")
                for l in sorted(by_l, key=int):
                    cells = []
                    for m in methods:
                        c = by_l[l].get(m)
                        if c is None:
                            cells.append("")
                            continue
                        txt = f"{c['mean']:.4f} ± {c['se']:.4f}"
                        vb = c.get("vs_best_baseline")
                        if vb:
                            txt += f" (×{vb['ratio']:.2f} {vb['wins']}/{vb['n']}, p={vb.get('p', float('nan')):.1g})"
                        cells.append(txt)
                    out.append(f"| {l} | " + " | ".join(cells) + " |")
    for take, by_m in summ.get("occlusion", {}).items():
        out.append(f"\n**occlusion · {take}** (RMS on the occluded frames)\n")
        out.append("| method | l | complete | occluded | ratio | ratio, no eyes |")
        out.append("|---|---|---|---|---|---|")
        for m in sorted(by_m, key=_order):
            for l, c in sorted(by_m[m].items(), key=lambda x: int(x[0])):
                out.append(f"| {m} | {l} | {c['complete']['mean']:.4f} | {c['occluded']['mean']:.4f} | "
                           f"{c['ratio']:.3f} | {c['ratio_noeye']:.3f} |")
    for take, by_m in summ.get("unlabeled", {}).items():
        out.append(f"\n**unlabelled points per space · {take} · l = 20** (RMS)\n")
        counts = sorted({int(c) for v in by_m.values() for c in v})
        out.append("| method | " + " | ".join(str(c) for c in counts) + " |")
        out.append("|---" * (len(counts) + 1) + "|")
        for m in sorted(by_m, key=_order):
            out.append(f"| {m} | " + " | ".join(f"{by_m[m][str(c)]['mean']:.4f} ± {by_m[m][str(c)]['se']:.4f}"
                                             if str(c) in by_m[m] else "" for c in counts) + " |")
    return "\n".join(out) + "\n"


def _order(m: str) -> int:
    base = m.split("(")[0]
    return ALL_METHODS.index(base) if base in ALL_METHODS else len(ALL_METHODS)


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--takes", default=",".join(fp.REPORT_TAKES),
                    help="test takes (tune only on 'facial'; report on S07-001,S88-001)")
    ap.add_argument("--methods", default=",".join(ALL_METHODS), help="comma list; name(key=value,...) overrides")
    ap.add_argument("--labels", default="5,10,20,40", help="comma list of l")
    ap.add_argument("--draws", type=int, default=20)
    ap.add_argument("--experiments", default=",".join(EXPERIMENTS))
    ap.add_argument("--occlusion-labels", default="20", help="l values at which the occlusion is scored")
    ap.add_argument("--unlabeled-counts", default="0,10,25,50,100")
    ap.add_argument("--n-unlabeled", type=int, default=100)
    ap.add_argument("--max-frames", type=int, default=None, help="score only the first N frames of each take")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(fp.RESULTS_DIR / "accuracy.json"))
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--merge", nargs="+", metavar="JSON", help="merge earlier runs' JSON (same seed/draws) into "
                    "--out, print the tables and plot; runs nothing")
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore", module="sklearn")
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    args.labels = [int(x) for x in args.labels.split(",") if x]
    args.occlusion_labels = [int(x) for x in args.occlusion_labels.split(",") if x]
    args.unlabeled_counts = [int(x) for x in args.unlabeled_counts.split(",") if x]
    args.experiments = [e for e in args.experiments.split(",") if e]
    for e in args.experiments:
        if e not in EXPERIMENTS:
            ap.error(f"--experiments: unknown {e!r} (known: {', '.join(EXPERIMENTS)})")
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
            for p in plot(summ, Path(args.out).parent, Path(args.out).stem):
                print("PNG:", p)
        return 0
    root = fp.facedata_root()
    if root is None:
        print("../shared/facedata not found (set USDRETARGET_FACEDATA): accuracy benchmark skipped")
        return 0
    runner = Runner(args, root)
    t0 = time.perf_counter()
    for take in [t for t in args.takes.split(",") if t]:
        if "labels" in args.experiments or "occlusion" in args.experiments:
            runner.run_labels(take)
        if "nonlinear" in args.experiments:
            runner.run_labels(take, nonlinear=True)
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
        for p in plot(summ, out.parent, out.stem):
            print("PNG:", p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
