"""Write the legacy-model fixtures of ``test_legacy_models.py``: small fitted models of both families saved as
an npz (``Retargeter.save``) and a model layer (``save_retargeter``), with the predictions they gave when written.

Run once with the version whose files must keep loading (it was run before the model-family packages were
introduced); the test only reads what this wrote.  Synthetic data, fixed seeds: rows are frames.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def synthetic(seed: int = 0, l: int = 12, m: int = 40, n: int = 30, dx: int = 9, dy: int = 4):
    """Labelled pairs, unlabelled frames/poses and a 20-frame test shot with occlusions (NaN)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(2, dx))
    B = rng.normal(size=(2, dy))

    def latent(k):
        t = np.linspace(0, 4 * np.pi, k)
        return np.column_stack([np.sin(t), np.cos(0.5 * t)]) + 0.05 * rng.normal(size=(k, 2))

    Zl, Zu, Zv, Zt = latent(l), latent(m), latent(n), latent(20)
    X_l, Y_l = np.tanh(Zl @ A), 0.5 + 0.4 * np.tanh(Zl @ B)
    X_u = np.tanh(Zu @ A)
    Y_u = 0.5 + 0.4 * np.tanh(Zv @ B)
    X_t = np.tanh(Zt @ A) + 0.01 * rng.normal(size=(20, dx))
    X_t[5:9, 0:3] = np.nan  # one marker hidden for four frames
    X_t[12, 3:6] = np.nan
    return X_l, Y_l, X_u, Y_u, X_t


CONFIGS = {
    "generative": {"random_state": 0},
    "sgplvm": {"config": "sgplvm", "latent_dim": 3, "n_neighbors": 5, "n_unlabeled": 20, "max_iter": 30,
               "random_state": 0},
}


def main() -> None:
    from usdretarget import Retargeter
    from usdretarget.usd.model_io import save_retargeter

    X_l, Y_l, X_u, Y_u, X_t = synthetic()
    src = [f"m{k // 3}.{'xyz'[k % 3]}" for k in range(X_l.shape[1])]
    tgt = [f"p{k}" for k in range(Y_l.shape[1])]
    out = {"X_t": X_t}
    for family, kw in CONFIGS.items():
        r = Retargeter(**kw).fit(X_l, Y_l, X_u, Y_u, source_names=src, target_names=tgt)
        r.save(HERE / f"legacy_{family}.npz")
        save_retargeter(HERE / f"legacy_{family}.usda", r, input_hash="legacy-fixture", meters_per_unit=1.0)
        for mode in ("online", "independent", "offline"):
            r.set_params(mode=mode)
            Y, std = r.predict(X_t, return_std=True)
            out[f"{family}.{mode}.Y"], out[f"{family}.{mode}.std"] = Y, std
        r.set_params(mode="online")
        known = np.array([True, False, True, False])
        out[f"{family}.pose"] = r.complete_pose(np.array([0.7, 0.0, 0.3, 0.0]), known)
    np.savez(HERE / "legacy_expected.npz", **out)


if __name__ == "__main__":
    main()
