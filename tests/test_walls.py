"""Walls of virtual particles: Coulomb friction, moving walls, openings and particle removal.

The inclined wall is modelled by tilting gravity over a horizontal floor: in the frame of the
incline the two problems are the same, and a lattice-aligned floor keeps the wall layers exact.
"""
import math

import numpy as np
import pytest

from conftest import floor_wall
from pysph_fortran import Results, run

G = 9.81
DX = 0.005
#: The elastic block (rho 1000, E 1 MPa) and its discretisation, shared by every case here.
BLOCK_SPH_AND_MATERIAL = """&sph
  density = 'continuity'
  search = 'cell_list'
  h_factor = 1.2
/
&material
  id = 1
  model = 'elastic'
  reference_density = 1000.0
  youngs_modulus = 1.0e6
  poisson_ratio = 0.3
/
"""


def block_case(tmp_path, name, gravity, friction, t_end, floor_velocity=0.0, gate_time=0.0, domain=False,
               output=0.01):
    """An elastic block 0.1 x 0.05 m (rho 1000, E 1 MPa) on a floor of three wall layers."""
    text = f"""
&run
  name = '{name}'
  dimension = 2
  t_end = {t_end}
  cfl = 0.3
  output_interval = {output}
  gravity = {gravity[0]!r}, {gravity[1]!r}
"""
    if domain:
        text += "  domain_min = -0.2, -0.2\n  domain_max = 0.8, 0.2\n"
    text += "/\n" + BLOCK_SPH_AND_MATERIAL + f"""&particles
  shape = 'rectangle'
  x_min = 0.0, 0.0
  x_max = 0.1, 0.05
  spacing = {DX}
  density = 1000.0
/
"""
    floors = [(-0.1, 0.6, 0.0)]
    if gate_time > 0:
        # a gate under the block (opening at gate_time) between two fixed floor parts
        floors = [(-0.1, -0.02, 0.0), (0.12, 0.6, 0.0), (-0.02, 0.12, gate_time)]
    for x0, x1, opens in floors:
        text += floor_wall(x0, x1, DX, 1000.0, friction, velocity=floor_velocity, open_time=opens)
    path = tmp_path / f"{name}.nml"
    path.write_text(text)
    return path


def block_track(results):
    """Times and mean x, vx of the block (real particles) in each frame."""
    times, x, vx, mass = [], [], [], []
    for k in range(len(results)):
        frame = results.frame(k)
        real = frame["type"] == 1
        times.append(results.time(k))
        x.append(frame["x"][real].mean() if real.any() else np.nan)
        vx.append(frame["vx"][real].mean() if real.any() else np.nan)
        mass.append(frame["mass"][real].sum())
    return np.array(times), np.array(x), np.array(vx), np.array(mass)


def fitted_acceleration(t, x, t_from):
    """Least-squares x = x0 + v0 t + a t^2 / 2 over t >= t_from (the elastic block rings a little)."""
    use = t >= t_from
    coefficients = np.polyfit(t[use], x[use], 2)
    return 2.0 * coefficients[0]


@pytest.mark.parametrize("friction, degrees", [(0.0, 30.0), (0.3, 30.0), (0.5, 30.0)])
def test_block_slides_at_g_sin_minus_mu_cos(tmp_path, friction, degrees):
    theta = math.radians(degrees)
    gravity = (G * math.sin(theta), -G * math.cos(theta))
    results = run(block_case(tmp_path, "slide", gravity, friction, t_end=0.25))
    assert results.status == "completed"
    t, x, _, _ = block_track(results)
    expected = G * (math.sin(theta) - friction * math.cos(theta))
    measured = fitted_acceleration(t, x, 0.05)
    # within 5% of g (sin theta - mu cos theta)
    assert measured == pytest.approx(expected, rel=0.05), (measured, expected)


