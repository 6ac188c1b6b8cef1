"""Validation bench: metal powder die filling from a moving shoe (thesis Paper B;
Wu & Cocks's experiments; docs/validation.md).

    python bench/die_fill.py [--spacing 0.5e-3] [--workers 2] [--parts simple,stepped] [--out bench/results]

Part `simple`: the simple die (5 mm x 38 mm) at shoe speeds 150-350 mm/s for the three readings
of the thesis's Drucker-Prager constants (k times the pressure, k times I1, q = d + k p;
cases/make_die_fill.py READINGS), and a sensitivity run of the friction coefficient between them
at 200-300 mm/s; fill ratio against Wu & Cocks's delta = min(1, (167.6 / v)^1.2):
die_fill_ratio.png (the thesis's Figure 4). Part `stepped`: the stepped die at 200 mm/s, wide-to-narrow (WN) and
narrow-to-wide (NW): the sections' densities over the mean beside the thesis's simulated and
Wu & Cocks's measured ones (thesis Table 1), a density map (its Figure 8) and flow snapshots
(its Figure 6): die_fill_stepped_density.png, die_fill_stepped_flow.png. All numbers go to
die_fill.json. Runs are kept in OUT/die_fill/ and reused when complete, so a second call only
redraws. Each run is one sphsim process on one thread; `--workers` run side by side.
"""
import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "cases"))
import make_die_fill  # noqa: E402

SPEEDS = (0.15, 0.2, 0.25, 0.3, 0.35)
READINGS = ("p", "I1", "q")
#: not readings: the friction coefficient alpha of f = sqrt(J2) + alpha I1 - d between the
#: readings q (0.129) and p (0.223), at the three speeds of the fill-ratio check, to show how the
#: fill ratio's slope over speed depends on the strength
SENSITIVITY_ALPHAS, SENSITIVITY_SPEEDS = (0.17,), (0.2, 0.25, 0.3)
LABELS = {"p": "k p (alpha = k/3)", "I1": "k I1 (alpha = k)", "q": "q = d + k p (alpha = k/(3 sqrt 3))"}
CRITICAL_SPEED = 0.1676     # m/s, Wu & Cocks's best fit (thesis Eq. 5)
#: thesis Table 1: density over the mean, (simulated, measured) for each direction
TABLE1 = {
    "WN": {"bottom_wide": (0.9848, 1.0148), "bottom_narrow": (0.9841, 0.9816), "top": (1.0050, 0.9985)},
    "NW": {"bottom_wide": (0.9776, 1.0126), "bottom_narrow": (0.9621, 0.9656), "top": (1.0090, 1.0010)},
}


def reference_fill(speed):
    """Wu & Cocks: delta = 1 up to the critical speed, (v_c / v)^1.2 above."""
    return min(1.0, (CRITICAL_SPEED / speed) ** 1.2)


def sphsim():
    from pysph_fortran.study import sphsim_path

    return sphsim_path()


def run_case(text, out, log):
    """Run one case unless a completed result of the same case text is there; the run's wall
    time (s)."""
    from pysph_fortran import Results

    case = out.with_suffix(".nml")
    if out.exists() and case.exists() and case.read_text() == text:
        try:
            with Results(out) as done:
                if done.status == "completed":
                    return float(done.run_info.get("wall_total", 0.0))
        except (OSError, KeyError):
            pass
    case.write_text(text)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    start = time.perf_counter()
    with open(log, "w") as stream:
        subprocess.run([sphsim(), str(case), "-o", str(out)], env=env, stdout=stream, stderr=subprocess.STDOUT,
                       check=True)
    return time.perf_counter() - start


