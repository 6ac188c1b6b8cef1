"""Validation: the Liu & Liu shock tube against the exact Riemann solution, and convergence
of the standard Sod problem (Liu & Liu 2003, sect. 4; Sod 1978; docs/validation.md)."""
import numpy as np
import pytest

import pysph_fortran as pf
from pysph_fortran.riemann import l1_density_error

# L1 density error of the original Liu & Liu Fortran code on this set-up (docs/validation.md,
# measured with gfortran -O2): ours must be lower.
LIU_LIU_L1 = 0.0137


def final_l1(results, left, right, x0, lo, hi, gamma=1.4):
    frame = results.frame(-1)
    return l1_density_error(frame["x"], frame["rho"], results.time(-1), left, right, gamma, x0, lo, hi)


def test_liu_liu_shock_tube_beats_the_original_code(cases, tmp_path):
    results = pf.run(cases / "shock_tube.nml", out=tmp_path / "shock_tube.h5")
    assert results.status == "completed"
    assert results.time(-1) == pytest.approx(0.2, abs=1e-12)
    assert results.n_particles == 400
    error = final_l1(results, (1.0, 0.0, 1.0), (0.25, 0.0, 0.1795), 0.0, -0.35, 0.35)
    print(f"shock tube L1 density error on [-0.35, 0.35]: {error:.5f} (Liu & Liu code: {LIU_LIU_L1})")
    assert error < LIU_LIU_L1


def sod_case(cases, refinement):
    """cases/sod.nml with every spacing and smoothing length divided by `refinement`."""
    case = pf.Case.from_file(cases / "sod.nml")
    for generator in case.particles:
        generator["spacing"] = generator["spacing"] / refinement
        generator["h"] = generator["h"] / refinement
    return case


def test_sod_error_falls_as_particles_double(cases, tmp_path):
    errors = []
    for refinement in (0.5, 1.0, 2.0):
        results = pf.run(sod_case(cases, refinement), out=tmp_path / f"sod_{refinement}.h5")
        errors.append(final_l1(results, (1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 0.5, 0.1, 0.9))
    print("Sod L1 density errors at 450, 900, 1800 particles:", errors)
    assert errors[1] < errors[0] and errors[2] < errors[1]
    # First order at a shock: each doubling should cut the error by a clear margin.
    assert errors[2] < 0.75 * errors[0]
