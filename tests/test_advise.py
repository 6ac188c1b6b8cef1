"""pysph-fortran advise: the leanest model form of the shipped cases, the cost model against the
committed benchmarks, and the warnings about settings a case does not need."""

import json
from pathlib import Path

import pytest

import pysph_fortran as pf
from pysph_fortran import advise as advise_module
from pysph_fortran.advise import advise, format_advice
from pysph_fortran.cli import main

REPO = Path(__file__).resolve().parent.parent
CASES = REPO / "cases"
BENCH = REPO / "bench" / "results"


def _forms(advice):
    return {f["form"]: f for f in advice["forms"]}


def test_taylor_bar_3d_is_exactly_axisymmetric_and_much_cheaper():
    advice = advise(CASES / "taylor_bar_3d.nml")
    forms = _forms(advice)
    assert not advice["leanest"]
    axi = forms["2D axisymmetric"]
    assert axi["exactness"] == "exact" and "rotational symmetry" in axi["reason"]
    assert forms["3D"]["particles"] == 4480
    # the axisymmetric twin at the same spacing: 6 rings across the radius, 40 along the bar
    assert axi["particles"] == 240
    # as much cheaper as measured: bench/results/taylor_axisymmetric.json's runs at this spacing
    # (12 across, 2 threads) within a factor 2 (the cost model's accuracy); the 10x of the
    # axisymmetric form is a measured claim, checked on the side-by-side runs at every spacing (10.5x at
    # 12 across, where the estimate from the timings of 1-2 s runs says 9.4x on 2 threads)
    assert axi["speedup"]["2"] > 5 and axi["speedup"]["1"] > 10
    bench = json.loads((BENCH / "taylor_axisymmetric.json").read_text())
    measured = {r["form"]: r["wall_seconds"] for r in bench["runs"] if r["across"] == 12}
    assert 0.5 < axi["speedup"]["2"] / (measured["3d"] / measured["axisymmetric"]) < 2.0
    assert all(pair["cost_ratio"] > 10 for pair in bench["axisymmetric_over_3d"])
    assert "2D plane strain" in advice["not_cheaper"]
    # the suggested form is a valid case that the reader accepts
    pf.Case.from_string(axi["case_text"]).check()


@pytest.mark.parametrize("name", ["taylor_bar_axisymmetric", "column_collapse_2d", "oscillating_plate_2d",
                                  "rubber_rings_2d", "silo_lab_axisymmetric"])
def test_two_dimensional_cases_that_vary_in_both_directions_are_already_the_leanest(name):
    advice = advise(CASES / f"{name}.nml")
    assert advice["leanest"], advice["forms"]
    assert "1D" in advice["not_cheaper"]
    assert "Already the leanest form" in format_advice(advice)


def test_planar_shock_2d_is_nearly_one_dimensional():
    advice = advise(CASES / "planar_shock_2d.nml")
    one = _forms(advice)["1D"]
    assert one["exactness"] == "approximate" and "free surfaces" in one["reason"]
    assert one["particles"] == 100   # 50 + 50 across x, the 2D strip has 20 rows of them
    assert one["speedup"]["1"] > 10
    pf.Case.from_string(one["case_text"]).check()


def test_planar_shock_between_mirror_planes_is_exactly_one_dimensional():
    case = pf.Case.from_file(CASES / "planar_shock_2d.nml")
    case.add_wall(point=[0.0, 0.0], normal=[0.0, 1.0])
    case.add_wall(point=[0.0, 0.2], normal=[0.0, -1.0])
    assert _forms(advise(case))["1D"]["exactness"] == "exact"


@pytest.mark.parametrize("name", ["shock_tube", "sod"])
def test_one_dimensional_cases_have_nothing_cheaper(name):
    advice = advise(CASES / f"{name}.nml")
    assert advice["leanest"] and len(advice["forms"]) == 1
    assert advice["warnings"] == []


def test_a_long_box_is_nearly_plane_strain():
    case = pf.Case(run={"name": "beam", "dimension": 3, "t_end": 1e-5, "gravity": [0.0, 0.0, -9.81]},
                   sph={"search": "cell_list", "h_factor": 1.3},
                   materials=[{"id": 1, "model": "elastic", "reference_density": 1000.0,
                               "youngs_modulus": 1e7, "poisson_ratio": 0.3}],
                   particles=[{"shape": "box", "x_min": [0.0, 0.0, 0.0], "x_max": [0.5, 0.05, 0.05],
                               "spacing": 0.005, "density": 1000.0}])
    plane = _forms(advise(case))["2D plane strain"]
    assert plane["exactness"] == "approximate" and plane["particles"] == 100
    assert "2D axisymmetric" in advise(case)["not_cheaper"]


