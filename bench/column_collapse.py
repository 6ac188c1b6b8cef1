"""Validation bench: granular column collapse at aspect ratios a = 0.5, 1 and 2 (cases/
column_collapse_2d.nml; Bui et al. 2008; the run-out and height laws of Nguyen et al. 2017,
docs/validation.md), at one or more particle spacings, plus the sensitivity of the run-out to
the floor friction (not given by the sources).

    python bench/column_collapse.py [--spacing 0.005 0.0025] [--out bench/results]

Runs each variant with one OpenMP thread, two variants at a time (the machine's two cores),
keeps each run's results file under OUT/column_collapse/ so an interrupted bench resumes, and
writes column_collapse.json and column_collapse.png (final profiles beside the laws).
"""
import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))


def variant(aspect, spacing, floor_friction, folder):
    """Run (or reuse) one collapse; return its final profile and cost."""
    import os
    os.environ["OMP_NUM_THREADS"] = "1"
    from pysph_fortran import Results, run
    from test_column_collapse import collapse_case, final_profile

    case, width, height = collapse_case(aspect, spacing, t_end=1.0)
    case.particles[1]["friction"] = floor_friction
    out = folder / f"a{aspect}_dx{spacing}_mu{floor_friction}.h5"
    start = time.perf_counter()
    if out.exists() and Results(out).status == "completed":
        results = Results(out)
    else:
        results = run(case, out=out)
    wall = results.run_info.get("wall_total", time.perf_counter() - start)
    run_out, at_wall, speed = final_profile(results, spacing)
    frame = results.frame(-1)
    real = frame["type"] == 1
    return {"aspect": aspect, "spacing": spacing, "floor_friction": floor_friction, "width": width,
            "height": height, "run_out": float(run_out), "height_at_wall": float(at_wall),
            "final_speed": float(speed), "wall_seconds": float(wall),
            "profile_x": frame["x"][real].tolist(), "profile_y": frame["y"][real].tolist()}


def main():
    from test_column_collapse import nguyen_laws

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--spacing", type=float, nargs="+", default=[0.005, 0.0025])
    parser.add_argument("--out", type=Path, default=HERE / "results")
    args = parser.parse_args()
    folder = args.out / "column_collapse"
    folder.mkdir(parents=True, exist_ok=True)
    jobs = [(a, dx, 0.36) for dx in args.spacing for a in (0.5, 1.0, 2.0)]
    jobs += [(1.0, max(args.spacing), mu) for mu in (0.25, 0.5)]
    with ProcessPoolExecutor(max_workers=2) as pool:
        futures = [pool.submit(variant, a, dx, mu, folder) for a, dx, mu in jobs]
        rows = []
        for k, future in enumerate(futures):
            rows.append(future.result())
            row = rows[-1]
            print(f"[{k + 1}/{len(jobs)}] a={row['aspect']} dx={row['spacing']} mu={row['floor_friction']}: "
                  f"d/d0={row['run_out'] / row['width']:.3f} h/h0={row['height_at_wall'] / row['height']:.3f} "
                  f"({row['wall_seconds']:.0f} s)", flush=True)
    for row in rows:
        h_law, d_law = nguyen_laws(row["aspect"])
        row["height_ratio"] = row["height_at_wall"] / row["height"]
        row["height_ratio_law"] = h_law
        row["run_out_ratio"] = row["run_out"] / row["width"]
        row["run_out_ratio_law"] = d_law
    summary = [{k: v for k, v in row.items() if not k.startswith("profile")} for row in rows]
    (args.out / "column_collapse.json").write_text(json.dumps(summary, indent=1) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(3, 1, figsize=(8, 9))
    for ax, aspect in zip(axes, (0.5, 1.0, 2.0)):
        for row in rows:
            if row["aspect"] != aspect or row["floor_friction"] != 0.36:
                continue
            ax.plot(row["profile_x"], row["profile_y"], ".", ms=1.5, label=f"dx = {row['spacing']} m")
            width, height = row["width"], row["height"]
        h_law, d_law = nguyen_laws(aspect)
        ax.axhline(h_law * height, color="k", ls="--", lw=0.8, label="height law")
        if d_law is not None:
            ax.axvline(d_law * width, color="r", ls="--", lw=0.8, label="run-out law")
        ax.plot([0, width, width], [height, height, 0], "k:", lw=0.8, label="initial column")
        ax.set_title(f"a = H0/L0 = {aspect}")
        ax.set_xlim(0, 0.9)
        ax.set_aspect("equal")
        ax.set_ylabel("y [m]")
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("x [m]")
    fig.suptitle("Granular column collapse, final deposits (Drucker-Prager, phi = 19.8 deg, floor mu = 0.36)")
    fig.tight_layout()
    fig.savefig(args.out / "column_collapse.png", dpi=130)
    print("wrote", args.out / "column_collapse.json", args.out / "column_collapse.png")


if __name__ == "__main__":
    main()
