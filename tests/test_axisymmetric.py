"""Axisymmetric SPH (geometry = 'axisymmetric'): rings in (r, z), the axis as a symmetry plane.

Checks: uniform states are reproduced to round-off (no spurious force from the ring weighting,
also next to the axis); the hoop strain rate; the axis is never crossed; a static column in a
frictionless cylinder carries its weight; and the two ring layouts of the generator."""
import math

import numpy as np
import pytest

from pysph_fortran import Simulation, run
from pysph_fortran.errors import CaseError

RHO = 1000.0


def rings_case(tmp_path, name="rings", velocity="0.0, 0.0", density=RHO, n_steps=1, extra_sph="",
               ring_mass="lattice", extra_run="", walls="", radius=0.1, height=0.1, spacing=0.005,
               material=None):
    material = material or """  model = 'elastic'
  reference_density = 1000.0
  bulk_modulus = 1.0e6
  shear_modulus = 0.5e6"""
    text = f"""
&run
  name = '{name}'
  dimension = 2
  geometry = 'axisymmetric'
  n_steps = {n_steps}
{extra_run}
/
&sph
  density = 'continuity'
  search = 'cell_list'
  h_factor = 1.3
{extra_sph}
/
&material
  id = 1
{material}
/
&particles
  shape = 'rectangle'
  x_min = 0.0, 0.0
  x_max = {radius}, {height}
  spacing = {spacing}
  density = {density}
  velocity = {velocity}
  ring_mass = '{ring_mass}'
/
{walls}
"""
    path = tmp_path / f"{name}.nml"
    path.write_text(text)
    return path


def test_uniform_pressure_gives_no_force_inside_and_at_the_axis(tmp_path):
    """A pressurised free cylinder (p = 10 kPa): only its surface accelerates. The cartesian
    sigma/rho^2 bracket applied to rings leaves errors of order (h/r)^3 (40% of p/(rho L) here);
    the area-weighted bracket leaves round-off."""
    with Simulation(rings_case(tmp_path, density=1.01 * RHO)) as sim:
        x, z = sim.field("x"), sim.field("y")
        a = np.hypot(sim.field("ax"), sim.field("ay"))
        assert sim.field("p") == pytest.approx(1.0e4)
    scale = 1.0e4 / (1.01 * RHO * 0.0065)           # p / (rho h): the surface acceleration scale
    inside = (x < 0.1 - 0.015) & (z > 0.015) & (z < 0.1 - 0.015)
    assert np.any(x[inside] < 0.005)                 # the rings next to the axis are included
    assert a[inside].max() < 1e-12 * scale
    assert a[~inside].max() > 0.1 * scale            # the free surface does push out


def test_rigid_translation_along_the_axis(tmp_path):
    speed, steps = 3.0, 20
    with Simulation(rings_case(tmp_path, velocity=f"0.0, {speed}", n_steps=steps)) as sim:
        x0, z0 = sim.field("x"), sim.field("y")
        sim.advance(steps)
        t = sim.info["time"]
        assert np.array_equal(sim.field("x"), x0)
        np.testing.assert_allclose(sim.field("y"), z0 + speed * t, rtol=0, atol=1e-14)
        np.testing.assert_allclose(sim.field("vy"), speed, rtol=1e-14)
        assert np.abs(sim.field("vx")).max() < 1e-12
        for name in ("sxx", "syy", "szz", "sxy"):
            assert np.abs(sim.field(name)).max() < 1e-6, name   # Pa, against K = 1 MPa
        assert sim.field("rho") == pytest.approx(RHO, rel=1e-14)


