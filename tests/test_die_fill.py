"""Dies filled from a moving shoe (cases/make_die_fill.py).

The simple die at the coarse spacing of 1 mm (five particles across the die): not the
fill-ratio validation (that needs 0.5 mm or finer: see the generator's docstring); it checks
that the die fills and keeps its powder, which a broken wall or density update shows at once (the die
empties again, or powder leaves the table).

The stepped die (23 x 23 mm, a 14 x 11 mm block on its floor, 200 mm/s) against the section
densities Wu & Cocks measured (thesis Paper B, Table 1; docs/validation.md), in both
directions: at 0.75 mm in the suite, at 0.5 mm behind the `validation` marker."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import DEBUG_BUILD
from pysph_fortran import Results, run

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "cases"))
import make_die_fill  # noqa: E402


def test_the_die_fills_and_keeps_its_powder(tmp_path):
    speed, spacing = 0.3, 1.0e-3
    case = tmp_path / "die_fill.nml"
    case.write_text(make_die_fill.case_text(speed=speed, spacing=spacing, settle=0.15))
    results = run(case, out=tmp_path / "die_fill.h5")
    assert results.status == "completed"
    travel_end = results.case_params["run.t_end"] - 0.15        # the shoe's rear wall has passed
    passed = int(np.argmin(np.abs(np.array([results.time(k) for k in range(len(results))]) - travel_end)))
    at_pass = make_die_fill.fill_ratio(tmp_path / "die_fill.h5", passed)
    settled = make_die_fill.fill_ratio(tmp_path / "die_fill.h5")
    assert 0.2 < settled["delta"] < 1.0
    # what entered stays: every particle below the die's mouth when the shoe has passed is still
    # in the die at the end (until keep_out_of_walls re-checked a particle it had put back onto
    # the floor, one in a floor corner crept under the side wall: the debug build's run lost id
    # 117 that way, 1 mm into the right wall at floor level)
    with Results(tmp_path / "die_fill.h5") as res:
        before, after = res.frame(passed), res.frame(-1)

        def ids_in_die(frame, below):
            inside = ((frame["type"] == 1) & (frame["x"] > -0.5 * spacing) &
                      (frame["x"] < make_die_fill.DIE_WIDTH + 0.5 * spacing) & (frame["y"] < below))
            return set(frame["id"][inside].tolist())

        entered = ids_in_die(before, -spacing)
        assert len(entered) > 0.15 * make_die_fill.DIE_DEPTH * make_die_fill.DIE_WIDTH / spacing**2
        assert entered <= ids_in_die(after, 0.0)
    assert settled["delta_mass"] >= at_pass["delta_mass"] - 1.0e-9
    # the powder in the die is packed (not loosened, not squeezed into the walls)
    assert abs(settled["rho_die"] / make_die_fill.DENSITY - 1.0) < 0.1
    free_fall = (speed**2 + 2 * 9.81 * (make_die_fill.POWDER_HEIGHT + make_die_fill.DIE_DEPTH)) ** 0.5
    with Results(tmp_path / "die_fill.h5") as res:
        for k in range(len(res)):
            frame = res.frame(k)
            real = frame["type"] == 1
            x, y = frame["x"][real], frame["y"][real]
            # nothing below the die floor's surface (keep_out_of_walls holds some on it) or past
            # the table's ends, nothing thrown up
            assert y.min() >= -make_die_fill.DIE_DEPTH - 1.0e-9
            # below the table top, powder is only in the die: none inside its side walls or the
            # table (walls' surfaces at x = 0, x = die width and y = 0)
            below = y < -1.0e-9
            if below.any():
                assert x[below].min() >= -1.0e-9 and x[below].max() <= make_die_fill.DIE_WIDTH + 1.0e-9
            assert y.max() < make_die_fill.POWDER_HEIGHT + 2 * spacing
            # no powder is faster than in free fall from the shoe's powder top to the die floor
            assert np.hypot(frame["vx"][real], frame["vy"][real]).max() < free_fall
        last = res.frame(-1)
        in_die = (last["x"] > 0) & (last["x"] < make_die_fill.DIE_WIDTH) & (last["y"] < 0) & (last["type"] == 1)
        assert np.hypot(last["vx"][in_die], last["vy"][in_die]).max() < 0.05


#: Wu & Cocks's measured densities over the mean (thesis Paper B, Table 1)
EXPERIMENT = {"WN": {"bottom_wide": 1.0148, "bottom_narrow": 0.9816, "top": 0.9985},
              "NW": {"bottom_wide": 1.0126, "bottom_narrow": 0.9656, "top": 1.0010}}


def stepped_sections(sphsim, tmp_path, spacing):
    """Run the stepped die both ways side by side (one sphsim process each, one thread) and
    measure the section densities."""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    runs = {}
    for direction in ("WN", "NW"):
        case = tmp_path / f"stepped_{direction}.nml"
        case.write_text(make_die_fill.case_text(speed=0.2, spacing=spacing, die="stepped", direction=direction))
        out = tmp_path / f"stepped_{direction}.h5"
        runs[direction] = (out, subprocess.Popen([sphsim, str(case), "-o", str(out), "--quiet"], env=env,
                                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
    sections = {}
    for direction, (out, process) in runs.items():
        output, _ = process.communicate(timeout=1800)
        assert process.returncode == 0, output
        with Results(out) as results:
            assert results.status == "completed"
        sections[direction] = make_die_fill.section_densities(out, direction)
    return sections


def test_stepped_die_section_densities_at_0_75_mm(sphsim, tmp_path):
    """At 0.75 mm (four particles across the narrow section) every section is within 3 % of
    the experiment in both directions (measured: WN 0.994 / 0.995 / 1.002, NW 0.992 / 0.948 /
    1.008 for bottom wide / bottom narrow / top), the narrow section is the lowest when the
    shoe passes it first (NW), and lower in NW than in WN as measured. Not asserted here: WN's
    narrow section lowest (0.995 against the wide 0.994: a tie at this spacing; 0.5 mm resolves
    it, see the validation test). The debug build (bounds checks, 3 minutes at 0.75 mm) runs
    the same checks at 1 mm, where they hold too (WN 0.993 / 1.006 / 1.001, NW 1.000 / 0.955 /
    1.005)."""
    sections = stepped_sections(sphsim, tmp_path, 1.0e-3 if DEBUG_BUILD else 0.75e-3)
    for direction, measured in EXPERIMENT.items():
        got = sections[direction]
        # the die is filled (the shoe passes at 200 mm/s, above the simple die's critical 167.6)
        assert got["fill"] > 0.9, (direction, got)
        for name, value in measured.items():
            assert abs(got[name] / value - 1.0) < 0.03, (direction, name, got[name], value)
    nw, wn = sections["NW"], sections["WN"]
    assert nw["bottom_narrow"] < min(nw["bottom_wide"], nw["top"])
    assert nw["bottom_narrow"] < wn["bottom_narrow"]


@pytest.mark.validation
def test_stepped_die_section_densities_at_0_5_mm(sphsim, tmp_path):
    """The section-density check at 0.5 mm (six particles across the narrow section; about 3 minutes
    a direction): in both directions the bottom narrow section has the lowest density, as the
    experiments show, and each section is within 3 % of the measured value (measured: WN 0.998
    / 0.981 / 1.003, NW 0.999 / 0.960 / 1.005)."""
    sections = stepped_sections(sphsim, tmp_path, 0.5e-3)
    for direction, measured in EXPERIMENT.items():
        got = sections[direction]
        assert got["bottom_narrow"] < min(got["bottom_wide"], got["top"]), (direction, got)
        for name, value in measured.items():
            assert abs(got[name] / value - 1.0) < 0.03, (direction, name, got[name], value)


def test_shipped_die_cases_are_the_generators(cases):
    """cases/die_fill_simple.nml and die_fill_stepped.nml are what make_die_fill.py writes by
    default, so the two cannot drift apart."""
    assert (cases / "die_fill_simple.nml").read_text() == make_die_fill.case_text()
    assert (cases / "die_fill_stepped.nml").read_text() == make_die_fill.case_text(die="stepped")
