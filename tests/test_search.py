"""Neighbour searches: the cell list and the position code find exactly the pair set of direct
search, for every point distribution that breaks searches; and they stay exact while particles
move, with global searches spaced by the thesis's rule and the drift check."""
import numpy as np
import pytest

import pysph_fortran as pf

METHODS = ["cell_list", "position_code"]
KAPPA = 2.0   # cubic spline support


def pair_rows(api, method, x, h, sort="auto", box=1.5, skin=0.3):
    """Rows of neighbours (ascending) per point, by the compiled search."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    dim, n = x.shape
    h = np.asarray(h, dtype=float)
    if n == 0:   # f2py cannot pass empty arrays: hand over one unused point
        x, h = np.zeros((dim, 1)), np.ones(1)
    capacity = max(64, 64 * n)
    while True:
        start, neighbour, n_entries, status = api.api_find_pairs(
            method, "cubic_spline", box, skin, sort, n, np.asfortranarray(x), h, capacity)
        if status != 5:
            break
        capacity = n_entries + 16
    assert status == 0
    assert start[n] - 1 == n_entries
    return [tuple(neighbour[start[i] - 1:start[i + 1] - 1]) for i in range(n)]


def brute_force(x, h):
    """Pairs with r_ij < kappa (h_i + h_j)/2, by numpy."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    h = np.asarray(h, dtype=float)
    d2 = ((x[:, :, None] - x[:, None, :]) ** 2).sum(axis=0)
    reach = KAPPA * 0.5 * (h[:, None] + h[None, :])
    inside = d2 < reach * reach
    np.fill_diagonal(inside, False)
    return [tuple(np.nonzero(row)[0] + 1) for row in inside]


def distribution(kind, dim, n, rng):
    if kind == "uniform":
        return rng.random((dim, n)), 0.05
    if kind == "clustered":
        centres = rng.random((dim, 5))
        x = centres[:, rng.integers(0, 5, n)] + 0.02 * rng.standard_normal((dim, n))
        return x, 0.01
    side = int(round(n ** (1.0 / dim)))
    axes = np.meshgrid(*([np.arange(side) * 0.1] * dim), indexing="ij")
    x = np.array([a.ravel() for a in axes])
    if kind == "jittered":
        x = x + 0.02 * rng.standard_normal(x.shape)
    return x, 0.12   # h = 1.2 spacing


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("kind", ["uniform", "clustered", "lattice", "jittered"])
def test_same_pairs_as_direct_search(api, method, dim, kind):
    rng = np.random.default_rng(17 + dim)
    x, h0 = distribution(kind, dim, {1: 300, 2: 400, 3: 512}[dim], rng)
    h = np.full(x.shape[1], h0)
    reference = pair_rows(api, "direct", x, h)
    assert reference == brute_force(x, h)
    assert sum(map(len, reference)) > 0
    assert pair_rows(api, method, x, h) == reference


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_variable_smoothing_length_over_a_factor_of_four(api, method, dim):
    rng = np.random.default_rng(5)
    x = rng.random((dim, 400))
    h = 0.02 * (1.0 + 3.0 * rng.random(400))
    assert pair_rows(api, method, x, h) == brute_force(x, h)


@pytest.mark.parametrize("sort", ["auto", "insertion", "radix"])
def test_domain_wider_than_1024_boxes_per_axis(api, sort):
    # 3000 particles along 3000 boxes of the thesis's 1.5 h: a 10-bit code would wrap around.
    rng = np.random.default_rng(3)
    h = 1.0
    x = np.vstack([np.sort(rng.random(3000)) * 3000 * 1.5 * h, rng.random(3000), rng.random(3000)])
    hs = np.full(3000, h)
    assert pair_rows(api, "position_code", x, hs, sort=sort) == brute_force(x, hs)
    assert pair_rows(api, "cell_list", x, hs) == brute_force(x, hs)


@pytest.mark.parametrize("method", METHODS)
def test_all_particles_in_one_box_and_coincident_points(api, method):
    rng = np.random.default_rng(8)
    x = 1e-3 * rng.random((3, 200))
    x[:, 100:110] = x[:, 0:1]   # eleven coincident points
    h = np.full(200, 0.5)
    rows = pair_rows(api, method, x, h)
    assert rows == brute_force(x, h)
    assert all(len(row) == 199 for row in rows)


@pytest.mark.parametrize("method", METHODS + ["direct"])
@pytest.mark.parametrize("n", [0, 1, 2])
def test_tiny_particle_counts(api, method, n):
    x = np.array([[0.0, 0.1][:n], [0.0, 0.0][:n]]).reshape(2, n)
    h = np.full(n, 0.1)
    assert pair_rows(api, method, x, h) == brute_force(x, h)


