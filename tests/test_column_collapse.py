"""Granular column collapse (cases/column_collapse_2d.nml; Bui et al. 2008, Nguyen et al. 2017;
docs/validation.md), Drucker-Prager on walls of virtual particles.

The default suite runs the shipped case coarsely and a known-bad time step; the scaling laws at
aspect ratios 0.5, 1 and 2 are checked by the `validation` runs (pytest -m validation; run by
.ci/run on the release build; bench/column_collapse.py plots the profiles)."""
import math

import numpy as np
import pytest

from pysph_fortran import Case, run
from pysph_fortran.errors import SimulationError

from conftest import CASES


def collapse_case(aspect, spacing, t_end):
    """The shipped case with the column's aspect ratio a = H0/L0 (L0 = 0.2 m for a < 1, else
    0.1 m, as in the experiments' range) and the particle spacing changed."""
    case = Case.from_file(CASES / "column_collapse_2d.nml")
    width = 0.2 if aspect < 1 else 0.1
    height = aspect * width
    case.run["t_end"] = t_end
    case.particles[0].update(x_max=[width, height], spacing=spacing)
    case.particles[1].update(x_min=[-3 * spacing, -3 * spacing], x_max=[1.0, 0.0], spacing=spacing)
    case.particles[2].update(x_min=[-3 * spacing, 0.0], x_max=[0.0, height + 0.05], spacing=spacing)
    return case, width, height


def final_profile(results, spacing):
    """Run-out (front of the deposit, ignoring the 0.2% outermost particles), height at the
    wall, and the largest speed at the end."""
    frame = results.frame(-1)
    real = frame["type"] == 1
    x, y = frame["x"][real], frame["y"][real]
    speed = np.hypot(frame["vx"][real], frame["vy"][real])
    run_out = np.percentile(x, 99.8) + 0.5 * spacing
    at_wall = y[x < 2 * spacing].max() + 0.5 * spacing
    return run_out, at_wall, speed.max()


def nguyen_laws(aspect):
    """Nguyen et al. (2017) for aluminium rods: final height at the wall h and run-out d."""
    if aspect < 0.65:
        return 1.0, None                       # h / h0; run-out not given by the law
    height_ratio = 1.0 / (1.42 * aspect ** (2.0 / 3.0))
    spread = 3.25 * aspect ** 0.96 if aspect < 1.5 else 3.80 * aspect ** 0.73
    return height_ratio, 1.0 + spread          # h / h0, d / d0


def test_coarse_collapse_keeps_its_height_at_the_wall():
    spacing = 0.01
    case, width, height = collapse_case(0.5, spacing, t_end=0.6)
    results = run(case)
    assert results.status == "completed"
    run_out, at_wall, speed = final_profile(results, spacing)
    assert at_wall == pytest.approx(height, rel=0.15)
    assert run_out > 1.3 * width                    # it did collapse
    assert speed < 0.05                             # and has come to rest


def test_time_step_past_the_limit_fails_detectably():
    case, _, _ = collapse_case(0.5, 0.01, t_end=0.2)
    case.run["dt"] = 1.0e-3                         # ~20x the CFL limit
    case.run["allow_unstable"] = True
    with pytest.raises(SimulationError, match=r"non-finite or invalid value at step \d+, time .*: particle \d+"):
        run(case)


@pytest.mark.validation
@pytest.mark.parametrize("aspect", [0.5, 1.0, 2.0])
def test_collapse_follows_the_scaling_laws(aspect):
    """The scaling-law check at 1.875 mm (15 to 40 minutes each on one core). Measured on commit
    dd031ff (README): a = 0.5 h/h0 0.993; a = 1 h/h0 0.679, d/d0 3.68 (-13.5 % of 4.25); a = 2
    h/h0 0.444, d/d0 6.99 (-4.2 % of 7.30). At 2.5 mm the run-out at a = 1 was 15.5 % short."""
    spacing = 0.001875
    case, width, height = collapse_case(aspect, spacing, t_end=1.0)
    results = run(case)
    run_out, at_wall, speed = final_profile(results, spacing)
    height_ratio, run_out_ratio = nguyen_laws(aspect)
    assert speed < 0.05
    # within 15% of the laws (docs/validation.md)
    assert at_wall / height == pytest.approx(height_ratio, rel=0.15)
    if run_out_ratio is not None:
        assert run_out / width == pytest.approx(run_out_ratio, rel=0.15)
