"""Tests for the exact Riemann solver in pysph_fortran/riemann.py.

riemann.py is loaded directly from its file path so these tests run whether
or not the compiled pysph_fortran extension (imported by the package
__init__) has been built.

Reference values: Toro, "Riemann Solvers and Numerical Methods for Fluid
Dynamics", Table 4.2 (tests 1-3), and the Liu & Liu SPH shock tube.
"""

import importlib.util
import pathlib

import numpy as np
import pytest

_RIEMANN_PATH = pathlib.Path(__file__).resolve().parents[1] / "pysph_fortran" / "riemann.py"
_spec = importlib.util.spec_from_file_location("pysph_fortran_riemann", _RIEMANN_PATH)
riemann = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(riemann)

star_state = riemann.star_state
exact_solution = riemann.exact_solution
wave_positions = riemann.wave_positions
l1_density_error = riemann.l1_density_error

GAMMA = 1.4
LIU_LEFT, LIU_RIGHT = (1.0, 0.0, 1.0), (0.25, 0.0, 0.1795)
SOD_LEFT, SOD_RIGHT = (1.0, 0.0, 1.0), (0.125, 0.0, 0.1)
TORO2_LEFT, TORO2_RIGHT = (1.0, -2.0, 0.4), (1.0, 2.0, 0.4)
TORO3_LEFT, TORO3_RIGHT = (1.0, 0.0, 1000.0), (1.0, 0.0, 0.01)


# 1. Liu & Liu and Sod shock tubes: star states (p*, u*, rho*_L, rho*_R) ------

@pytest.mark.parametrize("left, right, expected", [
    pytest.param(LIU_LEFT, LIU_RIGHT, (0.42935, 0.67310, 0.54666, 0.45733), id="liu_shock_tube"),
    pytest.param(SOD_LEFT, SOD_RIGHT, (0.30313, 0.92745, 0.42632, 0.26557), id="sod"),
])
def test_star_state(left, right, expected):
    p, u, rho_l, rho_r = star_state(left, right, GAMMA)
    rel = 2e-4
    assert p == pytest.approx(expected[0], rel=rel)
    assert u == pytest.approx(expected[1], rel=rel)
    assert rho_l == pytest.approx(expected[2], rel=rel)
    assert rho_r == pytest.approx(expected[3], rel=rel)


# 2. Liu & Liu and Sod shock tubes: wave positions ----------------------------

def test_liu_shock_tube_wave_positions():
    waves = wave_positions(0.2, LIU_LEFT, LIU_RIGHT, GAMMA, x0=0.0)
    assert {"left_head", "left_tail", "contact", "right_shock"} == set(waves)
    assert waves["contact"] == pytest.approx(0.1346, abs=5e-4)
    assert waves["right_shock"] == pytest.approx(0.2969, abs=5e-4)


def test_sod_wave_positions():
    waves = wave_positions(0.2, SOD_LEFT, SOD_RIGHT, GAMMA, x0=0.5)
    tol = 5e-4
    assert waves["left_head"] == pytest.approx(0.2634, abs=tol)
    assert waves["left_tail"] == pytest.approx(0.4859, abs=tol)
    assert waves["contact"] == pytest.approx(0.6855, abs=tol)
    assert waves["right_shock"] == pytest.approx(0.8504, abs=tol)


# 3. Toro tests 2 and 3 -------------------------------------------------------

def test_toro_123_problem():
    p, u, rho_l, rho_r = star_state(TORO2_LEFT, TORO2_RIGHT, GAMMA)
    # Toro Table 4.2 quotes p* = 0.00189 (5 decimal places).
    assert p == pytest.approx(0.00189, abs=1e-5)
    assert abs(u) < 1e-5
    # Symmetric data must give symmetric star densities and waves.
    assert rho_l == pytest.approx(rho_r, rel=1e-12)
    waves = wave_positions(0.15, TORO2_LEFT, TORO2_RIGHT, GAMMA)
    assert set(waves) == {"left_head", "left_tail", "contact", "right_head", "right_tail"}
    assert waves["left_head"] == pytest.approx(-waves["right_head"], rel=1e-12)
    assert waves["left_tail"] == pytest.approx(-waves["right_tail"], rel=1e-12)


