"""formulation = 'total_lagrangian' (fortran/src/forces/total_lagrangian.f90): sums over the
neighbours of the initial configuration with corrected kernel gradients taken there. Checked:
the deformation gradient is exact for a linear motion, a free block keeps its momentum, results
do not depend on the thread count, what the form does not model is refused, and the oscillating
plate's period (within 3 % of 0.2541 s, converging; bench/oscillating_plate.py)."""
import sys
from pathlib import Path

import numpy as np
import pytest

import pysph_fortran as pf

CASES = Path(__file__).resolve().parent.parent / "cases"
sys.path.insert(0, str(CASES))
import make_oscillating_plate as plate  # noqa: E402

RHO, YOUNGS, POISSON = 1000.0, 2.0e6, 0.3975
DX = 1.0e-3


def block_case(tmp_path, velocity, n=30, correction="quadratic", **sph):
    """A free square block of n x n particles (spacing DX, centred on the origin), elastic, with
    the velocity field velocity(x, y) -> (vx, vy), total Lagrangian."""
    c = (np.arange(n) - 0.5 * (n - 1)) * DX
    x, y = [a.ravel() for a in np.meshgrid(c, c, indexing="ij")]
    vx, vy = velocity(x, y)
    path = tmp_path / "block.particles"
    np.savetxt(path, np.column_stack([x, y, vx, vy]), header="x y vx vy")
    settings = dict(density="continuity", search="cell_list", h_factor=1.3, alpha=0.0, beta=0.0,
                    formulation="total_lagrangian", gradient_correction=correction)
    settings.update(sph)
    return pf.Case(
        run=dict(name="block", dimension=2, n_steps=3, cfl=0.3, output_interval=0.0),
        sph=settings,
        materials=[dict(id=1, model="elastic", reference_density=RHO, youngs_modulus=YOUNGS, poisson_ratio=POISSON)],
        particles=[dict(shape="file", file=str(path), spacing=DX, density=RHO)],
    )


@pytest.mark.parametrize("correction", ["none", "quadratic"])
def test_a_linear_motion_gives_the_exact_deformation(tmp_path, correction):
    # v = (a x, b y): after time t every particle that no edge disturbance has reached has
    # F = diag(1 + a t, 1 + b t), so rho = rho0 / ((1 + a t)(1 + b t)) and the stress is the
    # St. Venant-Kirchhoff stress of that stretch, also next to a free surface of the reference
    # (the corrected gradient is exact for linear fields); a disturbance travels one support a step.
    a, b = 2.0, -1.0
    case = block_case(tmp_path, lambda x, y: (a * x, b * y), correction=correction)
    with pf.Simulation(case) as sim:
        sim.advance(3)
        state = sim.state()
        t = sim.info["time"]
    x0 = state["x"] / (1.0 + a * t)
    y0 = state["y"] / (1.0 + b * t)
    inner = np.maximum(np.abs(x0), np.abs(y0)) < 15 * DX - 4 * 2.6e-3
    assert inner.sum() >= 4
    expected = RHO / ((1.0 + a * t) * (1.0 + b * t))
    assert np.allclose(state["rho"][inner], expected, rtol=1e-12, atol=0.0)
    lame = YOUNGS * POISSON / ((1 + POISSON) * (1 - 2 * POISSON))
    shear = YOUNGS / (2 * (1 + POISSON))
    ex, ey = 0.5 * ((1 + a * t) ** 2 - 1), 0.5 * ((1 + b * t) ** 2 - 1)
    s_xx = (lame * (ex + ey) + 2 * shear * ex)   # second Piola-Kirchhoff
    s_yy = (lame * (ex + ey) + 2 * shear * ey)
    s_zz = lame * (ex + ey)
    jac = (1 + a * t) * (1 + b * t)
    cauchy = np.array([s_xx * (1 + a * t) ** 2, s_yy * (1 + b * t) ** 2, s_zz]) / jac
    pressure = -cauchy.mean()
    assert np.allclose(state["p"][inner], pressure, rtol=1e-9, atol=1e-12 * abs(cauchy).max())
    # the deviator (xx) in Voigt order
    assert np.allclose(state["sxx"][inner], cauchy[0] + pressure, rtol=1e-9, atol=1e-9 * abs(cauchy).max())


def test_a_linear_motion_gives_the_exact_deformation_in_3d(tmp_path):
    # The same in 3D: v = (a x, b y, c z) on a 24^3 cube, the middle after 3 steps.
    a, b, c_ = 2.0, -1.0, 0.5
    n = 24
    grid = (np.arange(n) - 0.5 * (n - 1)) * DX
    x, y, z = [g.ravel() for g in np.meshgrid(grid, grid, grid, indexing="ij")]
    path = tmp_path / "cube.particles"
    np.savetxt(path, np.column_stack([x, y, z, a * x, b * y, c_ * z]), header="x y z vx vy vz")
    case = pf.Case(
        run=dict(name="cube", dimension=3, n_steps=3, cfl=0.3, output_interval=0.0),
        sph=dict(density="continuity", search="position_code", h_factor=1.3, alpha=0.0, beta=0.0,
                 formulation="total_lagrangian"),
        materials=[dict(id=1, model="elastic", reference_density=RHO, youngs_modulus=YOUNGS, poisson_ratio=POISSON)],
        particles=[dict(shape="file", file=str(path), spacing=DX, density=RHO)],
    )
    with pf.Simulation(case) as sim:
        sim.advance(3)
        state = sim.state()
        t = sim.info["time"]
    stretch = np.array([1.0 + a * t, 1.0 + b * t, 1.0 + c_ * t])
    x0 = np.stack([state["x"], state["y"], state["z"]]) / stretch[:, None]
    inner = np.abs(x0).max(axis=0) < 0.5 * n * DX - 4 * 2.6e-3
    assert inner.sum() >= 8
    assert np.allclose(state["rho"][inner], RHO / stretch.prod(), rtol=1e-12, atol=0.0)


