"""Particle generators: lattices, discs and rings, cylinders and particle files."""
import numpy as np
import pytest

import pysph_fortran as pf

GAS = [dict(id=1, model="ideal_gas")]


def initial_state(particles, dimension, tmp_path=None):
    case = pf.Case(run=dict(dimension=dimension, dt=1e-8, n_steps=1), materials=GAS, particles=particles)
    with pf.Simulation(case) as sim:
        return sim.state()


def test_lattice_positions_offset_and_mass():
    state = initial_state([dict(shape="rectangle", x_min=[0.0, 1.0], x_max=[1.0, 1.5], spacing=0.1,
                                density=2.0)], 2)
    assert state["x"].shape == (50,)
    assert np.isclose(state["x"].min(), 0.05) and np.isclose(state["y"].max(), 1.45)
    assert np.allclose(state["mass"], 2.0 * 0.1**2)
    corner = initial_state([dict(shape="line", x_min=[-0.6], x_max=[0.0], spacing=0.001875, offset=0.0,
                                 density=1.0)], 1)
    assert corner["x"].shape == (320,) and corner["x"][0] == -0.6


def test_ring_keeps_only_the_annulus():
    # The rubber ring of Gray et al. (2001): inner radius 0.03, outer 0.04, dx = 0.001.
    state = initial_state([dict(shape="disc", centre=[0.1, 0.0], radius=0.04, inner_radius=0.03,
                                spacing=0.001, density=1.0)], 2)
    r = np.hypot(state["x"] - 0.1, state["y"])
    assert r.min() >= 0.03 and r.max() < 0.04
    expected = np.pi * (0.04**2 - 0.03**2) / 0.001**2
    assert abs(len(r) - expected) / expected < 0.01


def test_cylinder_along_z():
    # The Taylor bar: D0 = 7.6 mm, L0 = 25.4 mm.
    dx = 7.6e-3 / 8
    state = initial_state([dict(shape="cylinder", centre=[0.0, 0.0, 0.0], radius=3.8e-3, length=25.4e-3,
                                spacing=dx, density=7850.0, velocity=[0.0, 0.0, -220.0])], 3)
    r = np.hypot(state["x"], state["y"])
    assert r.max() < 3.8e-3
    assert state["z"].min() > 0.0 and state["z"].max() < 25.4e-3
    assert np.all(state["vz"] == -220.0)
    volume = len(r) * dx**3
    assert abs(volume - np.pi * 3.8e-3**2 * 25.4e-3) / volume < 0.05


def test_particle_file_with_velocities(tmp_path):
    (tmp_path / "points.txt").write_text("# x y vx vy\n0.0 0.0  1.0 0.0\n0.1 0.0  0.0 2.0\n\n0.2 0.05 0 0\n")
    case = pf.Case(run=dict(dimension=2, dt=1e-4, n_steps=1), materials=GAS,
                   particles=[dict(shape="file", file="points.txt", spacing=0.1, density=1.0)])
    path = case.write(tmp_path / "case.nml")
    with pf.Simulation(path) as sim:
        state = sim.state()
    assert np.array_equal(state["x"], [0.0, 0.1, 0.2]) and np.array_equal(state["y"], [0.0, 0.0, 0.05])
    # The state is synchronised at t = 0, so the velocities are the ones given.
    assert np.array_equal(state["vx"], [1.0, 0.0, 0.0]) and np.array_equal(state["vy"], [0.0, 2.0, 0.0])


def test_particle_file_errors_name_the_line(tmp_path):
    (tmp_path / "points.txt").write_text("0.0 0.0\n0.1 oops\n")
    case = pf.Case(run=dict(dimension=2, dt=1e-4, n_steps=1), materials=GAS,
                   particles=[dict(shape="file", file="points.txt", spacing=0.1, density=1.0)])
    with pytest.raises(pf.CaseError, match=r"points.txt:2: not a number"):
        pf.Simulation(case.write(tmp_path / "case.nml"))
    (tmp_path / "points.txt").write_text("0.0 0.0\n0.1 0.2 0.3\n")
    with pytest.raises(pf.CaseError, match=r"points.txt:2: expected 2 position columns"):
        pf.Simulation(tmp_path / "case.nml")


@pytest.mark.parametrize("particles, message", [
    (dict(shape="disc", radius=0.1, x_min=[0.0, 0.0]), "'x_min' is not used by shape 'disc'"),
    (dict(shape="cylinder", radius=0.1), "shape 'cylinder' does not fit dimension 2"),
    (dict(shape="disc"), "shape 'disc' needs 'radius'"),
    (dict(shape="disc", radius=0.1, inner_radius=0.2), "inner_radius = 0.2 must be below radius = 0.1"),
    (dict(shape="rectangle", x_min=[0.0, 0.0]), "shape 'rectangle' needs 'x_max'"),
])
def test_shape_parameters_are_checked(tmp_path, particles, message):
    case = pf.Case(run=dict(dimension=2, dt=1e-4, n_steps=1), materials=GAS,
                   particles=[dict(particles, spacing=0.01, density=1.0)])
    with pytest.raises(pf.CaseError, match=message):
        case.check()
