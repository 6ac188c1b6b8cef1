"""Benchmark: strong scaling of an MPI run on this machine, side by side in one run.

Each case runs in three layouts: 1 rank of 1 thread, 2 ranks of 1 thread (mpirun -np 2) and
1 rank of 2 threads, repeated and interleaved, best of the repeats. The time of a step is the
difference of the run records' wall times of a run of --warm + --steps steps and one of --warm
steps, over --steps: set-up and the first steps cancel. The run record also gives each rank's
seconds of halo exchange and of global searches (sort, migration, halo build), so the table
splits the 2-rank step into computation, halo exchange and migration.

    python bench/mpi_scaling.py [--steps 100] [--warm 20] [--repeats 3] [--out bench/results]

Goals (the decomposition's): 2 ranks at >= 85 % parallel efficiency against 1 rank, and no
slower than 1 rank with 2 threads. Writes mpi_scaling.json and mpi_scaling.png.
"""
from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from pysph_fortran.case import Case  # noqa: E402
from pysph_fortran.launch import OPEN_MPI_DEFAULTS, build_info  # noqa: E402
from _output import pyplot, save, write_results  # noqa: E402

CASES = {
    "taylor_bar_3d": "taylor_bar_3d.nml",
    "silo_axisymmetric": "silo_axisymmetric.nml",
}
LAYOUTS = [(1, 1), (2, 1), (1, 2)]   # (ranks, threads)


def sphsim() -> str:
    beside = Path(sys.executable).parent / "sphsim"
    return str(beside) if beside.exists() else shutil.which("sphsim")


def write_case(name: str, steps: int, folder: Path) -> Path:
    """The case at the size of the comparison: the Taylor bar at 28 416 particles (the spacing of
    bench/taylor_bar.py's largest bar), the silo at 0.025 m everywhere (about 21 500 rings)."""
    case = Case.from_file(ROOT / "cases" / CASES[name])
    case.sph["search"] = "position_code"
    if name == "taylor_bar_3d":
        volume = np.pi * 3.8e-3**2 * 25.4e-3
        for group in case.particles:
            group["spacing"] = (volume / 28135) ** (1.0 / 3.0)
    else:
        for group in case.particles:
            group["spacing"] = 0.025
    return write_steps(case, steps, folder / f"{name}_{steps}.nml")


def write_steps(case: Case, steps: int, path: Path) -> Path:
    """Write `case` to `path` to run `steps` steps with no frames between, beside copies of the
    files the shipped cases read (so their relative references resolve)."""
    case.run["n_steps"] = steps
    case.run["t_end"] = None
    case.run["output_interval"] = 0.0
    for other in (ROOT / "cases").iterdir():
        if other.is_file() and other.suffix not in (".nml", ".md", ".py", ".toml"):
            shutil.copy2(other, path.parent / other.name)
    return case.write(path)


def run_once(case: Path, ranks: int, threads: int, out: Path) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), OMP_WAIT_POLICY="passive")
    for key, value in OPEN_MPI_DEFAULTS.items():
        env.setdefault(key, value)
    command = [sphsim(), str(case), "-o", str(out), "-q"]
    if ranks > 1:
        command = ["mpirun", "-np", str(ranks), "--bind-to", "core"] + command
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, env=env)
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)}: {done.stderr[-800:]}")
    with h5py.File(out) as f:
        attrs = dict(f["run"].attrs)
        n = f[sorted(k for k in f if k.startswith("Step#"))[0]]["x"].shape[0]
    record = {"process_seconds": elapsed, "wall_total": float(attrs["wall_total"]), "particles": int(n)}
    for key in ("rank_exchange_seconds", "rank_migration_seconds", "rank_particles", "rank_halo"):
        if key in attrs:
            record[key] = [float(v) for v in attrs[key]]
    return record


