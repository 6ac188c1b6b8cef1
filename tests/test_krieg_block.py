"""The Krieg model in the solver: a 1D column of pellets (uniaxial strain by construction)
compressed by a piston of wall particles and unloaded again, against the single material point
driven along the same strain path (issue 5: within 2%). Pellet data of thesis Paper A, Table 1."""
import numpy as np
import pytest

from pysph_fortran import run
from pysph_fortran.errors import CaseError

from test_krieg import A0, A1, A2, CURVE_PRESSURE, CURVE_STRAIN, G, K, P_CUT, loading_curve

RHO = 2260.0


def column_case(tmp_path, speed=0.05, reverse=0.03, t_end=0.04, curve=None, yield_table=None):
    strain, pressure = (CURVE_STRAIN, CURVE_PRESSURE) if curve is None else curve
    if yield_table is None:
        yield_lines = f"yield_a0 = {A0}\n  yield_a1 = {A1}\n  yield_a2 = {A2}"
    else:
        yield_lines = (f"yield_pressure = {', '.join(repr(float(v)) for v in yield_table[0])}\n"
                       f"  yield_curve = {', '.join(repr(float(v)) for v in yield_table[1])}")
    text = f"""
&run
  name = 'krieg_column'
  dimension = 1
  t_end = {t_end}
  output_interval = 0.001
/
&sph
  density = 'continuity'
  search = 'cell_list'
  h_factor = 1.2
  beta = 0.0
/
&material
  id = 1
  model = 'krieg'
  reference_density = {RHO}
  bulk_modulus = {K}
  shear_modulus = {G}
  {yield_lines}
  loading_strain = {', '.join(repr(float(v)) for v in strain)}
  loading_pressure = {', '.join(repr(float(v)) for v in pressure)}
  pressure_cutoff = {P_CUT}
/
&particles
  shape = 'line'
  x_min = 0.0
  x_max = 0.1
  spacing = 0.002
  density = {RHO}
/
&particles          ! fixed end
  shape = 'line'
  x_min = -0.006
  x_max = 0.0
  spacing = 0.002
  density = {RHO}
  wall = .true.
  wall_normal = 1
/
&particles          ! piston: in at {speed} m/s, back out after {reverse} s
  shape = 'line'
  x_min = 0.1
  x_max = 0.106
  spacing = 0.002
  density = {RHO}
  wall = .true.
  wall_normal = -1
  velocity = {-speed}
  reverse_time = {reverse}
/
"""
    path = tmp_path / "krieg_column.nml"
    path.write_text(text)
    return path


def interior_path(results):
    """Mean eps_v, ln(rho/rho0), p and s_xx of the particles away from the ends, per frame."""
    rows = []
    for k in range(len(results)):
        frame = results.frame(k)
        real = frame["type"] == 1
        x = frame["x"][real]
        inside = (x > 0.02) & (x < 0.08)
        rows.append([frame[name][real][inside].mean() for name in ("volume_strain", "rho", "p", "sxx")]
                    + [np.abs(frame["volume_strain"][real][inside]
                              - np.log(frame["rho"][real][inside] / RHO)).max()])
    return np.array(rows).T


@pytest.fixture(scope="module")
def column(tmp_path_factory):
    return run(column_case(tmp_path_factory.mktemp("krieg")))


def test_volumetric_strain_matches_the_density(column):
    eps_v, rho, _, _, worst = interior_path(column)
    # eps_v is integrated from -tr(grad v), rho from the continuity sum; the two discrete
    # divergences differ only where neighbouring densities differ, so they agree to 1e-5 of eps_v
    assert eps_v.max() > 0.012
    assert np.all(worst <= 1.0e-5 * eps_v.max())


def test_column_follows_the_material_point(api, column):
    eps_v, _, p, sxx, _ = interior_path(column)
    peak = int(np.argmax(eps_v))
    assert 0 < peak < len(eps_v) - 3
    # the material point along the same uniaxial strain path, in fine steps
    dt = 1.0e-6
    n_load = int(round(eps_v[peak] / dt))
    n_unload = int(round((eps_v[peak] - eps_v[-1]) / dt))
    gradients = [np.diag([-1.0, 0.0, 0.0])] * n_load + [np.diag([1.0, 0.0, 0.0])] * n_unload
    stress, p_point, eps_point = (np.asarray(a) for a in api.api_krieg_point(
        G, K, A0, A1, A2, P_CUT, CURVE_STRAIN, CURVE_PRESSURE, dt, np.asfortranarray(np.stack(gradients, -1)))[:3])
    stress = stress.T
    load, unload = slice(0, n_load), slice(n_load, None)
    for branch, frames in ((load, slice(1, peak + 1)), (unload, slice(peak + 1, None))):
        e = eps_point[branch]
        order = np.argsort(e)
        p_ref = np.interp(eps_v[frames], e[order], p_point[branch][order])
        s_ref = np.interp(eps_v[frames], e[order], stress[branch, 0][order])
        scale = np.abs(p_point).max()
        # issue 5: the block agrees with the material point within 2%
        assert np.all(np.abs(p[frames] - p_ref) <= 0.02 * scale), (p[frames], p_ref)
        assert np.all(np.abs(sxx[frames] - s_ref) <= 0.02 * np.abs(stress[:, 0]).max())
    # loading on the curve, unloading with slope K
    np.testing.assert_allclose(p[1:peak + 1], loading_curve(eps_v[1:peak + 1]), rtol=0.02, atol=2e3)


@pytest.mark.parametrize("curve, message", [
    (([0.0, 0.0105, 0.0105], [0.0, 240e3, 480e3]), "loading_strain must increase"),
    (([0.0, 0.0105, 0.0180], [0.0, 240e3, 200e3]), "loading_pressure must increase"),
    (([0.0, 0.0105, 0.0180], [0.0, 240e3]), "has 2 values but loading_strain has 3"),
])
def test_loading_curve_without_physical_sense_is_refused(tmp_path, curve, message):
    from pysph_fortran import Simulation
    with pytest.raises(CaseError, match=message) as caught:
        Simulation(column_case(tmp_path, curve=curve))
    assert "krieg_column.nml:" in str(caught.value)


def test_tabulated_yield_stress_caps_the_deviator(tmp_path):
    """Paper C's form: a von Mises yield stress tabulated against pressure (here 30 kPa + 0.1 p).
    In uniaxial strain the elastic von Mises stress 2 G eps_v outgrows it, and from then on the
    deviator stays on the table."""
    table = ([0.0, 1.0e6], [30.0e3, 130.0e3])
    results = run(column_case(tmp_path, reverse=0.0, t_end=0.025, yield_table=table))
    frame = results.frame(-1)
    real = frame["type"] == 1
    inside = real & (frame["x"] > 0.02) & (frame["x"] < 0.08)
    limit = np.interp(frame["p"][inside], *table)
    assert frame["volume_strain"][inside].mean() > 0.01
    np.testing.assert_allclose(frame["von_mises"][inside], limit, rtol=1e-9)
    assert np.all(frame["plastic_strain"][inside] > 0)
