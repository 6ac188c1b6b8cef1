"""Solids with strength: material point updates, the rigid wall, the Taylor bar and the rubber
rings (Gray, Monaghan & Swift 2001; Wilkins & Guinan 1973; docs/validation.md)."""
from pathlib import Path

import numpy as np
import pytest

import pysph_fortran as pf
from pysph_fortran import failures
from conftest import CASES

G, K, YIELD, RHO0 = 79.2e9, 171.7e9, 500.0e6, 7850.0


def drive_point(api, model, gradients, dt):
    gradients = np.asfortranarray(np.stack(gradients, axis=-1))
    stress, pressure, plastic, status = api.api_material_point(model, K, G, YIELD, RHO0, dt, gradients)
    assert status == 0
    return stress.T, pressure, plastic


def stretch(rate):
    """Velocity gradient of a spin-free stretch with shear and a volume change."""
    return np.array([[rate, 0.3 * rate, 0.0], [0.3 * rate, -0.4 * rate, 0.0], [0.0, 0.0, -0.4 * rate]])


def test_elastic_path_returns_exactly(api):
    # Load along a spin-free path, then unload along the same path reversed: the Jaumann rate is
    # then linear in the strain rate, so the stress must come back to zero to round-off.
    dt = 1.0e-7
    path = [stretch(1.0e3)] * 50 + [stretch(-1.0e3)] * 50
    stress, pressure, plastic = drive_point(api, "elastic", path, dt)
    # Loaded: s = 2 G dev(eps_dot) t, as (xx, yy, zz, xy, yz, zx).
    rate = stretch(1.0e3)
    deviator = rate - np.trace(rate) / 3.0 * np.eye(3)
    expected = 2 * G * 50 * dt * np.array([deviator[0, 0], deviator[1, 1], deviator[2, 2], deviator[0, 1], 0, 0])
    np.testing.assert_allclose(stress[49], expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
    assert pressure[49] < 0.0      # the volume grew: tension
    # Unloaded along the same path: back to zero to round-off.
    assert np.abs(stress[-1]).max() < 1e-12 * np.abs(expected).max()
    assert abs(pressure[-1]) < 1e-9 * abs(pressure[49])
    assert np.all(plastic == 0.0)


def test_plastic_path_stays_on_the_yield_surface(api):
    # Monotonic shear past yield: von Mises stress never above sigma_y, exactly sigma_y once yielded,
    # and the equivalent plastic strain grows at sqrt(2/3 e:e) = 2 e_xy / sqrt(3) per unit time.
    rate, dt, n = 1.0e4, 1.0e-8, 2000
    shear = np.array([[0.0, rate, 0.0], [rate, 0.0, 0.0], [0.0, 0.0, 0.0]])
    stress, _, plastic = drive_point(api, "von_mises", [shear] * n, dt)
    vm = np.sqrt(1.5 * (stress[:, :3] ** 2).sum(axis=1) + 3.0 * (stress[:, 3:] ** 2).sum(axis=1))
    assert np.all(vm <= YIELD * (1 + 1e-12))
    yielded = plastic > 0
    assert yielded.sum() > n // 2
    np.testing.assert_allclose(vm[yielded], YIELD, rtol=1e-12)
    first = np.argmax(yielded)
    growth = np.diff(plastic[first + 1:])
    np.testing.assert_allclose(growth, 2.0 * rate * dt / np.sqrt(3.0), rtol=1e-9)


def bouncing_bar():
    """A slender elastic steel bar falling on a rigid frictionless wall at 10 m/s, in 2D."""
    return pf.Case(
        run=dict(name="bounce", dimension=2, t_end=1.6e-5, cfl=0.3, output_interval=2.0e-6),
        sph=dict(density="continuity", search="cell_list", h_factor=1.3, alpha=0.2, beta=0.0),
        materials=[dict(id=1, model="elastic", reference_density=7850.0, youngs_modulus=206.0e9,
                        poisson_ratio=0.3)],
        particles=[dict(shape="rectangle", x_min=[-1.0e-3, 0.0], x_max=[1.0e-3, 20.0e-3], spacing=0.125e-3,
                        density=7850.0, velocity=[0.0, -10.0])],
        walls=[dict(point=[0.0, 0.0], normal=[0.0, 1.0])],
    )


def test_elastic_bar_bounces_off_a_rigid_wall(tmp_path):
    results = pf.run(bouncing_bar(), out=tmp_path / "bounce.h5")
    first, last = results.frame(0), results.frame(-1)
    m = first["mass"]
    before = (m * first["vy"]).sum()
    after = (m * last["vy"]).sum()
    print(f"restitution {after / -before:.4f}")
    # The bar has left the wall (contact lasts 2 L / c = 6.8 us) with its momentum reversed:
    # 5% may stay in lateral vibration and artificial viscosity.
    assert last["y"].min() > first["y"].min()
    assert 0.95 <= after / -before <= 1.0
    assert abs((m * last["vx"]).sum()) < 1e-12 * abs(before)
    energy = lambda f: (0.5 * f["mass"] * (f["vx"] ** 2 + f["vy"] ** 2) + f["mass"] * f["e"]).sum()
    assert energy(last) == pytest.approx(energy(first), rel=0.01)
    assert np.all(last["y"] > 0.0)


@pytest.fixture(scope="module")
def taylor_bar(tmp_path_factory):
    out = tmp_path_factory.mktemp("taylor") / "taylor.h5"
    return pf.run(CASES / "taylor_bar_3d.nml", out=out)


def test_taylor_bar_final_length(taylor_bar):
    # docs/validation.md (Taylor bar): L/L0 0.72-0.80 at this coarse resolution (12 particles across);
    # lengths measured between the outer particle surfaces (centre + spacing/2).
    half = 0.5 * 0.6333333333333333e-3
    first, last = taylor_bar.frame(0), taylor_bar.frame(-1)
    length = lambda f: f["z"].max() + half - (f["z"].min() - half)
    ratio = length(last) / length(first)
    foot = (np.hypot(last["x"], last["y"]).max() + half) / (np.hypot(first["x"], first["y"]).max() + half)
    print(f"Taylor bar: L/L0 = {ratio:.4f}, R/R0 = {foot:.3f}, peak plastic strain {last['plastic_strain'].max():.3f}")
    assert 0.72 <= ratio <= 0.80
    assert 1.3 < foot < 2.2
    assert np.abs(last["vz"]).mean() < 0.05 * 220.0     # the bar has stopped


def test_taylor_bar_never_above_the_yield_surface(taylor_bar):
    for k in range(len(taylor_bar)):
        assert taylor_bar.frame(k)["von_mises"].max() <= 500.0e6 * (1 + 1e-9)
    assert taylor_bar.frame(-1)["plastic_strain"].max() > 0.38   # beyond the mean bound: a peak


def ring_components(api, results, frame=-1):
    """Connected pieces of each ring and the particles without any neighbour."""
    f = results.frame(frame)
    x = np.asfortranarray(np.vstack([f["x"], f["y"]]))
    n = x.shape[1]
    start, neighbour, n_entries, status = api.api_find_pairs(
        "cell_list", "cubic_spline", 1.5, 0.3, "auto", n, x, f["h"], 64 * n)
    assert status == 0
    label = np.arange(n)

    def root(i):
        while label[i] != i:
            label[i] = label[label[i]]
            i = label[i]
        return i

    for i in range(n):
        for j in neighbour[start[i] - 1:start[i + 1] - 1] - 1:
            a, b = root(i), root(j)
            if a != b:
                label[max(a, b)] = min(a, b)
    roots = np.array([root(i) for i in range(n)])
    isolated = int(np.sum(np.diff(start) == 0))
    ring = np.arange(n) >= n // 2   # ids 1..n/2 form the left ring
    return len(set(roots[~ring])), len(set(roots[ring])), isolated


def rings_case(artificial_stress, t_end):
    case = pf.Case.from_file(CASES / "rubber_rings_2d.nml")
    case.run.update(t_end=t_end, output_interval=4.0e-5)
    case.sph["artificial_stress"] = artificial_stress
    return case


def test_rubber_rings_bounce_and_stay_whole(api, tmp_path):
    # Contact at once; the rings compress, spring back and separate at about 330 us.
    results = pf.run(rings_case(0.3, 4.0e-4), out=tmp_path / "rings.h5")
    for k in range(len(results)):
        assert ring_components(api, results, k) == (1, 1, 0), f"frame {k}"
    last = results.frame(-1)
    left = np.arange(len(last["x"])) < len(last["x"]) // 2
    assert last["vx"][left].mean() < -100.0 and last["vx"][~left].mean() > 100.0   # rebounded
    # the stability study's detectors (pysph_fortran.failures) agree: stable
    assert failures.classify(results)["outcome"] == "stable"


def test_without_artificial_stress_the_rings_fragment(api, tmp_path):
    # The tensile instability (Swegle et al. 1995): the failure must be detected, not hidden.
    results = pf.run(rings_case(0.0, 1.6e-4), out=tmp_path / "rings_no_as.h5")
    pieces_left, pieces_right, isolated = ring_components(api, results)
    print(f"without artificial stress: {pieces_left} + {pieces_right} pieces, {isolated} isolated particles")
    assert pieces_left > 1 or pieces_right > 1 or isolated > 0
    verdict = failures.classify(results)          # what the stability study reports for it
    assert verdict["outcome"] == "failed" and verdict["reason"] == "fragmentation", verdict
    assert 0.0 < verdict["time"] <= 1.6e-4


def test_solid_fields_in_the_state_and_the_frames(tmp_path):
    case = bouncing_bar()
    case.run.update(t_end=1.0e-6)
    with pf.Simulation(case, out=tmp_path / "bar.h5") as sim:
        sim.advance(5)
        state = sim.state()
        assert {"sxx", "syy", "szz", "sxy", "von_mises", "plastic_strain"} <= set(state)
        assert "syz" not in state                   # plane strain: no out-of-plane shear
        vm = np.sqrt(1.5 * (state["sxx"] ** 2 + state["syy"] ** 2 + state["szz"] ** 2) + 3.0 * state["sxy"] ** 2)
        np.testing.assert_allclose(state["von_mises"], vm, rtol=1e-12, atol=1e-6)
        assert np.abs(state["sxx"]).max() > 0.0     # the impact has loaded the bar
    with pf.Results(tmp_path / "bar.h5") as results:
        assert "von_mises" in results.frame(-1)


def test_jaumann_rate_rotates_the_stress_with_the_material(api):
    # Objectivity: load along x, then spin rigidly by 90 degrees (v = omega x r, no strain):
    # the stress must turn with the material, s_xx and s_yy swapping, and keep its invariants.
    load = np.diag([1.0e3, -0.5e3, -0.5e3])
    omega, dt, n_spin = 1.0e3, 1.0e-7, 15708            # 15708 steps of 1e-4 rad = pi/2
    spin = np.array([[0.0, -omega, 0.0], [omega, 0.0, 0.0], [0.0, 0.0, 0.0]])
    stress, _, _ = drive_point(api, "elastic", [load] * 10 + [spin] * n_spin, dt)
    before, after = stress[9], stress[-1]
    assert after[1] == pytest.approx(before[0], rel=2e-3) and after[0] == pytest.approx(before[1], rel=2e-3)
    vm = lambda s: np.sqrt(1.5 * (s[:3] ** 2).sum() + 3.0 * (s[3:] ** 2).sum())
    assert vm(after) == pytest.approx(vm(before), rel=2e-3)
    # Halfway (45 degrees) the uniaxial stress shows as shear of the same sign as the rotation.
    half = stress[9 + n_spin // 2]
    assert half[3] > 0.4 * (before[0] - before[1])


def test_gravity_accelerates_a_free_block(tmp_path):
    # Free fall: the centre of mass moves as g t^2 / 2 (internal forces cancel in pairs).
    case = bouncing_bar()
    case.run.update(t_end=2.0e-5, gravity=[0.0, -9.81e4])
    case.particles[0].update(velocity=[0.0, 0.0], x_min=[-1.0e-3, 5.0e-3], x_max=[1.0e-3, 25.0e-3])
    case.walls = []
    results = pf.run(case, out=tmp_path / "fall.h5")
    first, last = results.frame(0), results.frame(-1)
    t = results.time(-1)
    drop = first["y"].mean() - last["y"].mean()
    assert drop == pytest.approx(0.5 * 9.81e4 * t**2, rel=1e-9)
    assert last["vy"].mean() == pytest.approx(-9.81e4 * t, rel=1e-9)


def plate_period(case_path, t_end=0.65):
    """Period of cases/oscillating_plate_2d.nml from the upward zero crossings of the tip's
    transverse displacement about its mean (mid-thickness particle at the free end)."""
    case = pf.Case.from_file(case_path)
    case.run.update(t_end=t_end, output_interval=0.001)
    for group in case.particles:
        group["file"] = str(Path(case_path).parent / group["file"])
    times, tip = [], []
    with pf.Simulation(case) as sim:
        state = sim.state()
        k = np.argmin((state["x"] - state["x"].max()) ** 2 + state["y"] ** 2)
        tip_id, y0 = state["id"][k], state["y"][k]
        for step in range(1, round(t_end / 0.001) + 1):
            sim.advance_to(step * 0.001)
            state = sim.state()
            times.append(step * 0.001)
            tip.append(state["y"][np.nonzero(state["id"] == tip_id)[0][0]] - y0)
    t, d = np.array(times), np.array(tip) - np.mean(tip)
    ups = [t[i] - d[i] * (t[i + 1] - t[i]) / (d[i + 1] - d[i]) for i in range(len(d) - 1) if d[i] < 0.0 <= d[i + 1]]
    return np.diff(ups).mean(), len(ups) - 1


@pytest.mark.validation
def test_oscillating_plate_period(cases):
    # Thin-plate theory: T = 0.2541 s (Gray, Monaghan & Swift 2001); the plane-strain continuum by
    # finite elements: 0.2552 s (bench/oscillating_plate.py). The shipped case (6 across, total
    # Lagrangian with the quadratic correction) gives about +5.5 %; the 3 % band is checked at
    # 14 across in tests/test_total_lagrangian.py. (The updated form with artificial stress 0.3
    # stayed 5-6 % long at 6, 10 and 14 across.) This guards the shipped case: within 7 %.
    period, periods = plate_period(cases / "oscillating_plate_2d.nml")
    print(f"period {period:.4f} s ({period / 0.2541 - 1:+.1%} against thin-plate theory)")
    assert periods >= 2
    assert abs(period / 0.2541 - 1.0) < 0.07
