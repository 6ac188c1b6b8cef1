"""The oscillating plate of Gray, Monaghan & Swift (2001) (cases/oscillating_plate_2d.nml) at
three resolutions and with each kernel-gradient correction, against two references:

- thin-plate theory, T = 0.2541 s (Gray, Monaghan & Swift 2001, CMAME 190);
- the same plane-strain continuum solved by finite elements here: biquadratic (9-node)
  elements, the clamped end fixed, the lowest eigenvalue of K u = omega^2 M u. This includes
  the shear and rotary inertia that thin-plate theory leaves out, so it is what an SPH run
  converges to.

The SPH period is taken from the upward zero crossings of the tip's transverse displacement
(mid-thickness particle at the free end) about its mean, over t_end = 0.55 s (two periods).
Writes oscillating_plate.json and oscillating_plate.png.

    python bench/oscillating_plate.py [--across 6 10 14] [--jobs 2] [--out bench/results]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CASES = HERE.parent / "cases"
sys.path.insert(0, str(CASES))
import make_oscillating_plate as plate  # noqa: E402
from _output import label, pyplot, save  # noqa: E402

THEORY_PERIOD = 0.2541


def fem_period(n_long, n_thick):
    """Lowest period of the clamped plane-strain plate, 9-node elements (n_long x n_thick)."""
    import scipy.sparse as sparse
    import scipy.sparse.linalg as sparse_linalg

    e, nu, rho = plate.YOUNGS, plate.POISSON, plate.RHO
    lame = e * nu / ((1 + nu) * (1 - 2 * nu))
    shear = e / (2 * (1 + nu))
    elasticity = np.array([[lame + 2 * shear, lame, 0], [lame, lame + 2 * shear, 0], [0, 0, shear]])
    hx, hy = plate.LENGTH / n_long, plate.THICKNESS / n_thick
    nodes_y = 2 * n_thick + 1
    gauss = np.sqrt(0.6) * np.array([-1.0, 0.0, 1.0])
    gauss_w = np.array([5.0, 8.0, 5.0]) / 9.0

    def shape(t):  # 1D quadratic Lagrange functions on nodes -1, 0, 1 and their derivatives
        return np.array([t * (t - 1) / 2, 1 - t * t, t * (t + 1) / 2]), np.array([t - 0.5, -2 * t, t + 0.5])

    k_el = np.zeros((18, 18))
    m_el = np.zeros((18, 18))
    for wa, a in zip(gauss_w, gauss):
        for wb, b in zip(gauss_w, gauss):
            na, da = shape(a)
            nb, db = shape(b)
            n = np.outer(na, nb).ravel()
            dndx = np.outer(da, nb).ravel() * 2 / hx
            dndy = np.outer(na, db).ravel() * 2 / hy
            strain = np.zeros((3, 18))
            strain[0, 0::2], strain[1, 1::2] = dndx, dndy
            strain[2, 0::2], strain[2, 1::2] = dndy, dndx
            interp = np.zeros((2, 18))
            interp[0, 0::2], interp[1, 1::2] = n, n
            weight = wa * wb * hx * hy / 4
            k_el += weight * strain.T @ elasticity @ strain
            m_el += weight * rho * interp.T @ interp
    rows, cols = [], []
    for ex in range(n_long):
        for ey in range(n_thick):
            ids = [(2 * ex + i) * nodes_y + 2 * ey + j for i in range(3) for j in range(3)]
            dofs = np.array([[2 * q, 2 * q + 1] for q in ids]).ravel()
            rows.append(np.repeat(dofs, 18))
            cols.append(np.tile(dofs, 18))
    size = 2 * (2 * n_long + 1) * nodes_y
    count = n_long * n_thick
    k = sparse.csr_matrix((np.tile(k_el.ravel(), count), (np.concatenate(rows), np.concatenate(cols))), (size, size))
    m = sparse.csr_matrix((np.tile(m_el.ravel(), count), (np.concatenate(rows), np.concatenate(cols))), (size, size))
    free = np.arange(2 * nodes_y, size)  # the nodes of x = 0 (the first 2 nodes_y dofs) are clamped
    k, m = k[free][:, free], m[free][:, free]
    values = sparse_linalg.eigsh(k, k=2, M=m, sigma=0.0, which="LM", return_eigenvectors=False)
    return 2 * np.pi / np.sqrt(values.min())


def sphsim():
    beside = Path(sys.executable).parent / "sphsim"
    return str(beside) if beside.exists() else "sphsim"


def run(across, correction, folder, formulation="total_lagrangian"):
    """One run of the case at `across` particles through the thickness. formulation
    'updated' is the case in the updated form, with the artificial stress it needs to stay
    whole (Gray et al.'s epsilon 0.3, n = 4)."""
    import h5py

    folder = Path(folder) / f"{across}_{correction}_{formulation}"
    folder.mkdir(parents=True, exist_ok=True)
    spacing = plate.write(folder, across)
    text = (CASES / "oscillating_plate_2d.nml").read_text()
    old_spacing = "spacing = 0.0033333333333333335"
    old_correction = "gradient_correction = 'quadratic'"
    old_formulation = "  formulation = 'total_lagrangian'\n"
    assert old_spacing in text and old_correction in text and old_formulation in text
    text = text.replace(old_spacing, f"spacing = {spacing!r}")
    text = text.replace(old_correction, f"gradient_correction = '{correction}'")
    if formulation == "updated":
        text = text.replace(old_formulation, "  artificial_stress = 0.3\n  artificial_stress_exponent = 4.0\n")
    text = text.replace("output_interval = 0.0025", "output_interval = 0.001")
    case = folder / "plate.nml"
    case.write_text(text)
    out = folder / "plate.h5"
    start = time.perf_counter()
    done = subprocess.run([sphsim(), str(case), "-o", str(out), "--quiet"], capture_output=True, text=True,
                          env=dict(os.environ, OMP_NUM_THREADS="1"))
    wall = time.perf_counter() - start
    record = {"across": across, "correction": correction, "formulation": formulation, "spacing": spacing,
              "wall_seconds": wall}
    if done.returncode != 0:
        record["failed"] = (done.stderr or done.stdout).strip().splitlines()[-1:]
        return record
    with h5py.File(out, "r") as f:
        frames = sorted((k for k in f if k.startswith("Step#")), key=lambda k: int(k[5:]))
        first = f[frames[0]]
        x0, y0, ids = first["x"][()], first["y"][()], first["id"][()]
        tip_id = ids[np.argmin((x0 - x0.max()) ** 2 + y0 ** 2)]
        times, tip = [], []
        for name in frames:
            frame = f[name]
            k = np.nonzero(frame["id"][()] == tip_id)[0][0]
            times.append(frame.attrs["TimeValue"])
            tip.append(frame["y"][k])
        record["particles"] = int(len(x0))
        record["steps"] = int(np.ravel(f["run"].attrs["steps"])[0])
    times, tip = np.array(times).ravel(), np.array(tip) - tip[0]
    d = tip - tip.mean()
    ups = [times[i] - d[i] * (times[i + 1] - times[i]) / (d[i + 1] - d[i])
           for i in range(len(d) - 1) if d[i] < 0.0 <= d[i + 1]]
    record["period"] = float(np.diff(ups).mean()) if len(ups) > 1 else None
    record["periods_measured"] = max(len(ups) - 1, 0)
    record["amplitude"] = float(np.abs(d).max())
    record["tip_mean"] = float(tip.mean())
    return record


def plot(data, path):
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for formulation, style, name in (("updated", "--", "updated, artificial stress"), ("total_lagrangian", "-",
                                                                                      "total Lagrangian")):
        for correction, marker in (("none", "s"), ("linear", "^"), ("quadratic", "o")):
            rows = sorted((r for r in data["runs"] if r["correction"] == correction and r.get("period")
                           and r.get("formulation", "updated") == formulation), key=lambda r: r["across"])
            # the total Lagrangian form always corrects linearly: its 'none' is the linear correction
            shown = "linear" if formulation == "total_lagrangian" and correction == "none" else correction
            if rows:
                ax.plot([r["across"] for r in rows], [r["period"] for r in rows], marker=marker, ls=style,
                        label=f"{name}, {shown}")
    ax.axhline(THEORY_PERIOD, color="k", ls="--", lw=1, label="thin-plate theory 0.2541 s")
    ax.axhline(data["fem_period"], color="grey", ls=":", lw=1.5, label=f"plane-strain FE {data['fem_period']:.4f} s")
    label(ax, "particles across the thickness", "period (s)", "Oscillating plate (Gray et al. 2001), V_f = 0.01",
          fontsize=8)
    save(fig, path)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--across", type=int, nargs="+", default=[6, 10, 14])
    parser.add_argument("--corrections", nargs="+", default=None,
                        help="default: quadratic, linear, none (updated); quadratic, none (total Lagrangian)")
    parser.add_argument("--formulations", nargs="+", default=["total_lagrangian", "updated"],
                        choices=["total_lagrangian", "updated"])
    parser.add_argument("--merge", action="store_true",
                        help="keep the runs of the existing JSON that this call does not redo")
    parser.add_argument("--jobs", type=int, default=2, help="runs at a time, one thread each")
    parser.add_argument("--out", type=Path, default=HERE / "results")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    fem = {f"{n}x{m}": fem_period(n, m) for n, m in ((40, 4), (80, 8), (160, 16))}
    data = {"theory_period": THEORY_PERIOD, "fem_periods": fem, "fem_period": fem["160x16"], "runs": []}
    print("plane-strain FE periods:", fem, flush=True)
    defaults = {"updated": ["quadratic", "linear", "none"], "total_lagrangian": ["quadratic", "none"]}
    jobs = [(a, c, f) for f in args.formulations for c in (args.corrections or defaults[f]) for a in args.across]
    if args.merge and (args.out / "oscillating_plate.json").exists():
        old = json.loads((args.out / "oscillating_plate.json").read_text())["runs"]
        redo = set(jobs)
        data["runs"] = [r for r in old if (r["across"], r["correction"], r.get("formulation", "updated")) not in redo]
        for r in data["runs"]:
            r.setdefault("formulation", "updated")
    with tempfile.TemporaryDirectory() as scratch, ProcessPoolExecutor(args.jobs) as pool:
        futures = [pool.submit(run, a, c, scratch, f) for a, c, f in jobs]
        for future in futures:
            record = future.result()
            if record.get("period"):
                record["error_vs_theory"] = record["period"] / THEORY_PERIOD - 1.0
                record["error_vs_fem"] = record["period"] / data["fem_period"] - 1.0
            data["runs"].append(record)
            print(json.dumps(record), flush=True)
            (args.out / "oscillating_plate.json").write_text(json.dumps(data, indent=1))
    plot(data, args.out / "oscillating_plate.png")


if __name__ == "__main__":
    main()
