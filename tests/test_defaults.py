"""Defaults live in one place, the solver's parameter table.

The settings types the case reader fills carry no default values of their own (a field read only
where it applies starts at a neutral zero, false or "none" code), and Python reads defaults from the
compiled table (`parameter_default`), which must give what the solver applies to an omitted
parameter.
"""
import math
import re
import sys
from pathlib import Path

import pytest

try:
    import pysph_fortran  # noqa: F401
except ImportError:  # not installed: use the source tree
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pysph_fortran import Case, parameter_default, run

ROOT = Path(__file__).resolve().parents[1]
SETTINGS_SOURCES = sorted([*(ROOT / "fortran/src/case").glob("*.f90"), *(ROOT / "fortran/src/materials").glob("*.f90"),
                           ROOT / "fortran/src/search/neighbour_search.f90"])
NEUTRAL = re.compile(r"^(0|0\.0_dp|\.false\.|''|correction_none)$")


def settings_initialisers():
    """(file, type, component, initial value) of every initialised component of a *_settings_t."""
    found = []
    for path in SETTINGS_SOURCES:
        text = path.read_text()
        for match in re.finditer(r"^\s*type\s*::\s*(\w+_settings_t)\s*$(.*?)^\s*end type", text, re.M | re.S):
            for line in match.group(2).splitlines():
                code = line.split("!")[0]
                if "::" not in code:
                    continue
                for part in re.finditer(r"(\w+)(?:\([^)]*\))?\s*=\s*([^,]+)", code.split("::", 1)[1]):
                    found.append((path.name, match.group(1), part.group(1), part.group(2).strip()))
    return found


def test_settings_types_hold_no_defaults():
    initialised = settings_initialisers()
    assert any(t == "run_settings_t" for _, t, _, _ in initialised), "the type scan found nothing to check"
    non_neutral = [entry for entry in initialised if not NEUTRAL.match(entry[3])]
    assert non_neutral == [], f"defaults outside the parameter table: {non_neutral}"


def test_parameter_default_reads_the_table():
    assert parameter_default("run", "dimension") is None          # required
    assert parameter_default("run", "geometry") == "cartesian"
    assert parameter_default("run", "axis_mirror") is True
    assert parameter_default("sph", "h_factor") > 0.0
    with pytest.raises(KeyError):
        parameter_default("sph", "no_such_parameter")


def test_omitted_parameters_get_the_table_default(tmp_path):
    case = Case(run={"name": "defaults", "dimension": 1, "n_steps": 2})
    case.add_material(model="ideal_gas")
    case.add_particles(shape="line", x_min=[0.0], x_max=[0.1], spacing=0.01, density=1.0, energy=1.0,
                       material=1)
    results = run(case, tmp_path / "defaults.h5")
    given = {("run", k) for k in case.run} | {("sph", k) for k in case.sph}
    checked = 0
    for key, value in results.case_params.items():
        group, _, name = key.partition(".")
        if group not in ("run", "sph") or (group, name) in given:
            continue
        default = parameter_default(group, name)
        if isinstance(default, float):
            assert math.isclose(float(value), default, rel_tol=0.0, abs_tol=0.0), key
        elif isinstance(default, bool):
            assert bool(value) is default, key
        elif default is not None:
            value = value.decode() if isinstance(value, bytes) else str(value)
            assert value.strip().lower() == default.lower(), key
        checked += 1
    assert checked >= 20, f"only {checked} defaulted parameters were recorded"
