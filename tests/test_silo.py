"""Silo discharge, axisymmetric (cases/silo_lab_axisymmetric.nml, a coarse version): the walls,
friction, gate opening, particle removal and the Krieg model working together. Quantitative
checks against Beverloo and Janssen belong to the full-size silo (issue 6, bench)."""
import numpy as np
import pytest

from pysph_fortran import Case, run

from conftest import CASES


@pytest.fixture(scope="module")
def silo():
    case = Case.from_file(CASES / "silo_lab_axisymmetric.nml")
    case.run["t_end"] = 1.0
    case.run["output_interval"] = 0.1
    return run(case), case.particles[0]["spacing"]


def test_settles_then_discharges_through_the_opened_gate(silo):
    results, dx = silo
    times = np.array([results.time(k) for k in range(len(results))])
    removed = results.removed_mass()
    closed = times < 0.5
    walls = [int(np.sum(results.frame(k)["type"] == 2)) for k in range(len(results))]
    # nothing leaves while the gate is shut, and the material is at rest just before it opens
    assert np.all(removed[closed] == 0.0)
    before = results.frame(int(np.nonzero(closed)[0][-1]))
    real = before["type"] == 1
    assert np.abs(before["vy"][real]).max() < 0.02
    # the gate's wall particles are removed at 0.5 s; then material flows out and falls
    assert walls[-1] == walls[0] - 3 * round(0.06 / dx)
    last = results.frame(-1)
    real = last["type"] == 1
    assert np.sum(last["mass"][real][last["y"][real] < 0.0]) + removed[-1] > 0.0
    assert np.all(np.diff(removed) >= 0.0)


def test_funnel_flow_draws_the_centre_down_first(silo):
    results, dx = silo
    times = np.array([results.time(k) for k in range(len(results))])
    first = results.frame(int(np.nonzero(times < 0.5)[0][-1]))     # settled, gate still shut
    last = results.frame(-1)
    real0, real1 = first["type"] == 1, last["type"] == 1
    ids0, ids1 = first["id"][real0], last["id"][real1]
    z0 = dict(zip(ids0, first["y"][real0]))
    r1, z1 = last["x"][real1], last["y"][real1]
    drop = np.array([z0[i] - z for i, z in zip(ids1, z1)])
    centre = r1 < 0.1
    wall = r1 > 0.24 - 1.5 * dx
    upper = z1 > 0.3
    # since the gate opened, the core above the outlet has moved down, the material at the
    # wall much less
    assert drop[centre & upper].mean() > 0.005
    assert drop[centre & upper].mean() > 20 * max(drop[wall & upper].mean(), 1e-5)
