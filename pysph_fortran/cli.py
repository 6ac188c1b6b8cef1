"""The ``pysph-fortran`` command line.

Subcommands: ``run`` a case, ``info`` and ``plot`` a results file,
``study`` a family of variants of a case (accuracy against speed, stability),
``advise`` on the leanest model form of a case and its cost, ``calibrate`` case parameters
against measurements, ``describe`` the case parameters.  Exit status: 0 success, 1 other failure
(e.g. the compiled extension is missing), 2 bad case or usage, 3 the
simulation failed, 4 a file could not be read or written.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from . import __version__
from .errors import CaseError, PysphError, ResultsIOError, SimulationError

__all__ = ["main", "build_parser"]

PROG = "pysph-fortran"

_EXIT_CODES = ((CaseError, 2), (SimulationError, 3), (ResultsIOError, 4), (PysphError, 1))


def _positive_int(text: str) -> int:
    """An argparse type: an integer of at least 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {value}")
    return value


def _frame_indices(text: str) -> list:
    """An argparse type: comma-separated frame indices, e.g. ``0,5,-1``."""
    try:
        frames = [int(item) for item in text.split(",") if item.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a comma-separated list of frame indices: {text!r}") from None
    if not frames:
        raise argparse.ArgumentTypeError("no frame indices given")
    return frames


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser (one sub-parser per subcommand)."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Run and inspect simulations of the pysph-fortran SPH solver.",
        epilog="Exit status: 0 success, 1 other error, 2 invalid case or usage, "
        "3 the simulation failed, 4 file I/O error.  "
        f"Run '{PROG} COMMAND --help' for the options of a command.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    run = commands.add_parser(
        "run",
        help="run a case to its end",
        description="Run a case file to its end time or step limit and write the "
        "results (HDF5).  A progress bar is shown on stderr unless --quiet.  "
        "If the run fails, the results file still records the frames written "
        "so far and the failure.",
    )
    run.add_argument("case", metavar="CASE", help="case file (Fortran namelist)")
    run.add_argument(
        "-o", "--output", metavar="OUT.h5", type=Path,
        help="results file to write (default: CASE's name with suffix .h5, "
        "in the current directory)",
    )
    run.add_argument(
        "--plot", metavar="PNG", type=Path,
        help="also plot the final frame to this image; shock-tube cases get "
        "the exact Riemann solution overlaid",
    )
    run.add_argument(
        "--restart", metavar="OUT.h5", type=Path,
        help="continue the run of CASE that wrote this results file, from its last "
        "complete frame, writing on into it (the same steps as a run that never stopped)",
    )
    run.add_argument(
        "--ranks", metavar="N", type=int, default=1,
        help="run on N MPI ranks (mpirun -np N sphsim; a build with MPI, meson option -Dmpi)")
    run.add_argument(
        "--threads", metavar="T", type=int,
        help="OpenMP threads (of each rank); default: OMP_NUM_THREADS or all cores")
    run.add_argument("-q", "--quiet", action="store_true", help="do not show the progress bar")

    info = commands.add_parser(
        "info", help="summarise a results file",
        description="Print the case name, run status, frames, time span, "
        "particle count and wall-clock times of a results file.",
    )
    info.add_argument("results", metavar="RESULTS.h5", type=Path, help="results file")

    plot = commands.add_parser(
        "plot", help="plot frames of a results file, tracer layers or an animation",
        description="Plot one frame: 1-D cases as density, velocity, pressure and "
        "internal energy against x; 2-D/3-D cases as particle positions "
        "coloured by a field, with a colour bar in SI units and wall particles "
        "in faint grey (axisymmetric cases in (r, z), 3-D as the x-z side view).  "
        "--frames draws a row of snapshots on one colour scale, --tracers colours "
        "the material by layers of the initial fill, --animate writes a movie.",
    )
    plot.add_argument("results", metavar="RESULTS.h5", type=Path, help="results file")
    plot.add_argument(
        "-o", "--output", metavar="PNG", type=Path,
        help="image to write; the suffix selects the format "
        "(default: RESULTS with suffix .png; with --animate no image unless -o is given)",
    )
    which = plot.add_mutually_exclusive_group()
    which.add_argument(
        "--frame", metavar="K", type=int, default=-1,
        help="frame index, negative counts from the end (default: -1, the last frame)",
    )
    which.add_argument(
        "--frames", metavar="K1,K2,...", type=_frame_indices,
        help="several frames side by side sharing one colour scale (1-D: overlaid)",
    )
    plot.add_argument(
        "--field", metavar="NAME", default="rho",
        help="colour field for 2-D/3-D plots, e.g. rho, p, e, vx, speed, von_mises "
        "(default: rho)",
    )
    plot.add_argument(
        "--tracers", metavar="N", type=_positive_int,
        help="colour the material by N tracer layers instead of a field: equal-height "
        "bands of frame 0 (height y in 2-D, z in 3-D), followed by particle id",
    )
    plot.add_argument(
        "--animate", metavar="OUT.mp4|OUT.gif", type=Path,
        help="write an animation of the frames with one colour scale; mp4 needs ffmpeg "
        "on PATH, without it a GIF is written beside OUT.mp4 instead (with a note)",
    )
    plot.add_argument(
        "--fps", metavar="N", type=_positive_int, default=10,
        help="animation frames per second (default: 10)",
    )
    plot.add_argument(
        "--every", metavar="N", type=_positive_int, default=1,
        help="animate every N-th frame only (default: 1, all frames)",
    )
    plot.add_argument(
        "--no-exact", action="store_true",
        help="do not overlay the exact Riemann solution on shock-tube cases",
    )

    study = commands.add_parser(
        "study", help="run a family of variants of a case and chart them",
        description="Studies of a case, each variant run by sphsim with one thread, as many at "
        "a time as --workers; results per variant are kept under OUT, so an interrupted study "
        "resumes where it stopped.",
    )
    kinds = study.add_subparsers(dest="study", metavar="STUDY", required=True)
    accuracy = kinds.add_parser(
        "accuracy-speed", help="error against wall time over resolutions, kernels, density forms, searches",
        description="Run resolution levels, the other kernels, the other density form and the "
        "other neighbour searches of each CASE (give the 3-D and the axisymmetric form of a "
        "scene as two cases to compare model forms); measure each against the case's "
        "&reference; write OUT/accuracy_speed.json and OUT/accuracy_speed.png (error against "
        "wall time, log axes, Pareto front marked).",
    )
    accuracy.add_argument("cases", metavar="CASE", nargs="+", help="case file(s) with a &reference group")
    accuracy.add_argument(
        "--levels", metavar="F", type=float, nargs="+",
        help="spacing factors of the resolution levels (default: 2 1 0.5 0.25 in 1-D, 1.5 1 0.75 "
        "in 2-D and 3-D; 1 = the case as shipped, 0.5 = twice as fine)",
    )
    accuracy.add_argument(
        "--at", metavar="F", type=float, default=1.0,
        help="spacing factor at which the kernel, density and search variants run (default 1)",
    )
    accuracy.add_argument(
        "--only", metavar="FAMILY", nargs="+", choices=("resolution", "kernel", "density", "search"),
        help="run only these families of variants",
    )
    accuracy.add_argument(
        "--forms", action="store_true",
        help="also run the cheaper model forms that 'advise' finds for each case (e.g. the "
        "axisymmetric form of a 3-D cylinder), at the resolution levels",
    )
    stab = kinds.add_parser(
        "stability", help="sweep the settings where SPH is known to fail and classify each run",
        description="Run each CASE with the settings where SPH is known to fail (a time step "
        "past the CFL limit, a smoothing length too small or too large, artificial stress off, "
        "summation density at free surfaces) besides its own, classify every run as stable or "
        "failed (non-finite value, time step collapse, particles escaping, energy growth, "
        "fragmentation) with the time it happened; write OUT/stability.json and OUT/stability.png.",
    )
    stab.add_argument("cases", metavar="CASE", nargs="+", help="case file(s)")
    stab.add_argument(
        "--t-end", metavar="T", type=float,
        help="end each run at this time (default: the case's own end time)",
    )
    stab.add_argument(
        "--spacing-factor", metavar="F", type=float, default=1.0,
        help="run the sweep on the case with its particle spacing times F (e.g. 2: coarser and "
        "faster; default 1, the case as shipped)",
    )
    for sub in (accuracy, stab):
        sub.add_argument("-o", "--output", metavar="OUT", type=Path, default=Path("study"),
                         help="folder for the runs, the JSON table and the chart (default: ./study)")
        sub.add_argument("--workers", metavar="N", type=int,
                         help="runs at a time (default: the number of cores)")
        sub.add_argument("--time-limit", metavar="S", type=float,
                         help="stop any run after S wall seconds and record it as failed")

    advise = commands.add_parser(
        "advise", help="suggest the leanest model form of a case and estimate its run time",
        description="Say which cheaper model form of CASE gives the same answer exactly (a "
        "symmetry: 3D about an axis -> axisymmetric) or nearly (a long prism -> 2D plane strain, "
        "a uniform strip -> 1D), estimate the run time of each form on 1 and 2 threads from the "
        "cost model calibrated by the benchmarks, and warn about settings the case does not need.",
    )
    advise.add_argument("case", metavar="CASE", help="case file (Fortran namelist)")
    advise.add_argument("--benchmarks", metavar="DIR", type=Path,
                        help="calibrate the cost model from the benchmark JSON in DIR (e.g. "
                        "bench/results of a checkout); default: the constants the package keeps")
    advise.add_argument("--json", action="store_true",
                        help="print the advice as a JSON object instead of text")

    calib = commands.add_parser(
        "calibrate", help="fit case parameters to measured values (bounded weighted least squares)",
        description="Fit the parameters that SPEC names (case parameter paths with bounds) so that "
        "the metrics of its experiments' runs match the measured values, weighted by their "
        "uncertainties.  Runs go through sphsim, one thread each, --workers at a time; each run is "
        "kept under OUT/runs/ by the hash of its case text, so a stopped calibration resumes and a "
        "repeated one reruns nothing.  Writes OUT/calibration.json (every evaluation, the best "
        "parameters, each experiment's residual, the Jacobian's singular values and the covariance), "
        "OUT/calibration_fit.png and OUT/calibration_path.png.  A progress line per evaluation goes "
        "to stderr.  A bad spec exits 2 naming its file and line.  The spec format: docs/calibrate.md.",
    )
    calib.add_argument("spec", metavar="SPEC.toml", type=Path, help="calibration spec (TOML)")
    calib.add_argument(
        "-o", "--output", metavar="OUT", type=Path,
        help="folder for the runs, the JSON and the figures (default: [fit] output in the spec, "
        "else ./SPEC's name without .toml)",
    )
    calib.add_argument("--workers", metavar="N", type=_positive_int,
                       help="runs at a time (default: [fit] workers in the spec, else the number of cores)")
    calib.add_argument("--max-evaluations", metavar="N", type=_positive_int,
                       help="stop after N parameter points, finite-difference points included "
                       "(default: [fit] max_evaluations, else 40)")
    calib.add_argument("--time-limit", metavar="S", type=float,
                       help="stop any run after S wall seconds and count it as failed "
                       "(default: [fit] time_limit, else none)")
    calib.add_argument("--check", action="store_true",
                       help="only read and check the spec (parameters, bounds, metrics); run nothing")
    calib.add_argument("-q", "--quiet", action="store_true", help="no progress lines")

    describe = commands.add_parser(
        "describe", help="list the case parameters",
        description="Print every case-file parameter with its type, default and meaning.",
    )
    describe.add_argument(
        "--markdown", action="store_true", help="print a Markdown table instead of plain text"
    )
    return parser


