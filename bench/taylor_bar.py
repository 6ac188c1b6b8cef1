"""Benchmark: cost per time step of the 3D Taylor bar at the node counts of the thesis's Table 2
(2203, 4636, 10503, 28135), with 1 and 2 OpenMP threads, split by phase (search, density,
stress, forces, update), against the thesis's 3.42 s per step at 28135 nodes (2007 laptop,
position code; goal here: 100x less) and an independent Python SPH framework's 7.9 us per
particle-step on one core and 4.3 us on two (docs/performance.md; goal: 3x faster).

    python bench/taylor_bar.py [--steps 60] [--repeats 3] [--out bench/results]
    python bench/taylor_bar.py --accuracy      # full runs at 4636, 10503, 28135 nodes: L/L0, R/R0

Runs `sphsim` (the one next to this Python) on cases written from cases/taylor_bar_3d.nml with
the spacing chosen for each node count; each run does --steps steps from the impact, so the
bar is deforming plastically, and the per-step times are the solver's own phase timers.
Writes taylor_bar.json and taylor_bar.png.
"""
import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from _output import label, pyplot, save

HERE = Path(__file__).resolve().parent
CASE = HERE.parent / "cases" / "taylor_bar_3d.nml"
TABLE2 = {2203: 0.22, 4636: 0.49, 10503: 1.11, 28135: 3.42}   # thesis s/step, position code
PEER_US = {1: 7.87, 2: 4.28}     # us per particle-step, independent Python SPH framework
VOLUME = np.pi * 3.8e-3**2 * 25.4e-3
PHASES = ("search", "density", "stress", "forces", "update", "output")


def sphsim():
    beside = Path(sys.executable).parent / "sphsim"
    return str(beside) if beside.exists() else "sphsim"


def run(nodes, threads, steps, folder):
    import h5py

    spacing = (VOLUME / nodes) ** (1.0 / 3.0)
    text = CASE.read_text()
    text = text.replace("spacing = 0.6333333333333333e-3", f"spacing = {spacing!r}")
    text = text.replace("t_end = 9.0e-5", f"n_steps = {steps}")
    text = text.replace("output_interval = 1.0e-5", "output_interval = 0.0")
    case = folder / f"bar_{nodes}.nml"
    case.write_text(text)
    out = folder / f"bar_{nodes}_{threads}.h5"
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    subprocess.run([sphsim(), str(case), "-o", str(out), "--quiet"], check=True, env=env)
    with h5py.File(out, "r") as f:
        run_info = {k: (v.decode() if isinstance(v, bytes) else v.item() if hasattr(v, "item") else v)
                    for k, v in f["run"].attrs.items()}
        n = f["Step#0"]["x"].shape[0]
    per_step = {phase: run_info[f"wall_{phase}"] / steps for phase in PHASES}
    per_step["total"] = sum(per_step.values())
    return {"nodes_target": nodes, "nodes": n, "spacing": spacing, "threads": threads, "steps": steps,
            "seconds_per_step": per_step, "us_per_particle_step": 1e6 * per_step["total"] / n,
            "status": run_info["status"]}


def accuracy(out_folder, threads=2):
    """Full runs (90 us, the bar has stopped by 50 us) at three resolutions: final length L/L0,
    foot radius R/R0 (outer particle surfaces: centre +- spacing/2) and peak plastic strain,
    against docs/validation.md (L/L0 0.74-0.78, converging)."""
    import h5py

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for nodes in (4636, 10503, 28135):
            spacing = (VOLUME / nodes) ** (1.0 / 3.0)
            text = CASE.read_text().replace("spacing = 0.6333333333333333e-3", f"spacing = {spacing!r}")
            case = Path(tmp) / f"bar_{nodes}.nml"
            case.write_text(text)
            out = Path(tmp) / f"bar_{nodes}.h5"
            subprocess.run([sphsim(), str(case), "-o", str(out), "--quiet"], check=True,
                           env=dict(os.environ, OMP_NUM_THREADS=str(threads)))
            with h5py.File(out, "r") as f:
                frames = sorted((k for k in f if k.startswith("Step#")), key=lambda k: int(k[5:]))
                first, last = f[frames[0]], f[frames[-1]]
                length = lambda g: g["z"][:].max() - g["z"][:].min() + spacing
                radius = lambda g: np.hypot(g["x"][:], g["y"][:]).max() + 0.5 * spacing
                row = {"nodes_target": nodes, "nodes": int(first["x"].shape[0]), "spacing": spacing,
                       "across": 7.6e-3 / spacing,
                       "L_over_L0": float(length(last) / length(first)),
                       "R_over_R0": float(radius(last) / radius(first)),
                       "peak_plastic_strain": float(last["plastic_strain"][:].max()),
                       "steps": int(f["run"].attrs["steps"]), "wall_s": float(f["run"].attrs["wall_total"])}
            rows.append(row)
            print(f"N={row['nodes']:6d} ({row['across']:.1f} across): L/L0 = {row['L_over_L0']:.4f}, "
                  f"R/R0 = {row['R_over_R0']:.3f}, peak plastic strain {row['peak_plastic_strain']:.3f}, "
                  f"{row['steps']} steps in {row['wall_s']:.0f} s", flush=True)
    finest = rows[-1]["L_over_L0"]
    result = {"runs": rows, "reference": "Wilkins & Guinan 1973 and converged SPH (docs/validation.md): L/L0 0.74-0.78 and converging",
              "finest_in_range": 0.74 <= finest <= 0.78,
              "converging": all(a["L_over_L0"] > b["L_over_L0"] for a, b in zip(rows, rows[1:]))}
    (out_folder / "taylor_bar_accuracy.json").write_text(json.dumps(result, indent=1))
    plot_accuracy(result, out_folder / "taylor_bar_accuracy.png")
    print(json.dumps({k: v for k, v in result.items() if k != "runs"}, indent=1))


