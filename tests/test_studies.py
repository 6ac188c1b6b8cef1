"""Studies: the &reference group, the error metrics, the variants, the accuracy-speed
study and the stability study, and the failure detectors they rely on."""
import json

import h5py
import numpy as np
import pytest

import pysph_fortran as pf
from pysph_fortran import failures, metrics, study
from pysph_fortran.cli import main as cli_main
from pysph_fortran.riemann import l1_density_error

from conftest import CASES, run_sphsim


# --- &reference ---------------------------------------------------------------------------------

def test_shipped_cases_declare_their_reference():
    for name, metric in (("shock_tube", "riemann_l1"), ("sod", "riemann_l1"),
                         ("oscillating_plate_2d", "tip_period"), ("taylor_bar_3d", "length_ratio"),
                         ("taylor_bar_axisymmetric", "length_ratio"), ("column_collapse_2d", "height_ratio")):
        case = pf.Case.from_file(CASES / f"{name}.nml")
        assert metrics.reference_of(case)["metric"] == metric
        case.check()
        again = pf.Case.from_string(case.to_string())
        assert again == case and again.reference == case.reference


def test_a_case_without_reference_writes_no_empty_group():
    case = pf.Case.from_file(CASES / "rubber_rings_2d.nml")
    assert "&reference" not in case.to_string()
    with pytest.raises(ValueError, match="declares no &reference"):
        metrics.reference_of(case)


@pytest.mark.parametrize("edit, message", [
    (("value = 0.76", ""), "metric 'length_ratio' needs its reference value"),
    (("value = 0.76", "value = -1.0"), "value = -1.0: out of range"),
    (("metric = 'length_ratio'", "metric = 'speed'"), "not an allowed choice"),
    (("value = 0.76", "window = 0.0, 1.0"), "'window' is not used by metric 'length_ratio'"),
])
def test_bad_reference_is_refused_with_file_and_line(tmp_path, edit, message):
    text = (CASES / "taylor_bar_3d.nml").read_text().replace(*edit)
    path = tmp_path / "bad.nml"
    path.write_text(text)
    done = run_sphsim(path, "-o", tmp_path / "bad.h5")
    assert done.returncode == 2
    line = next(k for k, row in enumerate(text.splitlines(), 1) if row.startswith("&reference"))
    assert message in done.stderr
    assert f"bad.nml:{line}" in done.stderr or f"bad.nml:{line + 1}" in done.stderr or f"bad.nml:{line + 2}" in done.stderr


def test_riemann_window_must_be_increasing(tmp_path):
    text = (CASES / "shock_tube.nml").read_text().replace("window = -0.35, 0.35", "window = 0.35, -0.35")
    (tmp_path / "bad.nml").write_text(text)
    done = run_sphsim(tmp_path / "bad.nml", "-o", tmp_path / "bad.h5")
    assert done.returncode == 2 and "x_max must exceed x_min" in done.stderr


# --- metrics ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def shock_tube(tmp_path_factory):
    return pf.run(CASES / "shock_tube.nml", out=tmp_path_factory.mktemp("tube") / "tube.h5")


def test_riemann_metric_agrees_with_the_validation_test(shock_tube):
    frame = shock_tube.frame(-1)
    expected = l1_density_error(frame["x"], frame["rho"], shock_tube.time(-1), (1.0, 0.0, 1.0),
                                (0.25, 0.0, 0.1795), 1.4, 0.0, -0.35, 0.35)
    measured = metrics.evaluate(shock_tube)
    assert measured["metric"] == "riemann_l1"
    assert measured["error"] == pytest.approx(expected, rel=1e-9)
    assert 0.005 < measured["error"] < 0.0137       # the Liu & Liu code's 0.0137 (docs/validation.md)


def test_length_ratio_of_a_bar_that_does_not_move_is_one(tmp_path):
    case = pf.Case.from_file(CASES / "taylor_bar_3d.nml")
    case.particles[0].update(velocity=[0.0, 0.0, 0.0], radius=1.5e-3, length=4.0e-3, spacing=0.5e-3)
    case.run.update(t_end=2.0e-7)
    results = pf.run(case, out=tmp_path / "rest.h5")
    measured = metrics.evaluate(results)
    assert measured["measured"] == pytest.approx(1.0, abs=1e-6)
    assert measured["error"] == pytest.approx(abs(1.0 / 0.76 - 1.0), abs=1e-6)


