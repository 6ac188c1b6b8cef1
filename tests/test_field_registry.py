"""The particle field list and the material traits come from the compiled code: frames, the
restart record, the API's field names and its messages all follow the one field table, and
Python learns what each material model is from the model units."""
import h5py
import numpy as np
import pytest

from conftest import CASES, run_sphsim
from pysph_fortran import Simulation
from pysph_fortran.case import Case, describe_parameters
from pysph_fortran.errors import _text, load_api
from pysph_fortran.materials import material_traits, models_where

#: Every stored field of a granular case with walls (the restart record holds them all).
GRANULAR_STORED = {"x", "v", "rho", "p", "e", "h", "mass", "c", "stress", "plastic_strain", "volume_strain",
                   "id", "ptype", "material", "a", "v_half", "x_dot", "e_half", "rho_half", "de", "drho",
                   "hoop_factor", "spacing", "stress_half", "stress_rate", "grad_v", "history",
                   "volume_strain_half", "volume_strain_rate", "wall_normal", "corner_normal", "corner_offset",
                   "wall_friction", "wall_open_time", "wall_reverse_time", "wall_start_time",
                   "wall_start_velocity", "wall_stop_time", "contact_force", "contact_normal", "contact_friction",
                   "contact_velocity"}


def short(case_name, tmp_path, steps=3):
    case = Case.from_file(CASES / case_name)
    case.run["n_steps"] = steps
    return case.write(tmp_path / case_name)


def test_frames_restart_record_and_api_share_the_field_list(tmp_path):
    case = short("column_collapse_2d.nml", tmp_path)
    run_sphsim(case, "-o", tmp_path / "c.h5", "-q", check=True)
    with Simulation(case) as sim:
        api_fields = set(sim.fields)
    with h5py.File(tmp_path / "c.h5") as f:
        frame = set(f["Step#0"])
        stored = set(f["restart/particles"])
        n = int(f["restart"].attrs["n"])
        for name in stored:
            # h5py shows the Fortran (components, n) arrays as (n, components)
            assert f["restart/particles"][name].shape[0] == n, name
    # a 2D Drucker-Prager column on wall particles: the plane components, the granular history
    assert frame == api_fields
    assert {"x", "y", "vx", "vy", "sxx", "syy", "szz", "sxy", "von_mises", "plastic_strain",
            "volume_strain", "wall_force", "id", "type", "material"} <= frame
    assert not {"z", "vz", "syz", "szx"} & frame
    assert stored == GRANULAR_STORED | {"artificial"}   # the column uses artificial stress


def test_a_gas_stores_no_solid_or_wall_fields(tmp_path):
    run_sphsim(CASES / "shock_tube.nml", "-o", tmp_path / "g.h5", "-q", check=True)
    with h5py.File(tmp_path / "g.h5") as f:
        assert set(f["restart/particles"]) == {"x", "v", "rho", "p", "e", "h", "mass", "c", "id", "ptype",
                                               "material", "a", "v_half", "x_dot", "e_half", "rho_half",
                                               "de", "drho", "hoop_factor", "spacing"}
        assert set(f["Step#0"]) == {"x", "vx", "rho", "p", "e", "h", "mass", "c", "id", "type", "material"}


def test_unknown_and_absent_fields_are_named(tmp_path):
    with Simulation(CASES / "shock_tube.nml") as sim:
        api = load_api()
        n = sim.info["n_particles"]
        _, status, message = api.api_get_field(sim._handle, "volume_strain", n)
        assert status == 2 and "drucker_prager or krieg" in _text(message)
        _, status, message = api.api_get_field(sim._handle, "sxx", n)
        assert status == 2 and "solid material" in _text(message)
        _, status, message = api.api_get_field(sim._handle, "y", n)
        assert status == 2 and "does not exist in 1D" in _text(message)
        _, status, message = api.api_get_field(sim._handle, "nonsense", n)
        text = _text(message)
        # the message lists every readable name of this simulation, accelerations included
        assert status == 2 and "unknown field 'nonsense'" in text
        for name in ("x", "vx", "rho", "p", "e", "h", "mass", "c", "ax", "id", "type", "material"):
            assert f" {name}" in text, name
        assert np.all(np.diff(sim.field("id")) > 0)


def test_material_traits_come_from_the_model_units():
    traits = material_traits()
    # the models of the compiled code are the choices the parameter table offers
    table = describe_parameters("text")
    row = next(line for line in table.splitlines() if "ideal_gas" in line and "krieg" in line)
    assert set(traits) == {name for name in traits if name in row} and len(traits) == 5
    assert set(models_where(strength=True)) == {"elastic", "von_mises", "drucker_prager", "krieg"}
    assert set(models_where(granular=True)) == {"drucker_prager", "krieg"}
    assert set(models_where(strength=True, granular=False)) == {"elastic", "von_mises"}
    assert models_where(loading_curve=True) == ("krieg",)
    assert traits["krieg"].n_history == 1 and traits["elastic"].n_history == 0
    assert not traits["ideal_gas"].strength and traits["von_mises"].plastic
