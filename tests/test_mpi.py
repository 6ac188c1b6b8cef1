"""MPI runs: `mpirun -np N sphsim` gives the frames of the run on one rank, bit for bit.

Each rank owns a range of the position-code order and keeps a halo of copies of the remote
particles near its own (fortran/src/parallel/domain.f90); local storage keeps the global order,
so each owned particle sums its neighbours in the serial order. The checks run 2 ranks and 3
(a split that is not even; with 2 cores, 3 ranks are oversubscribed: a check of correctness,
not of speed). They need a build with MPI (meson -Dmpi) and mpirun; without them they are
skipped, unless PYSPH_REQUIRE_MPI=1 (CI) makes that a failure.
"""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from conftest import CASES, find_sphsim
from pysph_fortran.case import Case
from pysph_fortran.launch import OPEN_MPI_DEFAULTS, build_info

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))
from compare_builds import compare  # noqa: E402


def _mpi_available() -> str:
    """'' when MPI runs can be checked here, else why not."""
    if not build_info(find_sphsim())["mpi"]:
        return "this sphsim is a build without MPI (meson -Dmpi=enabled)"
    if shutil.which("mpirun") is None:
        return "mpirun is not on PATH"
    return ""


_REASON = _mpi_available()
if _REASON and os.environ.get("PYSPH_REQUIRE_MPI") == "1":
    raise RuntimeError(f"PYSPH_REQUIRE_MPI=1 but {_REASON}")
pytestmark = pytest.mark.skipif(bool(_REASON), reason=_REASON)


def mpi_env(threads=1):
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), OMP_WAIT_POLICY="passive")
    for key, value in OPEN_MPI_DEFAULTS.items():
        env.setdefault(key, value)
    return env


def run(case_path, out, ranks, timeout=900, threads=1):
    command = [find_sphsim(), str(case_path), "-o", str(out), "-q"]
    if ranks > 1:
        command = ["mpirun", "-np", str(ranks)] + command
    return subprocess.run(command, capture_output=True, text=True, env=mpi_env(threads), timeout=timeout)


def shipped(name, folder, steps=None, **changes):
    """A shipped case with the position-code search (the one an MPI run cuts along), written
    into `folder` with the files it names; `steps` sets n_steps, `changes` are 'group.key'."""
    case = Case.from_file(CASES / name)
    case.sph["search"] = "position_code"
    if steps is not None:
        case.run["n_steps"] = steps
    for key, value in changes.items():
        group, parameter = key.split("__")
        getattr(case, group)[parameter] = value
    for other in CASES.iterdir():
        if other.is_file() and other.suffix not in (".nml", ".md", ".py", ".toml"):
            shutil.copy2(other, folder / other.name)
    return case.write(folder / name)


def assert_same_as_serial(case_path, folder, ranks):
    serial = run(case_path, folder / "serial.h5", 1)
    assert serial.returncode == 0, serial.stderr
    parallel = run(case_path, folder / f"ranks{ranks}.h5", ranks)
    assert parallel.returncode == 0, parallel.stderr
    problems = compare(folder / "serial.h5", folder / f"ranks{ranks}.h5", 0.0)
    assert problems == [], problems[:5]
    with h5py.File(folder / f"ranks{ranks}.h5") as f:
        run_attrs = dict(f["run"].attrs)
    assert int(run_attrs["ranks"]) == ranks
    return run_attrs


@pytest.mark.parametrize("ranks", [2, 3])
@pytest.mark.parametrize("name, steps", [
    ("shock_tube.nml", None),
    ("taylor_bar_3d.nml", 200),
    ("column_collapse_2d.nml", 80),
    ("krieg_block_2d.nml", 120),
    ("die_fill_simple.nml", 60),
])
def test_shipped_case_is_bitwise_serial(tmp_path, name, steps, ranks):
    attrs = assert_same_as_serial(shipped(name, tmp_path, steps), tmp_path, ranks)
    # the ranges are cut for equal work (pairs plus particles; the particle counts then differ
    # where the pair counts do), and cut again at a global search once the busiest rank is 10 %
    # over the mean: between searches the work drifts a little further
    work = attrs["rank_work"]
    assert work.max() <= 1.25 * work.mean(), work


