"""How sphsim is started: a build without MPI refuses to run as several MPI ranks (each copy
would write the whole case into the same file) and runs normally as one. (CI runs the suite on
a build with MPI and on one without; the refusal is a property of the second.)"""
import os
import subprocess

import pytest

from conftest import CASES, find_sphsim
from pysph_fortran.launch import build_info


@pytest.mark.skipif(build_info(find_sphsim())["mpi"], reason="a build with MPI runs on the ranks it is given")
@pytest.mark.parametrize("variable", ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE"])
def test_serial_build_refuses_several_ranks_before_writing(tmp_path, variable):
    env = dict(os.environ, **{variable: "2"})
    out = tmp_path / "sod.h5"
    result = subprocess.run([find_sphsim(), str(CASES / "sod.nml"), "-o", str(out)], capture_output=True,
                            text=True, env=env, timeout=60)
    assert result.returncode == 2
    assert "2 MPI ranks" in result.stderr and variable in result.stderr
    assert not out.exists()


def test_one_rank_runs(tmp_path):
    env = dict(os.environ, OMPI_COMM_WORLD_SIZE="1", PMI_SIZE="1")
    case = CASES / "shock_tube.nml"
    result = subprocess.run([find_sphsim(), str(case), "-o", str(tmp_path / "s.h5"), "-q"],
                            capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "s.h5").exists()


def test_version_names_the_mpi_library_or_none():
    info = build_info(find_sphsim())
    assert info["version"].startswith("pysph-fortran ")
    assert info["mpi"] == bool(info["mpi_library"])
