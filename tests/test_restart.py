"""Restart: `sphsim CASE --restart OUT.h5` continues a run from the last complete frame of its
results file and takes exactly the steps of a run that never stopped (every frame bitwise
equal), through global searches, wall openings, particle removal and a killed process."""
import os
import shutil
import sys
from pathlib import Path
import signal
import subprocess
import time

import h5py
import numpy as np
import pytest

from conftest import CASES, find_sphsim, floor_wall, run_sphsim
from pysph_fortran.case import Case

DX = 0.005


def hopper_case(path, t_end=0.15, n_steps=None, search="position_code"):
    """A Drucker-Prager block on a floor whose middle opens at 0.03 s; what falls below
    y = -0.025 m (just under the floor) leaves the domain. Exercises the position code, walls, an opening, removal and
    the granular volumetric history."""
    text = f"""&run
  name = 'hopper'
  dimension = 2
  t_end = {t_end}
  cfl = 0.3
  output_interval = 0.01
  gravity = 0.0, -9.81
  domain_min = -0.2, -0.025
  domain_max = 0.4, 0.2
{f'  n_steps = {n_steps}' if n_steps else ''}
/
&sph
  density = 'continuity'
  search = '{search}'
  h_factor = 1.2
  alpha = 0.2
/
&material
  id = 1
  model = 'drucker_prager'
  reference_density = 2000.0
  youngs_modulus = 1.0e6
  poisson_ratio = 0.3
  friction_angle = 25.0
  cohesion = 0.0
  dilatancy_angle = 0.0
/
&particles
  shape = 'rectangle'
  x_min = 0.0, 0.0
  x_max = 0.1, 0.05
  spacing = {DX}
  density = 2000.0
/
"""
    for x0, x1, opens in [(-0.05, 0.02, 0.0), (0.08, 0.15, 0.0), (0.02, 0.08, 0.03)]:
        text += floor_wall(x0, x1, DX, 2000.0, 0.3, open_time=opens)
    path.write_text(text)
    return path


def frames_by_step(path):
    """{step: {dataset: array}} of every frame of a results file."""
    with h5py.File(path, "r") as f:
        return {int(f[k].attrs["Step"]): {d: f[k][d][()] for d in f[k]}
                for k in f if k.startswith("Step#")}


def assert_same_frames(uninterrupted, resumed):
    a, b = frames_by_step(uninterrupted), frames_by_step(resumed)
    common = sorted(set(a) & set(b))
    # the resumed file holds every frame of the uninterrupted one (and the stopped run's last)
    assert set(a) <= set(b), (sorted(a), sorted(b))
    for step in common:
        assert sorted(a[step]) == sorted(b[step])
        for name in a[step]:
            assert np.array_equal(a[step][name], b[step][name]), (step, name)
    return common


def stopped_then_resumed(tmp_path, make_case, stop_at):
    """Run the case uninterrupted, then stopped after `stop_at` steps and restarted."""
    full = make_case(tmp_path / "full.nml")
    stopped = make_case(tmp_path / "stopped.nml", n_steps=stop_at)
    run_sphsim(full, "-o", tmp_path / "a.h5", "-q", check=True, threads=1)
    run_sphsim(stopped, "-o", tmp_path / "b.h5", "-q", check=True, threads=1)
    resumed = run_sphsim(full, "--restart", tmp_path / "b.h5", threads=1)
    assert resumed.returncode == 0, resumed.stderr
    assert f"from step {stop_at}" in resumed.stdout
    return tmp_path / "a.h5", tmp_path / "b.h5"


def test_restart_through_an_opening_and_removal_is_bitwise_the_uninterrupted_run(tmp_path):
    a, b = stopped_then_resumed(tmp_path, hopper_case, stop_at=150)
    common = assert_same_frames(a, b)
    with h5py.File(a) as fa, h5py.File(b) as fb:
        assert "completed" in str(fb["run"].attrs["status"])
        last = f"Step#{len([k for k in fa if k.startswith('Step#')]) - 1}"
        # material left through the opened gate, the same mass in both runs
        assert fa[last].attrs["RemovedMass"] > 0.0
        assert fa[last].attrs["RemovedMass"] == fb[f"Step#{len([k for k in fb if k.startswith('Step#')]) - 1}"].attrs["RemovedMass"]
        assert fa["run"].attrs["search_global"] == fb["run"].attrs["search_global"]
    assert len(common) >= 10


@pytest.mark.parametrize("name, stop_at, steps", [("taylor_bar_axisymmetric.nml", 40, 100),
                                                  ("oscillating_plate_2d.nml", 40, 100)])
