"""Tests of the pure-Python Case reader and writer (no compiled extension needed)."""

import math
import struct
import sys
from pathlib import Path

import pytest

try:
    import pysph_fortran  # noqa: F401
except ImportError:  # not installed: use the source tree
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pysph_fortran import Case, CaseError


def _bits(x: float) -> bytes:
    return struct.pack("<d", x)


def sod_case() -> Case:
    case = Case(
        run={"name": "sod", "dimension": 1, "t_end": 0.1 + 0.2, "output_every": 20,
             "restart": False, "comment": None},
        sph={"kernel": "cubic_spline", "alpha": 1.0, "beta": 2.0, "eta": 1 / 3,
             "xsph": True},
    )
    case.add_material(model="ideal_gas", gamma=1.4)
    case.add_particles(shape="line", x_min=[-0.5], x_max=[0.0], spacing=1 / 800,
                       density=1.0, energy=2.5, velocity=[0.0], material=1)
    case.add_particles(shape="line", x_min=[0.0], x_max=[0.5], spacing=1 / 100,
                       density=0.125, energy=2.0, velocity=[0.0], material=1)
    return case


def test_round_trip_equal(tmp_path):
    case = sod_case()
    path = case.write(tmp_path / "sod.nml")
    again = Case.from_file(path)
    assert again == case
    assert again.run == {k: v for k, v in case.run.items() if v is not None}
    assert again.sph == case.sph
    assert again.materials == case.materials
    # A one-element list is a single namelist value: it reads back as a scalar.
    assert again.particles[1]["x_max"] == 0.5
    assert again.particles[1]["spacing"] == case.particles[1]["spacing"]
    assert len(again.particles) == 2


def test_floats_bit_exact(tmp_path):
    values = [0.1 + 0.2, 1 / 3, 1e-300, 5e-324, 123456789.123456789, -0.0,
              2.0 ** 60, 1.7976931348623157e308, math.pi, 1e16, 2.5e-7]
    case = Case(run={"name": "floats", "t_end": values[0]}, sph={"list": values})
    again = Case.from_file(case.write(tmp_path / "f.nml"))
    assert _bits(again.run["t_end"]) == _bits(values[0])
    assert [_bits(v) for v in again.sph["list"]] == [_bits(v) for v in values]
    assert all(isinstance(v, float) for v in again.sph["list"])


def test_integer_valued_float_stays_float(tmp_path):
    case = Case(run={"t_end": 2.0, "steps": 2})
    again = Case.from_file(case.write(tmp_path / "c.nml"))
    assert isinstance(again.run["t_end"], float)
    assert isinstance(again.run["steps"], int) and again.run["steps"] == 2


def test_repeated_groups_preserved(tmp_path):
    case = sod_case()
    case.add_material(model="tait", gamma=7.0)
    again = Case.from_file(case.write(tmp_path / "c.nml"))
    assert [m["id"] for m in again.materials] == [1, 2]
    assert [m["model"] for m in again.materials] == ["ideal_gas", "tait"]
    assert [p["density"] for p in again.particles] == [1.0, 0.125]
    text = (tmp_path / "c.nml").read_text()
    order = [line for line in text.splitlines() if line.startswith("&")]
    assert order == ["&run", "&sph", "&material", "&material", "&particles", "&particles"]


def test_single_occurrence_becomes_list(tmp_path):
    path = tmp_path / "one.nml"
    path.write_text(
        "! a hand-written case\n"
        "&RUN Name = 'one', DIMENSION = 2 /\n"
        "&material id = 1, model = 'ideal_gas' /\n"
        "&particles shape = 'line', x_min = 0.0, 0.0, x_max = 1.0,\n"
        "   1.0 /\n"
    )
    case = Case.from_file(path)
    assert case.run == {"name": "one", "dimension": 2}
    assert case.sph == {}
    assert case.materials == [{"id": 1, "model": "ideal_gas"}]
    assert case.particles[0]["x_max"] == [1.0, 1.0]
    assert case.name == "one" and case.dimension == 2


def test_none_omitted_and_strings_quoted(tmp_path):
    case = Case(run={"name": "it's / ! tricky", "label": "1.5", "flag": True,
                     "other": False, "skip": None, "empty": []})
    text = case.write(tmp_path / "c.nml").read_text()
    assert "skip" not in text and "empty" not in text
    assert "name = 'it''s / ! tricky'" in text
    assert "label = '1.5'" in text
    assert "flag = .true." in text and "other = .false." in text
    again = Case.from_file(tmp_path / "c.nml")
    assert again.run == {"name": "it's / ! tricky", "label": "1.5", "flag": True,
                         "other": False}


def test_long_list_wrapped_and_read_back(tmp_path):
    values = [i / 7 for i in range(40)]
    case = Case(sph={"table": values})
    text = case.write(tmp_path / "c.nml").read_text()
    assert max(len(line) for line in text.splitlines()) <= 100
    assert Case.from_file(tmp_path / "c.nml").sph["table"] == values


def test_copy_is_deep():
    case = sod_case()
    other = case.copy()
    other.particles[0]["x_min"][0] = -1.0
    other.run["name"] = "changed"
    assert case.particles[0]["x_min"] == [-0.5]
    assert case.run["name"] == "sod"
    assert other != case


def test_constructor_copies_and_lowercases():
    run = {"Name": "a", "T_End": 1.0}
    case = Case(run=run, materials=[{"ID": 3}])
    run["Name"] = "b"
    assert case.run == {"name": "a", "t_end": 1.0}
    assert case.material(3) == {"id": 3}
    assert case.add_material(model="x")["id"] == 4


def test_unknown_group_rejected(tmp_path):
    path = tmp_path / "bad.nml"
    path.write_text("&run name = 'x' /\n&bogus a = 1 /\n")
    with pytest.raises(CaseError, match="bogus"):
        Case.from_file(path)


def test_invalid_values_rejected():
    with pytest.raises(TypeError):
        Case(run={"x": object()}).to_string()
    with pytest.raises(CaseError):
        Case(run={"bad name": 1})
