"""The decomposition at scale, on paper: the ranges and halos an MPI run would have on particle
sets of 1e6 to 1e8, without time stepping, against an ideal cubic decomposition.

The particle sets are cubic lattices filling a 3D silo (a cylinder 4.2 m across and 6.4 m
high) and a 3D Taylor bar (7.6 mm across, 25.4 mm long) at the spacing that gives the count.
The ranges are those of the solver (fortran/src/parallel/domain.f90): the particles sorted by
the position code (boxes of side (kappa + skin) h, x fastest, then y, then z), cut into equal
counts (a lattice's interior particles have equal work). A rank's halo is every other particle
within one territory radius of the bounding box of its own, counted exactly on the lattice
with a summed-volume table. The ideal is a cube of n = N / P lattice points with a shell one
radius thick.

From the halo the bench estimates the bytes a step exchanges (every registry field of a
granular 3D particle, about 100 values of 8 bytes, at the 6 refreshes of a step with walls)
and, with a stated network model (latency and bandwidth) and the per-particle-step cost
measured on this machine (bench/results/taylor_bar.json, one thread, largest bar), the wall
time of a step of the 3D silo at 0.025 m on 64, 256 and 1024 cores.

    python bench/decomposition_scale.py [--sizes 1e6,1e7,1e8] [--ranks 8,64,512,4096]

Writes decomposition_scale.json and decomposition_scale.png into bench/results.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
H_FACTOR, KAPPA, SKIN = 1.2, 2.0, 0.3        # the shipped 3D cases: h = 1.2 dx, cubic spline
RADIUS = (KAPPA + SKIN) * H_FACTOR           # territory radius and box side, in spacings
VALUES_PER_PARTICLE = 100                    # registry fields of a 3D granular particle, doubles
REFRESHES_PER_STEP = 6
NETWORK = {"latency_s": 2.0e-6, "bandwidth_bytes_per_s": 10.0e9,
           "note": "a cluster interconnect of the InfiniBand HDR class, one message per neighbour per refresh"}
SHAPES = {"silo_3d": (2.1, 6.4), "taylor_bar_3d": (3.8e-3, 25.4e-3)}   # radius, height (m)


def lattice(shape: str, n_target: float):
    """Integer lattice coordinates (i, j, k) of the points inside the cylinder, and the spacing."""
    radius, height = SHAPES[shape]
    dx = (math.pi * radius**2 * height / n_target) ** (1.0 / 3.0)
    m = int(math.ceil(radius / dx))
    i = np.arange(-m, m, dtype=np.int32)
    ii, jj = np.meshgrid(i, i, indexing="ij")
    inside = ((ii + 0.5) ** 2 + (jj + 0.5) ** 2) * dx**2 <= radius**2
    ring_i, ring_j = ii[inside] + m, jj[inside] + m          # from 0
    layers = int(round(height / dx))
    return ring_i, ring_j, layers, dx, 2 * m


def decompose(shape: str, n_target: float, rank_counts: list[int]) -> dict:
    ring_i, ring_j, layers, dx, width = lattice(shape, n_target)
    n = ring_i.size * layers
    box = RADIUS                              # box side in spacings
    # The order within one z row of boxes: by, bx, then x; the layers of that z box interleave
    # (a box's points with the same x follow each other layer by layer). The global order is
    # never built: a range's bounding box is found from its places (range_bounds).
    bx = (ring_i // box).astype(np.int64)
    by = (ring_j // box).astype(np.int64)
    layer_order = np.lexsort((ring_i, bx, by))
    z_box = (np.arange(layers) // box).astype(np.int64)
    counts = np.zeros((width + 1, width + 1), dtype=np.int64)
    np.add.at(counts, (ring_i + 1, ring_j + 1), 1)
    plane = counts.cumsum(0).cumsum(1)                      # summed-area table of one layer

    def in_box(lo, hi):
        """Lattice points in the box lo..hi (inclusive, lattice units; z as layers)."""
        i0, j0, k0 = np.maximum(lo, 0)
        i1, j1, k1 = np.minimum(hi, [width - 1, width - 1, layers - 1])
        if i1 < i0 or j1 < j0 or k1 < k0:
            return 0
        area = plane[i1 + 1, j1 + 1] - plane[i0, j1 + 1] - plane[i1 + 1, j0] + plane[i0, j0]
        return int(area) * int(k1 - k0 + 1)

    results = {}
    reach = int(math.floor(RADIUS))           # lattice points within the radius, per axis
    for p in rank_counts:
        if p > n:
            continue
        cuts = (np.arange(p + 1) * n) // p
        halos = np.empty(p)
        bounds = np.empty((p, 2, 3), dtype=np.int64)
        for r in range(p):
            lo, hi = range_bounds(cuts[r], cuts[r + 1], ring_i, ring_j, layer_order, z_box)
            bounds[r] = lo, hi
            halos[r] = in_box(lo - reach, hi + reach) - (cuts[r + 1] - cuts[r])
        # neighbours: the ranks whose bounding box meets a rank's widened one
        overlap = np.all((bounds[:, None, 0, :] <= bounds[None, :, 1, :] + reach) &
                         (bounds[:, None, 1, :] + reach >= bounds[None, :, 0, :]), axis=2)
        neighbours = overlap.sum(axis=1) - 1
        owned = n / p
        ideal = ((owned ** (1.0 / 3.0) + 2.0 * RADIUS) ** 3 - owned) / owned
        results[p] = {"owned": owned, "halo_mean": float(halos.mean()), "halo_max": float(halos.max()),
                      "halo_fraction": float(halos.mean() / owned), "ideal_cubic_fraction": ideal,
                      "ratio_to_ideal": float(halos.mean() / owned / ideal),
                      "neighbours_mean": float(neighbours.mean()), "neighbours_max": int(neighbours.max()),
                      "bytes_per_step_max": float(halos.max() * VALUES_PER_PARTICLE * 8 * REFRESHES_PER_STEP),
                      "load_imbalance": float((cuts[1:] - cuts[:-1]).max() / owned - 1.0)}
    return {"particles": int(n), "spacing": dx, "ranks": results}


def range_bounds(first, last, ring_i, ring_j, layer_order, z_box):
    """Bounding box (lattice units) of global places first..last-1 of the position-code order."""
    per_layer = ring_i.size
    layers_in = np.bincount(z_box, minlength=z_box.max() + 1)
    starts = np.concatenate([[0], np.cumsum(layers_in * per_layer)])
    lo = np.array([np.iinfo(np.int64).max] * 3)
    hi = np.array([-1] * 3)
    zb0 = np.searchsorted(starts, first, side="right") - 1
    zb1 = np.searchsorted(starts, last - 1, side="right") - 1
    for zb in {zb0, zb1}:
        # partial z boxes at the ends: points of that z box in order (by, bx, x, layer)
        k0 = int(np.searchsorted(z_box, zb))
        nl = int(layers_in[zb])
        a = max(first - starts[zb], 0)
        b = min(last - starts[zb], nl * per_layer)
        if b <= a:
            continue
        place = np.arange(a, b)
        point = layer_order[place // nl]
        k = k0 + place % nl
        lo = np.minimum(lo, [ring_i[point].min(), ring_j[point].min(), k.min()])
        hi = np.maximum(hi, [ring_i[point].max(), ring_j[point].max(), k.max()])
    if zb1 - zb0 > 1:                          # whole z boxes in between
        k_first = int(np.searchsorted(z_box, zb0 + 1))
        k_last = int(np.searchsorted(z_box, zb1)) - 1
        lo = np.minimum(lo, [ring_i.min(), ring_j.min(), k_first])
        hi = np.maximum(hi, [ring_i.max(), ring_j.max(), k_last])
    return lo, hi


def project(per_particle_step_s: float) -> dict:
    """Wall time of a step of the 3D silo at 0.025 m on 64, 256, 1024 cores (one rank each):
    each rank computes the rows of its owned and its halo particles (the solver sums both), and
    each refresh sends its halo share to each neighbour at the model's latency and bandwidth."""
    shape = "silo_3d"
    radius, height = SHAPES[shape]
    n = math.pi * radius**2 * height / 0.025**3
    out = {}
    result = decompose(shape, n, [64, 256, 1024])
    for p, r in result["ranks"].items():
        compute = r["owned"] * (1.0 + r["halo_fraction"]) * per_particle_step_s
        communication = REFRESHES_PER_STEP * (r["neighbours_max"] * NETWORK["latency_s"] +
                                              r["bytes_per_step_max"] / REFRESHES_PER_STEP /
                                              NETWORK["bandwidth_bytes_per_s"])
        reductions = 5 * math.log2(p) * NETWORK["latency_s"]
        out[p] = {"particles": result["particles"], "compute_s": compute, "communication_s": communication,
                  "reductions_s": reductions, "step_s": compute + communication + reductions,
                  "halo_fraction": r["halo_fraction"], "neighbours_max": r["neighbours_max"]}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="1e6,1e7,1e8")
    parser.add_argument("--ranks", default="8,64,512,4096")
    parser.add_argument("--out", type=Path, default=HERE / "results")
    args = parser.parse_args()
    sizes = [float(s) for s in args.sizes.split(",")]
    ranks = [int(r) for r in args.ranks.split(",")]
    table = {}
    for shape in SHAPES:
        for size in sizes:
            key = f"{shape}/{size:.0e}"
            table[key] = decompose(shape, size, ranks)
            for p, r in table[key]["ranks"].items():
                print(f"{key:22s} P={p:5d} owned {r['owned']:11.0f} halo {100 * r['halo_fraction']:7.1f} % "
                      f"(cubic {100 * r['ideal_cubic_fraction']:6.1f} %, x{r['ratio_to_ideal']:5.2f}), "
                      f"neighbours {r['neighbours_max']}", flush=True)
    taylor = json.loads((HERE / "results" / "taylor_bar.json").read_text())
    single = [run for run in taylor["runs"] if run["threads"] == 1]
    per_particle = max(single, key=lambda run: run["nodes"])["us_per_particle_step"] * 1e-6
    projection = project(per_particle)
    for p, r in projection.items():
        print(f"3D silo at 0.025 m ({r['particles']:.3g} particles) on {p} cores: {1e3 * r['step_s']:.1f} ms a step "
              f"({1e3 * r['compute_s']:.1f} compute, {1e3 * r['communication_s']:.2f} halo, "
              f"{1e3 * r['reductions_s']:.3f} reductions)")
    result = {"method": {"radius_spacings": RADIUS, "values_per_particle": VALUES_PER_PARTICLE,
                         "refreshes_per_step": REFRESHES_PER_STEP, "network": NETWORK,
                         "per_particle_step_s": per_particle},
              "sets": table, "projection_3d_silo_0025": projection}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "decomposition_scale.json").write_text(json.dumps(result, indent=2) + "\n")
    plot(result, args.out / "decomposition_scale.png")
    print(f"wrote {args.out / 'decomposition_scale.json'}")


def plot(result: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for key, entry in result["sets"].items():
        ps = sorted(int(p) for p in entry["ranks"])
        ax.loglog(ps, [entry["ranks"][p]["halo_fraction"] for p in ps], "o-", label=f"{key} ranges")
    entry = next(iter(result["sets"].values()))
    ps = sorted(int(p) for p in entry["ranks"])
    ax.loglog(ps, [entry["ranks"][p]["ideal_cubic_fraction"] for p in ps], "k--", label="ideal cubes (first set)")
    ax.set_xlabel("ranks")
    ax.set_ylabel("halo / owned particles")
    ax.set_title("Halo of position-code ranges against cubes")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
