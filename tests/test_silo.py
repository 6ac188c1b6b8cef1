"""Silo discharge, axisymmetric (cases/silo_lab_axisymmetric.nml, a coarse version): the walls,
friction, gate opening, particle removal and the Krieg model working together; and the wall
pressure of the full-size silo's settled fill (cases/silo_axisymmetric.nml as one block at twice
its wall spacing) against Janssen's. The discharge against Beverloo belongs to the full-size
silo (bench/silo.py)."""
import numpy as np
import pytest

from pysph_fortran import Case, Simulation, run

from conftest import CASES

# ---- measurements shared with bench/silo.py ---------------------------------------------------

BULK_DENSITY = 2260.0     # kg/m3, the pellets (thesis Paper A)


def beverloo_rate(outlet_diameter, particle_diameter=0.012, c=0.58, k=1.5, rho=BULK_DENSITY, g=9.81):
    """Beverloo's mass discharge rate W = C rho_b sqrt(g) (D0 - k d)^(5/2) [kg/s] (Beverloo, Leniger & van de Velde 1961)."""
    return c * rho * np.sqrt(g) * (outlet_diameter - k * particle_diameter) ** 2.5


def janssen_wall_pressure(depth, diameter, friction, ratio, rho=BULK_DENSITY, g=9.81):
    """Janssen's wall pressure p_h = rho g D / (4 mu) (1 - exp(-depth / z0)), z0 = D / (4 mu K)."""
    z0 = diameter / (4.0 * friction * ratio)
    return rho * g * diameter / (4.0 * friction) * (1.0 - np.exp(-np.asarray(depth) / z0))


def discharged_mass(results):
    """Mass that has passed the outlet plane z = 0 in each frame: below it, or already removed."""
    removed = results.removed_mass()
    below = []
    for k in range(len(results)):
        frame = results.frame(k)
        real = frame["type"] == 1
        below.append(frame["mass"][real][frame["y"][real] < 0.0].sum())
    return removed + np.array(below)


def silo_parts(case):
    """A silo case's fill blocks (the groups that are not walls: a fine core and a coarser rest,
    or one block), its radius (the fill's outer extent) and its silo wall (the wall group at or
    beyond that radius)."""
    fills = [group for group in case.particles if not group.get("wall")]
    radius = max(float(group["x_max"][0]) for group in fills)
    wall = next(group for group in case.particles
                if group.get("wall") and float(group["x_min"][0]) >= radius - 1e-9)
    return fills, radius, wall


def wall_stresses(frame, radius, dx):
    """Just before the gate opens: depth below the fill's top, the wall pressure -sigma_rr of the
    column of rings next to the wall, and the mean vertical stress -sigma_zz of the cross-section,
    per row of rings (rows are the lattice's; ring-mass weighted over the section)."""
    real = frame["type"] == 1
    r, z, mass = frame["x"][real], frame["y"][real], frame["mass"][real]
    sigma_rr = -frame["p"][real] + frame["sxx"][real]
    sigma_zz = -frame["p"][real] + frame["syy"][real]
    top = z.max() + 0.5 * dx
    # rows of height dx from the floor (a finer core's rows fall two to a row of the wall's)
    rows = np.floor(z / dx).astype(int)
    depth, wall, vertical = [], [], []
    for row in np.unique(rows):
        in_row = rows == row
        at_wall = in_row & (r > radius - dx)
        if not at_wall.any():
            continue
        depth.append(top - z[in_row].mean())
        wall.append(-sigma_rr[at_wall].mean())
        vertical.append(-np.sum(sigma_zz[in_row] * mass[in_row]) / mass[in_row].sum())
    order = np.argsort(depth)
    return np.array(depth)[order], np.array(wall)[order], np.array(vertical)[order]