def test_restart_of_shipped_cases_is_bitwise(tmp_path, name, stop_at, steps):
    """The axisymmetric Taylor bar (von Mises rings, position code) and the total-Lagrangian
    plate (its reference state is part of the record)."""
    # a copy of the cases folder, so the files a case names resolve beside it
    folder = tmp_path / "cases"
    shutil.copytree(CASES, folder, ignore=shutil.ignore_patterns("*.nml", "*.md", "*.py", "*.toml"))
    source = CASES / name

    def make_case(path, n_steps=steps):
        case = Case.from_file(source)
        case.run["n_steps"] = n_steps
        return case.write(folder / f"{path.stem}.nml")

    a, b = stopped_then_resumed(tmp_path, make_case, stop_at=stop_at)
    assert_same_frames(a, b)


def test_a_killed_run_resumes_to_the_uninterrupted_result(tmp_path):
    case = hopper_case(tmp_path / "hopper.nml", t_end=0.2)
    run_sphsim(case, "-o", tmp_path / "a.h5", "-q", check=True)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.Popen([find_sphsim(), str(case), "-o", str(tmp_path / "b.h5"), "-q"], env=env)
    sidecar = tmp_path / "b.xmf"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        # the sidecar names only frames flushed whole: kill once a few are out
        if sidecar.exists() and sidecar.read_text().count("<Time ") >= 4:
            break
        time.sleep(0.02)
    if proc.poll() is not None:
        pytest.fail("the run ended before it could be killed; lengthen it")
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    resumed = run_sphsim(case, "--restart", tmp_path / "b.h5")
    assert resumed.returncode == 0, resumed.stderr
    assert_same_frames(tmp_path / "a.h5", tmp_path / "b.h5")
    # the rewritten sidecar describes every frame of the completed file
    assert sidecar.read_text().count("<Time ") == len(frames_by_step(tmp_path / "b.h5"))


def test_restart_with_another_case_is_refused(tmp_path):
    hopper = hopper_case(tmp_path / "hopper.nml", n_steps=20)
    run_sphsim(hopper, "-o", tmp_path / "b.h5", "-q", check=True)
    before = frames_by_step(tmp_path / "b.h5")
    other = run_sphsim(CASES / "shock_tube.nml", "--restart", tmp_path / "b.h5")
    assert other.returncode == 2
    assert "different case" in other.stderr and "b.h5" in other.stderr
    # the refused file is as it was: its frames and its run record
    after = frames_by_step(tmp_path / "b.h5")
    assert sorted(before) == sorted(after)
    with h5py.File(tmp_path / "b.h5") as f:
        assert f["run"].attrs["steps"] == 20
        assert "completed" in str(f["run"].attrs["status"])


def test_restart_needs_a_results_file_with_a_record(tmp_path):
    plain = tmp_path / "plain.h5"
    with h5py.File(plain, "w") as f:
        f.create_group("run")
    result = run_sphsim(hopper_case(tmp_path / "hopper.nml"), "--restart", plain)
    assert result.returncode == 2
    assert "no restart record" in result.stderr
    missing = run_sphsim(hopper_case(tmp_path / "hopper.nml"), "--restart", tmp_path / "none.h5")
    assert missing.returncode == 4
    assert "cannot open" in missing.stderr
    both = run_sphsim(hopper_case(tmp_path / "hopper.nml"), "--restart", plain, "-o", tmp_path / "x.h5")
    assert both.returncode == 1


def test_python_and_cli_restart_continue_the_same_way(tmp_path):
    from pysph_fortran import run

    full = hopper_case(tmp_path / "full.nml", t_end=0.06)
    stopped = hopper_case(tmp_path / "stopped.nml", t_end=0.06, n_steps=300)
    run_sphsim(full, "-o", tmp_path / "a.h5", "-q", check=True, threads=1)
    for name in ("py.h5", "cli.h5"):
        run_sphsim(stopped, "-o", tmp_path / name, "-q", check=True, threads=1)
    with run(full, out=tmp_path / "py.h5", restart=True) as results:
        assert results.status == "completed"
    assert_same_frames(tmp_path / "a.h5", tmp_path / "py.h5")
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cli = subprocess.run([str(Path(sys.executable).parent / "pysph-fortran"), "run", str(full), "--restart",
                          str(tmp_path / "cli.h5"), "-q"], capture_output=True, text=True, env=env)
    assert cli.returncode == 0, cli.stderr
    assert_same_frames(tmp_path / "a.h5", tmp_path / "cli.h5")
