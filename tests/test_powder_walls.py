"""The die-filling powder (Distaloy AE, Drucker-Prager with a separation density; thesis
Paper B) against walls of virtual particles with Coulomb friction: at rest in a die under
gravity, sliding on a table, dropped into a die, and sliding over the die's edge (a convex
corner block). At 1 mm spacing, summation density (the form cases/make_die_fill.py writes)
unless a test says otherwise."""
import sys
from pathlib import Path

import numpy as np
import pytest

from pysph_fortran import run

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "cases"))
import make_die_fill  # noqa: E402

G = 9.81
RHO, BULK, SHEAR = 3150.0, 54_700.0, 28_200.0
DX = 1.0e-3
DIE_WIDTH, DIE_DEPTH = 5.0e-3, 38.0e-3
WALL = 3 * DX


def header(name, t_end, output):
    return make_die_fill.powder_header(name, t_end, output)


def block(x_min, x_max, velocity=(0.0, 0.0), wall_normal=None, friction=0.15, corner_normal=None):
    text = f"""&particles
  shape = 'rectangle'
  x_min = {x_min[0]!r}, {x_min[1]!r}
  x_max = {x_max[0]!r}, {x_max[1]!r}
  spacing = {DX}
  density = {RHO}
  velocity = {velocity[0]!r}, {velocity[1]!r}
"""
    if wall_normal is not None:
        text += f"  wall = .true.\n  wall_normal = {wall_normal[0]!r}, {wall_normal[1]!r}\n  friction = {friction}\n"
    if corner_normal is not None:
        text += f"  corner_normal = {corner_normal[0]!r}, {corner_normal[1]!r}\n"
    return text + "/\n"


def die(friction, table=0.01):
    """The simple die of cases/make_die_fill.py (5 mm x 38 mm) with a table either side; its top
    edges are convex corner blocks between the die wall and the table top."""
    return "\n".join(make_die_fill.die_walls(DX, DIE_WIDTH, DIE_DEPTH, -table, DIE_WIDTH + table,
                                            friction=friction)) + "\n"


def powder_frame(results, k=-1):
    frame = results.frame(k)
    real = frame["type"] == 1
    return {name: values[real] for name, values in frame.items()}


@pytest.mark.parametrize("friction", [0.0, 0.15])
def test_powder_at_rest_in_a_die_carries_its_weight(tmp_path, friction):
    """A full die settling under gravity (damped for its first 0.1 s, so that it settles without
    overshoot, as powder poured in does) comes to rest in the die. Without wall friction the
    floor carries the whole weight: the vertical stress of the bottom rows is rho g depth. With
    friction 0.15 the walls carry part of it: the floor carries less, but more than Janssen's
    fully mobilised friction with the lateral stress ratio nu / (1 - nu) of the powder gives.
    (Loaded suddenly, the column's elastic rebound locks friction the other way: the floor then
    carried 1.2 times the weight.)"""
    case = tmp_path / "die_column.nml"
    text = header("die_column", 0.2, 0.05).replace("  gravity", "  damping = 300.0\n  damping_time = 0.1\n  gravity")
    case.write_text(text + die(friction) + block((0.0, -DIE_DEPTH), (DIE_WIDTH, 0.0)))
    results = run(case)
    assert results.status == "completed"
    last = powder_frame(results)
    assert len(last["x"]) == 190
    assert np.all((last["x"] > 0.0) & (last["x"] < DIE_WIDTH) & (last["y"] < 0.0) & (last["y"] > -DIE_DEPTH))
    assert np.hypot(last["vx"], last["vy"]).max() < 1.0e-3
    assert results.run_info["wall_returns"] == 0
    bottom = last["y"] < -DIE_DEPTH + 2 * DX                # the two bottom rows
    depth = last["y"].max() + 0.5 * DX - last["y"][bottom].mean()
    sigma_yy = -(-last["p"][bottom] + last["syy"][bottom]).mean()
    weight = RHO * G * depth
    if friction == 0.0:
        assert sigma_yy == pytest.approx(weight, rel=0.1), (sigma_yy, weight)
    else:
        nu = (3 * BULK - 2 * SHEAR) / (2 * (3 * BULK + SHEAR))
        decay = 2 * friction * nu / (1 - nu) / DIE_WIDTH    # 2D Janssen: a slot with two walls
        janssen = RHO * G / decay * (1 - np.exp(-decay * depth))
        assert janssen < sigma_yy < 0.9 * weight, (janssen, sigma_yy, weight)


def test_powder_sliding_on_a_table_decelerates_at_mu_g_and_comes_to_rest(tmp_path):
    """A block of powder 20 mm x 5 mm sliding at 0.3 m/s on a table with friction 0.15 slows at
    mu g (it stops after 0.2 s, 31 mm on) and then lies still: no grain is thrown. Before the
    kicked stage saw the summation density, a grain left behind, stressless below the
    separation density, stored the compression of settling onto the table in its volumetric
    strain and was fired up 25 mm when its density crossed the separation density."""
    speed, friction = 0.3, 0.15
    case = tmp_path / "powder_slide.nml"
    case.write_text(header("powder_slide", 0.3, 0.005) + block((-0.02, -WALL), (0.1, 0.0), wall_normal=(0.0, 1.0))
                    + block((0.0, 0.0), (0.02, 0.005), velocity=(speed, 0.0)))
    results = run(case)
    assert results.status == "completed"
    t = np.array([results.time(k) for k in range(len(results))])
    frames = [powder_frame(results, k) for k in range(len(results))]
    vx = np.array([f["vx"].mean() for f in frames])
    sliding = (t > 0.01) & (vx > 0.05)
    deceleration = -np.polyfit(t[sliding], vx[sliding], 1)[0]
    assert deceleration == pytest.approx(friction * G, rel=0.03)
    last = frames[-1]
    assert np.abs(last["vx"]).max() < 0.02 and np.abs(last["vy"]).max() < 0.02
    assert max(f["y"].max() for f in frames) < 0.005