# --- variants -----------------------------------------------------------------------------------

def test_refining_scales_spacing_time_step_and_keeps_wall_layers(tmp_path):
    tube = pf.Case.from_file(CASES / "shock_tube.nml")
    fine = study.refine(tube, 0.5, CASES, tmp_path)
    assert fine.particles[0]["spacing"] == tube.particles[0]["spacing"] / 2
    assert fine.particles[0]["h"] == tube.particles[0]["h"] / 2
    assert fine.run["dt"] == tube.run["dt"] / 2 and fine.run["n_steps"] == 2 * tube.run["n_steps"]

    column = pf.Case.from_file(CASES / "column_collapse_2d.nml")
    coarse = study.refine(column, 2.0, CASES, tmp_path)
    floor, side = coarse.particles[1], coarse.particles[2]
    layers = lambda lo, hi, dx: round((hi - lo) / dx)
    assert layers(floor["x_min"][1], floor["x_max"][1], floor["spacing"]) == 3   # 3 layers, as shipped
    assert layers(side["x_min"][0], side["x_max"][0], side["spacing"]) == 3
    assert floor["x_max"][0] == column.particles[1]["x_max"][0]              # the floor's length stays


def test_refining_a_case_of_particle_files_uses_its_maker(tmp_path):
    plate = study._absolute_files(pf.Case.from_file(CASES / "oscillating_plate_2d.nml"), CASES)
    coarse = study.refine(plate, 1.5, CASES, tmp_path)
    assert coarse.particles[0]["spacing"] == pytest.approx(0.02 / 4)
    rows = np.loadtxt(coarse.particles[0]["file"])
    assert len(np.unique(rows[:, 1])) == 4                                   # 4 particles across
    coarse.check()


def test_variants_of_a_case(tmp_path):
    variants = study.accuracy_speed_variants(CASES / "taylor_bar_axisymmetric.nml")
    names = [v.name.split("/", 1)[1] for v in variants]
    assert names == ["dx1.5", "base", "dx0.75", "kernel_quintic_spline", "kernel_wendland_c2",
                     "density_summation", "search_direct", "search_cell_list"]
    assert {v.case.sph.get("kernel", "cubic_spline") for v in variants} == set(study.KERNELS)


# --- the accuracy-speed study -------------------------------------------------------------------

def test_accuracy_speed_study_of_the_shock_tube(tmp_path, capsys):
    out = tmp_path / "study"
    code = cli_main(["study", "accuracy-speed", str(CASES / "shock_tube.nml"), "-o", str(out),
                     "--levels", "2", "1", "0.5", "--only", "resolution", "search", "density"])
    assert code == 0
    table = json.loads((out / "accuracy_speed.json").read_text())
    rows = {r["name"].split("/", 1)[1]: r for r in table["variants"]}
    assert set(rows) == {"dx2", "base", "dx0.5", "density_continuity", "search_cell_list",
                         "search_position_code"}
    # every run that completed was also checked by the stability detectors (the tube is stable)
    assert all(r["stability"]["outcome"] == "stable" for r in rows.values() if r["error"] is not None)
    errors = [rows[k]["error"] for k in ("dx2", "base", "dx0.5")]
    assert errors[0] > errors[1] > errors[2]                                 # converges
    # every search finds the same pairs, so the same result to round-off: the cell list orders
    # some rows differently from direct search, so sums can differ in the last bits (measured:
    # a velocity of -8.9e-18 that should be 0 differs at 1e-31 after one step)
    base = rows["base"]["error"]
    assert rows["search_cell_list"]["error"] == pytest.approx(base, rel=1e-12)
    assert rows["search_position_code"]["error"] == pytest.approx(base, rel=1e-12)
    # continuity density cannot hold the 4:1 density jump of this tube: recorded, not hidden
    assert rows["density_continuity"]["error"] is None
    assert rows["density_continuity"]["status"].startswith("failed")
    # the front: sorted by time, each member more accurate than every faster run
    front = [rows[n.split("/", 1)[1]] for n in table["pareto"]]
    assert front and all(a["wall_seconds"] <= b["wall_seconds"] and a["error"] > b["error"]
                         for a, b in zip(front, front[1:]))
    # a run off the front is beaten by a front member in time and, to round-off as
    # pareto_front counts it, in error
    for r in table["variants"]:
        if r["error"] is not None and r["name"] not in table["pareto"]:
            assert any(f["wall_seconds"] <= r["wall_seconds"] and f["error"] * (1.0 - 1e-9) <= r["error"]
                       for f in front)
    assert (out / "accuracy_speed.png").stat().st_size > 10000
    assert "[6/6]" in capsys.readouterr().err                                # progress

    # resumed: nothing runs again, the same table comes back
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("results.h5")}
    again = study.accuracy_speed([CASES / "shock_tube.nml"], out, levels=(2, 1, 0.5),
                                 families=("resolution", "search", "density"), stream=None)
    assert {p: p.stat().st_mtime_ns for p in out.rglob("results.h5")} == stamps
    assert [r["error"] for r in again["variants"]] == [r["error"] for r in table["variants"]]


