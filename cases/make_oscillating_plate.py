"""Write the particles of cases/oscillating_plate_2d.nml: a plate L = 0.2 m long, H = 0.02 m
thick, clamped over 0.06 m at x < 0 (those particles are written to a second file and held
fixed), with the first bending mode of a clamped-free beam as initial transverse velocity
(Gray, Monaghan & Swift 2001, CMAME 190; docs/validation.md):

    v_y(x) = V_f c0 [M (cos kx - cosh kx) - N (sin kx - sinh kx)] / Q,   kL = 1.875104,
    M = sin kL + sinh kL,  N = cos kL + cosh kL,  Q = 2 (cos kL sinh kL - sin kL cosh kL),

with c0 = sqrt(K / rho). Run: python cases/make_oscillating_plate.py [--across 6] [--vf 0.01]
"""
import argparse
from pathlib import Path

import numpy as np

LENGTH, THICKNESS, CLAMP = 0.2, 0.02, 0.06
RHO, YOUNGS, POISSON = 1000.0, 2.0e6, 0.3975
KL = 1.875104


def mode_velocity(x, vf):
    bulk = YOUNGS / (3.0 * (1.0 - 2.0 * POISSON))
    c0 = np.sqrt(bulk / RHO)
    k = KL / LENGTH
    m = np.sin(KL) + np.sinh(KL)
    n = np.cos(KL) + np.cosh(KL)
    q = 2.0 * (np.cos(KL) * np.sinh(KL) - np.sin(KL) * np.cosh(KL))
    return vf * c0 * (m * (np.cos(k * x) - np.cosh(k * x)) - n * (np.sin(k * x) - np.sinh(k * x))) / q


def write(folder, across=6, vf=0.01):
    """Write plate and clamp particle files for `across` particles through the thickness."""
    dx = THICKNESS / across
    ys = (np.arange(across) + 0.5) * dx - 0.5 * THICKNESS
    plate_x = (np.arange(round(LENGTH / dx)) + 0.5) * dx
    clamp_x = -(np.arange(round(CLAMP / dx)) + 0.5) * dx
    px, py = np.meshgrid(plate_x, ys, indexing="ij")
    cx, cy = np.meshgrid(clamp_x[::-1], ys, indexing="ij")
    plate = np.column_stack([px.ravel(), py.ravel(), np.zeros(px.size), mode_velocity(px.ravel(), vf)])
    clamp = np.column_stack([cx.ravel(), cy.ravel()])
    folder = Path(folder)
    header = f"oscillating plate, {across} particles across, spacing {dx!r}, V_f = {vf}"
    np.savetxt(folder / "oscillating_plate_2d.plate", plate, header=header + ": x y vx vy")
    np.savetxt(folder / "oscillating_plate_2d.clamp", clamp, header=header + ": x y (held fixed)")
    return dx


#: The cases whose particle files this script writes (pysph-fortran study finds it by this).
CASES = ("oscillating_plate_2d",)


def refine(case, factor, folder):
    """The plate case with the spacing times `factor` (rounded to a whole number of particles
    through the thickness), its particle files written into `folder`."""
    across = max(2, round(THICKNESS / float(case.particles[0]["spacing"]) / factor))
    spacing = write(folder, across)
    for group, name in zip(case.particles, ("oscillating_plate_2d.plate", "oscillating_plate_2d.clamp")):
        group["spacing"] = spacing
        group["file"] = str(Path(folder).resolve() / name)
    return case


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--across", type=int, default=6, help="particles through the thickness (default 6)")
    parser.add_argument("--vf", type=float, default=0.01, help="velocity amplitude factor V_f (default 0.01)")
    parser.add_argument("--out", default=Path(__file__).resolve().parent, help="folder for the files")
    args = parser.parse_args()
    print("spacing", write(args.out, args.across, args.vf))
