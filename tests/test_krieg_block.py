"""The Krieg model in the solver: a 1D column of pellets (uniaxial strain by construction)
compressed by a piston of wall particles and unloaded again, against the single material point
driven along the same strain path (within 2%). Pellet data of thesis Paper A, Table 1."""
import numpy as np
import pytest

from pysph_fortran import run
from pysph_fortran.errors import CaseError

from test_krieg import A0, A1, A2, CURVE_PRESSURE, CURVE_STRAIN, G, K, P_CUT, loading_curve

RHO = 2260.0


def column_case(tmp_path, t_end=None, curve=None, yield_table=None, reverse=None):
    """cases/krieg_column_1d.nml (the piston loads to eps_v 0.014 and unloads), written to
    tmp_path/krieg_column.nml with the loading curve, yield table, end time or piston reversal
    replaced when given (reverse = 0: the piston never reverses)."""
    from pysph_fortran import Case
    from conftest import CASES
    case = Case.from_file(CASES / "krieg_column_1d.nml")
    material = case.material(1)
    if curve is not None:
        material["loading_strain"], material["loading_pressure"] = list(curve[0]), list(curve[1])
    if yield_table is not None:
        for key in ("yield_a0", "yield_a1", "yield_a2"):
            material.pop(key)
        material["yield_pressure"], material["yield_curve"] = list(yield_table[0]), list(yield_table[1])
    if t_end is not None:
        case.run["t_end"] = t_end
    if reverse is not None:
        piston = case.particles[-1]
        piston["reverse_time"] = reverse if reverse > 0 else None
    return case.write(tmp_path / "krieg_column.nml")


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
        # the block agrees with the material point within 2%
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


# ---- the 2D block: uniaxial strain, then shear at constant volume (cases/krieg_block_2d.nml)

BLOCK_SIDE = 0.04      # m, the case's block (square)
SHEAR_START = 0.024    # s, the right wall starts moving out


def middle(x, y):
    """The middle quarter of the block by area, away from the walls' disturbance."""
    lo, hi = 0.25 * BLOCK_SIDE, 0.75 * BLOCK_SIDE
    return (x > lo) & (x < hi) & (y > lo) & (y < hi)


@pytest.fixture(scope="module")
def block(cases):
    from pysph_fortran.element import region_path
    results = run(cases / "krieg_block_2d.nml")
    return results, region_path(results, middle)


def test_block_deforms_homogeneously_in_the_middle(block):
    _, path = block
    F = path["F"]
    shear = path["time"] > SHEAR_START + 0.004
    # stage 1 compresses along y only; stage 2 stretches x as much as it shortens y
    assert abs(F[-1, 0, 0] - 1.0) > 0.01 and abs(F[-1, 1, 1] - 1.0) > 0.02
    np.testing.assert_allclose(np.log(F[-1, 0, 0] * F[-1, 1, 1]) - np.log(F[shear][0, 0, 0] * F[shear][0, 1, 1]),
                               0.0, atol=1e-3)
    # the fit of x = F X + c leaves less than 2 % of the spacing (2 mm) anywhere in the region
    # (measured: 1 % at the end, growing as the plastic flow starts to localise)
    assert path["residual"].max() < 0.04e-3
    # and the pressure varies across it by less than 2 % of its peak (measured 1.4 % at the end)
    assert np.all(path["p_std"] < 0.02 * path["p"].max())


def test_block_in_compression_and_shear_follows_the_material_point(block):
    """The SPH block agrees with the single material point within 2 %, here along the
    strain path measured in the block's middle (fitted F; eps_v as the block integrated it)."""
    from pysph_fortran.element import krieg_point, velocity_gradients
    results, path = block
    dt = 1.0e-6
    gradients, ends = velocity_gradients(path["time"], path["F"], dt, path["volume_strain"], path["dimension"])
    point = krieg_point(results.case.material(1), gradients, dt)
    at_frames = ends[1:] - 1
    p_point = np.r_[0.0, point["p"][at_frames]]
    s_point = np.vstack([np.zeros(6), point["stress"][at_frames]])
    scale = path["p"].max()
    assert scale > 2.0e5                       # compressed onto the loading curve's second segment
    assert np.abs(path["p"] - p_point).max() <= 0.02 * scale
    for k, name in enumerate(("sxx", "syy", "szz")):
        assert np.abs(path[name] - s_point[:, k]).max() <= 0.02 * scale, name
    assert np.abs(path["sxy"]).max() <= 0.02 * scale  # pure shear on the box axes: no s_xy


def test_block_shear_saturates_at_the_yield_stress_without_dilating(block):
    """Thesis Paper C: the deviator saturates at the yield stress of the reached pressure, and
    the model has no plastic volume change (it cannot dilate): p stays on the loading curve of
    the eps_v the walls impose while the block flows plastically."""
    _, path = block
    p, eps_v, vm = path["p"], path["volume_strain"], path["von_mises"]
    plastic = path["plastic_strain"] > 1.0e-3
    assert plastic.sum() >= 10 and np.all(path["time"][plastic] > SHEAR_START)
    elastic = path["time"] <= SHEAR_START
    assert np.all(path["plastic_strain"][elastic] == 0.0)
    yield_vm = np.sqrt(3.0 * (A0 + A1 * p + A2 * p**2))
    # the mean of sqrt(3 J2) over the region sits on the yield stress of the mean pressure within 1 %
    np.testing.assert_allclose(vm[plastic], yield_vm[plastic], rtol=0.01)
    # below it before, by a clear margin at the end of the compression
    assert vm[elastic][-1] < 0.7 * yield_vm[elastic][-1]
    np.testing.assert_allclose(p[plastic], loading_curve(eps_v[plastic]), rtol=0.005)
    # no dilatancy: confined, a dilatant material would build pressure as it flows (compare the
    # Drucker-Prager test with psi > 0); here p moves only with the walls' small compression
    assert np.ptp(p[plastic]) < 0.05 * p.max()
