"""Benchmark: the cost of a warm time step of six shipped cases, side by side in one run.

    python bench/step_cost.py [--repeats 3] [--cases taylor_bar_3d,silo_axisymmetric] [--out DIR]
    python bench/step_cost.py --quick      # a fifth of the steps, one repeat (bench/results/quick/)

The cases: the 3D Taylor bar at 28 416 particles (built by bench/mpi_scaling.py's write_case),
the column collapse, the simple die fill, the lab silo and the full-size silo at 0.025 m
everywhere (built by bench/silo.py's variant) and the oscillating plate (total Lagrangian).
Every case runs through `sphsim` (the one next to this Python) with its own search and no
output frames between the first and the last. Ratios between cases are what the bench is for:
the machine is shared, so every case is measured in the same run, in rounds over all cases and
both thread counts (a slow spell hits them alike), and each timing keeps the fastest repeat.

Method, quantity by quantity:

- **Time a step and per phase.** Each case runs twice on OMP_NUM_THREADS = 1 and 2: `warm`
  steps, and `warm + steps` steps. A step is the difference of the two run records'
  `wall_total` over `steps`, so set-up, reading the case, frame 0 and the first steps (the first
  global search, the first allocations) cancel. The phases (`wall_search`, `wall_density`,
  `wall_stress`, `wall_forces`, `wall_update`, `wall_output`) are differenced the same way;
  `other` is the rest of the total. Of the repeats, the pair of runs with the fastest step is kept.
- **Pairs a step.** The run record holds no pair count, so the pairs are counted from the last
  frame of the short run (the state where the timed steps begin) and of the long one (where they
  end), with the compiled search (`api_find_pairs`, cell list: every pair with
  r < 2 (h_i + h_j)/2, the solver's criterion, whichever search the case uses), on all particles
  as the solver searches them. Each pair is counted once and classed by the particle types:
  `particle` (two fill particles), `wall` (a fill particle and a wall or fixed one) and
  `wall_wall` (two wall or fixed particles: listed by the search, but no material between them).
  Mirror walls (`&wall`, the Taylor bar's target) add image pairs (i, image of j), counted the
  way mirror_walls builds them: for each particle near a wall and pressing on it or moving
  toward it, itself and each neighbour whose image is within reach (entries in rows by i, as the
  solver evaluates them). Corner images (two walls) are not counted: no case here has two
  walls. The total Lagrangian plate keeps the pairs of its reference state, so its pairs are
  counted on frame 0. The reported pairs are the mean of the two frames.
- **ns per pair** is the step's time over the interacting pairs (particle + wall + mirror, not
  wall_wall); **us per particle-step** the step's time over all particles (walls included: the
  solver carries them).
- **Memory per particle.** Every run goes through `/usr/bin/time -f %M`, the peak resident set
  of sphsim itself (getrusage of a child forked from Python starts from Python's own RSS). The
  long 1-thread run at the bench size and a short run with every spacing 1.5 times coarser
  give two (particles, peak RSS) points per case; the slope is the bytes per particle and the
  intercept the fixed part (executable, libraries, HDF5). The plate's particles are read from
  files at one spacing, so it has one point only.
- **Profile.** `perf record -e cpu-clock` (no hardware counters on this machine) of the long run
  of each case on 1 thread; the top 5 symbols by their share of the samples. The run includes
  the set-up and the warm steps, which the long run dilutes.

Writes step_cost.json and step_cost.png (ns per pair by case and phase, 1 and 2 threads; us per
particle-step; pairs per particle by kind; bytes per particle).
"""
from __future__ import annotations

import argparse
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

# the installed package (with its compiled search) before the bench modules put the source
# tree, which has no extension, first on the path
from pysph_fortran import _core
from pysph_fortran.case import Case

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import mpi_scaling  # noqa: E402
import silo  # noqa: E402
from _output import pyplot, save, write_results  # noqa: E402

#: name -> (case file, timed steps, warm steps). The step counts make each case's timed window
#: a few seconds at least on 2 threads: the small cases take many more steps than the large.
CASES = {
    "taylor_bar_3d": ("taylor_bar_3d.nml", 100, 10),
    "column_collapse_2d": ("column_collapse_2d.nml", 400, 20),
    "die_fill_simple": ("die_fill_simple.nml", 400, 20),
    "silo_lab_axisymmetric": ("silo_lab_axisymmetric.nml", 3000, 50),
    "silo_axisymmetric": ("silo_axisymmetric.nml", 150, 10),
    "oscillating_plate_2d": ("oscillating_plate_2d.nml", 4000, 50),
}
THREADS = (1, 2)
PHASES = ("search", "density", "stress", "forces", "update", "output")
SILO_SPACING = 0.025          # m, every block: fill and walls
COARSER = 1.5                 # the memory bench's second size: every spacing this much coarser
QUICK_FRACTION = 5            # --quick runs this many times fewer steps
TOP = 5