def simple_part(folder, spacing, workers, speeds, readings, alphas=(), alpha_speeds=()):
    """Fill ratios of the readings at `speeds` and of the sensitivity alphas at `alpha_speeds`
    (rows labelled 'alpha=...')."""
    variants = [(reading, {"reading": reading}, speeds) for reading in readings]
    variants += [(f"alpha={alpha:g}", {"alpha": alpha}, alpha_speeds) for alpha in alphas]
    jobs = []
    for label, options, at in variants:
        for speed in at:
            tag = f"simple_{label.replace('=', '')}_{speed * 1e3:.0f}_{spacing * 1e6:.0f}um"
            text = make_die_fill.case_text(speed=speed, spacing=spacing, name=tag, **options)
            jobs.append((label, speed, text, folder / f"{tag}.h5", folder / f"{tag}.log"))
    with ThreadPoolExecutor(max_workers=workers) as pool:
        seconds = list(pool.map(lambda job: run_case(*job[2:]), jobs))
    rows = []
    for (reading, speed, _, out, _), wall in zip(jobs, seconds):
        measured = make_die_fill.fill_ratio(out)
        reference = reference_fill(speed)
        rows.append({"reading": reading, "speed": speed, "reference": reference,
                     "relative_error": measured["delta"] / reference - 1.0, "wall_s": wall, **measured})
    return rows


def stepped_part(folder, spacing, workers, directions=("WN", "NW")):
    jobs = []
    for direction in directions:
        tag = f"stepped_{direction}_{spacing * 1e6:.0f}um"
        text = make_die_fill.case_text(speed=0.2, spacing=spacing, die="stepped", direction=direction, name=tag)
        jobs.append((direction, text, folder / f"{tag}.h5", folder / f"{tag}.log"))
    with ThreadPoolExecutor(max_workers=workers) as pool:
        seconds = list(pool.map(lambda job: run_case(*job[1:]), jobs))
    rows = {}
    for (direction, _, out, _), wall in zip(jobs, seconds):
        measured = make_die_fill.section_densities(out, direction)
        rows[direction] = {"wall_s": wall, "results": str(out), **measured,
                           "thesis_simulated": {k: v[0] for k, v in TABLE1[direction].items()},
                           "experiment": {k: v[1] for k, v in TABLE1[direction].items()},
                           "relative_to_experiment": {k: measured[k] / v[1] - 1.0
                                                      for k, v in TABLE1[direction].items()}}
    return rows


