"""The one batched solve (selector.linalg.solve): small stacks (inverse in the same LU) and the
large-N path (one LU per member, LAPACK condition estimate), against numpy and an exact
condition number computed in the test from the inverse."""

import numpy as np
import pytest

from selector.linalg import LARGE_N, RCOND_MIN, solve


def exact_rcond(M):
    # the equilibration of the docstring, written again: max-abs rows, then columns
    r = np.abs(M).max(axis=1, keepdims=True)
    Ms = M / r
    Ms = Ms / np.abs(Ms).max(axis=0, keepdims=True)
    return 1 / (np.abs(Ms).sum(axis=0).max() * np.abs(np.linalg.inv(Ms)).sum(axis=0).max())


@pytest.mark.parametrize("n", [8, LARGE_N - 1, LARGE_N, LARGE_N + 40])
def test_solve_matches_numpy_and_the_exact_condition_number(n):
    rng = np.random.default_rng(n)
    M = rng.normal(size=(3, n, n)) + 1j * rng.normal(size=(3, n, n))
    M[1] = M[1].real                                  # a real member (s = 0) in a complex stack
    M[2] = M[2] @ np.diag(np.logspace(0, -8, n))      # badly scaled columns
    R = rng.normal(size=(n, 2))
    X, rc = solve(M, R)
    for i in range(3):
        ref = np.linalg.solve(M[i], R)
        assert np.allclose(X[i], ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())
        # the estimate (large N) is within a small factor of the exact value
        assert exact_rcond(M[i]) / 3 <= rc[i] <= 3 * exact_rcond(M[i])


@pytest.mark.parametrize("n", [8, LARGE_N + 4])
def test_a_singular_member_is_flagged_not_raised(n):
    rng = np.random.default_rng(7)
    M = rng.normal(size=(2, n, n))
    M[1, :, 0] = M[1, :, 1]                           # two equal columns
    X, rc = solve(M, np.ones((n, 1)))
    assert np.isfinite(X[0]).all() and rc[0] > RCOND_MIN
    assert rc[1] < RCOND_MIN


def test_large_path_without_condition():
    rng = np.random.default_rng(3)
    n = LARGE_N + 1
    M = rng.normal(size=(n, n)) + np.eye(n) * n
    X, rc = solve(M[None], np.eye(n)[None, :, :2], condition=False)
    assert rc is None and np.allclose(M @ X[0], np.eye(n)[:, :2], atol=1e-12)


def test_the_equilibration_scaling_is_numpys_complex_division_bit_for_bit():
    # _scale multiplies both parts by 1/d where that is exact; numpy's division is the reference,
    # on magnitudes from subnormal to huge, exact zeros, and the -0 / inf cases it hands back
    from selector.linalg import _scale
    rng = np.random.default_rng(11)
    shape = (3, 5, 4)
    A = rng.normal(size=shape) * 10.0 ** rng.integers(-310, 300, shape) \
        + 1j * rng.normal(size=shape) * 10.0 ** rng.integers(-310, 300, shape)
    A.real[rng.random(shape) < 0.3] = 0.0
    A.imag[rng.random(shape) < 0.3] = 0.0
    odd = A.copy()
    odd.real[0, 0, 0], odd.imag[1, 2, 3], odd.imag[2, 1, 0] = -0.0, np.inf, -0.0
    for M in (A, odd):
        for d in (np.abs(M).max(axis=-1, keepdims=True), np.abs(M).max(axis=-2, keepdims=True)):
            d = np.where(d > 0, d, 1.0)
            with np.errstate(all="ignore"):         # inf parts, subnormal scales
                ref = (M / d).view(np.uint64)
                assert np.array_equal(_scale(M, d).view(np.uint64), ref)
                out = M.copy()
                _scale(out, d, out=out)
                assert np.array_equal(out.view(np.uint64), ref)


@pytest.mark.parametrize("n", [1, 2, 7, 26])
def test_the_equilibration_max_abs_is_numpys_reduction(n):
    # halving pairwise maxima against numpy's max over the axis, NaN included
    from selector.linalg import _max_abs
    rng = np.random.default_rng(n)
    A = rng.normal(size=(3, n, n)) + 1j * rng.normal(size=(3, n, n))
    A[rng.random(A.shape) < 0.5] = 0.0
    A[2, n - 1, 0] = np.nan
    for axis in (-1, -2):
        got, ref = _max_abs(A, axis), np.abs(A).max(axis=axis, keepdims=True)
        assert got.shape == ref.shape and np.array_equal(got, ref, equal_nan=True)