def test_block_stays_put_below_the_friction_angle(tmp_path):
    friction, theta = 0.3, math.radians(10.0)   # tan(10 deg) = 0.176 < 0.3
    gravity = (G * math.sin(theta), -G * math.cos(theta))
    results = run(block_case(tmp_path, "stick", gravity, friction, t_end=0.25))
    t, x, vx, _ = block_track(results)
    # Without friction the block would have slid g sin(theta) t^2 / 2 = 53 mm; it moves by its
    # elastic shear only (a few hundredths of a millimetre), and is at rest at the end.
    assert abs(x[-1] - x[0]) < 1.0e-4
    assert abs(vx[-1]) < 1.0e-3


def test_moving_floor_drags_block_up_to_its_speed(tmp_path):
    """A floor moving at 0.2 m/s under a block at rest: kinetic friction accelerates it at mu g
    until it moves with the floor (after 0.2 / (0.3 g) = 0.068 s), then it rides along."""
    speed, friction = 0.2, 0.3
    results = run(block_case(tmp_path, "conveyor", (0.0, -G), friction, t_end=0.15, floor_velocity=speed,
                             output=0.005))
    t, x, vx, _ = block_track(results)
    slipping = (t > 0.01) & (t < 0.055)
    slope = np.polyfit(t[slipping], vx[slipping], 1)[0]
    assert slope == pytest.approx(friction * G, rel=0.05)
    assert vx[-1] == pytest.approx(speed, rel=0.02)
    # the floor particles moved with their prescribed velocity
    frame0, frame1 = results.frame(0), results.frame(-1)
    wall = frame0["type"] == 2
    assert np.allclose(frame1["x"][frame1["type"] == 2] - frame0["x"][wall], speed * t[-1], atol=1e-12)


def test_gate_opens_and_block_leaves_the_domain(tmp_path):
    gate = 0.05
    results = run(block_case(tmp_path, "outlet", (0.0, -G), 0.3, t_end=0.3, gate_time=gate, domain=True))
    assert results.status == "completed"
    t, _, _, mass = block_track(results)
    removed = results.removed_mass()
    block_mass = mass[0]
    before = t < gate
    # resting on the closed gate nothing leaves; the wall particles of the gate are gone after it opens
    assert np.all(removed[before] == 0.0)
    assert np.all(mass[before] == pytest.approx(block_mass))
    walls = [int(np.sum(results.frame(k)["type"] == 2)) for k in range(len(results))]
    gate_particles = walls[0] - walls[-1]
    assert gate_particles == 3 * round(0.14 / DX)
    # a block falling from rest needs sqrt(2 * 0.2 / g) = 0.2 s to reach the domain's bottom at -0.2 m
    assert removed[-1] == pytest.approx(block_mass, rel=1e-12)
    assert mass[-1] == 0.0
    assert np.all(np.diff(removed) >= 0.0)
    # every frame holds ids in increasing order, with the removed ones missing
    last = results.frame(-1)
    assert np.all(np.diff(last["id"]) > 0)