def test_a_free_block_keeps_its_momentum(tmp_path):
    rng = np.random.default_rng(3)
    case = block_case(tmp_path, lambda x, y: (rng.normal(0.0, 0.05, x.size), rng.normal(0.0, 0.05, x.size)),
                      n=16, alpha=1.0, beta=1.0)
    case.run.update(n_steps=200)
    with pf.Simulation(case) as sim:
        first = sim.state()
        sim.advance(200)
        last = sim.state()
    scale = np.abs(first["mass"] * first["vx"]).sum()
    for v in ("vx", "vy"):
        before, after = (first["mass"] * first[v]).sum(), (last["mass"] * last[v]).sum()
        assert abs(after - before) < 1e-12 * scale


def test_a_vibrating_block_keeps_its_energy(tmp_path):
    # Kinetic plus internal energy (the strain energy, integrated in e through the stress power):
    # the semi-discrete system conserves it, so what changes is the time integration's error,
    # which falls as dt^2. A smooth vibration of the free block (half-width L: v = U (sin(pi x /
    # 2 L), sin(pi y / 2 L))) for 1.6 ms, no viscosity, at two fixed steps below the CFL step.
    half = 15 * DX
    energy = lambda s: (s["mass"] * (0.5 * (s["vx"] ** 2 + s["vy"] ** 2) + s["e"])).sum()
    kinetic = lambda s: (s["mass"] * 0.5 * (s["vx"] ** 2 + s["vy"] ** 2)).sum()
    errors = []
    for dt in (4.0e-6, 2.0e-6):
        case = block_case(tmp_path, lambda x, y: (0.05 * np.sin(0.5 * np.pi * x / half),
                                                  0.05 * np.sin(0.5 * np.pi * y / half)), alpha=0.0, beta=0.0)
        case.run.update(n_steps=round(1.6e-3 / dt), dt=dt)
        with pf.Simulation(case) as sim:
            first = sim.state()
            sim.run_to_end()
            last = sim.state()
        errors.append(abs(energy(last) / energy(first) - 1.0))
        print(f"dt {dt:.1e}: kinetic {kinetic(first):.4e} -> {kinetic(last):.4e}, energy error {errors[-1]:.2e}")
        assert kinetic(last) < 0.5 * kinetic(first)          # the energy did move into strain
    assert errors[1] < 1.0e-3
    assert errors[0] / errors[1] > 2.5        # second order in dt: no energy source of its own


def plate_case(tmp_path, across, t_end):
    """cases/oscillating_plate_2d.nml at `across` particles through the thickness."""
    case = pf.Case.from_file(CASES / "oscillating_plate_2d.nml")
    spacing = plate.write(tmp_path, across)
    for group, name in zip(case.particles, ("oscillating_plate_2d.plate", "oscillating_plate_2d.clamp")):
        group["spacing"] = spacing
        group["file"] = str(tmp_path / name)
    case.run.update(t_end=t_end)
    return case


def test_the_plate_case_is_total_lagrangian():
    case = pf.Case.from_file(CASES / "oscillating_plate_2d.nml")
    assert case.sph["formulation"] == "total_lagrangian"
    assert "artificial_stress" not in case.sph


def test_plate_does_not_depend_on_thread_count(tmp_path):
    from test_solver_paths import assert_thread_independent

    case = plate_case(tmp_path, 10, 0.0)
    case.run.update(n_steps=100, output_interval=0.0)
    assert_thread_independent(case.write(tmp_path / "plate_tl.nml"), tmp_path)


@pytest.mark.parametrize("edit, message", [
    (lambda c: c.materials[0].update(model="von_mises", yield_stress=1.0e5), "is not model = 'elastic'"),
    (lambda c: c.sph.update(artificial_stress=0.3), "artificial_stress > 0"),
    (lambda c: c.walls.append(dict(point=[0.0, -0.1], normal=[0.0, 1.0])), "&wall mirror planes"),
])
def test_what_total_lagrangian_does_not_model_is_refused(tmp_path, edit, message):
    case = block_case(tmp_path, lambda x, y: (0 * x, 0 * y), n=4)
    edit(case)
    with pytest.raises(pf.CaseError, match=message):
        pf.Simulation(case)


@pytest.mark.validation
def test_plate_period_within_three_percent(tmp_path):
    # Within 3 % of thin-plate theory's 0.2541 s (plane-strain FE: 0.2552 s) at the
    # test's resolution, 14 particles across (bench/oscillating_plate.py: 6 / 10 / 14 across
    # converge toward it). About 3 minutes.
    from test_solids import plate_period

    path = plate_case(tmp_path, 14, 0.65).write(tmp_path / "plate14.nml")
    period, periods = plate_period(path)
    print(f"period {period:.4f} s ({period / 0.2541 - 1:+.2%} against thin-plate theory)")
    assert periods >= 2
    assert abs(period / 0.2541 - 1.0) < 0.03