def test_powder_dropped_into_a_die_stays_in_it(tmp_path):
    """A block of powder 5 mm x 12 mm released at the top of the empty die falls 26 mm onto its
    floor (0.7 m/s) and comes to rest there (by 0.34 s; packed, it rebounds elastically first,
    to about the table's height). When the crack opening of the loosened powder was booked as
    plastic volume, its recompaction on landing raised pressures of 60 kPa (the weight is
    0.4 kPa) and threw 33 of the 60 particles out of the die at up to 8 m/s."""
    case = tmp_path / "die_drop.nml"
    case.write_text(header("die_drop", 0.4, 0.01) + die(0.15) + block((0.0, -0.012), (DIE_WIDTH, 0.0)))
    results = run(case)
    assert results.status == "completed"
    last = powder_frame(results)
    assert len(last["x"]) == 60
    in_die = (last["x"] > 0.0) & (last["x"] < DIE_WIDTH) & (last["y"] < 0.0) & (last["y"] > -DIE_DEPTH)
    assert in_die.all()
    assert np.hypot(last["vx"], last["vy"]).max() < 0.1
    assert last["p"].max() < 5 * RHO * G * 0.012
    # on the floor: the top of the powder lies within a few spacings of its 12 mm
    assert last["y"].max() < -DIE_DEPTH + 0.012 + 4 * DX


def test_powder_sliding_over_the_die_edge_keeps_its_density(tmp_path):
    """A layer of powder 3 mm thick sliding at 0.2 m/s over the table and across the die's top
    left edge (a convex corner block), weightless and frictionless, with continuity density.
    Beside the table face the corner acts as the table: the layer's density stays put while
    it crosses the corner block. With one diagonal normal for the whole block (the earlier
    die-fill case) the bottom row read the sliding as expansion and lost 3150 -> 400 kg/m3 in
    0.02 s."""
    case = tmp_path / "edge_slide.nml"
    text = header("edge_slide", 0.015, 0.0025).replace("density = 'summation'", "density = 'continuity'")
    text = text.replace(f"gravity = 0.0, {-G}", "gravity = 0.0, 0.0")
    case.write_text(text + die(0.0, table=0.03) + block((-0.025, 0.0), (-0.001, 0.003), velocity=(0.2, 0.0)))
    results = run(case)
    assert results.status == "completed"
    for k in range(len(results)):
        frame = powder_frame(results, k)
        over_corner = (frame["x"] > -WALL) & (frame["x"] < 0.0)
        if results.time(k) > 0.005:
            assert over_corner.sum() >= 6              # two rows of the layer are over the block
        if over_corner.any():
            assert frame["rho"][over_corner].min() > 0.97 * RHO, results.time(k)


@pytest.mark.parametrize("corner, message", [("1.0, 0.0", "parallel to wall_normal"), ("0.0, 0.0", "neither zero")])
def test_a_corner_needs_a_second_face(tmp_path, corner, message):
    from pysph_fortran import CaseError, Simulation

    case = tmp_path / "corner.nml"
    case.write_text(header("corner", 0.01, 0.01) + block((-WALL, -WALL), (0.0, 0.0), wall_normal=(1.0, 0.0))
                    .replace("  friction", f"  corner_normal = {corner}\n  friction") + block((0.0, 0.0), (0.002, 0.002)))
    with pytest.raises(CaseError, match=message):
        Simulation(case)


def test_a_corner_is_a_rectangle_or_box_wall(tmp_path):
    from pysph_fortran import CaseError, Simulation

    case = tmp_path / "corner_segment.nml"
    case.write_text(header("corner", 0.01, 0.01) + f"""&particles
  shape = 'segment'
  x_min = -0.01, 0.0
  x_max = 0.01, 0.0
  spacing = {DX}
  density = {RHO}
  wall = .true.
  wall_normal = 0.0, 1.0
  corner_normal = 1.0, 0.0
/
""" + block((0.0, 0.0), (0.002, 0.002)))
    with pytest.raises(CaseError, match="corner_normal belongs to wall blocks"):
        Simulation(case)


def test_a_corner_normal_off_a_wall_is_refused(tmp_path):
    """corner_normal given to particles that are not a wall: the case reader names it (the
    check's list once cut the name to 12 characters, so it passed unnoticed)."""
    from pysph_fortran import CaseError, Simulation

    case = tmp_path / "corner_powder.nml"
    case.write_text(header("corner", 0.01, 0.01) + block((0.0, 0.0), (0.002, 0.002), corner_normal=(1.0, 0.0)))
    with pytest.raises(CaseError, match="'corner_normal' is not used by particles that are not a wall"):
        Simulation(case)