def test_block_on_an_inclined_segment_wall(tmp_path):
    """The same law with a real incline: a segment wall at 30 degrees and the block laid on it
    (positions from a file in the incline's frame), gravity straight down."""
    theta, friction = math.radians(30.0), 0.3
    t = np.array([math.cos(theta), -math.sin(theta)])      # down the slope
    n = np.array([math.sin(theta), math.cos(theta)])       # out of the wall, into the block
    s, u = np.meshgrid(np.arange(0.05, 0.15, DX) + DX / 2, np.arange(0.0, 0.05, DX) + DX / 2, indexing="ij")
    points = s.reshape(-1, 1) * t + u.reshape(-1, 1) * n
    np.savetxt(tmp_path / "block.txt", points)
    end = 0.7 * t
    (tmp_path / "incline.nml").write_text(f"""
&run
  name = 'incline'
  dimension = 2
  t_end = 0.25
  output_interval = 0.01
  gravity = 0.0, {-G}
/
{BLOCK_SPH_AND_MATERIAL}&particles
  shape = 'file'
  file = 'block.txt'
  spacing = {DX}
  density = 1000.0
/
&particles
  shape = 'segment'
  x_min = 0.0, 0.0
  x_max = {float(end[0])!r}, {float(end[1])!r}
  spacing = {DX}
  density = 1000.0
  wall = .true.
  wall_normal = {float(n[0])!r}, {float(n[1])!r}
  friction = {friction}
/
""")
    results = run(tmp_path / "incline.nml")
    assert results.status == "completed"
    times, along = [], []
    for k in range(len(results)):
        frame = results.frame(k)
        real = frame["type"] == 1
        times.append(results.time(k))
        along.append(np.mean(frame["x"][real] * t[0] + frame["y"][real] * t[1]))
    measured = fitted_acceleration(np.array(times), np.array(along), 0.05)
    expected = G * (math.sin(theta) - friction * math.cos(theta))
    assert measured == pytest.approx(expected, rel=0.05), (measured, expected)
    # and the block stays on the wall (no particle below the segment's line)
    last = results.frame(-1)
    real = last["type"] == 1
    assert np.min(last["x"][real] * n[0] + last["y"][real] * n[1]) > 0.0


def cylinder_column_case(tmp_path, column="  layout = 'rings'\n", wall="  wall_facing = 'axis'\n  layout = 'rings'\n"):
    """An elastic column (rho 1000, E 1 MPa) 0.1 m high in a 3D cylinder of radius 0.05 m:
    a shell of wall particles 3 rings thick, facing the axis, on a floor 3 layers deep."""
    dx, radius, height = 0.01, 0.05, 0.1
    path = tmp_path / "cylinder_column.nml"
    path.write_text(f"""
&run
  name = 'cylinder_column'
  dimension = 3
  t_end = 0.2
  output_interval = 0.1
  gravity = 0.0, 0.0, {-G}
  damping = 40.0
/
{BLOCK_SPH_AND_MATERIAL}&particles
  shape = 'cylinder'
  centre = 0.0, 0.0, 0.0
  radius = {radius}
  length = {height}
  spacing = {dx}
  density = 1000.0
{column}/
&particles
  shape = 'cylinder'
  centre = 0.0, 0.0, 0.0
  inner_radius = {radius}
  radius = {radius + 3 * dx}
  length = {height + 2 * dx}
  spacing = {dx}
  density = 1000.0
  wall = .true.
{wall}/
&particles
  shape = 'cylinder'
  centre = 0.0, 0.0, {-3 * dx}
  radius = {radius + 3 * dx}
  length = {3 * dx}
  spacing = {dx}
  density = 1000.0
  wall = .true.
  wall_normal = 0, 0, 1
/
""")
    return path


def test_static_column_in_a_3d_cylindrical_wall(tmp_path):
    """A round wall in 3D (walls from cylinders): rings of wall particles whose normals
    point at the axis hold the column without a leak, and, frictionless, leave its whole weight to
    the floor: every layer's mean vertical stress is rho g depth within 2 % of rho g H."""
    results = run(cylinder_column_case(tmp_path))
    assert results.status == "completed"
    frame = results.frame(-1)
    real = frame["type"] == 1
    x, y, z = frame["x"][real], frame["y"][real], frame["z"][real]
    r = np.hypot(x, y)
    # the outer ring of the column lies half a spacing inside the wall at r = 0.05 m
    assert r.max() < 0.05 - 0.004
    assert z.min() > 0.0
    sigma_zz = -frame["p"][real] + frame["szz"][real]
    top = z.max() + 0.005
    scale = 1000.0 * G * 0.1
    levels = np.unique(np.round(z, 3))
    assert len(levels) == 10
    for level in levels:
        layer = np.abs(z - level) < 0.003
        assert abs(sigma_zz[layer].mean() + 1000.0 * G * (top - level)) < 0.02 * scale, level
    assert np.abs(np.c_[frame["vx"], frame["vy"], frame["vz"]][real]).max() < 1e-3