def test_direct_search_on_many_particles_is_warned_about():
    case = pf.Case.from_file(CASES / "taylor_bar_3d.nml")
    case.sph["search"] = "direct"
    warnings = advise(case)["warnings"]
    assert any("search = 'direct'" in w and "cell_list" in w for w in warnings), warnings
    assert not any("search = 'direct'" in w for w in advise(CASES / "taylor_bar_3d.nml")["warnings"])


def test_settings_without_effect_or_need_are_warned_about():
    gas = pf.Case.from_file(CASES / "planar_shock_2d.nml")
    gas.sph.update(artificial_stress=0.3, gradient_correction="linear", search_check=True)
    warnings = " | ".join(advise(gas)["warnings"])
    assert "artificial_stress" in warnings and "gradient_correction" in warnings
    assert "search_check" in warnings
    damped = pf.Case.from_file(CASES / "taylor_bar_3d.nml")
    damped.run["damping"] = 5.0
    assert any("whole run" in w for w in advise(damped)["warnings"])
    # the silo's damping stops at damping_time: nothing to say
    assert advise(CASES / "silo_lab_axisymmetric.nml")["warnings"] == []


def test_cost_model_is_within_a_factor_3_of_the_measured_taylor_bar():
    """bench/results/taylor_axisymmetric.json, 12 across: the 3D run (4480 particles, 2192 steps)
    and its axisymmetric twin, measured on 2 threads."""
    runs = json.loads((BENCH / "taylor_axisymmetric.json").read_text())["runs"]
    measured = {r["form"]: r for r in runs if r["across"] == 12}
    forms = _forms(advise(CASES / "taylor_bar_3d.nml"))
    for form, key in (("3D", "3d"), ("2D axisymmetric", "axisymmetric")):
        row = measured[key]
        assert forms[form]["particles"] == row["particles"]
        assert abs(forms[form]["steps"] / row["steps"] - 1) < 0.3
        assert 1 / 3 < forms[form]["seconds"]["2"] / row["wall_seconds"] < 3


def test_fallback_constants_match_the_committed_benchmarks():
    measured = advise_module.calibration_from_benchmarks(BENCH)
    assert measured is not None, "bench/results could not be read"
    fallback = advise_module.FALLBACK_CALIBRATION
    assert measured["pair_step"].keys() == fallback["pair_step"].keys()
    for key, rows in measured["pair_step"].items():
        assert [n for n, _ in rows] == [n for n, _ in fallback["pair_step"][key]], key
        for (_, value), (_, kept) in zip(rows, fallback["pair_step"][key]):
            assert kept == pytest.approx(value, rel=1e-3), key
    for kind, value in measured["correction"].items():
        assert fallback["correction"][kind] == pytest.approx(value, rel=1e-3)
    for threads, value in measured["direct_pair_test"].items():
        assert fallback["direct_pair_test"][threads] == pytest.approx(value, rel=1e-3)


def test_cli_advise_text_json_and_exit_codes(tmp_path, capsys):
    assert main(["advise", str(CASES / "taylor_bar_3d.nml")]) == 0
    text = capsys.readouterr().out
    assert "2D axisymmetric: exact" in text
    assert main(["advise", "--json", str(CASES / "planar_shock_2d.nml")]) == 0
    advice = json.loads(capsys.readouterr().out)
    assert [f["form"] for f in advice["forms"]] == ["2D plane strain", "1D"]
    bad = tmp_path / "bad.nml"
    bad.write_text((CASES / "sod.nml").read_text().replace("spacing = 0.01 ", "spacing = -0.01 "))
    assert main(["advise", str(bad)]) == 2
    assert "bad.nml" in capsys.readouterr().err
    assert main(["advise", str(tmp_path / "missing.nml")]) == 2


def test_documented_example_is_the_current_output():
    readme = (REPO / "docs" / "studies.md").read_text()
    example = readme.split("$ pysph-fortran advise cases/taylor_bar_3d.nml\n", 1)[1].split("```", 1)[0]
    current = format_advice(advise(CASES / "taylor_bar_3d.nml"))
    # the closing note names where the constants came from, which depends on the directory
    assert example.split("Estimates:")[0] == current.split("Estimates:")[0]