def test_toro_test3_strong_blast():
    p, u, _, _ = star_state(TORO3_LEFT, TORO3_RIGHT, GAMMA)
    assert p == pytest.approx(460.894, rel=1e-4)
    assert u == pytest.approx(19.5975, rel=1e-4)


# 4. Structure of the sampled solution ---------------------------------------

@pytest.mark.parametrize("left,right,x0", [(SOD_LEFT, SOD_RIGHT, 0.5),
                                           (LIU_LEFT, LIU_RIGHT, 0.0)])
def test_constant_outside_waves(left, right, x0):
    t = 0.2
    waves = wave_positions(t, left, right, GAMMA, x0=x0)
    x_left = np.linspace(waves["left_head"] - 1.0, waves["left_head"] - 1e-6, 50)
    x_right = np.linspace(waves["right_shock"] + 1e-6, waves["right_shock"] + 1.0, 50)
    sol_l = exact_solution(x_left, t, left, right, GAMMA, x0=x0)
    sol_r = exact_solution(x_right, t, left, right, GAMMA, x0=x0)
    for name, index in (("rho", 0), ("u", 1), ("p", 2)):
        np.testing.assert_array_equal(sol_l[name], left[index])
        np.testing.assert_array_equal(sol_r[name], right[index])
    np.testing.assert_allclose(sol_l["e"], left[2] / ((GAMMA - 1) * left[0]), rtol=1e-14)


def test_star_region_values_between_waves():
    t = 0.2
    p_s, u_s, rho_sl, rho_sr = star_state(SOD_LEFT, SOD_RIGHT, GAMMA)
    waves = wave_positions(t, SOD_LEFT, SOD_RIGHT, GAMMA, x0=0.5)
    x_sl = np.linspace(waves["left_tail"] + 1e-6, waves["contact"] - 1e-6, 20)
    x_sr = np.linspace(waves["contact"] + 1e-6, waves["right_shock"] - 1e-6, 20)
    sol_l = exact_solution(x_sl, t, SOD_LEFT, SOD_RIGHT, GAMMA, x0=0.5)
    sol_r = exact_solution(x_sr, t, SOD_LEFT, SOD_RIGHT, GAMMA, x0=0.5)
    np.testing.assert_array_equal(sol_l["rho"], rho_sl)
    np.testing.assert_array_equal(sol_r["rho"], rho_sr)
    for sol in (sol_l, sol_r):
        np.testing.assert_array_equal(sol["u"], u_s)
        np.testing.assert_array_equal(sol["p"], p_s)


@pytest.mark.parametrize("left,right", [(SOD_LEFT, SOD_RIGHT), (TORO2_LEFT, TORO2_RIGHT)])
def test_continuous_across_rarefaction_edges(left, right):
    t, eps = 0.2, 1e-9
    waves = wave_positions(t, left, right, GAMMA)
    edges = [waves[k] for k in ("left_head", "left_tail", "right_head", "right_tail")
             if k in waves]
    for edge in edges:
        sol = exact_solution(np.array([edge - eps, edge + eps]), t, left, right, GAMMA)
        for name in ("rho", "u", "p"):
            jump = abs(sol[name][1] - sol[name][0])
            # The profile is Lipschitz across a fan edge, so the jump over
            # 2*eps must be O(eps), far below any discontinuity.
            assert jump < 1e-6, (edge, name, jump)
    # Inside the fan the profile is monotone (expansion): density falls
    # from the head to the tail of a left rarefaction.
    x_fan = np.linspace(waves["left_head"], waves["left_tail"], 200)
    rho_fan = exact_solution(x_fan, t, left, right, GAMMA)["rho"]
    assert np.all(np.diff(rho_fan) < 0)


@pytest.mark.parametrize("left,right", [(SOD_LEFT, SOD_RIGHT),
                                        (LIU_LEFT, LIU_RIGHT),
                                        (TORO3_LEFT, TORO3_RIGHT)])