# ---- cases ----------------------------------------------------------------------------------

def build_case(name: str, steps: int, folder: Path, coarser: float = 1.0) -> Path:
    """The case file of `name` for `steps` steps, written into folder (with the files the cases
    read, such as the plate's particle lists); every spacing times `coarser`."""
    file = CASES[name][0]
    if name == "taylor_bar_3d":
        case = Case.from_file(mpi_scaling.write_case(name, steps, folder))
    elif name.startswith("silo"):
        case = silo.variant(Case.from_file(ROOT / "cases" / file), SILO_SPACING, None, None)
    else:
        case = Case.from_file(ROOT / "cases" / file)
    if coarser != 1.0:
        for group in case.particles:
            group["spacing"] = float(group["spacing"]) * coarser
    suffix = "" if coarser == 1.0 else f"_x{coarser:g}"
    return mpi_scaling.write_steps(case, steps, folder / f"{name}{suffix}_{steps}.nml")


def sphsim() -> str:
    return mpi_scaling.sphsim()


# ---- runs -----------------------------------------------------------------------------------

def run_record(path: Path) -> dict:
    with h5py.File(path) as f:
        attrs = dict(f["run"].attrs)
    plain = {key: (value.item() if hasattr(value, "item") else value) for key, value in attrs.items()}
    return {key: (value.decode() if isinstance(value, bytes) else value) for key, value in plain.items()}


def run(case: Path, threads: int, out: Path, perf: Path | None = None) -> dict:
    """One sphsim run: its run record and the peak RSS of sphsim itself (KiB)."""
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), OMP_WAIT_POLICY="passive")
    rss = out.with_suffix(".rss")
    command = [sphsim(), str(case), "-o", str(out), "-q"]
    if perf is not None:
        command = ["/usr/bin/perf", "record", "-e", "cpu-clock", "-q", "-o", str(perf), "--"] + command
    command = ["/usr/bin/time", "-f", "%M", "-o", str(rss)] + command
    done = subprocess.run(command, capture_output=True, text=True, env=env)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)}: {done.stderr[-800:]}")
    record = run_record(out)
    if record.get("status") != "completed":
        raise RuntimeError(f"{case}: {record.get('status')}")
    record["rss_kib"] = int(rss.read_text().split()[-1])
    return record


def step_of(long: dict, short: dict, steps: int) -> dict:
    """Seconds a step, in total and per phase, from a long and a short run's records."""
    per = {phase: (long[f"wall_{phase}"] - short[f"wall_{phase}"]) / steps for phase in PHASES}
    total = (long["wall_total"] - short["wall_total"]) / steps
    per["other"] = total - sum(per.values())
    per["total"] = total
    return per


# ---- pairs ----------------------------------------------------------------------------------

def last_frame(path: Path, first: bool = False) -> dict:
    with h5py.File(path) as f:
        frames = sorted((k for k in f if k.startswith("Step#")), key=lambda k: int(k[5:]))
        group = f[frames[0 if first else -1]]
        return {name: group[name][:] for name in group if isinstance(group[name], h5py.Dataset)}


def pair_rows(x: np.ndarray, h: np.ndarray):
    """Each pair once (i < j, 0-based) by the compiled cell-list search, and the rows."""
    api = _core.pysph_api
    dim, n = x.shape
    capacity = 64 * n
    while True:
        start, neighbour, n_entries, status = api.api_find_pairs(
            "cell_list", "cubic_spline", 1.5, 0.3, "auto", n, np.asfortranarray(x), h, capacity)
        if status != 5:
            break
        capacity = int(n_entries) + 16
    if status != 0:
        raise RuntimeError(f"api_find_pairs: status {status}")
    counts = np.diff(start[:n + 1])
    rows_i = np.repeat(np.arange(n), counts)
    rows_j = neighbour[:n_entries] - 1
    return rows_i, rows_j


