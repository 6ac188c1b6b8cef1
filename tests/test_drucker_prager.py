"""Single-element tests of the Drucker-Prager point update (Bui et al. 2008 form; see
fortran/src/materials/drucker_prager.f90), driven along velocity-gradient paths from Python with
the same routines the solver uses. Material: the column-collapse sand of Bui et al. 2008 (IJNAMG 32)
(E = 5.84 MPa, nu = 0.3, phi = 19.8 deg), with a cohesion where a test needs one."""
import math

import numpy as np
import pytest

E, NU = 5.84e6, 0.3
K, G = E / (3 * (1 - 2 * NU)), E / (2 * (1 + NU))


def plane_strain(angle_degrees, cohesion=0.0):
    t = math.tan(math.radians(angle_degrees))
    root = math.sqrt(9 + 12 * t * t)
    return t / root, 3 * cohesion / root


def drive(api, gradients, dt, alpha, k, alpha_psi=0.0, cracking=True):
    gradients = np.asfortranarray(np.stack(gradients, axis=-1))
    stress, p, strain, volume, status = api.api_drucker_prager_point(G, K, alpha, k, alpha_psi, dt, gradients,
                                                                     int(cracking))
    assert status == 0
    return stress.T, p, strain, volume


def sqrt_j2(s):
    s = np.atleast_2d(s)
    return np.sqrt(0.5 * (s[:, 0] ** 2 + s[:, 1] ** 2 + s[:, 2] ** 2) + s[:, 3] ** 2 + s[:, 4] ** 2 + s[:, 5] ** 2)


COMPRESS = np.diag([-1.0, -1.0, -1.0])                                    # isotropic compression
SHEAR = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])   # isochoric, no spin


def test_elastic_inside_the_cone(api):
    alpha, k = plane_strain(19.8, cohesion=1.0e5)
    dt, n = 1.0e-6, 400
    stress, p, strain, _ = drive(api, [COMPRESS] * n + [SHEAR] * 10, dt, alpha, k)
    eps_v = 3 * dt * n
    assert p[n - 1] == pytest.approx(K * eps_v, rel=1e-12)
    assert stress[-1, 3] == pytest.approx(2 * G * 10 * dt, rel=1e-9)   # s_xy = 2 G gamma/2
    assert np.all(strain == 0.0)


@pytest.mark.parametrize("cohesion", [0.0, 2.0e3])
def test_shear_saturates_on_the_cone_at_constant_pressure(api, cohesion):
    alpha, k = plane_strain(19.8, cohesion)
    dt = 1.0e-6
    stress, p, strain, volume = drive(api, [COMPRESS] * 300 + [SHEAR] * 3000, dt, alpha, k)
    p0 = K * 3 * dt * 300
    # psi = 0: the pressure does not change in isochoric shear, and sqrt(J2) stops exactly at
    # 3 alpha p + k (the cone, f = sqrt(J2) + alpha I1 - k = 0 with I1 = -3 p)
    np.testing.assert_allclose(p[300:], p0, rtol=1e-12)
    yielded = strain > 0
    assert yielded.sum() > 1000
    np.testing.assert_allclose(sqrt_j2(stress[yielded]), 3 * alpha * p0 + k, rtol=1e-10)
    assert np.all(np.diff(strain) >= 0)
    assert np.all(volume == 0.0)


def test_dilatancy_raises_pressure_in_confined_shear(api):
    """With psi > 0 the plastic flow wants volume; held at constant volume the pressure rises by
    3 K alpha_psi per unit d_lambda, and the state stays on the (growing) cone."""
    alpha, k = plane_strain(30.0)
    alpha_psi, _ = plane_strain(10.0)
    dt = 1.0e-6
    stress, p, strain, volume = drive(api, [COMPRESS] * 300 + [SHEAR] * 2000, dt, alpha, k, alpha_psi)
    yielded = strain > 0
    np.testing.assert_allclose(sqrt_j2(stress[yielded]), 3 * alpha * p[yielded] + k, rtol=1e-10)
    assert p[-1] > 1.2 * p[299]
    # the rise is 3 K alpha_psi sum(d_lambda), and the equivalent plastic strain is sum(d_lambda)/sqrt(3)
    assert p[-1] - p[299] == pytest.approx(3 * K * alpha_psi * math.sqrt(3) * strain[-1], rel=1e-9)
    # p = K (eps_v - eps_v^p): the plastic volumetric strain (compression positive) went negative
    np.testing.assert_allclose(p[-1], K * (3 * dt * 300 - volume[-1]), rtol=1e-12)
    assert volume[-1] < 0


def test_tension_cracking_without_cohesion(api):
    """Cohesionless sand carries no tension: stretched from rest it stays stress free."""
    alpha, k = plane_strain(19.8)
    stretch = np.diag([1.0, 0.0, 0.0])
    stress, p, _, _ = drive(api, [stretch] * 200, 1.0e-6, alpha, k)
    assert np.all(p == 0.0)
    assert np.all(stress == 0.0)


def test_without_tension_cracking_the_sand_holds_tension(api):
    """The known-bad setting of the stability study (tension_cracking = .false.): past the apex
    the deviator goes, but the tension stays and grows with the stretch, p = -K eps."""
    alpha, k = plane_strain(19.8)
    stretch = np.diag([1.0, 0.0, 0.0])
    dt = 1.0e-6
    stress, p, _, _ = drive(api, [stretch] * 200, dt, alpha, k, cracking=False)
    steps = np.arange(1, 201)
    assert np.allclose(p, -K * np.log1p(0.0) - K * steps * dt, rtol=1e-6)   # eps_v = -tr(L) t
    assert np.all(stress == 0.0)


