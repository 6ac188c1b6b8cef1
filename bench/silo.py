"""Validation bench: silo discharge of iron ore pellets, axisymmetric (thesis Paper A;
Beverloo et al. 1961, Janssen 1895; docs/validation.md).

    python bench/silo.py [--case cases/silo_axisymmetric.nml] [--threads 2] [--out bench/results]
    python bench/silo.py --spacing 0.025 --yield-a1 0 --t-end 6 --out bench/results/silo_variants/a1_0

Variants of the case for studies (each writes its case file beside its results): --spacing puts
every block (fill and walls) at one spacing, --yield-a1 replaces the Krieg a1 term (0: no
strength at zero pressure), --t-end shortens or lengthens the run.

Runs the case through sphsim (or reuses a completed results file under OUT/silo/, which git
ignores), then measures the silo's validation checks and writes OUT/silo.json and three figures:
- silo_discharge.png: discharged mass and volume against time beside Beverloo's rate;
- silo_wall_pressure.png: the wall pressure just before the gate opens beside Janssen's, with
  the lateral pressure ratio K measured from the stresses (the least-squares ratio of the wall
  pressure to the section's mean vertical stress);
- silo_flow.png: tracer layers (seven equal-height bands of the settled fill, the experiment's
  radio tags) and the velocity field at 0, 1 and 5 m3 discharged (the thesis's Figures 3-5).
Checks: funnel flow (the bottom wall's material below 5 % of the outlet speed), the top
surface drawn down at the axis before the wall, the steady rate within 20 % of Beverloo, the
wall pressure within 10 % of Janssen. Each is reported PASS or FAIL with its numbers. The
fill may be in blocks of different spacing (the case's fine core above the outlet): the rate
needs the outlet resolved (about 10 rings across its radius), the wall pressure does not.
"""
import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

VOLUMES = (0.0, 1.0, 5.0)   # m3 discharged: the thesis's Figure 5 states, of its 88.7 m3 fill
THESIS_FILL = np.pi * 2.1**2 * 6.4   # m3; a smaller silo is shown at the same fractions of its fill
THESIS = {"rings": 112112, "virtual_nodes": 4800, "dt_seconds": 60e-6}


def run_case(case_path, out, threads):
    from pysph_fortran import Results
    from pysph_fortran.study import sphsim_path

    if out.exists():
        with Results(out) as old:
            # a completed run is reused; so is a failed one (it would fail the same way again):
            # the bench then reports the failure and measures what it has
            if old.status == "completed" or old.status.startswith("failed"):
                return None
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    start = time.perf_counter()
    subprocess.run([str(sphsim_path()), str(case_path), "-o", str(out)], check=False, env=env)
    return time.perf_counter() - start


def geometry(case):
    """Silo radius, fill height, outlet radius, gate opening time, wall friction and the fill's
    spacings from the case. The fill may be several blocks (a fine core above the outlet in a
    coarser rest): the radius and height are their extent; `spacing` is the coarsest (the rows
    at the silo wall, where the wall pressure is measured), `outlet_spacing` the one at the axis."""
    from test_silo import silo_parts

    fills, radius, wall = silo_parts(case)
    gate = next(p for p in case.particles if p.get("open_time"))
    at_axis = min(fills, key=lambda p: float(p["x_min"][0]))
    return {"radius": radius, "fill_height": max(float(p["x_max"][1]) for p in fills),
            "outlet_radius": float(gate["x_max"][0]), "open_time": float(gate["open_time"]),
            "friction": float(wall.get("friction", 0.0)),
            "spacing": max(float(p["spacing"]) for p in fills), "outlet_spacing": float(at_axis["spacing"])}


def frame_at_volume(times, volume, wanted, after):
    """First frame after the gate opened with at least `wanted` m3 discharged (None if never)."""
    for k, (t, v) in enumerate(zip(times, volume)):
        if t >= after and v >= wanted:
            return k
    return None


