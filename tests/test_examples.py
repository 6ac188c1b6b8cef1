"""The scripts in examples/ run as a user would run them, on their small sizes."""
import subprocess
import sys

import pytest

from conftest import REPO

EXAMPLES = REPO / "examples"


def run_example(name, *args, cwd):
    result = subprocess.run([sys.executable, str(EXAMPLES / name), *map(str, args)], cwd=cwd,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_parameter_sweep_converges_and_draws_its_plot(tmp_path):
    out = run_example("parameter_sweep.py", "--small", "--out", tmp_path / "sweep", cwd=tmp_path)
    errors = [float(line.split("L1")[1].split()[0]) for line in out.splitlines() if " L1 " in line]
    assert len(errors) == 2 and errors[1] < 0.6 * errors[0]      # halves as the particles double
    assert (tmp_path / "sweep" / "sweep.png").stat().st_size > 10_000


def test_case_built_in_python_bounces_off_the_floor(tmp_path):
    out = run_example("case_from_python.py", "--small", "--out", tmp_path / "block", cwd=tmp_path)
    line = next(line for line in out.splitlines() if line.startswith("mean vertical velocity"))
    before, after = (float(word) for word in line.replace(",", " ").split() if word[0] in "+-")
    assert before == pytest.approx(-2.0) and after > 0.0
    assert (tmp_path / "block" / "rubber_block.nml").exists()


def test_results_read_with_plain_h5py(tmp_path):
    out = run_example("read_with_h5py.py", "--run", tmp_path / "tube.h5", cwd=tmp_path)
    assert "status completed, 5 frames" in out
    assert "Step#4   t = 0.200 s  400 particles" in out
    assert "total mass 0.750000" in out