def test_uniform_compression_has_the_exact_hoop_rate(tmp_path):
    """v = -rate (r, z): D_rr = D_zz = D_thth = -rate. With the gradient correction the planar
    part is exact and u_r / r is the hoop rate, so the first step leaves no deviator anywhere
    (also at the free surface and the axis), and the pressure inside is uniform to round-off
    (the ring continuity sum is area weighted). Later steps see the free surface accelerate."""
    rate = 10.0
    case = rings_case(tmp_path, n_steps=1, extra_sph="  gradient_correction = 'linear'")
    # the velocity field comes with the positions from a particle file
    x = np.arange(0.0025, 0.1, 0.005)
    r, z = np.meshgrid(x, x, indexing="ij")
    rows = np.column_stack([r.ravel(), z.ravel(), -rate * r.ravel(), -rate * z.ravel()])
    np.savetxt(tmp_path / "rings.txt", rows)
    text = case.read_text().replace("""  shape = 'rectangle'
  x_min = 0.0, 0.0
  x_max = 0.1, 0.1""", "  shape = 'file'\n  file = 'rings.txt'").replace("  velocity = 0.0, 0.0\n", "")
    case.write_text(text.replace("  ring_mass = 'lattice'\n", ""))
    with Simulation(case) as sim:
        sim.advance(1)
        p, r, z = sim.field("p"), sim.field("x"), sim.field("y")
        deviator = np.abs(np.stack([sim.field(k) for k in ("sxx", "syy", "szz", "sxy")]))
    inside = (r < 0.08) & (z > 0.02) & (z < 0.08)
    assert p.min() > 0.0
    assert deviator.max() < 1e-12 * p.max()
    assert p[inside].max() - p[inside].min() < 1e-9 * p.max()


def test_imploding_cylinder_never_crosses_the_axis(tmp_path):
    """Rings driven at the axis (v_r = -20 m/s, c = 39 m/s): the ghost reflection keeps every
    ring at r > 0 and every field finite while the core is squeezed."""
    results = run(rings_case(tmp_path, name="implode", velocity="-20.0, 0.0", n_steps=400,
                             extra_run="  output_interval = 1.0e-4"))
    assert results.status == "completed"
    for k in range(len(results)):
        frame = results.frame(k)
        assert frame["x"].min() > 0.0
        for name in ("rho", "p", "vx", "vy", "sxx", "szz"):
            assert np.all(np.isfinite(frame[name])), name
    assert results.frame(-1)["rho"].max() > 1.05 * RHO       # it was compressed


def test_static_column_in_a_frictionless_cylinder(tmp_path):
    """A column 0.2 m high in a frictionless cylinder of radius 0.1 m under gravity, settled by
    damping: the vertical stress is rho g depth (no wall friction, so no Janssen arching),
    within 2% of rho g H."""
    dx, radius, height, g = 0.005, 0.1, 0.2, 9.81
    walls = f"""
&particles
  shape = 'rectangle'
  x_min = 0.0, {-3 * dx}
  x_max = {radius + 3 * dx}, 0.0
  spacing = {dx}
  density = {RHO}
  wall = .true.
  wall_normal = 0, 1
/
&particles
  shape = 'rectangle'
  x_min = {radius}, 0.0
  x_max = {radius + 3 * dx}, {height + 0.05}
  spacing = {dx}
  density = {RHO}
  wall = .true.
  wall_normal = -1, 0
/
"""
    case = rings_case(tmp_path, name="column", n_steps=0, radius=radius, height=height, spacing=dx,
                      walls=walls, extra_run="  t_end = 0.4\n  gravity = 0.0, -9.81\n  damping = 40.0",
                      material="""  model = 'elastic'
  reference_density = 1000.0
  youngs_modulus = 1.0e6
  poisson_ratio = 0.3""")
    case.write_text(case.read_text().replace("  n_steps = 0\n", ""))
    results = run(case)
    frame = results.frame(-1)
    real = frame["type"] == 1
    r, z, mass = frame["x"][real], frame["y"][real], frame["mass"][real]
    sigma_zz = -frame["p"][real] + frame["syy"][real]
    top = z.max() + 0.5 * dx
    expected = -RHO * g * (top - z)
    scale = RHO * g * height
    # each layer's mean vertical stress (ring-mass weighted) carries the weight above it
    for level in np.unique(np.round(z, 4)):
        layer = np.abs(z - level) < 0.3 * dx
        mean = np.sum(sigma_zz[layer] * mass[layer]) / np.sum(mass[layer])
        assert abs(mean - expected[layer].mean()) < 0.02 * scale, level
    # pointwise away from the floor and the wall (the axis included)
    inside = (r < radius - 3 * dx) & (z > 3 * dx) & (z < top - 2 * dx)
    assert np.any(inside & (r < dx))
    assert np.abs(sigma_zz[inside] - expected[inside]).max() < 0.02 * scale
    assert np.abs(frame["vx"][real]).max() < 1e-3