def test_unstable_runs_stay_off_the_pareto_front():
    rows = [{"name": "fast", "wall_seconds": 1.0, "error": 0.1, "stability": {"outcome": "stable"}},
            {"name": "cheat", "wall_seconds": 2.0, "error": 0.01, "stability": {"outcome": "failed"}},
            {"name": "slow", "wall_seconds": 5.0, "error": 0.05, "stability": {"outcome": "stable"}},
            {"name": "worse", "wall_seconds": 6.0, "error": 0.08, "stability": {"outcome": "stable"}},
            {"name": "broken", "wall_seconds": 0.5, "error": None}]
    assert study.pareto_front(rows) == ["fast", "slow"]


def test_the_leaner_model_form_joins_the_study(tmp_path):
    """--forms: the axisymmetric form that advise finds for a 3D cylinder runs beside it, and
    both stay at rest (L/L0 = 1) when nothing moves."""
    case = pf.Case.from_file(CASES / "taylor_bar_3d.nml")
    case.particles[0].update(velocity=[0.0, 0.0, 0.0], radius=1.5e-3, length=4.0e-3, spacing=0.5e-3)
    case.run.update(t_end=2.0e-7, name="resting_bar")
    path = case.write(tmp_path / "resting_bar.nml")
    table = study.accuracy_speed([path], tmp_path / "study", levels=(1.0,), families=("resolution",),
                                 forms=True, stream=None)
    names = [r["name"] for r in table["variants"]]
    assert names == ["resting_bar/base", "resting_bar_axisymmetric/base"]
    assert len(table["cases"]) == 2
    for record in table["variants"]:
        assert record["measured"] == pytest.approx(1.0, abs=1e-6), record["name"]
    assert table["variants"][1]["particles"] < table["variants"][0]["particles"] / 5


def test_a_case_without_reference_is_refused_before_any_run(tmp_path):
    code = cli_main(["study", "accuracy-speed", str(CASES / "rubber_rings_2d.nml"), "-o", str(tmp_path / "s")])
    assert code == 2
    assert not (tmp_path / "s" / "rubber_rings_2d").exists()


# --- the stability study and the failure detectors ----------------------------------------------

def test_stability_study_flags_the_known_bad_settings(tmp_path):
    table = study.stability([CASES / "shock_tube.nml"], tmp_path / "stability", stream=None)
    outcome = {r["label"]: r for r in table["runs"]}
    assert outcome["as shipped"]["outcome"] == "stable"
    for label in ("Courant 1.5", "Courant 3"):                                # past the CFL limit
        assert outcome[label]["outcome"] == "failed", outcome[label]
        assert outcome[label]["reason"] in ("non-finite value", "time step collapse", "particles escaping",
                                            "energy growth")
        assert 0.0 < outcome[label]["time"] <= 0.2
    assert outcome["h x0.5"]["outcome"] == "failed"                          # h = 1 dx on the right side
    assert (tmp_path / "stability" / "stability.png").exists()