def plot_accuracy(result, path):
    """L/L0 and R/R0 against particles across the diameter, with the reference band and the
    independent SPH code's values (docs/validation.md)."""
    plt = pyplot()

    across = [r["across"] for r in result["runs"]]
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    left.plot(across, [r["L_over_L0"] for r in result["runs"]], "o-", label="pysph-fortran")
    left.plot([8, 16, 24], [0.785, 0.771, 0.762], "s--", label="independent SPH code")
    left.axhspan(0.74, 0.78, color="0.85", label="target band 0.74-0.78")
    label(left, "particles across the diameter", "final length L/L0", fontsize=8)
    right.plot(across, [r["R_over_R0"] for r in result["runs"]], "o-", label="pysph-fortran")
    right.plot([8, 16, 24], [1.65, 1.88, 1.98], "s--", label="independent SPH code")
    label(right, "particles across the diameter", "final foot radius R/R0", fontsize=8)
    fig.suptitle("Taylor bar, 220 m/s, von Mises steel: convergence with resolution")
    save(fig, path)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=60, help="time steps per run (default 60)")
    parser.add_argument("--repeats", type=int, default=3,
                        help="runs of each size and thread count, alternating; the fastest is kept (default 3)")
    parser.add_argument("--out", type=Path, default=HERE / "results", help="output folder")
    parser.add_argument("--accuracy", action="store_true",
                        help="instead of timing, run the bar to the end at three resolutions (a few minutes)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.accuracy:
        accuracy(args.out)
        return
    # Other work on a shared machine only ever adds time: each configuration runs `repeats`
    # times (rounds over all of them, so a slow spell hits every size alike) and keeps its
    # fastest run, with every run's total recorded.
    best, totals = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):
            for nodes in TABLE2:
                for threads in (1, 2):
                    row = run(nodes, threads, args.steps, Path(tmp))
                    key = (nodes, threads)
                    totals.setdefault(key, []).append(row["seconds_per_step"]["total"])
                    if key not in best or row["seconds_per_step"]["total"] < best[key]["seconds_per_step"]["total"]:
                        best[key] = row
                    print(f"round {repeat + 1}: N={row['nodes']:6d} threads={threads}: "
                          f"{1e3 * row['seconds_per_step']['total']:8.2f} ms/step, "
                          f"{row['us_per_particle_step']:.2f} us/particle-step", flush=True)
    rows = []
    for key in sorted(best):
        best[key]["totals_of_each_run"] = totals[key]
        rows.append(best[key])
    biggest = {r["threads"]: r for r in rows if r["nodes_target"] == 28135}
    verdicts = {
        "thesis_100x_at_28135": {
            "thesis_s_per_step": TABLE2[28135],
            "ours_s_per_step": {t: biggest[t]["seconds_per_step"]["total"] for t in biggest},
            "speedup": {t: TABLE2[28135] / biggest[t]["seconds_per_step"]["total"] for t in biggest},
            "pass": TABLE2[28135] / biggest[2]["seconds_per_step"]["total"] >= 100.0,
        },
        "peer_3x_per_particle_step": {
            "peer_us": PEER_US,
            "ours_us_at_28135": {t: biggest[t]["us_per_particle_step"] for t in biggest},
            "speedup": {t: PEER_US[t] / biggest[t]["us_per_particle_step"] for t in biggest},
            "pass": all(PEER_US[t] / biggest[t]["us_per_particle_step"] >= 3.0 for t in biggest),
        },
    }
    result = {"machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                          "cpu": _cpu_name()}, "runs": rows, "verdicts": verdicts}
    (args.out / "taylor_bar.json").write_text(json.dumps(result, indent=1))
    _plot(rows, args.out / "taylor_bar.png")
    print(json.dumps(verdicts, indent=1))


def _cpu_name():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def _plot(rows, path):
    plt = pyplot()

    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 5))
    for threads, hatch in ((1, ""), (2, "//")):
        sel = [r for r in rows if r["threads"] == threads]
        x = np.arange(len(sel)) + (0.0 if threads == 1 else 0.4)
        bottom = np.zeros(len(sel))
        for phase, color in zip(PHASES, plt.cm.tab10.colors):
            values = np.array([1e3 * r["seconds_per_step"][phase] for r in sel])
            left.bar(x, values, 0.38, bottom=bottom, color=color, hatch=hatch,
                     label=phase if threads == 1 else None, edgecolor="k", linewidth=0.3)
            bottom += values
        right.loglog([r["nodes"] for r in sel], [r["us_per_particle_step"] for r in sel], "o-",
                     label=f"pysph-fortran, {threads} thread{'s' if threads > 1 else ''}")
        right.axhline(PEER_US[threads], ls="--", color="C1" if threads == 1 else "C2",
                      label=f"Python SPH framework, {threads} thread{'s' if threads > 1 else ''}")
    nodes = [r["nodes"] for r in rows if r["threads"] == 1]
    left.set_xticks(np.arange(len(nodes)) + 0.2, [str(n) for n in nodes])
    label(left, "particles (left bar 1 thread, hatched 2 threads)", "ms per time step",
          "Taylor bar: time per step by phase")
    label(right, "particles", "us per particle-step", "cost per particle-step", fontsize=8)
    save(fig, path)


if __name__ == "__main__":
    main()
