"""Models saved by the version before the model-family packages still load and predict the same.

The fixtures in ``data/`` were written by ``data/make_fixtures.py`` with that version: for each family an npz
(``Retargeter.save``) and a model layer (``save_retargeter``), and the predictions (means and stds per mapping mode,
a posing completion) it gave on an occluded test shot.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from usdretarget import Retargeter
from usdretarget.usd.model_io import load_retargeter

DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="module")
def expected():
    with np.load(DATA / "legacy_expected.npz") as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize("family", ["generative", "sgplvm"])
@pytest.mark.parametrize("kind", ["npz", "usda"])
def test_legacy_model_reproduces_its_predictions(family, kind, expected):
    path = DATA / f"legacy_{family}.{kind}"
    r = Retargeter.load(path) if kind == "npz" else load_retargeter(path, meters_per_unit=1.0)
    assert r.family_ == family
    X_t = expected["X_t"]
    assert np.isnan(X_t).any()  # the shot has occlusions
    for mode in ("online", "independent", "offline"):
        r.set_params(mode=mode)
        Y, std = r.predict(X_t, return_std=True)
        np.testing.assert_allclose(Y, expected[f"{family}.{mode}.Y"], rtol=1e-9, atol=1e-10, err_msg=mode)
        np.testing.assert_allclose(std, expected[f"{family}.{mode}.std"], rtol=1e-9, atol=1e-10, err_msg=mode)
    r.set_params(mode="online")
    y = r.complete_pose(np.array([0.7, 0.0, 0.3, 0.0]), np.array([True, False, True, False]))
    np.testing.assert_allclose(y, expected[f"{family}.pose"], rtol=1e-8, atol=1e-9)


@pytest.mark.parametrize("family", ["generative", "sgplvm"])
def test_fitting_again_reproduces_the_legacy_predictions(family, expected):
    """The fit chain is unchanged too: the same data and settings give the saved version's predictions.  The
    generative fit changed on purpose (batched leave-one-out, averaged maps, calibrated std): refitting gives
    predictions within 10 % of the saved ones' spread (its saved files still reproduce exactly, above)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_fixtures", DATA / "make_fixtures.py")
    mk = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mk)
    X_l, Y_l, X_u, Y_u, X_t = mk.synthetic()
    r = Retargeter(**mk.CONFIGS[family]).fit(X_l, Y_l, X_u, Y_u)
    for mode in ("online", "independent", "offline"):
        r.set_params(mode=mode)
        Y, std = r.predict(X_t, return_std=True)
        if family == "generative":
            saved = expected[f"{family}.{mode}.Y"]
            assert np.sqrt(np.mean((Y - saved) ** 2)) < 0.1 * saved.std(), mode
            assert std.shape == saved.shape and np.all(std >= 0)
            continue
        np.testing.assert_allclose(Y, expected[f"{family}.{mode}.Y"], rtol=1e-9, atol=1e-10, err_msg=mode)
        np.testing.assert_allclose(std, expected[f"{family}.{mode}.std"], rtol=1e-9, atol=1e-10, err_msg=mode)