def test_rankine_hugoniot_across_right_shock(left, right):
    t = 1.0
    p_s, u_s, _, rho_sr = star_state(left, right, GAMMA)
    waves = wave_positions(t, left, right, GAMMA, x0=0.0)
    s = waves["right_shock"] / t
    rho_r, u_r, p_r = right
    # Mass flux through the shock in its own frame.
    mass_ahead = rho_r * (u_r - s)
    mass_behind = rho_sr * (u_s - s)
    assert mass_behind == pytest.approx(mass_ahead, rel=1e-10)
    # Momentum flux as an extra check of consistency.
    mom_ahead = rho_r * (u_r - s) ** 2 + p_r
    mom_behind = rho_sr * (u_s - s) ** 2 + p_s
    assert mom_behind == pytest.approx(mom_ahead, rel=1e-10)
    # The sampled field just either side of the shock has these states.
    sol = exact_solution(np.array([s * t - 1e-9, s * t + 1e-9]), t, left, right, GAMMA)
    assert sol["rho"][0] == rho_sr and sol["rho"][1] == rho_r


def test_scalar_and_shape_preserved():
    x = np.linspace(0.0, 1.0, 12).reshape(3, 4)
    sol = exact_solution(x, 0.2, SOD_LEFT, SOD_RIGHT, GAMMA, x0=0.5)
    assert all(sol[k].shape == (3, 4) for k in ("rho", "u", "p", "e"))
    np.testing.assert_allclose(sol["e"], sol["p"] / ((GAMMA - 1) * sol["rho"]), rtol=1e-14)


# 5. Bad input ---------------------------------------------------------------

@pytest.mark.parametrize("left,right", [
    ((0.0, 0.0, 1.0), SOD_RIGHT),       # zero density
    ((-1.0, 0.0, 1.0), SOD_RIGHT),      # negative density
    (SOD_LEFT, (0.125, 0.0, 0.0)),      # zero pressure
    (SOD_LEFT, (0.125, 0.0, -0.1)),     # negative pressure
    ((1.0, -10.0, 0.4), (1.0, 10.0, 0.4)),  # vacuum generation
])
def test_bad_input_raises(left, right):
    with pytest.raises(ValueError):
        star_state(left, right, GAMMA)
    with pytest.raises(ValueError):
        exact_solution(np.linspace(-1, 1, 5), 0.1, left, right, GAMMA)


def test_vacuum_message_and_other_bad_arguments():
    with pytest.raises(ValueError, match="vacuum"):
        star_state((1.0, -10.0, 0.4), (1.0, 10.0, 0.4), GAMMA)
    with pytest.raises(ValueError):
        star_state(SOD_LEFT, SOD_RIGHT, 1.0)  # gamma must exceed 1
    with pytest.raises(ValueError):
        exact_solution(np.zeros(3), 0.0, SOD_LEFT, SOD_RIGHT, GAMMA)  # t > 0


# 6. L1 density error --------------------------------------------------------

def test_l1_density_error():
    t, x0, lo, hi = 0.2, 0.5, 0.0, 1.0
    x = np.linspace(lo, hi, 2000)
    rho = exact_solution(x, t, SOD_LEFT, SOD_RIGHT, GAMMA, x0=x0)["rho"]
    # Shuffle to check that the particles are sorted before interpolation.
    perm = np.random.default_rng(0).permutation(x.size)
    err_exact = l1_density_error(x[perm], rho[perm], t, SOD_LEFT, SOD_RIGHT,
                                 GAMMA, x0, lo, hi)
    assert err_exact < 1e-3

    rho_shifted = exact_solution(x - 0.02, t, SOD_LEFT, SOD_RIGHT, GAMMA, x0=x0)["rho"]
    err_shifted = l1_density_error(x, rho_shifted, t, SOD_LEFT, SOD_RIGHT,
                                   GAMMA, x0, lo, hi)
    assert err_shifted > 5e-3
    assert err_shifted > 10 * err_exact