def measure(results, case):
    from test_silo import BULK_DENSITY, beverloo_rate, discharged_mass, flow_measures, janssen_comparison

    g = geometry(case)
    dx, radius = g["spacing"], g["radius"]
    times = np.array([results.time(k) for k in range(len(results))])
    mass = discharged_mass(results)
    volume = mass / BULK_DENSITY
    report = {"geometry": g, "frames": len(results), "t_end": float(times[-1]), "status": results.status}

    # steady discharge: the slope of the discharged mass from 0.5 m3 on (past the start-up)
    beverloo = beverloo_rate(2.0 * g["outlet_radius"])
    steady = (times > g["open_time"]) & (volume >= 0.5)
    rate = float(np.polyfit(times[steady], mass[steady], 1)[0]) if steady.sum() >= 3 else float("nan")
    # the rate while it flows: frame intervals in that window that pass at least 5 % of Beverloo's
    # rate (arches stop the flow for seconds at a time)
    steps_t, steps_m = np.diff(times[steady]), np.diff(mass[steady])
    flowing = steps_m > 0.05 * beverloo * steps_t
    flowing_rate = float(steps_m[flowing].sum() / steps_t[flowing].sum()) if flowing.any() else float("nan")
    report["discharge"] = {"beverloo_kg_per_s": float(beverloo), "measured_kg_per_s": rate,
                           "ratio": rate / beverloo, "window_frames": int(steady.sum()),
                           "flowing_kg_per_s": flowing_rate, "flowing_ratio": flowing_rate / beverloo,
                           "flowing_fraction_of_window": float(steps_t[flowing].sum() / max(steps_t.sum(), 1e-300)),
                           "discharged_m3_at_end": float(volume[-1]),
                           "check": "PASS" if abs(rate / beverloo - 1.0) <= 0.2 else "FAIL",
                           "tolerance": "within 20 % of Beverloo (C 0.58, k 1.5, d 12 mm)"}

    # the wall pressure at rest, just before the gate opens
    settled = int(np.nonzero(times < g["open_time"])[0][-1])
    janssen = janssen_comparison(results.frame(settled), radius, dx, g["fill_height"], g["friction"])
    ratio, worst, mobilised = janssen["lateral_ratio_K"], janssen["worst"], janssen["mobilised_friction"]
    report["wall_pressure"] = {"frame_time": float(times[settled]), "lateral_ratio_K": ratio,
                               "friction": g["friction"], "worst_relative_error_below_20pct_depth": worst,
                               "mobilised_friction_median": mobilised,
                               **{key: janssen[key].tolist() for key in
                                  ("depth", "wall_pressure", "vertical_stress", "janssen")},
                               "check": "PASS" if worst <= 0.1 else "FAIL",
                               "tolerance": "within 10 % of Janssen for the wall friction and the measured K"}

    # the flow pattern at 0, 1 and 5 m3 discharged
    states = []
    fill = np.pi * radius**2 * g["fill_height"]
    for wanted in (v * fill / THESIS_FILL for v in VOLUMES):
        k = settled if wanted == 0.0 else frame_at_volume(times, volume, wanted, g["open_time"])
        if k is None:
            states.append({"volume_m3": wanted, "reached": False})
            continue
        flow = flow_measures(results.frame(k), radius, g["outlet_radius"], dx, g["outlet_spacing"])
        states.append({"volume_m3": wanted, "reached": True, "frame": k, "time": float(times[k]), **flow})
    report["flow_states"] = states
    moving = [s for s in states if s.get("reached") and s["volume_m3"] > 0]
    funnel = bool(moving) and all(s["bottom_wall_speed"] < 0.05 * s["outlet_speed"] for s in moving)
    drawn = bool(moving) and all(s["top_at_axis"] < s["top_at_wall"] - dx for s in moving)
    report["funnel_flow"] = {"check": "PASS" if funnel else "FAIL",
                             "criterion": "mean speed at the bottom wall below 5 % of the outlet's, at 1 and 5 m3"}
    report["top_surface"] = {"check": "PASS" if drawn else "FAIL",
                             "criterion": "top surface at the axis lower than at the wall by more than a spacing"}
    return report, times, mass, volume


