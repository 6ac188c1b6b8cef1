"""What holds the axisymmetric silo's discharge back: the rings next to the axis are
unstable at low artificial viscosity, and the viscosity that holds them (alpha 0.5) also holds
back the flow.

    python bench/axis_stability.py [--discharge] [--out bench/results]

Part 1 (about 1 minute): an elastic column (the pellets' K = 32 MPa, G = 7 MPa, 2260 kg/m3;
0.3 m radius, 0.6 m high, 0.01 m spacing) resting on a mirror floor inside a mirror wall under
gravity, for 20 ms, in axisymmetric form and as a plane column (a mirror at x = 0 standing in for
the axis), at alpha 0, 0.05, 0.2 and 0.5, and the rings at alpha 0.5 and 1 with the viscosity on
reconstructed velocities (viscosity_reconstruction). Records the largest radial speed every millisecond and
the growth rate fitted to its logarithm while it grows from 1e-4 to 1 m/s. A column at rest under
its own weight should stay at rest: the plane column does, the rings do not below alpha 0.5.
Part 2 (--discharge, about 20 minutes): a small silo (0.3 m radius, 0.6 m fill, 0.2 m outlet,
0.01 m rings, the Krieg pellets of cases/silo_axisymmetric.nml, wall friction 0.3, gate opened
at 0.5 s, 1.5 s run) at alpha 0.5, 0.2, 0.1, 0.05 and 0: its discharge rate from 0.8 s on
against Beverloo's, and the radial speed noise in the settled fill before the gate opens.
Writes OUT/axis_stability.json.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

ALPHAS = (0.0, 0.05, 0.2, 0.5)
RECONSTRUCTED_ALPHAS = (0.5, 1.0)      # viscosity_reconstruction: the silo case's alpha 1 and half of it
DISCHARGE_ALPHAS = (0.5, 0.2, 0.1, 0.05, 0.0)
RADIUS, HEIGHT, SPACING = 0.3, 0.6, 0.01

MATERIAL_ELASTIC = """&material
  id = 1
  model = 'elastic'
  reference_density = 2260.0
  bulk_modulus = 32.0e6
  shear_modulus = 7.0e6
/"""

# cases/silo_axisymmetric.nml's pellets (thesis Paper A Table 1)
MATERIAL_KRIEG = """&material
  id = 1
  model = 'krieg'
  reference_density = 2260.0
  bulk_modulus = 32.0e6
  shear_modulus = 7.0e6
  yield_a0 = 0.0
  yield_a1 = 7.8e3
  yield_a2 = 0.3164
  loading_strain = 0.0, 0.0105, 0.0180
  loading_pressure = 0.0, 240.0e3, 480.0e3
  pressure_cutoff = 0.0
/"""


def header(geometry, alpha, t_end, interval, domain_min, domain_max, search="cell_list", reconstruction=False):
    return f"""&run
  name = 'axis_stability'
  dimension = 2
  geometry = '{geometry}'
  t_end = {t_end}
  cfl = 0.3
  output_interval = {interval}
  gravity = 0.0, -9.81
  damping = 20.0
  damping_time = 0.45
  domain_min = {domain_min[0]}, {domain_min[1]}
  domain_max = {domain_max[0]}, {domain_max[1]}
/
&sph
  kernel = 'cubic_spline'
  density = 'continuity'
  search = '{search}'
  h_factor = 1.2
  alpha = {alpha}
  beta = 0.0
  viscosity_reconstruction = {'.true.' if reconstruction else '.false.'}
