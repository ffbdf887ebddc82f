import numpy as np
import pytest

from usdretarget.model.validation import (
    check_array,
    check_finite,
    check_mask,
    check_matrix,
    check_positive_int,
    check_random_state,
    check_same_rows,
    check_vector,
)


def test_check_array_converts_and_passes_clean_input():
    out = check_array([[1, 2], [3, 4]], "X")
    assert out.dtype == np.float64 and out.shape == (2, 2)


@pytest.mark.parametrize("bad, word", [(np.nan, "NaN"), (np.inf, "inf"), (-np.inf, "inf")])
def test_non_finite_names_argument_and_position(bad, word):
    X = np.zeros((3, 4))
    X[2, 1] = bad
    with pytest.raises(ValueError, match=rf"X_train .*{word}.*\(2, 1\)"):
        check_array(X, "X_train")


def test_finite_false_allows_nan():
    X = np.array([[np.nan, 1.0]])
    assert np.isnan(check_array(X, "X", finite=False)[0, 0])


def test_dimension_rows_and_columns():
    with pytest.raises(ValueError, match="Y must be 2-D"):
        check_array(np.zeros(3), "Y")
    with pytest.raises(ValueError, match="U needs at least 9 row"):
        check_matrix(np.zeros((4, 2)), "U", min_rows=9)
    with pytest.raises(ValueError, match="Z must have 3 column"):
        check_matrix(np.zeros((4, 2)), "Z", n_cols=3)
    with pytest.raises(ValueError, match="X has no columns"):
        check_matrix(np.zeros((4, 0)), "X")
    with pytest.raises(ValueError, match="theta must have length 3"):
        check_vector([1.0, 2.0], "theta", size=3)
    with pytest.raises(ValueError, match="could not be converted"):
        check_array([["a", "b"]], "names")


def test_check_finite_direct():
    check_finite(np.ones(3), "v")
    with pytest.raises(ValueError, match="v contains 2 non-finite"):
        check_finite(np.array([np.nan, 1.0, np.inf]), "v")


def test_same_rows_and_ints():
    with pytest.raises(ValueError, match="X_l and Y_l must have the same number of rows, got 3 and 4"):
        check_same_rows(np.zeros((3, 1)), np.zeros((4, 1)), "X_l", "Y_l")
    assert check_positive_int(np.int64(3), "k") == 3
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="n_neighbors"):
            check_positive_int(bad, "n_neighbors")


def test_mask_shape_and_dtype():
    m = check_mask(np.array([[1, 0]]), "observed", (1, 2))
    assert m.dtype == bool and m.tolist() == [[True, False]]
    with pytest.raises(ValueError, match=r"observed must have shape \(2, 2\)"):
        check_mask(np.ones((1, 2), bool), "observed", (2, 2))
    with pytest.raises(ValueError, match="observed must be a boolean mask"):
        check_mask(np.full((1, 2), 0.5), "observed", (1, 2))


def test_random_state():
    a = check_random_state(3).standard_normal(4)
    b = check_random_state(3).standard_normal(4)
    assert np.array_equal(a, b)
    g = np.random.default_rng(0)
    assert check_random_state(g) is g
    with pytest.raises(ValueError, match="random_state"):
        check_random_state("seed")
