"""A failing run stops at once with a message naming the step, time, particle and field; the
frames written so far stay readable and /run says 'failed: <reason>'."""
import pytest

import pysph_fortran as pf
from conftest import run_sphsim


def colliding_streams(density_form="continuity", dt=0.005, **run):
    """Two gas blocks rushing into each other; with continuity density and a time step far
    past the CFL limit the density of the colliding particles goes negative within steps."""
    return pf.Case(
        run=dict(name="collide", dimension=1, dt=dt, n_steps=200, allow_unstable=dt > 0, **run),
        sph=dict(density=density_form),
        materials=[dict(id=1, model="ideal_gas", gamma=1.4)],
        particles=[
            dict(shape="line", x_min=[0.0], x_max=[1.0], spacing=0.01, density=1.0, energy=100.0),
            dict(shape="line", x_min=[1.0], x_max=[2.0], spacing=0.01, density=1.0, energy=100.0,
                 velocity=[-50.0]),
        ],
    )


def test_negative_density_past_the_cfl_limit_stops_the_run(tmp_path):
    out = tmp_path / "collide.h5"
    with pytest.raises(pf.SimulationError) as caught:
        pf.run(colliding_streams(), out=out)
    message = str(caught.value)
    assert "invalid value at step" in message and "time" in message
    assert "particle" in message and "field rho" in message
    with pf.Results(out) as results:
        assert results.status.startswith("failed: ")
        assert "field rho" in results.status
        assert len(results) >= 1
        assert results.frame(0)["rho"].shape == (200,)


def test_sphsim_exits_3_on_a_failed_run(tmp_path):
    case_path = colliding_streams().write(tmp_path / "collide.nml")
    out = tmp_path / "collide.h5"
    result = run_sphsim(case_path, "-o", out, "--quiet")
    assert result.returncode == 3, result.stderr
    assert "sphsim: error: non-finite or invalid value at step" in result.stderr
    assert "results so far are in" in result.stderr
    with pf.Results(out) as results:
        assert results.status.startswith("failed: ")


def test_time_step_collapse_is_detected(tmp_path):
    # A CFL step below the declared floor is a collapse: the run must stop, not crawl.
    case = colliding_streams(density_form="summation", dt=0.0, dt_min=1.0, t_end=1.0)
    case.run.pop("n_steps")
    out = tmp_path / "collapse.h5"
    with pytest.raises(pf.SimulationError, match="time step collapsed at step 0"):
        pf.run(case, out=out)
    with pf.Results(out) as results:
        assert results.status.startswith("failed: time step collapsed")


def test_summation_density_survives_the_same_collision(tmp_path):
    # The same collision at a stable CFL step with summation density runs to the end.
    case = colliding_streams(density_form="summation", dt=0.0, t_end=0.01)
    case.run.pop("n_steps")
    results = pf.run(case, out=tmp_path / "ok.h5")
    assert results.status == "completed"
    assert results.time(-1) == pytest.approx(0.01)


def test_fixed_step_past_the_stable_limit_is_refused(tmp_path):
    case = colliding_streams()
    case.run["allow_unstable"] = False
    with pytest.raises(pf.CaseError, match=r"dt = 0.005 exceeds the stable limit .* allow_unstable"):
        pf.Simulation(case)


def test_advancing_after_a_failure_keeps_failing(tmp_path):
    sim = pf.Simulation(colliding_streams())
    with pytest.raises(pf.SimulationError):
        sim.advance(200)
    with pytest.raises(pf.PysphError):
        sim.advance(1)
    sim.close()
