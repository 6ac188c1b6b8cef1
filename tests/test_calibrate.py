"""Calibration: the fit recovers the modulus that made synthetic data, resumes from its
records, and refuses bad specs with the file and line.

The model problem is the oscillating plate (cases/oscillating_plate_2d.nml) at two particles
through the thickness and 0.75 s, about a second a run: its tip period goes as E^-1/2, so
the data pin the modulus down and the Jacobian's standard deviation can be checked against
the one worked out by hand.
"""
import importlib.util
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pysph_fortran as pf
from conftest import CASES, run_sphsim
from pysph_fortran.calibrate import calibrate, key_lines, load_spec
from pysph_fortran.metrics import measure

CLI = [str(Path(sys.executable).parent / "pysph-fortran")]
TRUE_MODULUS = 2.0e6
START = 3.0e6
PERIOD_UNCERTAINTY = 0.003


def _plate_maker():
    spec = importlib.util.spec_from_file_location("make_oscillating_plate", CASES / "make_oscillating_plate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


SPEC = """# the plate's modulus from its period
[case]
file = "plate.nml"

[fit]
max_evaluations = {limit}
xtol = 1.0e-2

[[parameters]]
path = "material.youngs_modulus"
start = {start!r}
lower = 1.5e6
upper = 4.0e6
log = true

[[experiments]]
name = "tip period"
metric = "tip_period"
measured = {period!r}
uncertainty = {sigma!r}
set = {{ "run.output_interval" = 0.005 }}
"""


@pytest.fixture(scope="module")
def plate(tmp_path_factory):
    """A coarse plate case (52 particles) and the period it rings with at TRUE_MODULUS."""
    folder = tmp_path_factory.mktemp("plate")
    spacing = _plate_maker().write(folder, across=2)
    case = pf.Case.from_file(CASES / "oscillating_plate_2d.nml")
    for group in case.particles:
        group["spacing"] = spacing
    case.run["t_end"] = 0.75          # two periods at the lower bound of the fit
    case.run["output_interval"] = 0.005
    case.reference = {}
    case.write(folder / "plate.nml")
    data = case.copy()
    data.materials[0]["youngs_modulus"] = TRUE_MODULUS
    for group in data.particles:
        group["file"] = str(folder / group["file"])
    data.write(folder / "data.nml")
    run_sphsim(folder / "data.nml", "-o", folder / "data.h5", "--quiet", threads=1, check=True)
    with pf.Results(folder / "data.h5") as results:
        period = measure(results, "tip_period")
    return folder, period


def _spec(folder, period, limit=30, start=START):
    path = folder / f"plate_{limit}.toml"
    path.write_text(SPEC.format(limit=limit, start=start, period=period, sigma=PERIOD_UNCERTAINTY))
    return path


@pytest.fixture(scope="module")
def fits(plate):
    """Three calibrations into one folder: stopped after 3 evaluations (an interruption),
    then to the end, then once more."""
    folder, period = plate
    out = folder / "calibration"
    stopped = calibrate(_spec(folder, period, limit=3), out, workers=1, stream=None, figures=False)
    log = io.StringIO()
    full = calibrate(_spec(folder, period), out, workers=1, stream=log)
    again = calibrate(_spec(folder, period), out, workers=1, stream=None)
    return {"stopped": stopped, "full": full, "again": again, "log": log.getvalue(), "out": out,
            "period": period}


def test_fit_recovers_the_modulus_that_made_the_data(fits):
    full = fits["full"]
    fitted = full["best"]["parameters"]["material.youngs_modulus"]
    assert abs(fitted / TRUE_MODULUS - 1.0) < 0.01, fitted
    assert abs(full["experiments"][0]["fitted"] / fits["period"] - 1.0) < 2e-3
    # the start was far off: the data's period is missed by more than 15 uncertainties there
    assert abs(full["experiments"][0]["start"] - fits["period"]) > 15 * PERIOD_UNCERTAINTY
    assert abs(full["experiments"][0]["residual"]) < 0.5
    assert full["evaluations"][0]["parameters"]["material.youngs_modulus"] == START
    assert not full["parameters"][0]["at_bound"]


def test_jacobian_gives_the_standard_deviation_of_a_period_that_goes_as_one_over_root_modulus(fits):
    # T ~ E^-1/2, so sigma_E / E = 2 sigma_T / T
    full = fits["full"]
    fitted = full["best"]["parameters"]["material.youngs_modulus"]
    expected = 2.0 * PERIOD_UNCERTAINTY / fits["period"] * fitted
    assert full["uncertainty"]["standard_deviation"]["material.youngs_modulus"] == pytest.approx(expected, rel=0.05)
    # one parameter and one experiment: one singular value, the change of the residual over
    # the range of log10 E (0.43 decades) -- E^-1/2 makes that 0.5 ln(10) T / sigma_T per decade
    (singular,) = full["uncertainty"]["singular_values"]
    span = 0.42596873227228116   # log10(4e6 / 1.5e6)
    assert singular == pytest.approx(0.5 * 2.302585 * fits["period"] / PERIOD_UNCERTAINTY * span, rel=0.05)


def test_calibration_json_and_figures_are_written(fits):
    out = fits["out"]
    table = json.loads((out / "calibration.json").read_text())
    assert len(table["evaluations"]) == len(fits["full"]["evaluations"]) >= 4
    costs = [e["cost"] for e in table["evaluations"]]
    assert table["best"]["cost"] == min(costs) < costs[0]
    assert {e["kind"] for e in table["evaluations"]} >= {"start", "jacobian"}
    for image in ("calibration_fit.png", "calibration_path.png"):
        assert (out / image).stat().st_size > 15_000


def test_progress_line_shows_evaluations_best_cost_and_eta(fits):
    lines = [line for line in fits["log"].splitlines() if line.startswith("calibrate: evaluation ")]
    assert len(lines) == len(fits["full"]["evaluations"])
    assert "evaluation 2/30" in lines[1] and "best cost" in lines[1] and "ETA" in lines[-1]


def test_stopped_calibration_resumes_from_its_records_and_a_repeat_runs_nothing(fits):
    stopped, full, again = fits["stopped"], fits["full"], fits["again"]
    assert "limit of 3 evaluations" in stopped["message"]
    # every run of the stopped calibration lies on the full one's path and is not run again
    assert stopped["runs"]["new"] >= 3
    assert full["runs"]["kept"] == stopped["runs"]["new"]
    assert again["runs"] == {"new": 0, "kept": len({key for e in again["evaluations"] for key in e["runs"]})}
    assert again["best"] == full["best"]
    # one folder per distinct case text, each with its record
    runs = sorted((fits["out"] / "runs").iterdir())
    assert len(runs) == stopped["runs"]["new"] + full["runs"]["new"]
    assert all((run / "record.json").exists() for run in runs)


#: problem -> (text of the good spec, its replacement, start of the line named, words of the message)
BAD_SPECS = {
    "unknown parameter": ('path = "material.youngs_modulus"', 'path = "material.youngs_modulos"', 'path = ',
                          "did you mean youngs_modulus?"),
    "start outside the bounds": ("start = 3000000.0", "start = 5.0e6", "start = ", "outside the bounds"),
    "missing metric": ('metric = "tip_period"\n', "", "[[experiments]]", "has no metric"),
    "unknown metric": ('metric = "tip_period"', 'metric = "tip_periodd"', "metric = ", "unknown metric"),
    "unknown parameter set by an experiment": ('"run.output_interval"', '"run.output_intervall"', "set = ",
                                               "no output_intervall in &run"),
}


@pytest.mark.parametrize("problem", list(BAD_SPECS))
def test_bad_spec_exits_2_naming_file_and_line(plate, tmp_path, problem):
    folder, period = plate
    good = _spec(folder, period).read_text()
    old, new, marker, words = BAD_SPECS[problem]
    assert old in good
    text = good.replace(old, new)
    line = next(k for k, entry in enumerate(text.splitlines(), start=1) if entry.startswith(marker))
    bad = folder / f"bad_{problem.replace(' ', '_')}.toml"
    bad.write_text(text)
    result = subprocess.run([*CLI, "calibrate", bad, "-o", tmp_path / "out"], capture_output=True, text=True)
    assert result.returncode == 2, result.stderr
    assert f"{bad}:{line}:" in result.stderr and words in result.stderr, result.stderr
    assert not (tmp_path / "out" / "runs").exists()


def test_key_lines_finds_keys_of_arrays_of_tables_and_inline_tables():
    text = '[case]\nfile = "a.nml"  # c\n\n[[experiments]]\nname = "x"\n[[experiments]]\nset = { "run.t_end" = 1 }\n' \
           '[experiments.options]\nwindow = [0, 1]\n'
    lines = key_lines(text)
    assert lines[("case", "file")] == 2
    assert lines[("experiments", 1)] == 6
    assert lines[("experiments", 1, "set", "run.t_end")] == 7
    assert lines[("experiments", 1, "options", "window")] == 9


def test_shipped_example_spec_is_valid():
    spec = load_spec(CASES / "calibrate_plate.toml")
    assert [p.path for p in spec.parameters] == ["material.youngs_modulus"]
    assert spec.experiments[0].metric == "tip_period"


def test_calibrate_help_explains_every_option():
    result = subprocess.run([*CLI, "calibrate", "--help"], capture_output=True, text=True)
    assert result.returncode == 0
    for option in ("--output", "--workers", "--max-evaluations", "--time-limit", "--check", "--quiet"):
        assert option in result.stdout
    check = subprocess.run([*CLI, "calibrate", CASES / "calibrate_plate.toml", "--check"], capture_output=True, text=True)
    assert check.returncode == 0 and "valid" in check.stdout, check.stderr


BUILDER = '''
def case_text(speed=0.2, name="built"):
    walls = "".join(f"&particles\\n  shape = 'rectangle'\\n  x_min = 0.0, {k}.0\\n  x_max = 1.0, {k}.5\\n"
                    f"  spacing = 0.1\\n  wall = .true.\\n  friction = 0.15\\n/\\n" for k in range(2))
    return (f"&run\\n  name = '{name}'\\n  dimension = 2\\n  t_end = {1.0 / speed!r}\\n/\\n&sph\\n/\\n"
            "&material\\n  id = 1\\n  model = 'elastic'\\n  youngs_modulus = 1.0e6\\n/\\n"
            "&particles\\n  shape = 'rectangle'\\n  x_min = 0.0, 0.0\\n  x_max = 1.0, 1.0\\n  spacing = 0.1\\n/\\n"
            + walls)


def fill(path, scale=1.0):
    return {"delta": scale, "other": 0.0}
'''

BUILT_SPEC = '''[case]
builder = "maker.py"
arguments = { name = "fitted" }

[[parameters]]
path = "particles[*].friction"
start = 0.2
lower = 0.0
upper = 0.5

[[parameters]]
path = "material.youngs_modulus"
start = 2.0e6
lower = 1.0e6
upper = 4.0e6
log = true

[[experiments]]
name = "slow"
metric = "maker.py:fill"
key = "delta"
measured = 0.8
uncertainty = 0.01
[experiments.set]
build.speed = 0.25
'''


def test_builder_spec_addresses_builder_arguments_and_every_wall_with_friction(tmp_path):
    (tmp_path / "maker.py").write_text(BUILDER)
    (tmp_path / "built.toml").write_text(BUILT_SPEC)
    spec = load_spec(tmp_path / "built.toml")
    case = spec.case_for(spec.experiments[0], [0.35, 3.0e6])
    assert case.name == "fitted" and case.run["t_end"] == pytest.approx(4.0)   # speed 0.25 from the experiment
    assert [g.get("friction") for g in case.particles] == [None, 0.35, 0.35]     # the walls only
    assert case.materials[0]["youngs_modulus"] == 3.0e6
    assert spec.experiments[0].key == "delta"
    # a builder argument the function does not take is refused at its line
    bad = BUILT_SPEC.replace("build.speed", "build.sped")
    line = bad.splitlines().index("build.sped = 0.25") + 1
    (tmp_path / "bad.toml").write_text(bad)
    with pytest.raises(pf.CaseError, match=rf"bad\.toml:{line}: unknown parameter 'build\.sped'"):
        load_spec(tmp_path / "bad.toml")


def test_two_parameters_seen_only_through_their_ratio_leave_a_valley_and_no_covariance():
    from pysph_fortran.calibrate import Experiment, Parameter, Spec, _uncertainty

    params = [Parameter("material.youngs_modulus", 2e6, 1e6, 4e6, log=True),
              Parameter("material.reference_density", 1e3, 5e2, 2e3, log=True)]
    spec = Spec(path=Path("x.toml"), parameters=params,
                experiments=[Experiment(f"e{k}", "tip_period", 0.25, 0.003) for k in range(2)])
    best = {"cost": 0.0, "parameters": {"material.youngs_modulus": 2e6, "material.reference_density": 1e3}}
    # a period depends on E / rho: equal and opposite slopes per decade, both experiments alike
    span = np.log10(4.0) / 1.0
    ratio_only = np.array([[-30.0, 30.0], [-10.0, 10.0]]) * span
    found = _uncertainty(spec, ratio_only, best)
    assert found["singular_values"][1] == pytest.approx(0.0, abs=1e-9)
    (valley,) = found["valleys"]
    direction = valley["direction"]
    assert abs(abs(direction["material.youngs_modulus"]) - 2 ** -0.5) < 1e-9
    assert direction["material.youngs_modulus"] == pytest.approx(direction["material.reference_density"])
    assert found["covariance"] is None and found["standard_deviation"]["material.youngs_modulus"] is None
    # the same two parameters with independent data: no valley, a covariance
    independent = np.array([[-30.0, 0.0], [0.0, 10.0]]) * span
    found = _uncertainty(spec, independent, best)
    assert not found["valleys"] and found["condition_number"] == pytest.approx(3.0)
    assert found["standard_deviation"]["material.youngs_modulus"] == pytest.approx(2e6 * np.log(10) / 30.0, rel=1e-9)


def test_nelder_mead_runs_its_first_simplex_together_and_improves_on_the_start(plate):
    folder, period = plate
    spec = _spec(folder, period, limit=3)
    spec.write_text(spec.read_text().replace("[fit]\n", '[fit]\nmethod = "nelder_mead"\nsimplex_step = 0.2\n'))
    table = calibrate(spec, folder / "nelder_mead", workers=1, stream=None, figures=False)
    kinds = [e["kind"] for e in table["evaluations"]]
    assert kinds[:2] == ["start", "simplex"] and "limit of 3 evaluations" in table["message"]
    assert table["best"]["cost"] < 0.5 * table["evaluations"][0]["cost"]


def test_run_key_changes_with_the_particle_file_a_case_reads(tmp_path):
    from pysph_fortran.calibrate import _case_hash

    particles = tmp_path / "plate.xy"
    particles.write_text("0.0 0.0\n")
    case = pf.Case(run={"name": "p", "dimension": 2}, particles=[{"shape": "file", "file": str(particles)}])
    text = case.to_string()
    first = _case_hash(text, case)
    assert _case_hash(text, case) == first
    particles.write_text("0.0 0.1\n")
    assert _case_hash(text, case) != first
