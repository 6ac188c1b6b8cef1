"""Validation bench: the Krieg model on SPH blocks against the single material point.

    python bench/krieg_block.py [--out bench/results]

Runs cases/krieg_column_1d.nml (uniaxial strain: loading along the pressure-volumetric strain
curve, elastic unloading) and cases/krieg_block_2d.nml (uniaxial strain, then pure shear at
nearly constant volume until the deviator sits on the yield surface), follows the particles in
the middle of each (pysph_fortran.element.region_path), drives the solver's Krieg point update
along the strain path measured there, and writes krieg_block.json (the largest differences,
relative to the peak pressure) and krieg_block.png (block and point side by side).
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CASES = HERE.parent / "cases"
DT_POINT = 1.0e-6   # s, the point's step: 20-50 times below the SPH step, so its own error is negligible

#: the middle of each block, away from the walls (coordinates of the first frame)
REGIONS = {
    "krieg_column_1d": lambda x: (x > 0.02) & (x < 0.08),
    "krieg_block_2d": lambda x, y: (x > 0.01) & (x < 0.03) & (y > 0.01) & (y < 0.03),
}


def compare(name, folder):
    """Run (or reuse) one case; the block's path and the point driven along it."""
    from pysph_fortran import Results, run
    from pysph_fortran.element import krieg_point, region_path, velocity_gradients

    out = folder / f"{name}.h5"
    start = time.perf_counter()
    results = Results(out) if out.exists() and Results(out).status == "completed" else run(CASES / f"{name}.nml", out=out)
    seconds = results.run_info.get("wall_total", time.perf_counter() - start)
    path = region_path(results, REGIONS[name])
    gradients, ends = velocity_gradients(path["time"], path["F"], DT_POINT, path["volume_strain"], path["dimension"])
    point = krieg_point(results.case.material(1), gradients, DT_POINT)
    at = ends[1:] - 1
    point_path = {"p": np.r_[0.0, point["p"][at]], "volume_strain": np.r_[0.0, point["volume_strain"][at]]}
    for k, component in enumerate(("sxx", "syy", "szz")):
        point_path[component] = np.r_[0.0, point["stress"][at, k]]
    s = np.vstack([np.zeros(6), point["stress"][at]])
    point_path["von_mises"] = np.sqrt(1.5 * (s[:, :3] ** 2).sum(axis=1) + 3.0 * (s[:, 3:] ** 2).sum(axis=1))
    material = results.case.material(1)
    p = path["p"]
    yield_vm = np.sqrt(3.0 * np.maximum(material["yield_a0"] + material["yield_a1"] * p + material["yield_a2"] * p**2, 0))
    scale = float(np.abs(p).max())
    differences = {c: float(np.abs(path[c] - point_path[c]).max() / scale)
                   for c in ("p", "sxx", "syy", "szz", "von_mises") if c in path}
    return results, path, point_path, yield_vm, {"case": f"cases/{name}.nml", "wall_seconds": float(seconds),
                                                 "peak_pressure": scale, "max_difference_over_peak_p": differences,
                                                 "region_particles": int(len(path["ids"])),
                                                 "fit_residual_max": float(path["residual"].max())}


def loading_curve(material, eps):
    strain, pressure = np.asarray(material["loading_strain"]), np.asarray(material["loading_pressure"])
    slope = (pressure[-1] - pressure[-2]) / (strain[-1] - strain[-2])
    return np.where(eps <= strain[-1], np.interp(eps, strain, pressure), pressure[-1] + slope * (eps - strain[-1]))


def plot(column, block, path_png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5))
    results, path, point, _, _ = column
    material = results.case.material(1)
    eps = np.linspace(0.0, path["volume_strain"].max() * 1.05, 100)
    ax = axes[0, 0]
    ax.plot(eps, loading_curve(material, eps) / 1e3, color="0.7", lw=3, label="loading curve (Paper A)")
    ax.plot(path["volume_strain"], path["p"] / 1e3, "o", ms=4, label="SPH column, middle")
    ax.plot(point["volume_strain"], point["p"] / 1e3, "-", color="k", lw=1, label="material point")
    ax.set(xlabel="volumetric strain eps_v", ylabel="pressure p [kPa]", title="1D column: load and unload")
    ax.text(0.98, 0.04, "unloading slope K = 32 MPa equals the slope of\nthe curve's second segment: the paths overlap",
            transform=ax.transAxes, ha="right", va="bottom", fontsize=8, color="0.3")
    ax.legend()
    ax = axes[0, 1]
    ax.plot(path["volume_strain"], path["sxx"] / 1e3, "o", ms=4, label="SPH column s_xx")
    ax.plot(point["volume_strain"], point["sxx"] / 1e3, "-", color="k", lw=1, label="material point")
    ax.set(xlabel="volumetric strain eps_v", ylabel="deviatoric stress s_xx [kPa]", title="1D column: deviator")
    ax.legend()
    results, path, point, yield_vm, _ = block
    t = path["time"] * 1e3
    ax = axes[1, 0]
    ax.plot(t, yield_vm / 1e3, color="0.7", lw=3, label="yield stress of the reached p")
    ax.plot(t, path["von_mises"] / 1e3, "o", ms=4, label="SPH block, middle")
    ax.plot(t, point["von_mises"] / 1e3, "-", color="k", lw=1, label="material point")
    ax.axvline(24.0, color="0.5", ls=":", lw=1)
    ax.set(xlabel="time [ms] (shear from 24 ms)", ylabel="von Mises stress [kPa]",
           title="2D block: uniaxial strain, then pure shear")
    ax.legend()
    ax = axes[1, 1]
    for component, marker in (("p", "o"), ("sxx", "s"), ("syy", "^")):
        ax.plot(t, path[component] / 1e3, marker, ms=3.5, label=f"SPH {component}")
        ax.plot(t, point[component] / 1e3, "-", color="k", lw=1)
    ax.axvline(24.0, color="0.5", ls=":", lw=1)
    ax.set(xlabel="time [ms]", ylabel="stress [kPa]", title="2D block: pressure and deviator (lines: point)")
    ax.legend()
    fig.suptitle("Krieg model (pellets, thesis Paper A Table 1): SPH blocks against the material point")
    fig.tight_layout()
    fig.savefig(path_png, dpi=110)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=HERE / "results")
    args = parser.parse_args()
    folder = args.out / "krieg_block"
    folder.mkdir(parents=True, exist_ok=True)
    column = compare("krieg_column_1d", folder)
    block = compare("krieg_block_2d", folder)
    report = {"tolerance": "block and point agree within 2 % (here of the peak pressure)",
              "point_step_seconds": DT_POINT, "column_1d": column[-1], "block_2d": block[-1]}
    worst = max(max(c[-1]["max_difference_over_peak_p"].values()) for c in (column, block))
    report["verdict"] = "PASS" if worst <= 0.02 else "FAIL"
    (args.out / "krieg_block.json").write_text(json.dumps(report, indent=2) + "\n")
    plot(column, block, args.out / "krieg_block.png")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