def test_pairs_are_symmetric(api):
    rng = np.random.default_rng(2)
    x = rng.random((2, 500))
    h = 0.02 * (1 + rng.random(500))
    rows = pair_rows(api, "position_code", x, h)
    pairs = {(i + 1, j) for i, row in enumerate(rows) for j in row}
    assert pairs == {(j, i) for i, j in pairs}


def random_gas_case(tmp_path, method, speeds):
    """A 2D gas whose particles start with random velocities (some pairs rushing head-on),
    checked against direct search at every step by the solver itself (search_check)."""
    rng = np.random.default_rng(11)
    side = 20
    grid = np.stack(np.meshgrid(np.arange(side) * 0.01, np.arange(side) * 0.01, indexing="ij"), -1)
    x = grid.reshape(-1, 2) + 0.002 * rng.standard_normal((side * side, 2))
    v = speeds * rng.standard_normal((side * side, 2))
    v[0], v[1] = [50.0, 0.0], [-50.0, 0.0]    # two particles aimed at each other
    x[1] = x[0] + [0.05, 0.0]
    np.savetxt(tmp_path / "gas.txt", np.hstack([x, v]))
    return pf.Case(
        run=dict(name="random_gas", dimension=2, dt=2e-5, n_steps=300),
        sph=dict(search=method, search_check=True, h_factor=1.3),
        materials=[dict(id=1, model="ideal_gas")],
        particles=[dict(shape="file", file=str(tmp_path / "gas.txt"), spacing=0.01, density=1.0, energy=1.0)],
    )


def test_moving_particles_never_miss_a_pair(tmp_path):
    out = tmp_path / "gas.h5"
    results = pf.run(random_gas_case(tmp_path, "position_code", 5.0), out=out)
    assert results.status == "completed"   # search_check would have failed the run otherwise
    searches = results.run_info["search_global"]
    # Global searches were needed (particles moved more than the skin) but not at every step.
    assert 1 < searches < 300
    assert results.run_info["search_insertion_sorts"] + results.run_info["search_radix_sorts"] == searches


def test_search_check_detects_a_wrong_pair_list(api):
    # The checker behind search_check must fail on a list with one pair missing or one extra.
    rng = np.random.default_rng(4)
    x = np.asfortranarray(rng.random((2, 200)))
    h = np.full(200, 0.05)
    start, neighbour, n_entries, status = api.api_find_pairs(
        "position_code", "cubic_spline", 1.5, 0.3, "auto", 200, x, h, 200 * 64)
    neighbour = neighbour[:n_entries]
    status, _ = api.api_check_pairs(x, h, start, neighbour)
    assert status == 0
    missing = neighbour.copy()
    missing[start[7] - 1] = missing[start[7]]      # particle 8 loses its first neighbour
    status, message = api.api_check_pairs(x, h, start, missing)
    assert status == 3 and b"particle 8" in bytes(message)
    far = int(np.argmax(np.hypot(*(x - x[:, [10]]))))   # a point far from particle 11
    wrong = neighbour.copy()
    wrong[start[10] - 1] = far + 1
    status, message = api.api_check_pairs(x, h, start, wrong)
    assert status == 3 and b"particle 11" in bytes(message)


def test_reordering_keeps_fields_attached_to_particles(cases, tmp_path):
    case = pf.Case.from_file(cases / "planar_shock_2d.nml")
    direct = pf.run(case, out=tmp_path / "direct.h5")
    case.sph["search"] = "position_code"
    coded = pf.run(case, out=tmp_path / "coded.h5")
    first_d, first_c = direct.frame(0), coded.frame(0)
    for name in ("x", "y", "mass", "h", "id", "material"):
        assert np.array_equal(first_d[name], first_c[name]), name
    last_d, last_c = direct.frame(-1), coded.frame(-1)
    for name in ("x", "y", "vx", "vy", "rho", "e"):
        np.testing.assert_allclose(last_c[name], last_d[name], rtol=1e-9, atol=1e-12, err_msg=name)
    assert coded.run_info["search_global"] >= 1


@pytest.mark.parametrize("box", [0.05, 0.5, 1.5, 4.0])
def test_position_code_exact_for_any_box_size(api, box):
    rng = np.random.default_rng(21)
    x = rng.random((3, 300))
    h = 0.04 * (1.0 + rng.random(300))
    assert pair_rows(api, "position_code", x, h, box=box) == brute_force(x, h)