def janssen_comparison(frame, radius, dx, fill_height, friction):
    """The settled fill's wall pressure against Janssen's, from wall_stresses: K measured
    from the stresses (least-squares ratio of the wall pressure to the section's mean vertical
    stress over the rows more than two spacings from the top and the floor), Janssen's wall
    pressure for that K and the wall friction, the largest relative difference from it below a
    fifth of the fill's height, and the friction the wall actually carries there: a slice's
    vertical balance d(sigma_v)/d(depth) = rho g - 4 tau_w / D gives tau_w, and the median of
    tau_w / p_h is the mobilised friction (Janssen assumes it is mu)."""
    depth, wall, vertical = wall_stresses(frame, radius, dx)
    use = (depth > 2 * dx) & (depth < fill_height - 2 * dx)
    ratio = float(np.sum(wall[use] * vertical[use]) / np.sum(vertical[use] ** 2))
    janssen = janssen_wall_pressure(depth, 2.0 * radius, friction, ratio)
    deep = use & (depth > 0.2 * fill_height)
    shear = 0.5 * radius * (BULK_DENSITY * 9.81 - np.gradient(vertical, depth))
    return {"depth": depth, "wall_pressure": wall, "vertical_stress": vertical, "janssen": janssen,
            "lateral_ratio_K": ratio, "mobilised_friction": float(np.median(shear[deep] / wall[deep])),
            "worst": float(np.abs(wall[deep] / janssen[deep] - 1.0).max())}


def flow_measures(frame, radius, outlet_radius, dx, axis_dx=None):
    """Funnel-flow measures of one frame: mean speed of the material at the outlet (r < outlet
    radius, |z| < 2 axis_dx), mean speed at the wall near the bottom (r > radius - 3 dx, z < radius / 2),
    and the top surface's height near the axis (r < 3 axis_dx) and at the wall (r > radius - 3 dx).
    dx is the spacing of the rings at the wall, axis_dx that at the axis (default dx): a fill in
    blocks has finer rings over the outlet."""
    axis_dx = dx if axis_dx is None else axis_dx
    real = frame["type"] == 1
    r, z = frame["x"][real], frame["y"][real]
    speed = np.hypot(frame["vx"][real], frame["vy"][real])
    outlet = (r < outlet_radius) & (np.abs(z) < 2 * axis_dx)
    bottom_wall = (r > radius - 3 * dx) & (z > 0.0) & (z < 0.5 * radius)
    inside = z > 0.0

    def surface(band):
        chosen = band & inside
        return float(z[chosen].max()) if chosen.any() else float("nan")

    return {"outlet_speed": float(speed[outlet].mean()) if outlet.any() else 0.0,
            "bottom_wall_speed": float(speed[bottom_wall].mean()),
            "top_at_axis": surface(r < 3 * axis_dx), "top_at_wall": surface(r > radius - 3 * dx)}



@pytest.fixture(scope="module")
def silo():
    case = Case.from_file(CASES / "silo_lab_axisymmetric.nml")
    case.run["t_end"] = 1.0
    case.run["output_interval"] = 0.1
    return run(case), case.particles[0]["spacing"]


def test_settles_then_discharges_through_the_opened_gate(silo):
    results, dx = silo
    times = np.array([results.time(k) for k in range(len(results))])
    removed = results.removed_mass()
    closed = times < 0.5
    walls = [int(np.sum(results.frame(k)["type"] == 2)) for k in range(len(results))]
    # nothing leaves while the gate is shut, and the material is at rest just before it opens
    assert np.all(removed[closed] == 0.0)
    before = results.frame(int(np.nonzero(closed)[0][-1]))
    real = before["type"] == 1
    assert np.abs(before["vy"][real]).max() < 0.02
    # the gate's wall particles are removed at 0.5 s; then material flows out and falls
    assert walls[-1] == walls[0] - 3 * round(0.06 / dx)
    last = results.frame(-1)
    real = last["type"] == 1
    assert np.sum(last["mass"][real][last["y"][real] < 0.0]) + removed[-1] > 0.0
    assert np.all(np.diff(removed) >= 0.0)