/
"""


def column_case(geometry, alpha, reconstruction=False):
    """The elastic column on a mirror floor inside a mirror wall (and a mirror at x = 0 for the
    plane column: the axis's counterpart)."""
    text = header(geometry, alpha, 0.02, 0.001, (0.0, -0.1), (RADIUS + 0.1, HEIGHT + 0.2),
                  reconstruction=reconstruction)
    text += MATERIAL_ELASTIC + f"""
&particles
  shape = 'rectangle'
  x_min = 0.0, 0.0
  x_max = {RADIUS}, {HEIGHT}
  spacing = {SPACING}
  density = 2260.0
/
&wall
  point = 0.0, 0.0
  normal = 0.0, 1.0
/
&wall
  point = {RADIUS}, 0.0
  normal = -1.0, 0.0
/
"""
    if geometry == "cartesian":
        text += "&wall\n  point = 0.0, 0.0\n  normal = 1.0, 0.0\n/\n"
    return text


def silo_case(alpha, outlet_radius=0.1, friction=0.3, reconstruction=False):
    """A small silo of wall particles: wall, floor, the outlet's inner face and top edge, gate."""
    dx, wall = SPACING, 3 * SPACING
    text = header("axisymmetric", alpha, 1.5, 0.05, (0.0, -0.3 - wall), (RADIUS + 2 * wall, HEIGHT + 1.0),
                  reconstruction=reconstruction)
    text += MATERIAL_KRIEG + "\n"
    blocks = [((0.0, 0.0), (RADIUS, HEIGHT), None, None),
              ((RADIUS, 0.0), (RADIUS + wall, HEIGHT + 4 * dx), "-1, 0", None),
              ((outlet_radius + dx, -wall), (RADIUS + wall, 0.0), "0, 1", None),
              ((outlet_radius, -wall), (outlet_radius + dx, -dx), "-1, 0", None),
              ((outlet_radius, -dx), (outlet_radius + dx, 0.0), "-1, 1", None),
              ((0.0, -wall), (outlet_radius, 0.0), "0, 1", 0.5)]
    for low, high, normal, open_time in blocks:
        text += (f"&particles\n  shape = 'rectangle'\n  x_min = {low[0]}, {low[1]}\n"
                 f"  x_max = {high[0]}, {high[1]}\n  spacing = {dx}\n  density = 2260.0\n")
        if normal is not None:
            text += f"  wall = .true.\n  wall_normal = {normal}\n  friction = {friction}\n"
        if open_time is not None:
            text += f"  open_time = {open_time}\n"
        text += "/\n"
    return text


def run(text, folder, name):
    from pysph_fortran.study import sphsim_path

    case, out = folder / f"{name}.nml", folder / f"{name}.h5"
    case.write_text(text)
    subprocess.run([str(sphsim_path()), str(case), "-o", str(out), "--quiet"], check=False,
                   env=dict(os.environ, OMP_NUM_THREADS="1"))
    return out


def growth(out):
    """Largest radial speed of the column per frame and its fitted growth rate [1/s]."""
    from pysph_fortran import Results

    with Results(out) as results:
        times = np.array([results.time(k) for k in range(len(results))])
        peak = np.array([np.abs(results.frame(k)["vx"]).max() for k in range(len(results))])
        status = results.status
    rising = (peak > 1e-4) & (peak < 1.0)
    rate = float(np.polyfit(times[rising], np.log(peak[rising]), 1)[0]) if rising.sum() >= 3 else None
    return {"status": status, "t_end": float(times[-1]), "peak_radial_speed": peak.tolist(),
            "times": times.tolist(), "growth_rate_per_s": rate, "final_peak_radial_speed": float(peak[-1])}


def discharge(out, outlet_radius=0.1):
    from pysph_fortran import Results
    from test_silo import beverloo_rate, discharged_mass

    with Results(out) as results:
        times = np.array([results.time(k) for k in range(len(results))])
        mass = discharged_mass(results)
        settled = int(np.nonzero(times < 0.5)[0][-1])
        frame = results.frame(settled)
        real = frame["type"] == 1
        noise = float(np.sqrt(np.mean(frame["vx"][real] ** 2)))
        status = results.status
    window = times >= 0.8
    rate = float(np.polyfit(times[window], mass[window], 1)[0]) if window.sum() >= 3 else None
    beverloo = beverloo_rate(2.0 * outlet_radius)
    return {"status": status, "t_end": float(times[-1]), "rate_kg_per_s": rate, "beverloo_kg_per_s": beverloo,
            "ratio": None if rate is None else rate / beverloo, "discharged_kg": float(mass[-1]),
            "settled_rms_radial_speed": noise}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--discharge", action="store_true", help="also the small silo's discharge sweep (~20 min)")
    parser.add_argument("--out", type=Path, default=HERE / "results")
    args = parser.parse_args()
    report = {"column": [], "discharge": []}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        variants = [(geometry, alpha, False) for geometry in ("axisymmetric", "cartesian") for alpha in ALPHAS]
        variants += [("axisymmetric", alpha, True) for alpha in RECONSTRUCTED_ALPHAS]
        for geometry, alpha, reconstruction in variants:
                row = {"geometry": geometry, "alpha": alpha, "viscosity_reconstruction": reconstruction,
                       **growth(run(column_case(geometry, alpha, reconstruction), folder,
                                    f"column_{geometry}_{alpha}_{reconstruction}"))}
                report["column"].append(row)
                print(f"column {geometry:12s} alpha {alpha:4.2f}{' reconstructed' if reconstruction else ''}: "
                      f"{row['status'][:40]:40s} "
                      f"peak radial speed {row['final_peak_radial_speed']:.2e} m/s, growth rate "
                      f"{row['growth_rate_per_s'] if row['growth_rate_per_s'] is None else round(row['growth_rate_per_s'])} 1/s",
                      flush=True)
        if args.discharge:
            for alpha in DISCHARGE_ALPHAS:
                row = {"alpha": alpha, **discharge(run(silo_case(alpha), folder, f"silo_{alpha}"))}
                report["discharge"].append(row)
                print(f"silo alpha {alpha:4.2f}: {row['status'][:40]:40s} rate {row['rate_kg_per_s']} kg/s, "
                      f"ratio to Beverloo {row['ratio']}, settled rms radial speed {row['settled_rms_radial_speed']:.2e}",
                      flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "axis_stability.json"
    if not args.discharge and path.exists():
        report["discharge"] = json.loads(path.read_text()).get("discharge", [])   # keep an earlier sweep
    path.write_text(json.dumps(report, indent=1) + "\n")
    print("wrote", path)


if __name__ == "__main__":
    main()