def mirror_entries(frame: dict, case: Case, x, h, rows_i, rows_j) -> int:
    """The image pairs of the case's mirror walls, as mirror_walls builds them (see the
    docstring): rows by particle i, over i itself and its neighbours."""
    dim = x.shape[0]
    kappa = 2.0
    walls = [(np.array(w.get("point", [0.0] * dim), float)[:dim], np.array(w["normal"], float)[:dim], False)
             for w in case.walls]
    if case.run.get("geometry") == "axisymmetric" and case.run.get("axis_mirror"):
        walls.append((np.zeros(dim), np.eye(dim)[0], True))
    axes = "xyz"[:dim]
    v = np.array([frame[f"v{a}"] for a in axes])
    total = 0
    for point, normal, symmetry in walls:
        normal = normal / np.linalg.norm(normal)
        distance = (x - point[:, None]).T @ normal
        near = distance < 0.5 * kappa * (h + h.max())
        if not symmetry:
            stress_nn = -frame["p"].copy()
            if "sxx" in frame:
                names = {(0, 0): "sxx", (1, 1): "syy", (2, 2): "szz", (0, 1): "sxy", (1, 2): "syz", (0, 2): "szx"}
                for (a, b), name in names.items():
                    if a < dim and b < dim and name in frame:
                        stress_nn += (1.0 if a == b else 2.0) * frame[name] * normal[a] * normal[b]
            near &= ((v.T @ normal) < 0.0) | (stress_nn < 0.0)
        # the rows hold each pair both ways, so (i, j) entries by row i are the rows of near i
        i = np.concatenate([np.nonzero(near)[0], rows_i[near[rows_i]]])
        j = np.concatenate([np.nonzero(near)[0], rows_j[near[rows_i]]])
        image = x[:, j] - 2.0 * ((x[:, j] - point[:, None]).T @ normal)[None, :] * normal[:, None]
        reach = kappa * 0.5 * (h[i] + h[j])
        total += int(np.count_nonzero(((x[:, i] - image) ** 2).sum(axis=0) < reach**2))
    return total


def count_pairs(path: Path, case: Case, first: bool = False) -> dict:
    """Pairs of one frame of a run, each once, by kind (see the docstring)."""
    frame = last_frame(path, first)
    dim = 3 if "z" in frame else 2
    x = np.array([frame[a] for a in "xyz"[:dim]], dtype=float)
    h = np.asarray(frame["h"], dtype=float)
    rows_i, rows_j = pair_rows(x, h)
    once = rows_i < rows_j
    fill = np.asarray(frame["type"]) == 1
    a, b = fill[rows_i[once]], fill[rows_j[once]]
    return {"particles": int(x.shape[1]), "fill_particles": int(fill.sum()),
            "particle": int(np.count_nonzero(a & b)), "wall": int(np.count_nonzero(a ^ b)),
            "wall_wall": int(np.count_nonzero(~a & ~b)),
            "mirror": mirror_entries(frame, case, x, h, rows_i, rows_j)}


# ---- profile --------------------------------------------------------------------------------

def top_symbols(perf_data: Path, top: int = TOP) -> list:
    """The `top` symbols of a perf record by their share of the cpu-clock samples."""
    report = subprocess.run(["/usr/bin/perf", "report", "-i", str(perf_data), "--stdio", "--no-children",
                             "--sort", "symbol"], capture_output=True, text=True).stdout
    rows = []
    for line in report.splitlines():
        match = re.match(r"\s*([\d.]+)%\s+\[(.)\]\s+(\S.*?)\s*$", line)
        if match:
            symbol = re.sub(r"\s+-\s+-\s*$", "", match.group(3)).strip()
            rows.append({"symbol": symbol, "share": float(match.group(1)) / 100.0,
                         "space": "kernel" if match.group(2) == "k" else "user"})
        if len(rows) == top:
            break
    return rows


# ---- the bench ------------------------------------------------------------------------------