def test_funnel_flow_draws_the_centre_down_first(silo):
    results, dx = silo
    times = np.array([results.time(k) for k in range(len(results))])
    first = results.frame(int(np.nonzero(times < 0.5)[0][-1]))     # settled, gate still shut
    last = results.frame(-1)
    real0, real1 = first["type"] == 1, last["type"] == 1
    ids0, ids1 = first["id"][real0], last["id"][real1]
    z0 = dict(zip(ids0, first["y"][real0]))
    r1, z1 = last["x"][real1], last["y"][real1]
    drop = np.array([z0[i] - z for i, z in zip(ids1, z1)])
    centre = r1 < 0.1
    wall = r1 > 0.24 - 1.5 * dx
    upper = z1 > 0.3
    # since the gate opened, the core above the outlet has moved down, the material at the
    # wall much less. The discharge is intermittent (arches form and break), so how far the core
    # has come by 1 s depends on round-off: a change of the kernel's arithmetic alone (same
    # formula, another order of operations) moved it from 10.2 mm to 3.9 mm, the wall's staying
    # under 0.1 mm; hence 2 mm and the ratio to the wall. (With the settling that slides the
    # silo wall up: 3.8 mm, the wall 0.08 mm.)
    assert drop[centre & upper].mean() > 0.002
    assert drop[centre & upper].mean() > 20 * max(drop[wall & upper].mean(), 1e-5)


def test_full_size_fill_blocks_tile_the_cylinder_once():
    """The full-size case fills its silo in blocks of two spacings (0.025 m rings in the core
    above the outlet, 0.05 m in the rest): together they hold the cylinder's mass once, no ring
    doubled at the seam (a missing or doubled column of 0.05 m rings at the seam would change
    the mass by 2-3 %, a row of the fine core by 0.1 %), and no two rings sit closer than the
    finer lattice's spacing allows."""
    case = Case.from_file(CASES / "silo_axisymmetric.nml")
    fills, radius, _ = silo_parts(case)
    spacings = sorted({group["spacing"] for group in fills})
    assert len(spacings) == 2
    height = max(group["x_max"][1] for group in fills)
    with Simulation(case) as sim:
        real = sim.field("type") == 1
        x, z, mass = sim.field("x")[real], sim.field("y")[real], sim.field("mass")[real]
    # a ring's mass is rho 2 pi r A at its cell's centre: exact for the cylinder's volume
    assert mass.sum() == pytest.approx(BULK_DENSITY * np.pi * radius**2 * height, rel=1e-9)
    core = min(fills, key=lambda group: group["spacing"])["x_max"][0]
    seam = np.abs(x - core) < 2 * spacings[1]
    points = np.column_stack([x[seam], z[seam]])
    gaps = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(gaps, np.inf)
    assert gaps.min() > 0.99 * spacings[0]


