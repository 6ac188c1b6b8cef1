"""Run every shipped case for a fixed number of steps on two builds and compare the frames.

A refactoring that must not change results is checked with this: each case of ``cases/``
runs ``--steps`` steps (``&run n_steps`` set, everything else as shipped) with the reference
``sphsim`` and with the one under test, and every dataset of every frame must be bitwise equal.  ``--tolerance`` allows a relative difference instead, for
changes that reorder sums (round-off).

    python bench/compare_builds.py --reference /path/to/old/sphsim [--candidate sphsim]

Exit status 0 when every case agrees, 1 otherwise; a JSON summary goes to ``--json``.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pysph_fortran.case import Case  # noqa: E402


def shortened_case(path: Path, steps: int, folder: Path) -> Path:
    """The case at ``path`` with ``n_steps`` set, written into ``folder``, which holds a copy
    of the files beside the case (so its relative file references resolve)."""
    case = Case.from_file(path)
    case.run["n_steps"] = steps
    for other in path.parent.iterdir():
        if other.is_file() and other.suffix not in (".nml", ".md", ".py", ".toml"):
            shutil.copy2(other, folder / other.name)
    return case.write(folder / path.name)


def run(sphsim: str, case: Path, out: Path) -> tuple[int, float, str]:
    start = time.perf_counter()
    proc = subprocess.run([sphsim, str(case), "-o", str(out), "--quiet"], capture_output=True, text=True)
    return proc.returncode, time.perf_counter() - start, proc.stderr.strip()


def frames(path: Path) -> dict[str, dict[str, np.ndarray]]:
    with h5py.File(path, "r") as f:
        return {
            name: {key: f[name][key][()] for key in f[name]}
            for name in f
            if name.startswith("Step#")
        }


def compare(a: Path, b: Path, tolerance: float) -> list[str]:
    """Differences between two results files, as lines; empty when they agree."""
    fa, fb = frames(a), frames(b)
    problems = []
    if sorted(fa) != sorted(fb):
        return [f"frames differ: {len(fa)} against {len(fb)}"]
    for name in sorted(fa, key=lambda s: int(s.split("#")[1])):
        if sorted(fa[name]) != sorted(fb[name]):
            problems.append(f"{name}: fields {sorted(fa[name])} against {sorted(fb[name])}")
            continue
        for key, va in fa[name].items():
            vb = fb[name][key]
            if va.shape != vb.shape:
                problems.append(f"{name}/{key}: shape {va.shape} against {vb.shape}")
            elif tolerance == 0.0:
                if not np.array_equal(va, vb, equal_nan=True):
                    problems.append(f"{name}/{key}: max |diff| {np.max(np.abs(va - vb)):.3e}")
            else:
                scale = max(float(np.max(np.abs(va))), 1e-300)
                diff = float(np.max(np.abs(va - vb))) / scale if va.size else 0.0
                if diff > tolerance:
                    problems.append(f"{name}/{key}: relative diff {diff:.3e}")
    return problems


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--reference", required=True, help="sphsim of the reference (parent) build")
    parser.add_argument("--candidate", default=shutil.which("sphsim") or "sphsim", help="sphsim under test")
    parser.add_argument("--steps", type=int, default=60, help="steps each case runs (default 60)")
    parser.add_argument("--tolerance", type=float, default=0.0, help="relative tolerance (default 0: bitwise)")
    parser.add_argument("--cases", nargs="*", help="case files (default: every cases/*.nml)")
    parser.add_argument("--json", type=Path, help="write the summary here")
    args = parser.parse_args(argv)

    paths = [Path(c) for c in args.cases] if args.cases else sorted((ROOT / "cases").glob("*.nml"))
    summary = {"reference": args.reference, "candidate": args.candidate, "steps": args.steps,
               "tolerance": args.tolerance, "cases": {}}
    failures = 0
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for path in paths:
            short = shortened_case(path, args.steps, tmp)
            ra = run(args.reference, short, tmp / "a.h5")
            rb = run(args.candidate, short, tmp / "b.h5")
            record = {"reference_s": round(ra[1], 2), "candidate_s": round(rb[1], 2),
                      "exit": [ra[0], rb[0]]}
            if ra[0] != rb[0]:
                problems = [f"exit status {ra[0]} against {rb[0]}: {ra[2]} | {rb[2]}"]
            elif not (tmp / "a.h5").exists():
                problems = [] if ra[0] == rb[0] else ["no results"]
            else:
                problems = compare(tmp / "a.h5", tmp / "b.h5", args.tolerance)
            record["problems"] = problems
            record["equal"] = not problems
            failures += bool(problems)
            summary["cases"][path.name] = record
            state = "equal" if not problems else "DIFFER: " + "; ".join(problems[:3])
            print(f"{path.name:34s} {ra[1]:7.1f} s {rb[1]:7.1f} s  {state}", flush=True)
            for name in ("a.h5", "b.h5", "a.xmf", "b.xmf"):
                (tmp / name).unlink(missing_ok=True)
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    print(f"{len(paths) - failures} of {len(paths)} cases agree")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
