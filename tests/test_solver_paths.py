"""The executable and Python run the same solver: identical particle data (bitwise with one
thread), independent of the thread count, of how a run is chunked, and of other simulations
in the same process. Results follow the H5Part layout and survive a killed run."""
import os
import signal
import subprocess
import time

import h5py
import numpy as np
import pytest

import pysph_fortran as pf
from conftest import CASES as CASES_DIR, find_sphsim, run_sphsim


def frames_equal(path_a, path_b):
    with h5py.File(path_a, "r", locking=False) as a, h5py.File(path_b, "r", locking=False) as b:
        steps_a = sorted(k for k in a if k.startswith("Step#"))
        steps_b = sorted(k for k in b if k.startswith("Step#"))
        assert steps_a == steps_b
        for step in steps_a:
            assert a[step].attrs["TimeValue"] == b[step].attrs["TimeValue"]
            assert sorted(a[step]) == sorted(b[step])
            for field in a[step]:
                if not np.array_equal(a[step][field][:], b[step][field][:]):
                    return False
    return True


@pytest.fixture(scope="module")
def sph_runs(tmp_path_factory, cases):
    """The shock tube and a 2D case run through sphsim with 1 and 2 threads."""
    base = tmp_path_factory.mktemp("runs")
    outputs = {}
    for case in ("shock_tube", "planar_shock_2d"):
        for threads in (1, 2):
            out = base / f"{case}_{threads}.h5"
            result = run_sphsim(cases / f"{case}.nml", "-o", out, "--quiet", threads=threads)
            assert result.returncode == 0, result.stderr
            outputs[case, threads] = out
    return outputs


@pytest.mark.parametrize("case", ["shock_tube", "planar_shock_2d"])
def test_sphsim_and_python_agree_bitwise(sph_runs, cases, tmp_path, monkeypatch, case):
    out = tmp_path / "python.h5"
    pf.run(cases / f"{case}.nml", out=out)
    # Python runs in this process with its own thread count; the particle sums are in a fixed
    # order per particle, so even the thread count does not change a bit.
    assert frames_equal(sph_runs[case, 1], out)


@pytest.mark.parametrize("case", ["shock_tube", "planar_shock_2d"])
def test_results_do_not_depend_on_thread_count(sph_runs, case):
    assert frames_equal(sph_runs[case, 1], sph_runs[case, 2])
    with pf.Results(sph_runs[case, 2]) as results:
        assert results.run_info["threads"] == 2


def test_stepwise_driving_matches_a_single_run(cases, tmp_path):
    whole = pf.run(cases / "shock_tube.nml", out=tmp_path / "whole.h5")
    with pf.Simulation(cases / "shock_tube.nml", out=tmp_path / "steps.h5") as sim:
        sim.advance(7)
        assert sim.info["step"] == 7
        state = sim.state()
        assert state["x"].shape == (400,) and state["id"][0] == 1
        sim.advance_to(0.1)
        assert sim.info["time"] == pytest.approx(0.1)
        sim.state()   # asking for the state must not change the run
        sim.run_to_end()
        assert sim.info["finished"]
        final = sim.state()
    assert np.array_equal(final["rho"], whole.frame(-1)["rho"])
    assert frames_equal(tmp_path / "whole.h5", tmp_path / "steps.h5")


def test_two_simulations_in_one_process_do_not_interfere(cases, tmp_path):
    reference = pf.run(cases / "shock_tube.nml", out=tmp_path / "ref.h5").frame(-1)
    sod = pf.Simulation(cases / "sod.nml")
    tube = pf.Simulation(cases / "shock_tube.nml", out=tmp_path / "tube.h5")
    for _ in range(4):
        sod.advance(5)
        tube.advance(10)
    sod.close()
    tube.close()
    assert np.array_equal(pf.Results(tmp_path / "tube.h5").frame(-1)["rho"], reference["rho"])


def test_results_layout_is_h5part(sph_runs, cases):
    path = sph_runs["planar_shock_2d", 1]
    with h5py.File(path, "r", locking=False) as f:
        steps = [k for k in f if k.startswith("Step#")]
        assert steps and all(isinstance(f[k].attrs["TimeValue"], np.floating) for k in steps)
        frame = f["Step#0"]
        for name in ("x", "y", "vx", "vy", "rho", "p", "e", "h", "mass", "c", "id", "type", "material"):
            assert frame[name].ndim == 1
        assert "z" not in frame and "vz" not in frame
        assert frame["id"].dtype.kind == "i"
        assert np.array_equal(frame["id"][:], np.arange(1, frame["id"].shape[0] + 1))
        case = f["case"].attrs
        assert case["text"].decode() == (cases / "planar_shock_2d.nml").read_text()
        assert case["run.dimension"] == 2
        assert case["sph.kernel"].decode() == "cubic_spline"
        assert case["particles(1).spacing"] > 0
        run = f["run"].attrs
        assert run["status"].decode() == "completed"
        for phase in ("search", "density", "forces", "update", "output", "total"):
            assert run[f"wall_{phase}"] >= 0.0
        assert run["wall_total"] >= run["wall_search"]


