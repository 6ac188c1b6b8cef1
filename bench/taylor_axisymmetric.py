"""What the cheaper model costs in accuracy: the Taylor bar in 3D (cases/taylor_bar_3d.nml) and
in axisymmetric form (cases/taylor_bar_axisymmetric.nml), side by side in one run, at the same
particle spacings (12, 16, 22 and 32 particles across the diameter), plus finer axisymmetric runs
that 3D cannot afford here. Records final length L/L0, foot radius R/R0 (rim_radius: the
outer particle surfaces, over the same measure of the undeformed bar) and wall time; writes taylor_axisymmetric.json and taylor_axisymmetric.png.

    python bench/taylor_axisymmetric.py [--threads 2] [--out bench/results]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CASES = HERE.parent / "cases"
DIAMETER, LENGTH = 7.6e-3, 25.4e-3
SECTORS = 16      # azimuthal sectors of the 3D rim: two or more rim particles each at 12 across


def sphsim():
    beside = Path(sys.executable).parent / "sphsim"
    return str(beside) if beside.exists() else "sphsim"


def rim_radius(frame, form, spacing, sectors=SECTORS):
    """The foot's radius: the outer surface (+ half a spacing) of the outermost particle, and in
    3D the mean of that over equal azimuthal sectors. A single maximum over all azimuths picks
    the lattice's most outlying particle: the undeformed 3D bar measures 1.03-1.05 R0 that way
    (12-32 across) against 1.000 for the rings, and a ragged rim's one outlier moves it further."""
    x, y = frame["x"][()], frame["y"][()]
    if form != "3d":
        return float(x.max() + 0.5 * spacing)
    radius = np.hypot(x, y)
    sector = np.floor((np.arctan2(y, x) + np.pi) / (2.0 * np.pi) * sectors).astype(int) % sectors
    outer = np.full(sectors, -np.inf)
    np.maximum.at(outer, sector, radius)
    return float(outer.mean() + 0.5 * spacing)


def run(form, across, threads, folder):
    import h5py

    spacing = DIAMETER / across
    source = CASES / ("taylor_bar_3d.nml" if form == "3d" else "taylor_bar_axisymmetric.nml")
    text = source.read_text()
    old = "spacing = 0.6333333333333333e-3" if form == "3d" else "spacing = 0.3166666666666667e-3"
    assert old in text
    case = folder / f"{form}_{across}.nml"
    case.write_text(text.replace(old, f"spacing = {spacing!r}"))
    out = folder / f"{form}_{across}.h5"
    subprocess.run([sphsim(), str(case), "-o", str(out), "--quiet"], check=True,
                   env=dict(os.environ, OMP_NUM_THREADS=str(threads)))
    with h5py.File(out, "r") as f:
        frames = sorted((k for k in f if k.startswith("Step#")), key=lambda k: int(k[5:]))
        first, last = f[frames[0]], f[frames[-1]]
        length = last["z" if form == "3d" else "y"][()].max() + 0.5 * spacing
        outer = rim_radius(last, form, spacing)
        # the same measure of the undeformed bar: the 3D lattice's rim does not lie on R0
        start = rim_radius(first, form, spacing)
        x, y = last["x"][()], last["y"][()]
        outermost = (np.hypot(x, y).max() if form == "3d" else x.max()) + 0.5 * spacing
        wall = float(np.ravel(f["run"].attrs["wall_total"])[0])
        steps = int(np.ravel(f["run"].attrs["steps"])[0])
        n = len(x)
    return {"form": form, "across": across, "spacing": spacing, "particles": n, "steps": steps,
            "L_over_L0": float(length / LENGTH), "R_over_R0": float(outer / start),
            "outermost_R_over_R0": float(outermost / (0.5 * DIAMETER)),
            "wall_seconds": wall}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path, default=HERE / "results")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for form, across in [("3d", 12), ("axisymmetric", 12), ("3d", 16), ("axisymmetric", 16), ("3d", 22),
                             ("axisymmetric", 22), ("axisymmetric", 32), ("3d", 32), ("axisymmetric", 48)]:
            row = run(form, across, args.threads, Path(tmp))
            rows.append(row)
            print(f"{form:13s} {across:3d} across: N = {row['particles']:6d}, L/L0 = {row['L_over_L0']:.4f}, "
                  f"R/R0 = {row['R_over_R0']:.3f}, {row['wall_seconds']:.1f} s", flush=True)
    pairs = []
    for across in (12, 16, 22, 32):
        three = next(r for r in rows if r["form"] == "3d" and r["across"] == across)
        axi = next(r for r in rows if r["form"] == "axisymmetric" and r["across"] == across)
        pairs.append({"across": across, "L_ratio": axi["L_over_L0"] / three["L_over_L0"],
                      "R_ratio": axi["R_over_R0"] / three["R_over_R0"],
                      "cost_ratio": three["wall_seconds"] / axi["wall_seconds"]})
    result = {"runs": rows, "axisymmetric_over_3d": pairs, "threads": args.threads,
              "target": "L/L0 and R/R0 within 2% of 3D at >= 10x less cost"}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "taylor_axisymmetric.json").write_text(json.dumps(result, indent=1) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (left, middle, right) = plt.subplots(1, 3, figsize=(14, 4))
    for form, marker in (("3d", "o-"), ("axisymmetric", "s-")):
        sel = [r for r in rows if r["form"] == form]
        left.plot([r["across"] for r in sel], [r["L_over_L0"] for r in sel], marker, label=form)
        middle.plot([r["across"] for r in sel], [r["R_over_R0"] for r in sel], marker, label=form)
        right.loglog([r["wall_seconds"] for r in sel], [r["L_over_L0"] for r in sel], marker, label=form)
        for r in sel:
            right.annotate(str(r["across"]), (r["wall_seconds"], r["L_over_L0"]), fontsize=7)
    left.axhspan(0.74, 0.78, color="0.9", label="reference band")
    left.set_xlabel("particles across the diameter")
    left.set_ylabel("L / L0")
    left.legend()
    middle.set_xlabel("particles across the diameter")
    middle.set_ylabel("R / R0 (the foot's rim)")
    middle.legend()
    right.set_xlabel(f"wall time [s], {args.threads} threads")
    right.set_ylabel("L / L0")
    right.set_title("accuracy against cost (labels: particles across)")
    fig.tight_layout()
    fig.savefig(args.out / "taylor_axisymmetric.png", dpi=130)
    print("wrote", args.out / "taylor_axisymmetric.json")


if __name__ == "__main__":
    main()