def _plot(results_path: Path, image: Path, frame: int, field: str, exact: bool,
          frames=None, tracers=None) -> None:
    """Plot a results file, overlaying the Riemann solution when it applies."""
    from .plot import plot_results, plot_tracers
    from .results import Results

    with Results(results_path) as results:
        chosen = [frame] if frames is None else frames
        if tracers is not None:
            plot_tracers(results, image, layers=tracers, frames=chosen)
        else:
            solution = _exact_solution(results, exact)
            try:
                plot_results(results, image, field=field, exact=solution, frames=chosen)
            except ImportError as exc:
                if solution is None:
                    raise
                print(f"{PROG}: warning: no exact solution ({exc})", file=sys.stderr)
                plot_results(results, image, field=field, frames=chosen)
    print(f"plot written to {image}")


def _exact_solution(results, wanted: bool):
    """The exact Riemann solution of a 1-D shock-tube case, else None."""
    from .riemann import shock_tube_exact

    return shock_tube_exact(results.case) if wanted and results.dimension == 1 else None


def _animate(args) -> None:
    """Write the animation asked for with --animate, saying so if it became a GIF."""
    from .plot import animate_results
    from .results import Results

    with Results(args.results) as results:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")   # the ffmpeg fallback is reported below instead
            written = animate_results(results, args.animate, field=args.field, fps=args.fps,
                                      every=args.every, tracers=args.tracers,
                                      exact=_exact_solution(results, not args.no_exact))
    if written != args.animate:
        print(f"{PROG}: note: ffmpeg is not on PATH, so a GIF was written instead of "
              f"{args.animate}", file=sys.stderr)
    print(f"animation written to {written}")