def test_ring_layout_holds_the_mass_of_the_region(tmp_path):
    from pysph_fortran import Simulation
    with Simulation(cylinder_column_case(tmp_path)) as sim:
        kind, mass, x, y, z = (sim.field(name) for name in ("type", "mass", "x", "y", "z"))
        column = kind == 1
        assert mass[column].sum() == pytest.approx(1000.0 * math.pi * 0.05**2 * 0.1, rel=1e-12)
        shell = (kind == 2) & (z > 0.0)
        assert mass[shell].sum() == pytest.approx(1000.0 * math.pi * (0.08**2 - 0.05**2) * 0.12, rel=1e-12)
        # ring spacing along the circumference stays within 10 % of the spacing on every ring
        r = np.round(np.hypot(x[column], y[column]), 6)
        for radius in np.unique(r)[1:]:
            count = np.sum(np.isclose(r, radius) & np.isclose(z[column], 0.005))
            assert abs(2 * math.pi * radius / count / 0.01 - 1.0) < 0.1


@pytest.mark.parametrize("column, wall, message", [
    ("", "  wall_facing = 'axis'\n", "a round wall needs layout = 'rings'"),
    ("", "  wall_facing = 'axis'\n  layout = 'rings'\n  wall_normal = 1, 0, 0\n", "'wall_normal' is not used by a wall with wall_facing"),
    ("", "  layout = 'rings'\n", "needs 'wall_normal'"),
    ("  start_time = 0.1\n", "  wall_facing = 'axis'\n  layout = 'rings'\n", "'start_time' is not used by particles that are not a wall"),
    ("  wall_facing = 'away'\n", "  wall_facing = 'axis'\n  layout = 'rings'\n", "'wall_facing' is not used by particles that are not a wall"),
    ("", "  wall_facing = 'axis'\n  layout = 'rings'\n  start_time = 0.2\n  reverse_time = 0.1\n", "must come after start_time"),
    ("", "  wall_facing = 'axis'\n  layout = 'rings'\n  reverse_time = 0.2\n  stop_time = 0.1\n", "stop_time = 0.1 must come after start_time and reverse_time"),
    ("  stop_time = 0.1\n", "  wall_facing = 'axis'\n  layout = 'rings'\n", "'stop_time' is not used by particles that are not a wall"),
])
def test_round_wall_input_is_checked(tmp_path, column, wall, message):
    from pysph_fortran import Simulation
    from pysph_fortran.errors import CaseError
    with pytest.raises(CaseError, match=message) as caught:
        Simulation(cylinder_column_case(tmp_path, column=column, wall=wall))
    assert "cylinder_column.nml:" in str(caught.value)


def test_layout_and_wall_facing_belong_to_round_shapes(tmp_path):
    from pysph_fortran import Simulation
    from pysph_fortran.errors import CaseError
    case = block_case(tmp_path, "square", (0.0, -G), 0.0, t_end=0.01)
    text = case.read_text()
    for extra, message in (("  layout = 'rings'\n", "'layout' is not used by shape 'rectangle'"),
                           ("  wall_facing = 'axis'\n", "wall_facing belongs to round walls")):
        case.write_text(text.replace("  friction = 0.0\n", "  friction = 0.0\n" + extra, 1))
        with pytest.raises(CaseError, match=message):
            Simulation(case)


