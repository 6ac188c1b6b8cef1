"""Bad input stops the run before any step, with a message naming the file, line, group,
parameter, the bad value and what is allowed: exit status 2 from sphsim, CaseError from
Python (and the Python process lives on)."""
import textwrap

import pytest

import pysph_fortran as pf
from conftest import run_sphsim

GOOD = """\
&run
  name = 'tiny'
  dimension = 1
  dt = 0.001
  n_steps = 3
/
&material
  id = 1
  model = 'ideal_gas'
/
&particles
  shape = 'line'
  x_min = 0.0
  x_max = 1.0
  spacing = 0.05
  density = 1.0
  energy = 1.0
/
"""


def write_case(tmp_path, text, name="case.nml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def replace_line(old, new):
    assert old in GOOD
    return GOOD.replace(old, new)


# (case text, fragments the message must contain)
BAD_CASES = {
    "unknown parameter": (replace_line("  n_steps = 3", "  n_step = 3"),
                          [":5:", "&run", "unknown parameter 'n_step'", "n_steps"]),
    "wrong type (text for an integer)": (replace_line("  dimension = 1", "  dimension = 'one'"),
                                         [":3:", "dimension = 'one'", "expected one integer", "integer >= 1"]),
    "wrong type (real for an integer)": (replace_line("  n_steps = 3", "  n_steps = 2.5"),
                                         [":5:", "n_steps = 2.5", "expected one integer"]),
    "wrong type (text for a number)": (replace_line("  spacing = 0.05", "  spacing = fine"),
                                       [":15:", "spacing = fine", "expected one number", "> 0"]),
    "out of range": (replace_line("  density = 1.0", "  density = -2.0"),
                     [":16:", "&particles", "density = -2.0", "out of range", "> 0"]),
    "out of range integer": (replace_line("  dimension = 1", "  dimension = 4"),
                             [":3:", "dimension = 4", "out of range", "<= 3"]),
    "not an allowed choice": (replace_line("  model = 'ideal_gas'", "  model = 'water'"),
                              [":9:", "&material", "model = 'water'", "not an allowed choice", "ideal_gas"]),
    "missing required value": (replace_line("  spacing = 0.05\n", ""),
                               [":11:", "&particles", "required parameter 'spacing' is missing"]),
    "unknown group": (GOOD + "&solver\n  x = 1\n/\n", [":19:", "unknown group '&solver'"]),
    "group not closed": (GOOD + "&sph\n  kernel = 'cubic_spline'\n", [":19:", "'&sph' is not closed"]),
    "parameter given twice": (replace_line("  n_steps = 3", "  n_steps = 3\n  n_steps = 4"),
                              [":6:", "'n_steps' is given twice", "line 5"]),
    "no end of run": (replace_line("  n_steps = 3\n", ""), ["the run has no end"]),
    "undefined material": (replace_line("  energy = 1.0", "  energy = 1.0\n  material = 7"),
                           [":18:", "material = 7 is not defined"]),
    "shape does not fit dimension": (replace_line("  shape = 'line'", "  shape = 'box'"),
                                     [":12:", "shape 'box' does not fit dimension 1"]),
    "empty region": (replace_line("  x_max = 1.0", "  x_max = -1.0"),
                     [":14:", "x_max must exceed x_min"]),
    "vector too long": (replace_line("  x_min = 0.0", "  x_min = 0.0, 0.0"),
                        [":13:", "expected 1 to 1 numbers"]),
    "missing value": (replace_line("  dt = 0.001", "  dt ="), [":4:", "'dt' has no value"]),
}


@pytest.mark.parametrize("kind", BAD_CASES)
def test_sphsim_refuses_bad_case_with_exit_2(tmp_path, kind):
    text, fragments = BAD_CASES[kind]
    path = write_case(tmp_path, text)
    out = tmp_path / "out.h5"
    result = run_sphsim(path, "-o", out, "--quiet")
    assert result.returncode == 2, result.stderr
    message = result.stderr
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    assert not out.exists(), "no results file is written for a case that fails to read"


@pytest.mark.parametrize("kind", BAD_CASES)
def test_python_raises_case_error_and_lives_on(tmp_path, kind):
    text, fragments = BAD_CASES[kind]
    path = write_case(tmp_path, text)
    with pytest.raises(pf.CaseError) as caught:
        pf.Simulation(path)
    for fragment in fragments:
        assert fragment in str(caught.value), (fragment, str(caught.value))
    # The interpreter is still alive and the solver still works after the failure.
    good = write_case(tmp_path, GOOD, "good.nml")
    with pf.Simulation(good) as sim:
        sim.advance(3)
        assert sim.info["step"] == 3


def test_missing_case_file(tmp_path):
    missing = tmp_path / "nowhere.nml"
    result = run_sphsim(missing, "--quiet")
    assert result.returncode == 2
    assert "does not exist" in result.stderr and str(missing) in result.stderr
    with pytest.raises(pf.CaseError):
        pf.Simulation(missing)


def test_good_case_passes_the_check(tmp_path):
    case = pf.Case.from_file(write_case(tmp_path, GOOD))
    case.check()   # raises on failure


def test_usage_errors_exit_1(tmp_path):
    assert run_sphsim().returncode == 1
    assert run_sphsim("--frobnicate").returncode == 1
    assert "usage" in run_sphsim("--help").stdout