def measure(name: str, steps: int, warm: int, repeats: int, folder: Path) -> dict:
    long_case = write_case(name, steps + warm, folder)
    short_case = write_case(name, warm, folder)
    best: dict = {}
    for _ in range(repeats):
        for ranks, threads in LAYOUTS:
            key = f"{ranks}x{threads}"
            full = run_once(long_case, ranks, threads, folder / f"{name}_{key}_long.h5")
            base = run_once(short_case, ranks, threads, folder / f"{name}_{key}_short.h5")
            step = (full["wall_total"] - base["wall_total"]) / steps
            entry = {"ranks": ranks, "threads": threads, "step_seconds": step, "particles": full["particles"]}
            if ranks > 1:
                entry["exchange_per_step"] = float(np.max(np.subtract(full["rank_exchange_seconds"],
                                                                      base["rank_exchange_seconds"]))) / steps
                entry["migration_per_step"] = float(np.max(np.subtract(full["rank_migration_seconds"],
                                                                       base["rank_migration_seconds"]))) / steps
                entry["compute_per_step"] = step - entry["exchange_per_step"] - entry["migration_per_step"]
                entry["rank_particles"] = full["rank_particles"]
                entry["rank_halo"] = full["rank_halo"]
            if key not in best or step < best[key]["step_seconds"]:
                best[key] = entry
    one, two_ranks, two_threads = best["1x1"]["step_seconds"], best["2x1"]["step_seconds"], best["1x2"]["step_seconds"]
    return {"layouts": best, "efficiency_2_ranks": one / (2.0 * two_ranks),
            "ranks_over_threads": two_ranks / two_threads,
            "goal_efficiency_met": one / (2.0 * two_ranks) >= 0.85, "goal_vs_threads_met": two_ranks <= two_threads}


def plot(results: dict, path: Path) -> None:
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(7, 4))
    names = list(results["cases"])
    width = 0.25
    for k, (ranks, threads) in enumerate(LAYOUTS):
        key = f"{ranks}x{threads}"
        values = [1e3 * results["cases"][n]["layouts"][key]["step_seconds"] for n in names]
        ax.bar(np.arange(len(names)) + (k - 1) * width, values, width, label=f"{ranks} rank(s) x {threads} thread(s)")
    for j, n in enumerate(names):
        entry = results["cases"][n]["layouts"]["2x1"]
        ax.bar(j, 1e3 * (entry["exchange_per_step"] + entry["migration_per_step"]), width * 0.5, color="k",
               alpha=0.5, label="halo exchange + migration (2 ranks)" if j == 0 else None)
        ax.text(j, 1e3 * entry["step_seconds"] * 1.03,
                f"eff. {100 * results['cases'][n]['efficiency_2_ranks']:.0f} %", ha="center", fontsize=8)
    ax.set_xticks(np.arange(len(names)), names)
    ax.set_ylabel("ms per step")
    ax.set_title("Strong scaling on this machine (best of repeats)")
    ax.legend(fontsize=8)
    save(fig, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--warm", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--out", type=Path, default=HERE / "results")
    args = parser.parse_args()
    info = build_info(sphsim())
    if not info["mpi"]:
        raise SystemExit("mpi_scaling: this sphsim has no MPI (build with meson -Dmpi=enabled)")
    results = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "mpi": info["mpi_library"]},
               "steps": args.steps, "warm": args.warm, "repeats": args.repeats, "cases": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.cases.split(","):
            results["cases"][name] = measure(name, args.steps, args.warm, args.repeats, Path(tmp))
            c = results["cases"][name]
            print(f"{name}: " + ", ".join(f"{k} {1e3 * v['step_seconds']:.2f} ms" for k, v in c["layouts"].items()) +
                  f"; efficiency {100 * c['efficiency_2_ranks']:.0f} %, 2 ranks / 2 threads "
                  f"{c['ranks_over_threads']:.2f}", flush=True)
    table, image = write_results(args.out, "mpi_scaling", results, plot)
    print(f"wrote {table} and {image}")


if __name__ == "__main__":
    main()