def _synthetic(path, frames, case, status="completed"):
    """A results file in the solver's layout with the given frames (dicts of arrays)."""
    with h5py.File(path, "w") as f:
        for k, (t, frame) in enumerate(frames):
            group = f.create_group(f"Step#{k}")
            group.attrs["TimeValue"] = t
            group.attrs["Step"] = k
            for name, values in frame.items():
                group[name] = values
        f.create_group("case").attrs["text"] = case.to_string()
        run = f.create_group("run")
        run.attrs["status"] = status
        run.attrs["frames"] = len(frames)
    return pf.Results(path)


def _gas(n=20):
    x = np.linspace(0.0, 1.0, n)
    return {"x": x, "vx": np.zeros(n), "e": np.ones(n), "mass": np.full(n, 0.05), "h": np.full(n, 0.1),
            "rho": np.ones(n), "id": np.arange(1, n + 1, dtype=np.int32), "type": np.ones(n, dtype=np.int32)}


def _gas_case():
    return pf.Case(run=dict(name="synthetic", dimension=1, t_end=1.0),
                   materials=[dict(id=1, model="ideal_gas", gamma=1.4)],
                   particles=[dict(shape="line", x_min=0.0, x_max=1.0, spacing=0.05, density=1.0)])


def test_detector_energy_growth(tmp_path):
    start = _gas()
    same = dict(start, e=start["e"] * 1.05)                                  # +5 %: within the bound
    grown = dict(start, vx=np.full(20, 0.6))                                 # +18 % of the energy in play
    ok = failures.classify(_synthetic(tmp_path / "a.h5", [(0.0, start), (0.1, same)], _gas_case()))
    bad = failures.classify(_synthetic(tmp_path / "b.h5", [(0.0, start), (0.1, same), (0.2, grown)], _gas_case()))
    assert ok["outcome"] == "stable"
    assert bad["outcome"] == "failed" and bad["reason"] == "energy growth" and bad["time"] == 0.2


def test_detector_particles_escaping(tmp_path):
    start = _gas()
    moved = dict(start, x=start["x"] + 0.5)                                  # within half the extent + 2 h
    flown = dict(start, x=np.where(start["id"] == 7, 3.0, start["x"]))
    flown["id"] = start["id"]
    ok = failures.classify(_synthetic(tmp_path / "a.h5", [(0.0, start), (0.1, moved)], _gas_case()))
    bad = failures.classify(_synthetic(tmp_path / "b.h5", [(0.0, start), (0.1, flown)], _gas_case()))
    assert ok["outcome"] == "stable"
    assert bad["reason"] == "particles escaping" and bad["time"] == 0.1
    # removed particles (ids gone) are not mistaken for escapes
    kept = {k: v[5:] for k, v in start.items()}
    assert failures.classify(_synthetic(tmp_path / "c.h5", [(0.0, start), (0.1, kept)], _gas_case()))["outcome"] == "stable"


def test_detector_reads_the_solvers_own_failure(tmp_path):
    status = "failed: time step collapse at step 120, time 0.00123: dt = 1e-12 below dt_min"
    result = failures.classify(_synthetic(tmp_path / "a.h5", [(0.0, _gas())], _gas_case(), status=status))
    assert result == {"outcome": "failed", "reason": "time step collapse", "time": 0.00123,
                      "detail": status.split(": ", 1)[1]}


def test_pieces_counts_connected_parts():
    rng = np.random.default_rng(3)
    blob = rng.uniform(0.0, 1.0, (200, 2))
    h = np.full(400, 0.06)
    assert failures.pieces(np.vstack([blob, blob + [1.2, 0.0]]), h) == 2     # a gap of 0.2 > 2 h
    assert failures.pieces(np.vstack([blob, blob + [1.05, 0.0]]), h) == 1
    line = np.column_stack([np.arange(10) * 0.1, np.zeros(10)])
    assert failures.pieces(line, np.full(10, 0.049), support=2.0) == 10      # 0.1 > 2 * 0.049: no pairs
    assert failures.pieces(line, np.full(10, 0.051), support=2.0) == 1