def _cmd_run(args) -> int:
    from .simulation import run

    if args.restart and args.output and args.output != args.restart:
        print(f"{PROG}: --restart continues writing into the file it reads; leave out -o "
              "or give the same file", file=sys.stderr)
        return 1
    out = args.restart or args.output or Path(Path(args.case).stem + ".h5")
    try:
        with run(args.case, out=out, progress=not args.quiet, restart=bool(args.restart), ranks=args.ranks,
                 threads=args.threads) as results:
            print(f"results written to {out} ({len(results)} frames, "
                  f"t = {results.times[-1]:.6g}, status: {results.status})")
    except SimulationError:
        if out.exists():
            print(f"{PROG}: partial results written to {out}", file=sys.stderr)
        raise
    if args.plot:
        _plot(out, args.plot, frame=-1, field="rho", exact=True)
    return 0


def _cmd_info(args) -> int:
    from .results import Results

    with Results(args.results) as results:
        print(results.summary())
    return 0


def _cmd_plot(args) -> int:
    _check_field(args.results, args.field)
    try:
        if args.animate:
            _animate(args)
        if args.output or not args.animate:
            image = args.output or args.results.with_suffix(".png")
            _plot(args.results, image, frame=args.frame, field=args.field,
                  exact=not args.no_exact, frames=args.frames, tracers=args.tracers)
    except ValueError as exc:   # e.g. fewer particle rows than tracer layers, a bad suffix
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    return 0