def plot_fill(rows, image):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    v = np.linspace(0.1, 0.4, 200)
    ax.plot(v * 1e3, [reference_fill(s) for s in v], "k-", label="Wu & Cocks: (167.6 / v)$^{1.2}$")
    labels = list(dict.fromkeys(r["reading"] for r in rows))
    for reading, marker in zip(labels, "os^vD"):
        mine = [r for r in rows if r["reading"] == reading]
        label = LABELS.get(reading, reading + ", d (sensitivity, not a reading)")
        ax.plot([r["speed"] * 1e3 for r in mine], [r["delta"] for r in mine], marker + "--", label=f"SPH, {label}")
    ax.fill_between(v * 1e3, [0.9 * reference_fill(s) for s in v], [1.1 * reference_fill(s) for s in v],
                    color="0.85", zorder=0, label="reference +/- 10 % (the acceptance band)")
    ax.set_xlabel("shoe speed (mm/s)")
    ax.set_ylabel("fill ratio")
    ax.set_ylim(0.0, 1.1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title("Simple die 5 x 38 mm (thesis Paper B, Figure 4)")
    fig.tight_layout()
    fig.savefig(image, dpi=120)
    plt.close(fig)


def _draw_frame(ax, frame, vmin, vmax, title):
    real = frame["type"] == 1
    ax.scatter(frame["x"][~real] * 1e3, frame["y"][~real] * 1e3, s=1, c="0.7", marker="s", linewidths=0)
    shown = ax.scatter(frame["x"][real] * 1e3, frame["y"][real] * 1e3, s=2, c=frame["rho"][real],
                       vmin=vmin, vmax=vmax, cmap="viridis", linewidths=0)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    return shown


def plot_stepped(rows, density_image, flow_image):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pysph_fortran import Results

    fig, axes = plt.subplots(1, len(rows), figsize=(5.5 * len(rows), 5.0), squeeze=False)
    for ax, (direction, row) in zip(axes[0], rows.items()):
        with Results(row["results"]) as results:
            last = results.frame(-1)
        mean = row["mean"]
        shown = _draw_frame(ax, last, 0.9 * mean, 1.1 * mean,
                            f"{direction}: wide {row['bottom_wide']:.3f}, narrow {row['bottom_narrow']:.3f}, "
                            f"top {row['top']:.3f}")
        ax.set_xlim(-3, make_die_fill.STEPPED_WIDTH * 1e3 + 3)
        ax.set_ylim(-make_die_fill.STEPPED_DEPTH * 1e3 - 3, 2)
        ax.set_xlabel("x (mm); the shoe moved to +x")
        fig.colorbar(shown, ax=ax, label="density (kg/m$^3$; colour range mean $\\pm$ 10 %)", shrink=0.8)
    fig.suptitle("Stepped die after filling at 200 mm/s (thesis Paper B, Figure 8): section density / mean")
    fig.tight_layout()
    fig.savefig(density_image, dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(len(rows), 6, figsize=(18, 2.9 * len(rows)), squeeze=False, layout="constrained")
    for line, (direction, row) in zip(axes, rows.items()):
        with Results(row["results"]) as results:
            frames = np.linspace(0, len(results) - 1, 6).round().astype(int)
            for ax, k in zip(line, frames):
                shown = _draw_frame(ax, results.frame(int(k)), 2800.0, 3300.0,
                                    f"{direction}, t = {results.time(int(k)) * 1e3:.0f} ms")
                ax.set_xlim(-12, 40)
                ax.set_ylim(-26, 14)
    fig.colorbar(shown, ax=axes, label="density (kg/m$^3$)", shrink=0.8)
    fig.suptitle("Stepped die, flow at 200 mm/s (thesis Paper B, Figure 6)")
    fig.savefig(flow_image, dpi=100)
    plt.close(fig)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--spacing", type=float, default=0.5e-3, help="particle spacing, m (default 0.5e-3)")
    parser.add_argument("--workers", type=int, default=2, help="runs side by side (default 2)")
    parser.add_argument("--parts", default="simple,stepped", help="comma list of simple, stepped")
    parser.add_argument("--out", type=Path, default=HERE / "results", help="output folder")
    args = parser.parse_args()
    parts = set(args.parts.split(","))
    folder = args.out / "die_fill"
    folder.mkdir(parents=True, exist_ok=True)
    json_path = args.out / "die_fill.json"
    data = json.loads(json_path.read_text()) if json_path.exists() else {}
    data.update({"spacing": args.spacing, "critical_speed": CRITICAL_SPEED})
    if "simple" in parts:
        data["simple"] = simple_part(folder, args.spacing, args.workers, SPEEDS, READINGS, SENSITIVITY_ALPHAS,
                                     SENSITIVITY_SPEEDS)
        plot_fill(data["simple"], args.out / "die_fill_ratio.png")
        for r in data["simple"]:
            print(f"simple {r['reading']:>10} {r['speed'] * 1e3:4.0f} mm/s: fill {r['delta']:.3f} "
                  f"(reference {r['reference']:.3f}, {100 * r['relative_error']:+.1f} %), {r['wall_s']:.0f} s")
    if "stepped" in parts:
        data["stepped"] = stepped_part(folder, args.spacing, args.workers)
        plot_stepped(data["stepped"], args.out / "die_fill_stepped_density.png", args.out / "die_fill_stepped_flow.png")
        for direction, r in data["stepped"].items():
            print(f"stepped {direction}: " + ", ".join(
                f"{k} {r[k]:.4f} (exp {TABLE1[direction][k][1]:.4f}, thesis {TABLE1[direction][k][0]:.4f})"
                for k in TABLE1[direction]) + f"; {r['wall_s']:.0f} s")
    json_path.write_text(json.dumps(data, indent=1) + "\n")
    print("wrote", json_path)


if __name__ == "__main__":
    main()