def plot(results, report, times, mass, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pysph_fortran.plot import TracerLayers, tracer_figure

    g = report["geometry"]
    # discharge
    fig, ax = plt.subplots(figsize=(7, 4.5))
    rings = (f"{g['outlet_spacing']} m rings at the outlet, {g['spacing']} m at the wall"
             if g["outlet_spacing"] != g["spacing"] else f"{g['spacing']} m rings")
    ax.plot(times, mass / 1e3, label=f"SPH, {rings}: mass past the outlet")
    opened = times >= g["open_time"]
    beverloo = report["discharge"]["beverloo_kg_per_s"]
    ax.plot(times[opened], beverloo * (times[opened] - g["open_time"]) / 1e3, "k--",
            label=f"Beverloo {beverloo:.0f} kg/s")
    ax.set(xlabel="time [s]", ylabel="discharged mass [t]",
           title=f"{results.name}: discharge (measured {report['discharge']['measured_kg_per_s']:.0f} kg/s)")
    right = ax.secondary_yaxis("right", functions=(lambda t: t * 1e3 / 2260.0, lambda v: v * 2260.0 / 1e3))
    right.set_ylabel("discharged volume [m3]")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "silo_discharge.png", dpi=110)
    plt.close(fig)
    # wall pressure
    w = report["wall_pressure"]
    fig, ax = plt.subplots(figsize=(5.5, 6))
    ax.plot(np.array(w["wall_pressure"]) / 1e3, w["depth"], "o", ms=3, label="SPH: -sigma_rr at the wall")
    ax.plot(np.array(w["janssen"]) / 1e3, w["depth"], "k-",
            label=f"Janssen, mu {w['friction']}, K {w['lateral_ratio_K']:.3f} (measured)")
    ax.plot(np.array(w["vertical_stress"]) / 1e3, w["depth"], "s", ms=3, color="0.6",
            label="SPH: mean -sigma_zz of the section")
    ax.invert_yaxis()
    ax.set(xlabel="stress [kPa]", ylabel="depth below the fill's top [m]",
           title=f"before opening (t = {w['frame_time']:.2f} s)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "silo_wall_pressure.png", dpi=110)
    plt.close(fig)
    # tracers and velocity at 0, 1, 5 m3
    reached = [s for s in report["flow_states"] if s.get("reached")]
    frames = [s["frame"] for s in reached]
    tracers = TracerLayers.from_results(results, 7, frame=frames[0])
    fig = plt.figure(figsize=(4.2 * len(frames), 6.5))
    tracer_figure(results, frames=frames, tracers=tracers, fig=fig)
    for ax, s in zip(fig.axes, reached):
        ax.set_title(f"{s['volume_m3']:.3g} m3 discharged, t = {s['time']:.1f} s", fontsize=9)
    fig.savefig(out / "silo_tracers.png", dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, len(frames), figsize=(4.2 * len(frames), 6.5), sharey=True, squeeze=False)
    for ax, s in zip(axes[0], reached):
        frame = results.frame(s["frame"])
        real = frame["type"] == 1
        speed = np.hypot(frame["vx"][real], frame["vy"][real])
        shown = ax.scatter(frame["x"][real], frame["y"][real], c=speed, s=2, cmap="viridis",
                           vmin=0.0, vmax=max(0.05, np.percentile(speed, 99)))
        every = max(1, real.sum() // 600)
        ax.quiver(frame["x"][real][::every], frame["y"][real][::every], frame["vx"][real][::every],
                  frame["vy"][real][::every], color="w", width=0.003)
        ax.set(aspect="equal", xlabel="r [m]", title=f"{s['volume_m3']:.3g} m3, t = {s['time']:.1f} s")
        fig.colorbar(shown, ax=ax, label="speed [m/s]", shrink=0.7)
    axes[0, 0].set_ylabel("z [m]")
    fig.suptitle(f"{results.name}: velocity field")
    fig.tight_layout()
    fig.savefig(out / "silo_velocity.png", dpi=110)
    plt.close(fig)


def variant(case, spacing, yield_a1, t_end):
    """A copy of the case with every block at one spacing, another a1, or another end time."""
    case = case.copy()
    if spacing is not None:
        for group in case.particles:
            group["spacing"] = spacing
    if yield_a1 is not None:
        for material in case.materials:
            if material.get("model") == "krieg":
                material["yield_a1"] = yield_a1
    if t_end is not None:
        case.run["t_end"] = t_end
    case.check()
    return case


def main():
    from pysph_fortran import Case, Results

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--case", type=Path, default=HERE.parent / "cases" / "silo_axisymmetric.nml")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path, default=HERE / "results")
    parser.add_argument("--spacing", type=float, help="one spacing for every block, fill and walls (m)")
    parser.add_argument("--yield-a1", type=float, help="the Krieg yield surface's a1 (Pa)")
    parser.add_argument("--t-end", type=float, help="end time (s)")
    args = parser.parse_args()
    folder = args.out / "silo"
    folder.mkdir(parents=True, exist_ok=True)
    case = Case.from_file(args.case)
    if args.spacing is not None or args.yield_a1 is not None or args.t_end is not None:
        case = variant(case, args.spacing, args.yield_a1, args.t_end)
        args.case = case.write(folder / f"{args.case.stem}_variant.nml")
    h5 = folder / f"{args.case.stem}.h5"
    seconds = run_case(args.case, h5, args.threads)
    with Results(h5) as results:
        report, times, mass, _ = measure(results, case)
        info = results.run_info
        report["cost"] = {"rings": int(np.sum(results.frame(0)["type"] == 1)),
                          "virtual_nodes": int(np.sum(results.frame(0)["type"] == 2)),
                          "steps": int(info.get("steps", 0)), "wall_seconds": info.get("wall_total", seconds),
                          "threads": args.threads, "thesis": THESIS}
        report["case"] = str(args.case.relative_to(HERE.parent)) if args.case.is_relative_to(HERE.parent) else str(args.case)
        plot(results, report, times, mass, args.out)
    (args.out / "silo.json").write_text(json.dumps(report, indent=2) + "\n")
    summary = {key: report[key]["check"] for key in ("discharge", "wall_pressure", "funnel_flow", "top_surface")}
    summary["run"] = report["status"]
    print(json.dumps({"checks": summary, "discharge": {k: report["discharge"][k] for k in
                                                       ("measured_kg_per_s", "flowing_kg_per_s", "flowing_fraction_of_window",
                                                        "beverloo_kg_per_s")},
                      "K": report["wall_pressure"]["lateral_ratio_K"],
                      "mobilised_friction": report["wall_pressure"]["mobilised_friction_median"],
                      "wall_pressure_worst": report["wall_pressure"]["worst_relative_error_below_20pct_depth"],
                      "states": report["flow_states"], "cost": report["cost"]}, indent=2))


if __name__ == "__main__":
    main()