def _cmd_study(args) -> int:
    from . import study

    if args.workers is not None and args.workers < 1:
        raise CaseError(f"--workers {args.workers}: must be at least 1")
    for path in args.cases:
        if not Path(path).is_file():
            raise ResultsIOError(f"{path}: no such case file")
    if args.study == "accuracy-speed":
        try:
            table = study.accuracy_speed(args.cases, args.output, levels=args.levels, at=args.at,
                                         families=args.only, workers=args.workers, timeout=args.time_limit,
                                         forms=args.forms)
        except ValueError as exc:
            raise CaseError(str(exc)) from None
        print(f"{len(table['variants'])} variants; Pareto front: {', '.join(table['pareto']) or 'none'}")
        print(f"table {args.output / 'accuracy_speed.json'}, chart {args.output / 'accuracy_speed.png'}")
    else:
        if not args.spacing_factor > 0.0:
            raise CaseError(f"--spacing-factor {args.spacing_factor}: must be positive")
        table = study.stability(args.cases, args.output, t_end=args.t_end, workers=args.workers,
                                timeout=args.time_limit, spacing_factor=args.spacing_factor)
        failed = [r["name"] for r in table["runs"] if r["outcome"] == "failed"]
        print(f"{len(table['runs'])} runs, {len(failed)} failed: {', '.join(failed) or 'none'}")
        print(f"map {args.output / 'stability.json'}, figure {args.output / 'stability.png'}")
    return 0