def test_bench_variant_puts_every_block_at_one_spacing_and_keeps_the_cylinder():
    """bench/silo.py's study variants: --spacing puts the fill blocks and the walls at one
    spacing (the fine core's: the blocks then tile as one lattice, the cylinder's mass kept
    exactly), --yield-a1 replaces the Krieg a1 and nothing else, --t-end the end time."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("silo_bench", CASES.parent / "bench" / "silo.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    case = Case.from_file(CASES / "silo_axisymmetric.nml")
    study = bench.variant(case, 0.025, 0.0, 4.5)
    assert {group["spacing"] for group in study.particles} == {0.025}
    assert {group["spacing"] for group in case.particles} == {0.025, 0.05}     # the case untouched
    krieg = next(m for m in study.materials if m["model"] == "krieg")
    original = next(m for m in case.materials if m["model"] == "krieg")
    assert krieg["yield_a1"] == 0.0 and original["yield_a1"] == 7.8e3
    assert krieg["yield_a2"] == original["yield_a2"] and study.run["t_end"] == 4.5
    fills, radius, _ = silo_parts(study)
    height = max(group["x_max"][1] for group in fills)
    with Simulation(study) as sim:
        real = sim.field("type") == 1
        x, mass = sim.field("x")[real], sim.field("mass")[real]
    assert real.sum() == round(radius / 0.025) * round(height / 0.025)
    assert mass.sum() == pytest.approx(BULK_DENSITY * np.pi * radius**2 * height, rel=1e-9)
    gaps = np.diff(np.unique(np.round(x, 9)))
    assert np.allclose(gaps, 0.025)


def janssen_column(spacing):
    """The full-size silo (cases/silo_axisymmetric.nml: fill, Krieg pellets, wall friction and its
    settling - the wall slid up past the fill until stop_time, near-critical damping) at another
    spacing, on a closed floor, up to the end of the damping: the state in which the gate opens."""
    case = Case.from_file(CASES / "silo_axisymmetric.nml")
    # the case's fill may be several blocks (a fine core above the outlet): one block here
    fills, radius, wall = silo_parts(case)
    floor = next(group for group in case.particles if group.get("wall") and
                 np.allclose(group["wall_normal"], [0, 1]) and not group.get("open_time"))
    fill, top = fills[0], wall["x_max"][1]
    fill.update(spacing=spacing, x_min=[0.0, 0.0], x_max=[radius, max(group["x_max"][1] for group in fills)])
    wall.update(spacing=spacing, x_max=[radius + 3 * spacing, top])
    floor.update(spacing=spacing, x_min=[0.0, -3 * spacing], x_max=[radius + 3 * spacing, 0.0])
    case.particles[:] = [fill, wall, floor]
    case.run["t_end"] = case.run["damping_time"]
    case.run["output_interval"] = 0.05
    return case


def settled_against_janssen(spacing):
    """Run janssen_column(spacing) and compare its last frame with Janssen (janssen_comparison)."""
    case = janssen_column(spacing)
    fill, wall = case.particles[0], case.particles[1]
    results = run(case)
    measured = janssen_comparison(results.frame(-1), fill["x_max"][0], spacing, fill["x_max"][1],
                                  wall["friction"])
    return results, case, measured


def test_settled_fill_carries_its_weight_on_the_wall_friction():
    """Janssen assumes the wall friction fully mobilised (tau_w = mu p_h). A fill settling from a
    stress-free start against a wall at rest barely slipped: the wall carried 0.09 of the wall
    pressure in friction (full size; 0.12 in the lab silo) and the pressure was 44 % off Janssen's.
    With the wall slid up past the fill while it settles, at 0.1 m (21 rings across; the bench
    runs 0.05 m) the friction below a fifth of the height is 0.96 mu and the largest difference
    from Janssen 10.8 % (9.9 % at 0.05 m, test_full_size_silo_wall_pressure_is_janssens): the rest
    is K, which rises with depth (0.48 near the top to 0.57 above the floor) where Janssen takes
    one value, and the rows next to the floor."""
    results, case, measured = settled_against_janssen(0.1)
    fill, wall = case.particles[0], case.particles[1]
    last = results.frame(-1)
    real = last["type"] == 1
    # at rest; the wall moved up by its speed times stop_time and then stopped
    assert np.hypot(last["vx"][real], last["vy"][real]).max() < 0.01
    first = results.frame(0)
    # the wall above the floor (same ids in the same order: nothing was removed)
    shell = (first["type"] == 2) & (first["x"] > fill["x_max"][0]) & (first["y"] > 0.0)
    lift = last["y"][shell] - first["y"][shell]
    assert np.allclose(lift, wall["velocity"][1] * wall["stop_time"], rtol=0.02)
    times = np.array([results.time(k) for k in range(len(results))])
    after_stop = results.frame(int(np.argmin(np.abs(times - 0.4))))
    assert np.array_equal(after_stop["y"][shell], last["y"][shell])
    assert measured["mobilised_friction"] > 0.9 * wall["friction"]
    # a guard at this spacing (10.8 % measured); the 10 % acceptance band at the bench's spacing below
    assert measured["worst"] < 0.12


@pytest.mark.validation
def test_full_size_silo_wall_pressure_is_janssens():
    """The wall pressure before the gate opens within 10 % of Janssen's for the wall
    friction and the K measured from the stresses, at the full-size silo's wall spacing (0.05 m,
    as one block, up to the end of the damping; about 40 s). Measured 9.9 % (K 0.538, friction
    mobilised 0.29): little margin."""
    _, case, measured = settled_against_janssen(0.05)
    assert measured["mobilised_friction"] > 0.9 * case.particles[1]["friction"]
    assert measured["worst"] < 0.1