def measure(names: list, repeats: int, fraction: int, folder: Path, profile: bool) -> dict:
    plan = {}
    for name in names:
        _, steps, warm = CASES[name]
        steps = max(steps // fraction, 10)
        plan[name] = {"steps": steps, "warm": warm, "long": build_case(name, warm + steps, folder),
                      "short": build_case(name, warm, folder)}
    best: dict = {}
    rounds: dict = {}
    for repeat in range(repeats):
        for name in names:
            p = plan[name]
            for threads in THREADS:
                key = (name, threads)
                long = run(p["long"], threads, folder / f"{name}_{threads}_long.h5")
                short = run(p["short"], threads, folder / f"{name}_{threads}_short.h5")
                step = step_of(long, short, p["steps"])
                rounds.setdefault(key, []).append(step["total"])
                if key not in best or step["total"] < best[key]["seconds"]["total"]:
                    best[key] = {"seconds": step, "rss_kib": long["rss_kib"], "threads_recorded": long.get("threads"),
                                 "search_global": long.get("search_global", 0) - short.get("search_global", 0)}
                    if threads == 1:
                        # the frames of this pair of runs give the pair counts
                        for kind in ("long", "short"):
                            shutil.copy2(folder / f"{name}_1_{kind}.h5", folder / f"{name}_pairs_{kind}.h5")
                print(f"round {repeat + 1}: {name:24s} {threads} thread(s) {1e3 * step['total']:9.3f} ms/step",
                      flush=True)
    cases = {}
    for name in names:
        p = plan[name]
        case = Case.from_file(p["long"])
        if case.sph.get("formulation") == "total_lagrangian":
            counts = [count_pairs(folder / f"{name}_pairs_short.h5", case, first=True)]
        else:
            counts = [count_pairs(folder / f"{name}_pairs_{kind}.h5", case) for kind in ("short", "long")]
        pairs = {k: float(np.mean([c[k] for c in counts])) for k in ("particle", "wall", "wall_wall", "mirror")}
        n = counts[-1]["particles"]
        interacting = pairs["particle"] + pairs["wall"] + pairs["mirror"]
        entry = {"case_file": CASES[name][0], "particles": n, "fill_particles": counts[-1]["fill_particles"],
                 "steps": p["steps"], "warm": p["warm"], "pairs": pairs, "pairs_by_frame": counts,
                 "interacting_pairs": interacting, "pairs_per_particle": interacting / n, "threads": {}}
        for threads in THREADS:
            b = best[(name, threads)]
            seconds = b["seconds"]
            entry["threads"][str(threads)] = {
                "ms_per_step": 1e3 * seconds["total"],
                "ms_per_step_by_phase": {k: 1e3 * v for k, v in seconds.items() if k != "total"},
                "ns_per_pair": 1e9 * seconds["total"] / interacting,
                "ns_per_pair_by_phase": {k: 1e9 * v / interacting for k, v in seconds.items() if k != "total"},
                "us_per_particle_step": 1e6 * seconds["total"] / n,
                "global_searches_in_window": b["search_global"],
                "ms_per_step_of_each_repeat": [1e3 * s for s in rounds[(name, threads)]],
                "peak_rss_mib": b["rss_kib"] / 1024.0}
        entry["memory"] = memory(name, n, best[(name, 1)]["rss_kib"], folder)
        if profile:
            data = folder / f"{name}.perf"
            run(p["long"], 1, folder / f"{name}_perf.h5", perf=data)
            entry["profile_1_thread"] = {"event": "cpu-clock", "steps": p["warm"] + p["steps"],
                                         "top": top_symbols(data)}
        one, two = entry["threads"]["1"], entry["threads"]["2"]
        entry["speedup_2_threads"] = one["ms_per_step"] / two["ms_per_step"]
        cases[name] = entry
        print(f"{name:24s} {n:7d} particles {interacting / n:6.1f} pairs/particle "
              f"{one['ms_per_step']:8.3f} / {two['ms_per_step']:8.3f} ms  {two['ns_per_pair']:6.1f} ns/pair (2 thr)  "
              f"{entry['memory'].get('bytes_per_particle', float('nan')):7.0f} B/particle", flush=True)
    return cases


def memory(name: str, particles: int, rss_kib: int, folder: Path) -> dict:
    """Peak RSS at the bench size and with every spacing COARSER times larger: the slope is
    the bytes per particle, the intercept the fixed part."""
    points = [{"particles": particles, "peak_rss_mib": rss_kib / 1024.0}]
    if name != "oscillating_plate_2d":     # read from files at one spacing
        warm = CASES[name][2]
        case = build_case(name, warm, folder, coarser=COARSER)
        out = folder / f"{name}_coarse.h5"
        record = run(case, 1, out)
        with h5py.File(out) as f:
            n = int(f["Step#0"]["x"].shape[0])
        points.append({"particles": n, "peak_rss_mib": record["rss_kib"] / 1024.0, "spacing_factor": COARSER})
    result = {"points": points, "method": "peak RSS of sphsim (/usr/bin/time %M), 1 thread"}
    if len(points) == 2 and points[0]["particles"] != points[1]["particles"]:
        (n1, r1), (n2, r2) = [(q["particles"], q["peak_rss_mib"] * 2**20) for q in points]
        slope = (r1 - r2) / (n1 - n2)
        result["bytes_per_particle"] = slope
        result["fixed_mib"] = (r1 - slope * n1) / 2**20
    result["total_bytes_per_particle"] = rss_kib * 1024.0 / particles
    return result


def plot(results: dict, path: Path) -> None:
    plt = pyplot()
    cases = results["cases"]
    names = list(cases)
    x = np.arange(len(names))
    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    ax = axes[0, 0]
    colours = plt.cm.tab10.colors
    for offset, threads, hatch in ((-0.2, "1", ""), (0.2, "2", "//")):
        bottom = np.zeros(len(names))
        for k, phase in enumerate(PHASES + ("other",)):
            values = np.array([cases[n]["threads"][threads]["ns_per_pair_by_phase"][phase] for n in names])
            ax.bar(x + offset, values, 0.38, bottom=bottom, color=colours[k], hatch=hatch, edgecolor="k",
                   linewidth=0.3, label=phase if threads == "1" else None)
            bottom += values
    ax.set_xticks(x, names, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("ns per interacting pair")
    ax.set_title("time a step over the pairs, by phase (left 1 thread, hatched 2)")
    ax.legend(fontsize=7, ncol=2)
    ax = axes[0, 1]
    for offset, threads in ((-0.2, "1"), (0.2, "2")):
        ax.bar(x + offset, [cases[n]["threads"][threads]["us_per_particle_step"] for n in names], 0.38,
               label=f"{threads} thread(s)")
    ax.set_xticks(x, names, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("us per particle-step")
    ax.set_title("time a step over the particles (walls included)")
    ax.legend(fontsize=8)
    ax = axes[1, 0]
    bottom = np.zeros(len(names))
    for k, kind in enumerate(("particle", "wall", "mirror", "wall_wall")):
        values = np.array([cases[n]["pairs"][kind] / cases[n]["particles"] for n in names])
        ax.bar(x, values, 0.6, bottom=bottom, color=colours[k], label=kind + (" (not counted)" if kind == "wall_wall" else ""))
        bottom += values
    ax.set_xticks(x, names, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("unique pairs per particle")
    ax.set_title("pairs a step by kind")
    ax.legend(fontsize=8)
    ax = axes[1, 1]
    per = [cases[n]["memory"].get("bytes_per_particle", np.nan) for n in names]
    total = [cases[n]["memory"]["total_bytes_per_particle"] for n in names]
    ax.bar(x - 0.2, per, 0.38, label="slope of peak RSS (two sizes)")
    ax.bar(x + 0.2, total, 0.38, label="peak RSS / particles at the bench size")
    for j, n in enumerate(names):
        fixed = cases[n]["memory"].get("fixed_mib")
        if fixed is not None:
            ax.text(j - 0.2, per[j], f"{fixed:.0f} MiB\nfixed", ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x, names, rotation=20, ha="right", fontsize=8)
    ax.set_yscale("log")      # the small cases' totals are mostly the fixed part
    ax.set_ylabel("bytes per particle")
    ax.set_title("resident memory (1 thread)")
    ax.legend(fontsize=8)
    fig.suptitle("Cost of a warm step, side by side (fastest of the repeats)")
    save(fig, path)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", default=",".join(CASES), help="comma-separated, of: " + ", ".join(CASES))
    parser.add_argument("--repeats", type=int, default=3, help="rounds over every case and thread count")
    parser.add_argument("--quick", action="store_true", help=f"1/{QUICK_FRACTION} of the steps, one repeat")
    parser.add_argument("--no-perf", action="store_true", help="skip the perf profiles")
    parser.add_argument("--out", type=Path, help="default bench/results (bench/results/quick with --quick)")
    args = parser.parse_args(argv)
    names = args.cases.split(",")
    unknown = [n for n in names if n not in CASES]
    if unknown:
        parser.error(f"unknown case(s) {', '.join(unknown)}; choose from {', '.join(CASES)}")
    repeats = 1 if args.quick else args.repeats
    fraction = QUICK_FRACTION if args.quick else 1
    out = args.out or (HERE / "results" / "quick" if args.quick else HERE / "results")
    profile = not args.no_perf and Path("/usr/bin/perf").exists()
    started = time.time()
    with tempfile.TemporaryDirectory(prefix="step_cost_") as tmp:
        cases = measure(names, repeats, fraction, Path(tmp), profile)
    results = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                           "loadavg_at_end": list(os.getloadavg())},
               "build": {"sphsim": sphsim(), "version": subprocess.run([sphsim(), "--version"], capture_output=True,
                                                                      text=True).stdout.strip()},
               "started": time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(started)),
               "seconds": time.time() - started, "repeats": repeats, "quick": args.quick,
               "method": __doc__.split("Method, quantity by quantity:")[1].split("Writes")[0].strip(),
               "cases": cases}
    table, image = write_results(out, "step_cost", results, plot)
    print(f"wrote {table} and {image} in {results['seconds']:.0f} s")


if __name__ == "__main__":
    main()
