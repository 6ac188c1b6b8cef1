"""Calibration bench: the powder of the simple die fitted to Wu & Cocks's fill ratios, then
asked for the speeds it was not fitted to (Wu & Cocks 2004; docs/validation.md, die fill).

    python bench/calibrate_die_fill.py [--spacing 0.5e-3] [--workers 2] [--method nelder_mead]
                                       [--max-evaluations 60] [--out bench/results]
                                       [--runs /tmp/pysph_calibrate_die_fill] [--quick]

Fits the Drucker-Prager cohesion d (`material.dp_k`, Pa, log scale), the friction coefficient
(`material.dp_alpha`; k / 3 in the reading p of cases/make_die_fill.py, f = sqrt(J2) + alpha I1
- d) and the Coulomb friction of every wall (`particles[*].friction`: die, table and shoe) to
the fill ratio delta = (167.6 / v)^1.2 (Wu, Dihoru & Cocks, Powder Technol. 134, 2003; v in
mm/s) at shoe speeds 200, 250 and 300 mm/s, through `pysph-fortran calibrate`
(pysph_fortran.calibrate; docs/calibrate.md), starting from the thesis's reading p (d = 10 Pa,
alpha = 0.223) and wall friction 0.15.  The uncertainty of each fill ratio is taken as 5 % of
it: the law is a fit through scattered measurements, not a measurement itself.  Then the
fitted powder fills the die at 150 and 350 mm/s, a prediction to set beside the law.

Three parameters and three data: the singular values in the JSON say whether the fill ratios
pin them down or leave a valley (a weaker powder and more wall friction may fill alike).  The
fill ratio counts particle columns in the die, so it steps with the parameters; the default
method is the bounded Nelder-Mead of the calibration module.

Each run is one sphsim process on one thread, minutes at 0.5 mm (bench/die_fill.py); a full fit
is tens of evaluations of three runs each, so hours on two cores.  The runs are kept under
RUNS/runs/ by the hash of their case text (RUNS outside the source tree by default), so a
stopped fit resumes where it was when called again with the same options.
`--quick` checks the machinery only: 1.25 mm spacing, a short settling, four evaluations
(the first simplex) -- its numbers mean nothing.

Writes RUNS/spec.toml and RUNS/calibration.json (every evaluation), and into OUT
calibrate_die_fill.json (the fit, its singular values and the predictions),
calibrate_die_fill.png (fill ratio against speed: the law, the start, the fit and the
predictions) and calibrate_die_fill_{fit,path}.png (the calibration's own figures); with
--quick the names end in _quick.
"""
import argparse
import json
import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
CASES = HERE.parent / "cases"
sys.path.insert(0, str(CASES))
import make_die_fill  # noqa: E402

CRITICAL_SPEED = 0.1676        # m/s, Wu & Cocks's best fit
EXPONENT = 1.2
FIT_SPEEDS = (0.2, 0.25, 0.3)
PREDICT_SPEEDS = (0.15, 0.35)
RELATIVE_UNCERTAINTY = 0.05
D0, ALPHA0 = make_die_fill.READINGS["p"][1], make_die_fill.READINGS["p"][0]


def reference_fill(speed):
    """Wu & Cocks: delta = 1 up to the critical speed, (v_c / v)^1.2 above."""
    return min(1.0, (CRITICAL_SPEED / speed) ** EXPONENT)


def spec_text(spacing, settle, method, max_evaluations, workers):
    """The calibration spec (TOML) of the die fill."""
    experiments = "\n".join(f"""[[experiments]]
name = "{speed * 1e3:.0f} mm/s"
metric = "{(CASES / 'make_die_fill.py').as_posix()}:fill_ratio"
key = "delta"
measured = {reference_fill(speed)!r}
uncertainty = {RELATIVE_UNCERTAINTY * reference_fill(speed)!r}
set = {{ "build.speed" = {speed!r} }}
""" for speed in FIT_SPEEDS)
    return f"""# Written by bench/calibrate_die_fill.py: the simple die's powder against Wu & Cocks's
# delta = (167.6 / v)^1.2 at 200, 250 and 300 mm/s.
[case]
builder = "{(CASES / 'make_die_fill.py').as_posix()}"
function = "case_text"
arguments = {{ spacing = {spacing!r}, settle = {settle!r}, reading = "p", name = "die_fill_calibrate" }}

[fit]
method = "{method}"
max_evaluations = {max_evaluations}
diff_step = 0.05
xtol = 0.01
ftol = 1.0e-3
simplex_step = 0.15
workers = {workers}

[[parameters]]
path = "material.dp_k"          # the cohesion d, Pa
start = {D0!r}
lower = 1.0
upper = 200.0
log = true

[[parameters]]
path = "material.dp_alpha"      # k / 3 in the reading p
start = {ALPHA0!r}
lower = 0.05
upper = 0.45

[[parameters]]
path = "particles[*].friction"  # every wall: die, table, shoe
start = {make_die_fill.FRICTION!r}
lower = 0.0
upper = 0.5

{experiments}"""


