"""The decomposition at scale, on paper: the ranges and halos an MPI run would have on particle
sets of 1e6 to 1e8, without time stepping, against an ideal cubic decomposition.

The particle sets are cubic lattices filling a 3D silo (a cylinder 4.2 m across and 6.4 m
high) and a 3D Taylor bar (7.6 mm across, 25.4 mm long) at the spacing that gives the count.
Space is cut into the solver's boxes (side (kappa + skin) h, the territory radius). The boxes
are put in the order that assigns ownership and cut into ranges of equal particle count:
`morton`, the solver's (fortran/src/parallel/domain.f90: box indices interleaved bit by bit),
or `code`, the thesis's position code itself (x fastest, then y, then z), which gives slabs.
A rank's halo is the particles of the boxes next to its own (one box, one territory radius,
in every direction), the halo of a cube of the same count is the shell one radius thick
around it.

From the halo the bench estimates the bytes a step exchanges (every registry field of a
granular 3D particle, about 100 values of 8 bytes, at the 6 refreshes of a step with walls)
and, with a stated network model (latency and bandwidth) and the per-particle-step cost
measured on this machine (bench/results/taylor_bar.json, one thread, largest bar), the wall
time of a step of the 3D silo at 0.025 m on 64, 256 and 1024 cores.

    python bench/decomposition_scale.py [--sizes 1e6,1e7] [--ranks 8,64,512,4096]

Writes decomposition_scale.json and decomposition_scale.png into bench/results.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from _output import label, pyplot, save, write_results

HERE = Path(__file__).resolve().parent
H_FACTOR, KAPPA, SKIN = 1.2, 2.0, 0.3        # the shipped 3D cases: h = 1.2 dx, cubic spline
RADIUS = (KAPPA + SKIN) * H_FACTOR           # territory radius and box side, in spacings
VALUES_PER_PARTICLE = 100                    # registry fields of a 3D granular particle, doubles
REFRESHES_PER_STEP = 6
NETWORK = {"latency_s": 2.0e-6, "bandwidth_bytes_per_s": 10.0e9,
           "note": "a cluster interconnect of the InfiniBand HDR class; one message per neighbour "
                   "rank per refresh"}
SHAPES = {"silo_3d": (2.1, 6.4), "taylor_bar_3d": (3.8e-3, 25.4e-3)}   # radius, height (m)
ORDERS = ("morton", "code")


def box_counts(shape: str, n_target: float):
    """Particles in each box (3D array) of the lattice filling the cylinder, and the count."""
    radius, height = SHAPES[shape]
    dx = (math.pi * radius**2 * height / n_target) ** (1.0 / 3.0)
    m = int(math.ceil(radius / dx))
    i = np.arange(-m, m)
    ii, jj = np.meshgrid(i, i, indexing="ij")
    inside = ((ii + 0.5) ** 2 + (jj + 0.5) ** 2) * dx**2 <= radius**2
    bx = ((ii[inside] + m) / RADIUS).astype(np.int64)
    by = ((jj[inside] + m) / RADIUS).astype(np.int64)
    layers = int(round(height / dx))
    bz = (np.arange(layers) / RADIUS).astype(np.int64)
    plane = np.zeros((bx.max() + 1, by.max() + 1), dtype=np.int64)
    np.add.at(plane, (bx, by), 1)
    per_z = np.bincount(bz)
    counts = plane[:, :, None] * per_z[None, None, :]
    return counts, int(counts.sum()), dx


def morton(b: np.ndarray) -> np.ndarray:
    """Morton keys of box indices b (n, 3): bits interleaved, x the lowest of each triple."""
    key = np.zeros(len(b), dtype=np.int64)
    for bit in range(21):
        for d in range(3):
            key |= ((b[:, d] >> bit) & 1) << (3 * bit + d)
    return key


def decompose(counts: np.ndarray, order_name: str, rank_counts: list[int]) -> dict:
    shape = np.array(counts.shape)
    occupied = np.argwhere(counts > 0)                       # (bx, by, bz)
    weight = counts[tuple(occupied.T)]
    if order_name == "morton":
        key = morton(occupied)
    else:
        key = occupied[:, 0] + shape[0] * (occupied[:, 1] + shape[1] * occupied[:, 2])
    order = np.argsort(key, kind="stable")
    occupied, weight = occupied[order], weight[order]
    linear = occupied[:, 0] + shape[0] * (occupied[:, 1] + shape[1] * occupied[:, 2])
    total = weight.sum()
    cumulative = np.cumsum(weight)
    offsets = np.array([(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)])
    flat_counts = counts.reshape(-1, order="F")
    out = {}
    for p in rank_counts:
        ends = np.searchsorted(cumulative, (np.arange(1, p + 1) * total) / p, side="left") + 1
        ends[-1] = len(occupied)
        starts = np.concatenate([[0], ends[:-1]])
        halo = np.zeros(p)
        owned = np.zeros(p)
        neighbours = np.zeros(p, dtype=np.int64)
        owner = np.empty(len(occupied), dtype=np.int64)
        for r in range(p):
            owner[starts[r]:ends[r]] = r
        owner_of = np.full(flat_counts.size, -1, dtype=np.int64)
        owner_of[linear] = owner
        for r in range(p):
            mine = occupied[starts[r]:ends[r]]
            owned[r] = weight[starts[r]:ends[r]].sum()
            if len(mine) == 0:
                continue
            near = (mine[:, None, :] + offsets[None, :, :]).reshape(-1, 3)
            valid = np.all((near >= 0) & (near < shape), axis=1)
            near = near[valid]
            lin = np.unique(near[:, 0] + shape[0] * (near[:, 1] + shape[1] * near[:, 2]))
            others = owner_of[lin]
            keep = (others >= 0) & (others != r)
            halo[r] = flat_counts[lin[keep]].sum()
            neighbours[r] = np.unique(others[keep]).size
        mean_owned = total / p
        ideal = ((mean_owned ** (1.0 / 3.0) + 2.0 * RADIUS) ** 3 - mean_owned) / mean_owned
        fraction = float(halo.mean() / mean_owned)
        out[p] = {"owned_mean": mean_owned, "load_imbalance": float(owned.max() / mean_owned - 1.0),
                  "halo_mean": float(halo.mean()), "halo_max": float(halo.max()), "halo_fraction": fraction,
                  "ideal_cubic_fraction": ideal, "ratio_to_ideal": fraction / ideal,
                  "neighbours_mean": float(neighbours.mean()), "neighbours_max": int(neighbours.max()),
                  "bytes_per_step_max": float(halo.max() * VALUES_PER_PARTICLE * 8 * REFRESHES_PER_STEP)}
    return out


def project(per_particle_step_s: float) -> dict:
    """Wall time of a step of the 3D silo at 0.025 m on 64, 256, 1024 cores (one rank each, the
    Morton ranges): each rank computes the rows of its owned and halo particles (the solver sums
    both), and each refresh sends its halo share to each neighbour at the model's latency and
    bandwidth; five reductions a step cost log2(P) latencies each."""
    radius, height = SHAPES["silo_3d"]
    counts, n, _ = box_counts("silo_3d", math.pi * radius**2 * height / 0.025**3)
    out = {}
    for p, r in decompose(counts, "morton", [64, 256, 1024]).items():
        compute = r["owned_mean"] * (1.0 + r["load_imbalance"] + r["halo_max"] / r["owned_mean"]) * per_particle_step_s
        communication = REFRESHES_PER_STEP * (r["neighbours_max"] * NETWORK["latency_s"] +
                                              r["bytes_per_step_max"] / REFRESHES_PER_STEP /
                                              NETWORK["bandwidth_bytes_per_s"])
        reductions = 5 * math.log2(p) * NETWORK["latency_s"]
        out[p] = {"particles": n, "compute_s": compute, "communication_s": communication, "reductions_s": reductions,
                  "step_s": compute + communication + reductions, "halo_fraction": r["halo_fraction"],
                  "neighbours_max": r["neighbours_max"]}
    return out


def plot(result: dict, path: Path) -> None:
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for key, entry in result["sets"].items():
        for order_name, style in zip(ORDERS, ("o-", "s:")):
            ps = sorted(int(p) for p in entry[order_name])
            ax.loglog(ps, [entry[order_name][p]["halo_fraction"] for p in ps], style, label=f"{key}, {order_name}")
    entry = next(iter(result["sets"].values()))["morton"]
    ps = sorted(int(p) for p in entry)
    ax.loglog(ps, [entry[p]["ideal_cubic_fraction"] for p in ps], "k--", label="ideal cubes (first set)")
    label(ax, "ranks", "halo / owned particles", "Halo of Morton ranges and of position-code ranges against cubes",
          fontsize=6)
    save(fig, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="1e6,1e7")
    parser.add_argument("--ranks", default="8,64,512,4096")
    parser.add_argument("--out", type=Path, default=HERE / "results")
    args = parser.parse_args()
    ranks = [int(r) for r in args.ranks.split(",")]
    table = {}
    for shape in SHAPES:
        for size in (float(s) for s in args.sizes.split(",")):
            counts, n, dx = box_counts(shape, size)
            key = f"{shape}/{size:.0e}"
            table[key] = {"particles": n, "spacing": dx}
            for order_name in ORDERS:
                table[key][order_name] = decompose(counts, order_name, [p for p in ranks if p <= n])
                for p, r in table[key][order_name].items():
                    print(f"{key:20s} {order_name:6s} P={p:5d} halo {100 * r['halo_fraction']:7.1f} % (cubes "
                          f"{100 * r['ideal_cubic_fraction']:6.1f} %, x{r['ratio_to_ideal']:5.2f}), neighbours "
                          f"{r['neighbours_max']}, imbalance {100 * r['load_imbalance']:.1f} %", flush=True)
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
    table, _ = write_results(args.out, "decomposition_scale", result, plot)
    print(f"wrote {table}")


if __name__ == "__main__":
    main()
