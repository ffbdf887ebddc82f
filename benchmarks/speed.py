"""Speed benchmark of the retargeting engine at the paper's size.

Training: 40 labelled pairs + 100 unlabelled source frames + 100 unlabelled target poses, dz = 8, 108 markers
(dx = 324), 52 target parameters.  Mapping: a 2000-frame shot (30 fps, 2 % of marker coordinates missing in
bursts and one frame lost entirely) in each mode.  For comparison, scikit-learn's GaussianProcessRegressor
(ARD RBF + white noise, our GPRBaseline) fit + predict on the same data, in the same run.

The data are synthetic but shaped like a real capture: 52 blend-shape weight curves (smooth, sparse, 0..1) drive
108 markers through spatially smooth per-shape displacements with a mild non-linearity (skin sliding), plus
0.2 mm marker noise, in metres; eight expression drivers mix into the 52 weights (a face moves in
coordinated groups), so the intrinsic dimension is about the paper's dz = 8.

    python benchmarks/speed.py [--frames 2000] [--repeat 3] [--no-gpr] [--out benchmarks/results/speed.json]

Prints a table and writes JSON.  Times are wall-clock seconds (best of --repeat); peak memory is the largest
traced allocation (tracemalloc) during the step, measured in a separate run of it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from usdretarget.model.retargeter import Retargeter  # noqa: E402

N_MARKERS, N_TARGETS = 108, 52


def synthetic_capture(n_frames: int, rng: np.random.Generator, offsets, neutral, mixing, *, noise=2e-4):
    """Blend-shape weight curves (n_frames, 52) and the markers they drive (n_frames, 324), metres.

    Eight expression drivers (smooth, sparse activations in time) mix into the 52 weights through a fixed sparse
    non-negative matrix (faces move in coordinated groups: intrinsic dimension ~8), plus a little independent
    motion per shape, clipped to 0..1.
    """
    t = np.arange(n_frames) / 30.0
    E = np.zeros((n_frames, mixing.shape[0]))
    for j in range(mixing.shape[0]):
        for _ in range(max(1, int(rng.poisson(t[-1] / 6.0 + 1)))):
            c, w, a = rng.uniform(0, t[-1] + 1e-9), rng.uniform(0.3, 1.5), rng.uniform(0.4, 1.0)
            E[:, j] += a * np.exp(-0.5 * ((t - c) / w) ** 2)
    jitter = 0.03 * np.sin(t[:, None] * rng.uniform(0.5, 3, N_TARGETS) + rng.uniform(0, 6.3, N_TARGETS))
    W = np.clip(E @ mixing + jitter, 0.0, 1.0)
    disp = np.einsum("ts,smc->tmc", W, offsets)
    disp = disp + 0.15 * np.tanh(disp / 0.004) * 0.004  # skin sliding: mildly non-linear
    markers = neutral[None] + disp + noise * rng.standard_normal(disp.shape)
    return W, markers.reshape(n_frames, -1)


def make_data(n_frames: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    neutral = rng.uniform(-0.08, 0.08, (N_MARKERS, 3))
    centres = rng.uniform(-0.08, 0.08, (N_TARGETS, 3))
    d2 = ((neutral[None, :, :] - centres[:, None, :]) ** 2).sum(-1)
    falloff = np.exp(-d2 / (2 * 0.03**2))  # each shape moves the markers near its centre
    offsets = falloff[:, :, None] * rng.normal(0, 0.006, (N_TARGETS, 1, 3))
    mixing = np.zeros((8, N_TARGETS))
    for s in range(N_TARGETS):
        drivers = rng.choice(8, rng.integers(1, 3), replace=False)
        mixing[drivers, s] = rng.uniform(0.5, 1.0, drivers.size)
    W_perf, X_perf = synthetic_capture(max(n_frames, 1200), rng, offsets, neutral, mixing)
    W_anim, _ = synthetic_capture(1200, rng, offsets, neutral, mixing)
    W_test, X_test = synthetic_capture(n_frames, rng, offsets, neutral, mixing)
    lab = np.sort(rng.choice(W_perf.shape[0], 40, replace=False))
    observed = np.ones_like(X_test, dtype=bool)
    for _ in range(12):  # bursts of a lost marker
        m, s = rng.integers(N_MARKERS), rng.integers(0, n_frames - 60)
        observed[s : s + rng.integers(10, 60), 3 * m : 3 * m + 3] = False
    observed[n_frames // 2] = False  # one frame lost entirely
    return {
        "X_l": X_perf[lab], "Y_l": W_perf[lab], "X_u": X_perf, "Y_u": W_anim, "labeled_index": lab,
        "X_test": np.where(observed, X_test, np.nan), "Y_test": W_test, "observed": observed,
    }


def _blas_info():
    """BLAS libraries and their default thread counts (the engine limits them to 1 around its hot loops)."""
    try:
        from threadpoolctl import threadpool_info

        return [{k: i.get(k) for k in ("internal_api", "num_threads", "version")} for i in threadpool_info()]
    except Exception:  # pragma: no cover - informational only
        return []


def timed(fn, repeat: int):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def peak_mb(fn) -> float:
    tracemalloc.start()
    try:
        fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 2**20


def rms(a, b) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-gpr", action="store_true", help="skip the scikit-learn GPR comparison")
    ap.add_argument("--generative-offline", action="store_true",
                    help="also time the generative family's offline smoother (slow: one L-BFGS-B over the shot)")
    ap.add_argument("--auto", action="store_true", help="also time latent_dim='auto' (cross-validated) training")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "speed.json"))
    args = ap.parse_args(argv)

    data = make_data(args.frames)
    T = args.frames
    rows = []
    results = {"frames": T, "labelled": 40, "unlabelled_per_space": 100, "latent_dim": 8, "markers": N_MARKERS,
               "targets": N_TARGETS, "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                                                  "numpy": np.__version__, "blas": _blas_info()}}

    def fit():
        return Retargeter(config="sgplvm", latent_dim=8, random_state=0).fit(
            data["X_l"], data["Y_l"], data["X_u"], data["Y_u"], labeled_index_x=data["labeled_index"]
        )

    t_fit, r = timed(fit, args.repeat)
    train_s = float(r.model_.info.get("seconds", np.nan))
    results["training"] = {"fit_seconds": t_fit, "train_seconds": train_s, "iterations": int(r.model_.n_iter),
                           "peak_mb": peak_mb(fit)}
    rows.append(("training (fit, all steps)", t_fit, None, results["training"]["peak_mb"], None))
    rows.append(("  of which train()", train_s, None, None, None))

    results["mapping"] = {}
    for mode in ("online", "offline", "independent"):
        r.set_params(mode=mode)
        t_map, Y = timed(lambda: r.predict(data["X_test"], data["observed"]), args.repeat)
        mem = peak_mb(lambda: r.predict(data["X_test"], data["observed"]))
        err = rms(Y, data["Y_test"])
        results["mapping"][mode] = {"seconds": t_map, "ms_per_frame": 1e3 * t_map / T, "peak_mb": mem,
                                    "rms": err}
        rows.append((f"map {T} frames, {mode}", t_map, 1e3 * t_map / T, mem, err))
    r.set_params(mode="online")

    # the default family (generative, Retargeter()) on the same data: fit (the batched leave-one-out over the
    # (σ², λ) grid dominates, then the averaged maps and the calibration) and mapping
    def fit_default():
        return Retargeter(random_state=0).fit(data["X_l"], data["Y_l"], data["X_u"], data["Y_u"],
                                              labeled_index_x=data["labeled_index"])

    t_gen_fit, rg = timed(fit_default, args.repeat)
    results["generative"] = {"fit_seconds": t_gen_fit, "averaged_maps": len(rg.model_.map_.maps), "mapping": {}}
    rows.append(("default Retargeter() fit (generative family)", t_gen_fit, None, None, None))
    for mode in ("online", "independent") + (("offline",) if args.generative_offline else ()):
        rg.set_params(mode=mode)
        t_map, Y = timed(lambda: rg.predict(data["X_test"], data["observed"]), 1 if mode == "offline" else args.repeat)
        err = rms(Y, data["Y_test"])
        results["generative"]["mapping"][mode] = {"seconds": t_map, "ms_per_frame": 1e3 * t_map / T, "rms": err}
        rows.append((f"  generative map {T} frames, {mode}", t_map, 1e3 * t_map / T, None, err))

    if not args.no_gpr:
        from usdretarget.model.baselines import GPRBaseline

        complete = ~np.isnan(data["X_test"]).any(axis=1)
        Xc = np.where(data["observed"], data["X_test"], 0.0)  # GPR cannot take missing values: holes as 0
        import warnings

        t0 = time.perf_counter()
        with warnings.catch_warnings():  # length scales at their bounds: expected with 324 ARD dimensions
            warnings.simplefilter("ignore")
            g = GPRBaseline(ard=True, n_restarts=2, random_state=0).fit(data["X_l"], data["Y_l"])
        t_gfit = time.perf_counter() - t0
        t0 = time.perf_counter()
        Yg = g.predict(Xc)
        t_gpred = time.perf_counter() - t0
        results["sklearn_gpr"] = {
            "fit_seconds": t_gfit, "predict_seconds": t_gpred, "ms_per_frame": 1e3 * t_gpred / T,
            "rms_complete_frames": rms(Yg[complete], data["Y_test"][complete]),
            "ratio_fit_to_ours": t_gfit / t_fit,
            "ratio_predict_to_online": t_gpred / results["mapping"]["online"]["seconds"],
        }
        results["rms_complete_frames_online"] = rms(r.predict(data["X_test"], data["observed"])[complete],
                                                    data["Y_test"][complete])
        rows.append(("sklearn GPR fit (40 labels)", t_gfit, None, None, None))
        rows.append((f"sklearn GPR predict {T} frames", t_gpred, 1e3 * t_gpred / T, None,
                     results["sklearn_gpr"]["rms_complete_frames"]))

    if args.auto:
        t0 = time.perf_counter()
        ra = Retargeter(config="sgplvm", latent_dim="auto", random_state=0).fit(
            data["X_l"], data["Y_l"], data["X_u"], data["Y_u"], labeled_index_x=data["labeled_index"]
        )
        t_auto = time.perf_counter() - t0
        t_map, Y = timed(lambda: ra.predict(data["X_test"], data["observed"]), 1)
        results["auto"] = {"fit_seconds": t_auto, "latent_dim": ra.latent_dim_, "online_ms_per_frame": 1e3 * t_map / T,
                           "rms": rms(Y, data["Y_test"]), "cv_rms": {str(k): v for k, v in ra.cv_results_["latent_dim"].items()}}
        rows.append((f"training latent_dim='auto' (-> {ra.latent_dim_})", t_auto, None, None, None))
        rows.append((f"map {T} frames, online, dz={ra.latent_dim_}", t_map, 1e3 * t_map / T, None, results["auto"]["rms"]))

    targets = {"training_s": 0.5, "offline_ms_per_frame": 0.5, "online_ms_per_frame": 2.0, "default_fit_s": 0.5,
               "default_mapping_ms_per_frame": 0.5}
    results["targets"] = targets
    results["meets_targets"] = {
        "training": train_s <= targets["training_s"],
        "offline": results["mapping"]["offline"]["ms_per_frame"] <= targets["offline_ms_per_frame"],
        "online": results["mapping"]["online"]["ms_per_frame"] <= targets["online_ms_per_frame"],
        "default_fit": t_gen_fit <= targets["default_fit_s"],
        "default_mapping": all(results["generative"]["mapping"][m]["ms_per_frame"]
                               <= targets["default_mapping_ms_per_frame"] for m in ("online", "independent")),
    }

    print(f"{'step':44s} {'seconds':>9s} {'ms/frame':>9s} {'peak MB':>8s} {'RMS':>8s}")
    for name, s, ms, mb, e in rows:
        fmt = lambda v, f: (format(v, f) if v is not None else "")  # noqa: E731
        print(f"{name:44s} {s:9.3f} {fmt(ms, '9.3f'):>9s} {fmt(mb, '8.1f'):>8s} {fmt(e, '8.4f'):>8s}")
    if "sklearn_gpr" in results:
        sg = results["sklearn_gpr"]
        print(f"ratios: sklearn GPR fit / our fit = {sg['ratio_fit_to_ours']:.1f}x, "
              f"GPR predict / our online mapping = {sg['ratio_predict_to_online']:.2f}x; "
              f"RMS on complete frames: ours online {results['rms_complete_frames_online']:.4f}, "
              f"GPR {sg['rms_complete_frames']:.4f} (blend-shape weights 0..1)")
    print("targets met:", results["meets_targets"])
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
