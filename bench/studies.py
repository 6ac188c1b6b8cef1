"""The committed studies: accuracy against speed and stability for the shipped cases.

    python bench/studies.py [--runs DIR] [--out bench/results/studies] [--only NAME ...]

Each study runs through pysph_fortran.study (sphsim, one thread per run, two runs at a time);
the runs are kept under --runs (default /tmp/pysph_studies), so an interrupted bench resumes.
The JSON tables and charts are copied to --out as <name>_accuracy_speed.{json,png} and
<name>_stability.{json,png}.
"""
import argparse
import shutil
from pathlib import Path

from pysph_fortran import study

HERE = Path(__file__).resolve().parent
CASES = HERE.parent / "cases"

#: name -> (kind, cases, options). Resolution levels are spacing factors (1 = as shipped); the
#: column collapse runs coarser than shipped (2.5 mm takes 17 min a run on one core). At a = 0.5
#: (the shipped column) the metric is the height kept at the wall, which hardly discriminates;
#: the a = 2 column (5 mm as shipped) is measured by its run-out against Nguyen et al.'s law.
STUDIES = {
    "shock_tube": ("accuracy", ["shock_tube.nml"], {}),
    "oscillating_plate": ("accuracy", ["oscillating_plate_2d.nml"], {}),
    "taylor_bar": ("accuracy", ["taylor_bar_3d.nml", "taylor_bar_axisymmetric.nml"], {}),
    "column_collapse": ("accuracy", ["column_collapse_2d.nml"], {"levels": (4.0, 2.0, 1.4), "at": 2.0}),
    "column_collapse_a2": ("accuracy", ["column_collapse_a2_2d.nml"], {"levels": (2.0, 1.0, 0.7)}),
    "stability": ("stability", ["shock_tube.nml", "rubber_rings_2d.nml", "taylor_bar_axisymmetric.nml"], {}),
    "stability_plate": ("stability", ["oscillating_plate_2d.nml"], {"t_end": 0.3}),
    "stability_column": ("stability", ["column_collapse_2d.nml"], {"spacing_factor": 2.0, "t_end": 0.5}),
}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=Path, default=Path("/tmp/pysph_studies"))
    parser.add_argument("--out", type=Path, default=HERE / "results" / "studies")
    parser.add_argument("--only", nargs="+", choices=sorted(STUDIES))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.only or STUDIES:
        kind, cases, options = STUDIES[name]
        paths = [CASES / c for c in cases]
        folder = args.runs / name
        print(f"== {name}: {kind} of {', '.join(cases)}", flush=True)
        if kind == "accuracy":
            study.accuracy_speed(paths, folder, **options)
            stem = "accuracy_speed"
        else:
            study.stability(paths, folder, **options)
            stem = "stability"
        target = name if kind == "stability" else f"{name}_accuracy_speed"
        for suffix in (".json", ".png"):
            shutil.copy(folder / f"{stem}{suffix}", args.out / f"{target}{suffix}")


if __name__ == "__main__":
    main()