def test_a_particle_without_stress_cannot_pass_a_wall(tmp_path):
    """Wall forces act through the stress, so a particle that carries none (here gas at zero
    internal energy and no artificial viscosity to heat it: p = 0 at any density) thrown at a floor would fly through its wall
    particles; keep_out_of_walls puts it back on the surface (y = 0, half a spacing above the
    first layer) and takes its velocity into the wall away, leaving the sliding one (free slip)."""
    case = tmp_path / "lone.nml"
    case.write_text(f"""
&run
  name = 'lone'
  dimension = 2
  t_end = 0.1
  dt = 1.0e-4
  output_interval = 0.01
/
&sph
  density = 'continuity'
  search = 'cell_list'
  h_factor = 1.2
  alpha = 0.0
  beta = 0.0
/
&material
  id = 1
  model = 'ideal_gas'
  gamma = 1.4
/
&particles
  shape = 'rectangle'
  x_min = 0.05, 0.02
  x_max = {0.05 + DX}, {0.02 + DX}
  spacing = {DX}
  density = 1.0
  velocity = 0.3, -1.0
/
&particles
  shape = 'rectangle'
  x_min = -0.1, {-3 * DX}
  x_max = 0.3, 0.0
  spacing = {DX}
  density = 1.0
  wall = .true.
  wall_normal = 0, 1
/
""")
    results = run(case)
    heights = [results.frame(k)["y"][results.frame(k)["type"] == 1] for k in range(len(results))]
    assert all(len(y) == 1 for y in heights)
    heights = np.concatenate(heights)
    assert heights.min() >= -1e-12              # never below the floor's surface
    assert heights[-1] == pytest.approx(0.0, abs=1e-12)   # on it from t = 0.0225 s on
    last = results.frame(-1)
    lone = last["type"] == 1
    assert abs(last["vy"][lone][0]) < 1e-12 and last["vx"][lone][0] == pytest.approx(0.3, rel=1e-12)
    assert results.run_info["wall_returns"] > 0


def test_a_block_resting_on_a_floor_is_never_put_back(tmp_path):
    results = run(block_case(tmp_path, "resting", (0.0, -G), 0.3, t_end=0.1))
    assert results.status == "completed"
    assert results.run_info["wall_returns"] == 0


def test_round_wall_in_2d_holds_a_disc_thrown_at_it(tmp_path):
    """The 2D form (a drum): a disc of rings inside a ring wall facing its centre. The masses add
    up to the regions' and the disc, thrown sideways at 1 m/s, stays inside the wall's radius
    (the normals point at the centre: pushed along them, nothing crosses)."""
    from pysph_fortran import Simulation
    path = tmp_path / "drum.nml"
    path.write_text(f"""
&run
  name = 'drum'
  dimension = 2
  t_end = 0.05
  output_interval = 0.01
/
{BLOCK_SPH_AND_MATERIAL}&particles
  shape = 'disc'
  centre = 0.1, 0.2
  radius = 0.04
  spacing = {DX}
  density = 1000.0
  layout = 'rings'
  velocity = 1.0, 0.0
/
&particles
  shape = 'disc'
  centre = 0.1, 0.2
  inner_radius = 0.05
  radius = {0.05 + 3 * DX}
  spacing = {DX}
  density = 1000.0
  wall = .true.
  wall_facing = 'axis'
  layout = 'rings'
/
""")
    with Simulation(path) as sim:
        kind, mass = sim.field("type"), sim.field("mass")
        assert mass[kind == 1].sum() == pytest.approx(1000.0 * math.pi * 0.04**2, rel=1e-12)
        assert mass[kind == 2].sum() == pytest.approx(1000.0 * math.pi * ((0.05 + 3 * DX)**2 - 0.05**2), rel=1e-12)
    results = run(path)
    assert results.status == "completed"
    reach = []
    for k in range(len(results)):
        frame = results.frame(k)
        disc = frame["type"] == 1
        reach.append(np.hypot(frame["x"][disc] - 0.1, frame["y"][disc] - 0.2).max())
    # its outer ring (r = 0.0375 m) came within a spacing of the wall's surface, was pushed back
    # (measured: 0.0459 m at 0.01 s, 0.0407 m at 0.02 s) and never crossed the surface
    assert max(reach) > 0.05 - 1.0 * DX
    assert reach[2] < max(reach) - 0.002
    assert max(reach) <= 0.05 + 1e-12