def plot(summary, image):
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(6.5, 4.5), constrained_layout=True)
    FigureCanvasAgg(figure)
    ax = figure.add_subplot()
    v = np.linspace(0.14, 0.36, 200)
    ax.plot(v * 1e3, [reference_fill(s) for s in v], "k-", label="Wu & Cocks: (167.6 / v)^1.2")
    rows = summary["speeds"]
    for kind, style, label in (("start", "x", "SPH at the start (thesis, reading p)"),
                               ("fitted", "s", "SPH, fitted"), ("predicted", "o", "SPH, fitted powder, predicted")):
        points = [(r["speed"] * 1e3, r[kind]) for r in rows if r.get(kind) is not None]
        if points:
            ax.plot(*zip(*points), style, mfc="none", markersize=8, label=label)
    ax.set_xlabel("shoe speed (mm/s)")
    ax.set_ylabel("fill ratio delta")
    best = ", ".join(f"{k.split('.')[-1]} {v:.3g}" for k, v in summary["best"].items())
    ax.set_title(f"die fill calibrated at 200-300 mm/s: {best}" + (" (--quick)" if summary["quick"] else ""),
                 fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    figure.savefig(image, dpi=120)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--spacing", type=float, default=0.5e-3, help="particle spacing, m (default 0.5e-3)")
    parser.add_argument("--settle", type=float, default=0.15, help="settling after the shoe has passed, s (default 0.15)")
    parser.add_argument("--workers", type=int, default=2, help="runs side by side (default 2)")
    parser.add_argument("--method", choices=("nelder_mead", "least_squares"), default="nelder_mead",
                        help="fit method (default nelder_mead: the fill ratio steps with the parameters)")
    parser.add_argument("--max-evaluations", type=int, default=60, help="parameter points at most (default 60)")
    parser.add_argument("--out", type=Path, default=HERE / "results", help="output folder (default bench/results)")
    parser.add_argument("--runs", type=Path, default=None,
                        help="folder of the runs and the spec (default /tmp/pysph_calibrate_die_fill, _quick with --quick)")
    parser.add_argument("--quick", action="store_true",
                        help="check the machinery: 1.25 mm, settle 0.05 s, 4 evaluations; the numbers mean nothing")
    args = parser.parse_args()
    from pysph_fortran.calibrate import Experiment, calibrate, predict

    if args.quick:
        args.spacing, args.settle, args.max_evaluations = 1.25e-3, 0.05, 4
    name = "calibrate_die_fill_quick" if args.quick else "calibrate_die_fill"
    folder = args.runs or Path("/tmp") / f"pysph_{name}"
    folder.mkdir(parents=True, exist_ok=True)
    args.out.mkdir(parents=True, exist_ok=True)
    spec = folder / "spec.toml"
    spec.write_text(spec_text(args.spacing, args.settle, args.method, args.max_evaluations, args.workers))
    table = calibrate(spec, folder, workers=args.workers)
    best = table["best"]["parameters"]
    metric = f"{(CASES / 'make_die_fill.py').as_posix()}:fill_ratio"
    asked = [Experiment(f"{s * 1e3:.0f} mm/s", metric, reference_fill(s), RELATIVE_UNCERTAINTY * reference_fill(s),
                        {"build.speed": s}, {}, "delta") for s in PREDICT_SPEEDS]
    predicted = predict(spec, best, asked, folder, workers=args.workers, stream=sys.stderr)
    rows = [{"speed": e["set"]["build.speed"], "reference": e["measured"], "start": e["start"], "fitted": e["fitted"],
             "residual": e["residual"]} for e in table["experiments"]]
    rows += [{"speed": s, "reference": reference_fill(s), "predicted": predicted[f"{s * 1e3:.0f} mm/s"]}
             for s in PREDICT_SPEEDS]
    rows.sort(key=lambda r: r["speed"])
    summary = {"quick": args.quick, "runs_folder": str(folder), "spacing": args.spacing, "settle": args.settle, "method": args.method,
               "message": table["message"], "best": best, "cost": table["best"]["cost"],
               "singular_values": table["uncertainty"]["singular_values"],
               "standard_deviation": table["uncertainty"]["standard_deviation"],
               "runs": table["runs"], "evaluations": len(table["evaluations"]), "speeds": rows,
               "prediction_failures": predicted["failed"]}
    (args.out / f"{name}.json").write_text(json.dumps(summary, indent=1) + "\n")
    plot(summary, args.out / f"{name}.png")
    for figure in ("fit", "path"):
        shutil.copyfile(folder / f"calibration_{figure}.png", args.out / f"{name}_{figure}.png")
    for r in rows:
        model = r.get("fitted", r.get("predicted"))
        kind = "fitted" if "fitted" in r else "predicted"
        shown = "failed" if model is None else f"{model:.3f} ({100 * (model / r['reference'] - 1):+.1f} %)"
        print(f"{r['speed'] * 1e3:4.0f} mm/s: reference {r['reference']:.3f}, {kind} {shown}")
    print("best:", ", ".join(f"{k} = {v:.4g}" for k, v in best.items()),
          "; singular values:", ", ".join(f"{s:.3g}" for s in summary["singular_values"]))
    print("wrote", args.out / f"{name}.json", "and", args.out / f"{name}.png")


if __name__ == "__main__":
    main()