def test_killed_run_keeps_its_frames(tmp_path):
    # A long run with frequent output, killed mid-way: every completed frame reads back.
    case = pf.Case(
        run=dict(name="long", dimension=1, dt=1e-5, n_steps=10_000_000, output_interval=1e-3),
        materials=[dict(id=1, model="ideal_gas")],
        particles=[dict(shape="line", x_min=[0.0], x_max=[1.0], spacing=0.01, density=1.0, energy=1.0)],
    )
    case_path = case.write(tmp_path / "long.nml")
    out = tmp_path / "long.h5"
    process = subprocess.Popen([find_sphsim(), str(case_path), "-o", str(out), "--quiet"])
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            time.sleep(0.5)
            if out.exists() and out.stat().st_size > 100_000:
                break
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    with pf.Results(out) as results:
        assert len(results) >= 2
        assert results.status == "running"
        assert np.all(np.isfinite(results.frame(-1)["x"]))
        assert results.time(-1) > 0.0


@pytest.mark.parametrize("case, edits", [
    # walls of virtual particles with friction, Drucker-Prager, artificial stress (1 500 particles)
    ("column_collapse_2d", {"run": {"t_end": 0.0, "n_steps": 150, "output_interval": 0.0},
                            "particles0": {"spacing": 0.005},
                            "particles1": {"spacing": 0.005, "x_min": [-0.015, -0.015], "x_max": [0.5, 0.0]},
                            "particles2": {"spacing": 0.005, "x_min": [-0.015, 0.0], "x_max": [0.0, 0.15]}}),
    # axisymmetric rings with the axis images and a mirror wall (1 520 rings)
    ("taylor_bar_axisymmetric", {"run": {"t_end": 0.0, "n_steps": 150, "output_interval": 0.0},
                                 "particles0": {"spacing": 0.25e-3}}),
])
def test_new_physics_does_not_depend_on_thread_count(cases, tmp_path, case, edits):
    model = pf.Case.from_file(cases / f"{case}.nml")
    for group, values in edits.items():
        target = model.run if group == "run" else model.particles[int(group[-1])]
        target.update(values)
    assert_thread_independent(model.write(tmp_path / f"{case}.nml"), tmp_path)


def assert_thread_independent(path, folder):
    """Run a case file (of more than 1000 particles) with 1 and 2 threads: identical frames."""
    outputs = []
    for threads in (1, 2):
        out = folder / f"{path.stem}_{threads}.h5"
        result = run_sphsim(path, "-o", out, "--quiet", threads=threads)
        assert result.returncode == 0, result.stderr
        outputs.append(out)
    with pf.Results(outputs[0]) as results:
        assert len(results.frame(-1)["x"]) > 1000        # above the threshold for threading
    assert frames_equal(*outputs)


def coarse_taylor_bar(tmp_path, search):
    """The 3D Taylor bar at 1 mm (about 1 800 particles), 40 steps into the impact."""
    model = pf.Case.from_file(CASES_DIR / "taylor_bar_3d.nml")
    model.run.update({"t_end": 0.0, "n_steps": 40, "output_interval": 0.0})
    model.sph.update({"search": search})
    model.particles[0].update({"spacing": 1.0e-3})
    return model.write(tmp_path / f"taylor_{search}.nml")


def test_solid_pair_sweep_does_not_depend_on_thread_count(tmp_path):
    # A Cartesian solid without corrections or wall particles sums its velocity gradient in
    # the momentum sweep, over pairs that store no W (position code): still thread-independent.
    assert_thread_independent(coarse_taylor_bar(tmp_path, "position_code"), tmp_path)


def test_pairs_without_kernel_values_give_the_same_bar(tmp_path):
    # The position code skips W for the Taylor bar (no sum reads it); the cell list stores W
    # and gradients as before. The pair sets agree, only the order of the sums differs, so
    # after 40 steps of plastic flow the fields agree to round-off (stated bounds: positions
    # 1e-12 of the bar length, stresses 1e-9 of the yield stress).
    outputs = {}
    for search in ("position_code", "cell_list"):
        out = tmp_path / f"{search}.h5"
        result = run_sphsim(coarse_taylor_bar(tmp_path, search), "-o", out, "--quiet", threads=1)
        assert result.returncode == 0, result.stderr
        with pf.Results(out) as results:
            frame = results.frame(-1)
        order = np.argsort(frame["id"])
        outputs[search] = {k: np.asarray(frame[k])[order] for k in ("x", "y", "z", "vz", "sxx", "szz", "plastic_strain")}
    a, b = outputs["position_code"], outputs["cell_list"]
    assert a["plastic_strain"].max() > 0.01                 # the bar is flowing plastically
    for key in ("x", "y", "z"):
        assert np.max(np.abs(a[key] - b[key])) < 1e-12 * 25.4e-3
    assert np.max(np.abs(a["vz"] - b["vz"])) < 1e-9 * 220.0
    for key in ("sxx", "szz"):
        assert np.max(np.abs(a[key] - b[key])) < 1e-9 * 500.0e6
