"""A case built in Python from nothing: a 2D rubber block dropped onto a rigid floor (a mirror
plane), run, and its bounce measured. No case file is read.

    python examples/case_from_python.py [--out DIR] [--small]

--small uses 5 particles across instead of 10 (about a second).
"""
import argparse
from pathlib import Path

import numpy as np

import pysph_fortran as pf


def rubber_block(across, drop_speed=2.0):
    size = 0.02
    spacing = size / across
    case = pf.Case(
        run={"name": "rubber_block", "dimension": 2, "t_end": 0.012, "cfl": 0.3,
             "output_interval": 0.0005},
        sph={"search": "cell_list", "artificial_stress": 0.3},
    )
    rubber = case.add_material(model="elastic", reference_density=1000.0,
                               youngs_modulus=1.0e6, poisson_ratio=0.3)
    # the block's lowest particles sit half a spacing above the floor at y = 0
    case.add_particles(shape="rectangle", x_min=[0.0, 0.0], x_max=[size, size], spacing=spacing,
                       offset=0.5, density=1000.0, velocity=[0.0, -drop_speed],
                       material=rubber["id"])
    case.add_wall(point=[0.0, 0.0], normal=[0.0, 1.0])   # the rigid frictionless floor
    return case


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("block"), help="folder for the results")
    parser.add_argument("--small", action="store_true", help="5 particles across")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    case = rubber_block(5 if args.small else 10)
    case.check()
    case.write(args.out / "rubber_block.nml")          # the same case as a file, for sphsim
    with pf.run(case, out=args.out / "rubber_block.h5") as results:
        vy = np.array([results.frame(k)["vy"].mean() for k in range(len(results))])
        low = min(results.frame(k)["y"].min() for k in range(len(results)))
        print(results.summary().splitlines()[0])
    print(f"mean vertical velocity: {vy[0]:+.3f} m/s before, {vy[-1]:+.3f} m/s after the bounce")
    print(f"lowest particle centre: {low * 1000:.2f} mm above the floor")
    return vy


if __name__ == "__main__":
    main()
