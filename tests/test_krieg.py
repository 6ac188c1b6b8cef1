"""Single-element tests of the Krieg soil/concrete point update with the pellet data of thesis
Paper A, Table 1 (Krieg 1972; docs/validation.md): G = 7.0 MPa, K = 32.0 MPa, a0 = 0,
a1 = 7.8e3 Pa, a2 = 0.3164, loading curve (0, 0), (0.0105, 240 kPa), (0.0180, 480 kPa)."""
import numpy as np
import pytest

G, K = 7.0e6, 32.0e6
A0, A1, A2 = 0.0, 7.8e3, 0.3164
CURVE_STRAIN = np.array([0.0, 0.0105, 0.0180])
CURVE_PRESSURE = np.array([0.0, 240.0e3, 480.0e3])
P_CUT = -10.0e3


def drive(api, gradients, dt):
    gradients = np.asfortranarray(np.stack(gradients, axis=-1))
    stress, pressure, eps_v, status = api.api_krieg_point(G, K, A0, A1, A2, P_CUT, CURVE_STRAIN, CURVE_PRESSURE,
                                                          dt, gradients)
    assert status == 0
    return stress.T, pressure, eps_v


def uniaxial(rate):
    """Uniaxial strain along x: compression for rate > 0."""
    return np.diag([-rate, 0.0, 0.0])


def loading_curve(eps):
    """The curve, continued past its last point with the last segment's slope (as the model does)."""
    eps = np.asarray(eps)
    slope = (CURVE_PRESSURE[-1] - CURVE_PRESSURE[-2]) / (CURVE_STRAIN[-1] - CURVE_STRAIN[-2])
    beyond = CURVE_PRESSURE[-1] + slope * (eps - CURVE_STRAIN[-1])
    return np.where(eps > CURVE_STRAIN[-1], beyond, np.interp(eps, CURVE_STRAIN, CURVE_PRESSURE))


@pytest.mark.parametrize("peak", [0.005, 0.012, 0.017])
def test_uniaxial_compression_follows_the_curve_and_unloads_with_k(api, peak):
    rate, dt = 1.0, 1.0e-5
    n_load = int(round(peak / (rate * dt)))
    n_unload = n_load // 4
    stress, p, eps_v = drive(api, [uniaxial(rate)] * n_load + [uniaxial(-rate)] * n_unload, dt)
    load, unload = slice(0, n_load), slice(n_load, n_load + n_unload)
    # Loading: exactly on the piecewise-linear curve.
    np.testing.assert_allclose(p[load], loading_curve(eps_v[load]), rtol=1e-10, atol=1e-6)
    # Unloading: straight line of slope K from the peak.
    eps_max, p_max = eps_v[n_load - 1], p[n_load - 1]
    np.testing.assert_allclose(p[unload], p_max - K * (eps_max - eps_v[unload]), rtol=1e-10, atol=1e-6)
    assert eps_max == pytest.approx(peak, rel=1e-9)
    # Reloading elastically goes back up the same line and rejoins the curve.
    stress2, p2, eps2 = drive(api, [uniaxial(rate)] * n_load + [uniaxial(-rate)] * n_unload
                              + [uniaxial(rate)] * (2 * n_unload), dt)
    back = p2[n_load + n_unload:n_load + 2 * n_unload]
    np.testing.assert_allclose(back, p_max - K * (eps_max - eps2[n_load + n_unload:n_load + 2 * n_unload]),
                               rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(p2[-n_unload // 2:], loading_curve(eps2[-n_unload // 2:]), rtol=1e-10)


def test_shear_at_constant_pressure_saturates_at_the_yield_stress(api):
    dt = 1.0e-5
    compress = [uniaxial(1.0)] * 800                 # eps_v = 0.008, on the first segment
    shear = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])   # isochoric
    stress, p, eps_v = drive(api, compress + [shear] * 3000, dt)
    sheared = slice(800, None)
    assert np.ptp(p[sheared]) == 0.0                 # the volume does not change: nor does p
    vm = np.sqrt(1.5 * (stress[:, :3] ** 2).sum(axis=1) + 3.0 * (stress[:, 3:] ** 2).sum(axis=1))
    yield_vm = np.sqrt(3.0 * (A0 + A1 * p + A2 * p**2))
    assert np.all(vm <= yield_vm * (1 + 1e-12))
    np.testing.assert_allclose(vm[-1000:], yield_vm[-1000:], rtol=1e-12)


def test_tension_cutoff_zeroes_the_deviator(api):
    dt = 1.0e-5
    stress, p, eps_v = drive(api, [uniaxial(-1.0)] * 100, dt)    # stretching: eps_v < 0
    assert np.all(p >= P_CUT)
    assert p[-1] == P_CUT
    assert np.all(stress[p == P_CUT] == 0.0)