@pytest.mark.parametrize("name, options", [
    ("rubber_rings_2d.nml", {"xsph_epsilon": 0.3}),
    ("rubber_rings_2d.nml", {"gradient_correction": "linear"}),
    ("rubber_rings_2d.nml", {"density": "continuity", "density_filter_interval": 5}),
    ("krieg_block_2d.nml", {"density": "summation"}),
    ("taylor_bar_axisymmetric.nml", {"gradient_correction": "quadratic"}),
    ("silo_axisymmetric.nml", {}),      # the reconstructed viscosity, graded rings, walls
])
def test_options_are_bitwise_serial(tmp_path, name, options):
    case = Case.from_file(shipped(name, tmp_path, steps=40))
    case.sph.update(options)
    assert_same_as_serial(case.write(tmp_path / name), tmp_path, 3)


@pytest.mark.parametrize("ranks", [2, 3])
def test_lab_silo_through_its_opening_is_bitwise_serial(tmp_path, ranks):
    # the gate opens after 2 ms instead of 0.5 s, so the fill starts to leave through the
    # outlet (and the removal domain) within a few hundred steps
    case = Case.from_file(CASES / "silo_lab_axisymmetric.nml")
    case.sph["search"] = "position_code"
    case.run.update(t_end=0.04, output_interval=0.01, damping=0.0)
    gates = [p for p in case.particles if p.get("open_time") is not None]
    assert gates
    for gate in gates:
        gate["open_time"] = 0.002
    attrs = assert_same_as_serial(case.write(tmp_path / "silo.nml"), tmp_path, ranks)
    assert attrs["status"].decode().startswith("completed")


def column(folder, **run_changes):
    """A column of 24 elastic particles (one wide) moving up out of the removal domain, row
    by row: at the end fewer particles than ranks are left, so ranks own nothing."""
    case = Case(
        run=dict(name="leaving", dimension=2, t_end=0.00118, dt=2.0e-6, output_interval=1.0e-4,
                 domain_min=[-1.0, -1.0], domain_max=[1.0, 0.0245], **run_changes),
        sph=dict(search="position_code", density="continuity", h_factor=1.2),
        materials=[dict(id=1, model="elastic", reference_density=1000.0, bulk_modulus=1.0e6,
                        shear_modulus=0.5e6)],
        particles=[dict(shape="rectangle", x_min=[0.0, 0.0], x_max=[0.001, 0.024], spacing=0.001,
                        density=1000.0, velocity=[0.0, 20.0])])
    return case.write(folder / "leaving.nml")


def test_ranks_that_own_nothing(tmp_path):
    attrs = assert_same_as_serial(column(tmp_path), tmp_path, 3)
    with h5py.File(tmp_path / "ranks3.h5") as f:
        frames = sorted((k for k in f if k.startswith("Step#")), key=lambda s: int(s[5:]))
        left = f[frames[-1]]["x"].shape[0]
    assert left < 3, left                       # fewer particles than ranks at the end
    assert np.count_nonzero(attrs["rank_particles"] == 0) >= 1


def test_particles_migrate_from_their_first_ranks(tmp_path):
    # the particles are created in file order, block after block; rank r starts with the r-th
    # third of that list, and the first global search sends most of them to the owner of their
    # range of the position-code order (the walls, created last, go to every rank)
    case = shipped("column_collapse_2d.nml", tmp_path, steps=30)
    attrs = assert_same_as_serial(case, tmp_path, 3)
    assert attrs["search_global"] >= 1
    assert np.all(attrs["rank_cuts"] >= 1)
    assert attrs["rank_work"].max() <= 1.25 * attrs["rank_work"].mean()


def two_blocks(folder):
    """A soft block at rest below a stiff one whose halves slide past each other: at the fixed
    step the stiff block is unstable and blows up; the soft one (on another rank) stays quiet."""
    case = Case(
        run=dict(name="blow_up", dimension=2, n_steps=400, dt=2.0e-6, output_interval=1.0e-5,
                 allow_unstable=True),
        sph=dict(search="position_code", density="continuity", h_factor=1.2),
        materials=[dict(id=1, model="elastic", reference_density=1000.0, bulk_modulus=1.0e5,
                        shear_modulus=0.5e5),
                   dict(id=2, model="elastic", reference_density=1000.0, bulk_modulus=3.0e8,
                        shear_modulus=1.0e8)],
        particles=[dict(shape="rectangle", x_min=[0.0, 0.0], x_max=[0.01, 0.01], spacing=0.001,
                        density=1000.0, material=1),
                   dict(shape="rectangle", x_min=[0.0, 0.1], x_max=[0.01, 0.105], spacing=0.001,
                        density=1000.0, material=2, velocity=[1.0, 0.0]),
                   dict(shape="rectangle", x_min=[0.0, 0.105], x_max=[0.01, 0.11], spacing=0.001,
                        density=1000.0, material=2, velocity=[-1.0, 0.0])])
    return case.write(folder / "blow_up.nml")