def test_an_open_crack_closes_without_stress(api):
    """Stretched past the apex and compressed back, cohesionless sand carries no pressure until
    its volume is back where it cracked (the crack opening is a gap, not plastic volume), then
    p = K eps_v. Booked as plastic volume, the pressure rose from the first compressing step
    and reached K e (here 0.6 % of K) when the volume was back at its start."""
    alpha, k = plane_strain(19.8)
    dt, n = 1.0e-6, 200
    stretch, squeeze = -COMPRESS, COMPRESS          # isotropic extension, then compression
    stress, p, _, volume = drive(api, [stretch] * n + [squeeze] * (2 * n), dt, alpha, k)
    assert np.all(p[: 2 * n] == 0.0)               # open, then closing: no pressure
    eps_v = 3 * dt * (np.arange(1, n + 1))         # compression past the crack's start
    np.testing.assert_allclose(p[2 * n:], K * eps_v, rtol=1e-9)
    assert np.all(volume == 0.0)


def test_tension_cracking_with_cohesion_stops_at_the_apex(api):
    alpha, k = plane_strain(19.8, cohesion=1.0e3)
    apex = -k / (3 * alpha)
    stress, p, _, _ = drive(api, [-COMPRESS] * 200, 1.0e-6, alpha, k)   # isotropic extension
    assert p.min() == pytest.approx(apex, rel=1e-12)
    assert p[-1] == pytest.approx(apex, rel=1e-12)
    assert np.all(sqrt_j2(stress) <= 3 * alpha * p + k + 1e-9)



def stretched_block(tmp_path, separation_density):
    """A free 2D Drucker-Prager block with cohesion (the die-filling powder: apex tension
    k / (3 alpha) = 14.9 Pa) pulled apart by v = 20 (x, y) / s, so that its density falls by
    4 % per millisecond."""
    import pysph_fortran as pf

    material = dict(id=1, model="drucker_prager", reference_density=3150.0, bulk_modulus=54_700.0,
                    shear_modulus=28_200.0, dp_alpha=0.67 / 3, dp_k=10.0)
    if separation_density is not None:
        material["separation_density"] = separation_density
    xs = (np.arange(20) + 0.5) * 0.5e-3 - 5.0e-3
    x, y = (a.ravel() for a in np.meshgrid(xs, xs, indexing="ij"))
    path = tmp_path / "block.txt"
    np.savetxt(path, np.column_stack([x, y, 20.0 * x, 20.0 * y]))
    return pf.Case(
        run=dict(name="stretch", dimension=2, dt=2.0e-5, n_steps=300, output_interval=0.0),
        sph=dict(density="continuity", search="cell_list", h_factor=1.3, alpha=0.1, beta=0.0),
        materials=[material],
        particles=[dict(shape="file", file=str(path), spacing=0.5e-3, density=3150.0)],
    )


def test_separated_particles_carry_no_stress(tmp_path):
    import pysph_fortran as pf

    def final_state(separation):
        with pf.Simulation(stretched_block(tmp_path, separation)) as sim:
            sim.advance(300)
            return sim.state()

    separation = 2800.0
    loose = final_state(separation)
    below = loose["rho"] < separation
    assert below.sum() > 10                       # the stretch has loosened the block
    assert np.all(loose["p"][below] == 0.0)
    for component in ("sxx", "syy", "szz", "sxy"):
        assert np.all(loose[component][below] == 0.0)
    # without a separation density the same particles hold the cohesive apex tension
    cohesive = final_state(None)
    assert np.all(cohesive["p"][below] < -1.0)


def test_separation_density_must_lie_below_the_reference_density(tmp_path):
    import pysph_fortran as pf

    with pytest.raises(pf.CaseError, match="separation_density"):
        with pf.Simulation(stretched_block(tmp_path, 3150.0)):
            pass


def test_a_loosening_granular_density_stops_at_the_particles_own_share(tmp_path):
    """Granular continuity density never falls below m W(0, h), what the summation would give a
    particle with no neighbour left (leapfrog:density_floor). The stretched block (free of stress,
    so x = x0 (1 + 20 t)), run on to 100 ms, would reach rho_0 / (1 + 20 t)^2 = 0.11 rho_0; the floor is
    (10 / (7 pi)) / 1.3^2 rho_0 = 0.269 rho_0 for the cubic spline at h = 1.3 dx in 2D."""
    import pysph_fortran as pf

    case = stretched_block(tmp_path, 2800.0)
    case.run["n_steps"] = 5000
    floor = 10.0 / (7.0 * np.pi) / 1.3**2 * 3150.0
    with pf.Simulation(case) as sim:
        sim.advance(1000)                     # 20 ms: 0.51 rho_0, above the floor
        assert sim.field("rho").min() > 1.5 * floor
        sim.advance(4000)
        rho = sim.field("rho")
    assert np.all(np.isfinite(rho))
    # at the floor, not below it (within 0.1 %: the half-step prediction of the density from
    # its floored value may add a little)
    assert rho.min() >= floor * (1.0 - 1e-12)
    assert rho.min() < floor * 1.001
    assert np.mean(rho < floor * 1.001) > 0.2
