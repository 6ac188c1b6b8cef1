"""Kernels through the compiled API: normalisation, gradient, compact support, and the
double-precision mapping of the f2py wrapper."""
import math

import numpy as np
import pytest

KERNELS = {"cubic_spline": 2.0, "quintic_spline": 3.0, "wendland_c2": 2.0}


def kernel(api, name, dim, r, h):
    r = np.ascontiguousarray(r, dtype=np.float64).ravel()
    w, dwdr, status = api.api_kernel_values(name, dim, r, h)
    assert status == 0
    return w, dwdr


def pair_row(api, name, dim, seed, n):
    """h, r and the full pair row's W and (dW/dr)/r for n pairs: smoothing lengths over a factor
    of 3 and distances from 0 (coincident) to just past the support, q in [0, 1.1 kappa]."""
    h = np.random.default_rng(seed).uniform(0.5, 1.5, n)
    r = h * np.linspace(0.0, 1.1 * KERNELS[name], n)
    w, factor, status = api.api_pair_kernel_row(name, dim, r, h)
    assert status == 0
    return h, r, w, factor


def test_wrapper_returns_double_precision(api):
    # W(0) of the 1D cubic spline is 2/3 / h: a float32 mapping would give 0.6666666865.
    w, dwdr, status = api.api_kernel("cubic_spline", 1, 0.0, 1.0)
    assert status == 0
    assert w == 2.0 / 3.0
    assert dwdr == 0.0


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_kernel_integrates_to_one(api, name, dim):
    # Lattice sum of W over a fine grid centred on the particle: sum W dx^d -> 1.
    h = 0.7
    kappa = KERNELS[name]
    n_per_h = {1: 400, 2: 60, 3: 24}[dim]
    dx = h / n_per_h
    m = int(math.ceil(kappa * n_per_h)) + 1
    axis = dx * np.arange(-m, m + 1)
    grids = np.meshgrid(*([axis] * dim), indexing="ij")
    r = np.sqrt(sum(g**2 for g in grids))
    w, _ = kernel(api, name, dim, r, h)
    integral = w.sum() * dx**dim
    assert abs(integral - 1.0) < 1e-6, integral


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_gradient_matches_finite_difference(api, name, dim):
    h = 1.3
    r = np.linspace(0.01, KERNELS[name] * h - 0.01, 400)
    step = 1e-6
    w_plus, _ = kernel(api, name, dim, r + step, h)
    w_minus, _ = kernel(api, name, dim, r - step, h)
    _, dwdr = kernel(api, name, dim, r, h)
    numeric = (w_plus - w_minus) / (2 * step)
    scale = np.abs(dwdr).max()
    assert np.abs(numeric - dwdr).max() < 1e-6 * scale


@pytest.mark.parametrize("name", KERNELS)
def test_compact_support_positive_and_decreasing(api, name):
    h = 0.5
    kappa = KERNELS[name]
    r = np.linspace(0.0, 1.5 * kappa * h, 3001)
    w, dwdr = kernel(api, name, 3, r, h)
    inside = r < kappa * h
    assert np.all(w[~inside] == 0.0) and np.all(dwdr[~inside] == 0.0)
    assert np.all(w[inside] > 0.0)
    assert np.all(np.diff(w[inside]) <= 0.0)
    assert np.all(dwdr[inside] <= 0.0)


def test_quintic_gradient_inside_q_below_one(api):
    # The Liu & Liu code's quintic gradient is wrong for q <= 1; ours must match the
    # derivative of W there: dW/dq = sigma [-5 (3-q)^4 + 30 (2-q)^4 - 75 (1-q)^4], 1D sigma=1/120h.
    h = 1.0
    q = np.array([0.1, 0.5, 0.9])
    _, dwdr = kernel(api, "quintic_spline", 1, q * h, h)
    expected = (-5 * (3 - q) ** 4 + 30 * (2 - q) ** 4 - 75 * (1 - q) ** 4) / 120.0
    np.testing.assert_allclose(dwdr, expected, rtol=1e-13)


def test_unknown_kernel_is_refused(api):
    *_, status = api.api_kernel("gaussian", 1, 0.0, 1.0)
    assert status == 2


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_pair_row_matches_the_kernel(api, name, dim):
    # The pair lists' kernel values (one routine a row of pairs, its own arithmetic for the
    # cubic spline) agree with the kernel function: W and (dW/dr)/r to 1e-13 relative, over
    # q in [0, 2.2] and smoothing lengths over a factor of 3; coincident pairs get a zero gradient.
    h, r, w, factor = pair_row(api, name, dim, seed=7, n=400)
    for k in range(0, 400, 7):
        w_ref, dwdr_ref = kernel(api, name, dim, [r[k]], h[k])
        scale = kernel(api, name, dim, [0.0], h[k])[0][0]
        assert abs(w[k] - w_ref[0]) <= 1e-13 * scale
        if r[k] > 0.0:
            assert abs(factor[k] - dwdr_ref[0] / r[k]) <= 1e-13 * scale / h[k] ** 2 * 10.0
        else:
            assert factor[k] == 0.0
    assert np.all(w[r >= KERNELS[name] * h] == 0.0) and np.all(factor[r >= KERNELS[name] * h] == 0.0)
    assert api.api_pair_kernel_row("no_such_kernel", dim, r, h)[2] != 0


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_gradient_row_gives_the_pair_rows_gradients(api, name, dim):
    # Pair lists that store no W (a run whose sums read only gradients) take their gradient
    # factors from a second row routine: bit for bit those of the full row, zero at r = 0.
    h, r, _, factor = pair_row(api, name, dim, seed=11, n=300)
    gradient_only, status = api.api_pair_gradient_row(name, dim, r, h)
    assert status == 0
    assert np.array_equal(gradient_only, factor)
    assert gradient_only[0] == 0.0 and np.any(gradient_only != 0.0)
    assert api.api_pair_gradient_row("no_such_kernel", dim, r, h)[1] != 0
    assert api.api_pair_gradient_row(name, dim, r, -h)[1] != 0