def _check_field(results_path: Path, field: str) -> None:
    """Fail early (KeyError, exit 2) on a field the results file does not have."""
    from .plot import check_field
    from .results import Results

    with Results(results_path) as results:
        if results.dimension > 1:
            check_field(results, field)


def _cmd_advise(args) -> int:
    import json

    from .advise import advise, format_advice

    advice = advise(args.case, benchmarks=args.benchmarks)   # a missing or bad case file raises CaseError: exit 2, as for run
    if args.json:
        print(json.dumps(advice, indent=1))
    else:
        sys.stdout.write(format_advice(advice))
    return 0


def _cmd_calibrate(args) -> int:
    from . import calibrate

    if args.time_limit is not None and not args.time_limit > 0.0:
        raise CaseError(f"--time-limit {args.time_limit}: must be positive")
    if args.check:
        spec = calibrate.load_spec(args.spec)
        print(f"{args.spec}: {len(spec.parameters)} parameter(s), {len(spec.experiments)} experiment(s), "
              f"method {spec.method}: the spec is valid")
        return 0
    table = calibrate.calibrate(args.spec, args.output, workers=args.workers,
                                max_evaluations=args.max_evaluations, time_limit=args.time_limit,
                                stream=None if args.quiet else "stderr")
    best = ", ".join(f"{k} = {v:.6g}" for k, v in table["best"]["parameters"].items())
    spread = table["uncertainty"]["standard_deviation"]
    print(f"{table['message']}; {len(table['evaluations'])} evaluations, {table['runs']['new']} runs "
          f"({table['runs']['kept']} kept from earlier)")
    print(f"best: {best} (cost {table['best']['cost']:.4g}); standard deviations: "
          + ", ".join(f"{k} {'unbounded' if v is None else format(v, '.3g')}" for k, v in spread.items()))
    print("singular values of the weighted Jacobian: "
          + ", ".join(f"{s:.3g}" for s in table["uncertainty"]["singular_values"]))
    for valley in table["uncertainty"]["valleys"]:
        print("valley: the data do not pin down the direction "
              + ", ".join(f"{v:+.2f} {k}" for k, v in valley["direction"].items()))
    print(f"written: {table['output']}/calibration.json, calibration_fit.png, calibration_path.png")
    return 0


def _cmd_describe(args) -> int:
    from .case import describe_parameters

    sys.stdout.write(describe_parameters("markdown" if args.markdown else "text"))
    return 0


_COMMANDS = {"run": _cmd_run, "info": _cmd_info, "plot": _cmd_plot, "study": _cmd_study,
             "advise": _cmd_advise, "calibrate": _cmd_calibrate, "describe": _cmd_describe}


def main(argv=None) -> int:
    """Entry point of the ``pysph-fortran`` console script; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return _COMMANDS[args.command](args)
    except PysphError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return next(code for kind, code in _EXIT_CODES if isinstance(exc, kind))
    except (KeyError, IndexError) as exc:  # e.g. unknown --field or --frame
        message = exc.args[0] if exc.args else exc
        print(f"{PROG}: error: {message}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. the image or results directory does not exist
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 4
    except ImportError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\n{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
