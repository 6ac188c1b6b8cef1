"""The case reference cannot drift from the parameter table, and the command line works."""
import subprocess
import sys
from pathlib import Path

import pytest

import pysph_fortran as pf
from conftest import REPO, run_sphsim

# The installed console script, run outside the source tree so the installed package is used.
CLI = [str(Path(sys.executable).parent / "pysph-fortran")]


def test_case_reference_is_generated_from_the_parameter_table():
    generated = run_sphsim("--describe", "--markdown", check=True).stdout
    committed = (REPO / "docs" / "cases.md").read_text()
    assert committed == generated, "regenerate with: sphsim --describe --markdown > docs/cases.md"


def test_cases_index_lists_every_shipped_case_and_points_to_the_reference(cases):
    index = (cases / "README.md").read_text()
    assert "../docs/cases.md" in index
    for path in cases.glob("*.nml"):
        assert f"`{path.name}`" in index, path.name


def test_describe_lists_every_parameter_the_reader_accepts(cases):
    text = pf.describe_parameters("text")
    for name in ("dimension", "t_end", "n_steps", "dt", "cfl", "kernel", "density", "alpha",
                 "beta", "eta", "h_factor", "model", "gamma", "shape", "x_min", "spacing", "energy"):
        assert f"  {name} " in text
    # Every parameter used in a shipped case is documented.
    for path in cases.glob("*.nml"):
        case = pf.Case.from_file(path)
        for group, params in case.groups():
            for key in params:
                assert f"  {key} " in text, (path.name, group, key)


def test_shipped_cases_are_valid(cases):
    for path in cases.glob("*.nml"):
        pf.Case.from_file(path).check()


def cli(*args):
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, cwd=Path.home())


def test_cli_run_info_plot(cases, tmp_path):
    out = tmp_path / "tube.h5"
    png = tmp_path / "tube.png"
    result = cli("run", cases / "shock_tube.nml", "-o", out, "--plot", png, "--quiet")
    assert result.returncode == 0, result.stderr
    assert out.exists() and png.stat().st_size > 10_000
    info = cli("info", out)
    assert info.returncode == 0 and "completed" in info.stdout and "400" in info.stdout
    png2 = tmp_path / "frame0.png"
    plot = cli("plot", out, "-o", png2, "--frame", "0")
    assert plot.returncode == 0 and png2.exists()


def test_cli_reports_a_bad_case_with_exit_2(cases, tmp_path):
    text = (cases / "shock_tube.nml").read_text()
    line = text.splitlines().index("  dimension = 1") + 1
    bad = tmp_path / "bad.nml"
    bad.write_text(text.replace("  dimension = 1", "  dimension = 7"))
    result = cli("run", bad, "-o", tmp_path / "bad.h5")
    assert result.returncode == 2
    assert f"bad.nml:{line}:" in result.stderr and "dimension = 7" in result.stderr


def test_cli_help_explains_the_commands():
    result = cli("--help")
    assert result.returncode == 0
    for command in ("run", "info", "plot", "describe"):
        assert command in result.stdout
