"""A parameter sweep driven from Python: the shock tube at several resolutions and with each
kernel, measured against the exact Riemann solution, ending in a plot of error against run time.

    python examples/parameter_sweep.py [--out DIR] [--small]

--small runs two resolutions and one kernel (a few seconds), as the test suite does.
"""
import argparse
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import pysph_fortran as pf
from pysph_fortran.metrics import evaluate

CASE = Path(__file__).resolve().parents[1] / "cases" / "shock_tube.nml"


def variant(factor, kernel):
    """The shipped tube with every spacing and smoothing length scaled by 1/factor."""
    case = pf.Case.from_file(CASE)
    for generator in case.particles:
        generator["spacing"] /= factor
        generator["h"] /= factor
    case.run["dt"] /= factor            # keep the Courant number of the shipped case
    case.run["n_steps"] = int(round(case.run["n_steps"] * factor))
    case.sph["kernel"] = kernel
    return case


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("sweep"), help="folder for results and plot")
    parser.add_argument("--small", action="store_true", help="two resolutions, one kernel")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    factors = [0.5, 1.0] if args.small else [0.5, 1.0, 2.0, 4.0]
    kernels = ["cubic_spline"] if args.small else ["cubic_spline", "quintic", "wendland_c2"]

    fig, ax = plt.subplots(figsize=(6, 4.5))
    for kernel in kernels:
        rows = []
        for factor in factors:
            case = variant(factor, kernel)
            start = time.perf_counter()
            with pf.run(case, out=args.out / f"{kernel}_{factor:g}.h5") as results:
                seconds = time.perf_counter() - start
                error = evaluate(results)["error"]   # against the case as the solver read it
                rows.append((seconds, error, results.n_particles))
            print(f"{kernel:13s} {rows[-1][2]:5d} particles  L1 {error:.4f}  {seconds:.2f} s")
        ax.loglog([r[0] for r in rows], [r[1] for r in rows], "o-", label=kernel)
    ax.set_xlabel("wall time (s)")
    ax.set_ylabel("L1 density error on [-0.35, 0.35]")
    ax.set_title("shock tube: accuracy against run time")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(args.out / "sweep.png", dpi=110)
    print(f"plot written to {args.out / 'sweep.png'}")


if __name__ == "__main__":
    main()