def test_a_blow_up_on_one_rank_stops_every_rank(tmp_path):
    case = two_blocks(tmp_path)
    serial = run(case, tmp_path / "serial.h5", 1)
    assert serial.returncode == 3, serial.stderr
    parallel = run(case, tmp_path / "ranks2.h5", 2)
    assert parallel.returncode == 3, parallel.stderr
    errors = [line for line in parallel.stderr.splitlines() if line.startswith("sphsim: error:")]
    assert len(errors) == 1, parallel.stderr           # reported once, by rank 0
    serial_error = [line for line in serial.stderr.splitlines() if line.startswith("sphsim: error:")]
    assert errors == serial_error                     # the same step, particle and value
    with h5py.File(tmp_path / "ranks2.h5") as f:
        assert f["run"].attrs["status"].decode().startswith("failed: ")
        frames = [k for k in f if k.startswith("Step#")]
        assert len(frames) >= 2
        for name in frames:
            assert np.all(np.isfinite(f[name]["x"][()]))
    assert compare(tmp_path / "serial.h5", tmp_path / "ranks2.h5", 0.0) == []


def test_cases_that_cannot_be_split_are_refused(tmp_path):
    direct = Case.from_file(CASES / "shock_tube.nml")   # ships with the direct search
    result = run(direct.write(tmp_path / "direct.nml"), tmp_path / "d.h5", 2)
    assert result.returncode == 2
    assert "cannot run on 2 MPI ranks" in result.stderr and "position_code" in result.stderr
    plate = Case.from_file(CASES / "oscillating_plate_2d.nml")
    for other in CASES.glob("oscillating_plate_2d.*"):
        shutil.copy2(other, tmp_path / other.name)
    plate.sph["search"] = "position_code"
    result = run(plate.write(tmp_path / "oscillating_plate_2d.nml"), tmp_path / "p.h5", 2)
    assert result.returncode == 2 and "total_lagrangian" in result.stderr
    tiny = Case.from_file(CASES / "shock_tube.nml")
    tiny.sph["search"] = "position_code"
    result = run(column(tmp_path), tmp_path / "c.h5", 30)
    assert result.returncode == 2 and "24 particles for 30 ranks" in result.stderr


def test_threads_inside_ranks_are_bitwise_serial(tmp_path):
    case = shipped("column_collapse_2d.nml", tmp_path, steps=40)
    serial = run(case, tmp_path / "serial.h5", 1)
    assert serial.returncode == 0, serial.stderr
    hybrid = run(case, tmp_path / "hybrid.h5", 2, threads=2)
    assert hybrid.returncode == 0, hybrid.stderr
    assert compare(tmp_path / "serial.h5", tmp_path / "hybrid.h5", 0.0) == []
    with h5py.File(tmp_path / "hybrid.h5") as f:
        assert int(f["run"].attrs["threads"]) == 2 and int(f["run"].attrs["ranks"]) == 2


def test_python_and_cli_launch_ranks(tmp_path):
    import pysph_fortran as pf
    from pysph_fortran.cli import main

    case = Case.from_file(shipped("krieg_block_2d.nml", tmp_path, steps=20))
    with pf.run(case, out=tmp_path / "python.h5", ranks=2, threads=1) as results:
        assert int(results.run_info["ranks"]) == 2
        assert "MPI ranks:  2" in results.summary()
    assert main(["run", str(tmp_path / "krieg_block_2d.nml"), "-o", str(tmp_path / "cli.h5"), "--ranks", "2",
                 "--threads", "1", "-q"]) == 0
    assert compare(tmp_path / "python.h5", tmp_path / "cli.h5", 0.0) == []