def test_layouts_hold_the_mass_of_the_region(tmp_path):
    for layout in ("lattice", "equal"):
        with Simulation(rings_case(tmp_path, name=layout, ring_mass=layout)) as sim:
            mass = sim.field("mass")
            x = sim.field("x")
        assert mass.sum() == pytest.approx(RHO * math.pi * 0.1**2 * 0.1, rel=1e-12)
        if layout == "equal":
            # columns of equal ring mass, the spacing growing toward the axis
            outer = mass[x > 0.05]
            assert outer.max() / outer.min() < 1.1
            assert len(np.unique(np.round(x, 12))) < 20


def test_axisymmetric_input_is_checked(tmp_path):
    case = rings_case(tmp_path)
    bad = case.read_text().replace("x_min = 0.0, 0.0", "x_min = -0.01, 0.0")
    case.write_text(bad)
    with pytest.raises(CaseError, match="radius and must be >= 0"):
        Simulation(case)
    case.write_text(bad.replace("x_min = -0.01, 0.0", "x_min = 0.0, 0.0").replace("density = 'continuity'",
                                                                                    "density = 'summation'"))
    with pytest.raises(CaseError, match="needs density = 'continuity'"):
        Simulation(case)


def test_without_the_axis_mirror_the_imploding_cylinder_fails_detectably(tmp_path):
    """The known-bad setting of the stability study (&run axis_mirror = .false.): the kernel is
    cut off at the axis, nothing holds the rings at r > 0, and the run must stop with a failure
    (or be classified as one), never pass silently."""
    from pysph_fortran import failures
    from pysph_fortran.errors import SimulationError
    from pysph_fortran.results import Results

    out = tmp_path / "a.h5"
    case = rings_case(tmp_path, name="open_axis", velocity="-20.0, 0.0", n_steps=400,
                      extra_run="  output_interval = 1.0e-4\n  axis_mirror = .false.")
    try:
        results = run(case, out=out)
    except SimulationError:
        results = Results(out)      # the solver stopped it; the file records the failure
    verdict = failures.classify(results)
    assert verdict["outcome"] == "failed", verdict


def test_axis_mirror_belongs_to_axisymmetric_cases(tmp_path):
    case = rings_case(tmp_path, extra_run="  axis_mirror = .false.")
    case.write_text(case.read_text().replace("  geometry = 'axisymmetric'\n", ""))
    with pytest.raises(CaseError, match="axis_mirror is used only with geometry = 'axisymmetric'"):
        Simulation(case)


def test_ring_column_at_rest_with_the_silo_viscosity(tmp_path):
    """bench/axis_stability.py's elastic column (the pellets' K and G, 0.01 m rings) on a mirror
    floor in a mirror wall under gravity: at the silo cases' alpha = 0.5 the rings stay at rest
    for 20 ms (largest radial speed below 1e-3 m/s; 1.5e-5 measured), as the plane column does
    without viscosity. Below alpha 0.5 the rings next to the axis are unstable (bench/axis_stability.py
    records the growth rates): this guards the operating point the silo relies on."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))
    from axis_stability import column_case, growth

    # and alpha 1 on the reconstructed approach (viscosity_reconstruction, the silo cases' choice):
    # the rings' particle-scale mode keeps its whole approach there (1.3e-4 m/s at most measured)
    for geometry, alpha, reconstruction in (("axisymmetric", 0.5, False), ("cartesian", 0.0, False),
                                            ("axisymmetric", 1.0, True)):
        path = tmp_path / f"column_{geometry}_{reconstruction}.nml"
        path.write_text(column_case(geometry, alpha, reconstruction))
        out = tmp_path / f"column_{geometry}_{reconstruction}.h5"
        run(path, out).close()
        row = growth(out)
        assert row["status"] == "completed", (geometry, row["status"])
        assert max(row["peak_radial_speed"]) < 1e-3, (geometry, alpha, max(row["peak_radial_speed"]))
