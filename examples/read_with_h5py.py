"""Reading results with plain h5py, without pysph_fortran, and opening them in ParaView.

    python examples/read_with_h5py.py RESULTS.h5
    python examples/read_with_h5py.py --run     # runs cases/shock_tube.nml first (about a second)

The file is HDF5 in the H5Part layout: one group /Step#k per frame, with the attribute TimeValue
and one dataset per field; /case holds the case, /run the status and timings (docs/results.md).

In ParaView (5.x), with RESULTS.xmf beside RESULTS.h5:
  1. File > Open, choose RESULTS.xmf, reader "XDMF Reader", Apply.
  2. In the toolbar choose the colouring field (rho, p, velocity, stress, ...), and
     Representation "Points" (Point Gaussian for larger spheres).
  3. The time controls step through the frames; velocity is a vector (Glyph filter for arrows),
     stress a symmetric tensor (Tensor Glyph, or its components).
"""
import argparse
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np


def frames(f):
    """The frame groups in time order (Step#10 after Step#9)."""
    return sorted((name for name in f if name.startswith("Step#")), key=lambda name: int(name[5:]))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="?", type=Path, default=Path("shock_tube.h5"))
    parser.add_argument("--run", action="store_true", help="run the shipped shock tube first")
    args = parser.parse_args(argv)
    if args.run:
        case = Path(__file__).resolve().parents[1] / "cases" / "shock_tube.nml"
        sphsim = Path(sys.executable).parent / "sphsim"
        subprocess.run([str(sphsim), str(case), "-o", str(args.results), "--quiet"], check=True)

    with h5py.File(args.results, "r") as f:
        run = f["run"].attrs
        status = run["status"]
        status = status.decode() if isinstance(status, bytes) else str(status)   # stored as bytes
        print(f"status {status}, {len(frames(f))} frames, {run['wall_total']:.2f} s wall time")
        for name in frames(f):
            step = f[name]
            rho = step["rho"][()]
            print(f"{name:8s} t = {step.attrs['TimeValue']:.3f} s  {rho.size} particles  "
                  f"rho {rho.min():.3f} .. {rho.max():.3f}")
        last = f[frames(f)[-1]]
        fields = sorted(last)
        print("fields:", ", ".join(fields))
        mass = last["mass"][()]
        print(f"total mass {np.sum(mass):.6f}")
    return fields


if __name__ == "__main__":
    main()
