"""Advice on the leanest model form of a case, its estimated run time, and unneeded physics.

:func:`advise` looks at a case's geometry and loads and says which cheaper model form gives the
same answer (exactly, by a symmetry) or nearly the same (with the condition under which it
holds):

* 3D with rotational symmetry about z (every generator a ``cylinder`` on one axis, velocities,
  gravity, mirror planes and wall normals along that axis) -> axisymmetric (r, z), exact;
* 3D long prism (``box`` generators much longer in x or y than across, nothing varying or
  moving along that direction) -> 2D plane strain, approximate (exact between mirror planes
  at both ends);
* 2D strip in which nothing varies along y -> 1D, approximate (exact between mirror planes at
  both sides of the strip).

Every form's run time is estimated from a cost model calibrated by the committed benchmarks::

    seconds = particles x neighbours per particle x steps x (seconds per pair-step)

Particle counts are exact: the solver creates the particles of each form (no output file).
Neighbours follow from the kernel support and h / spacing; steps from t_end and the CFL time
step of the initial state (the solver's own rule, ``fortran/src/integrate/time_step.f90``) or
the fixed dt / n_steps.  The seconds per pair-step come from ``bench/results/*.json`` when the
source tree is at hand and otherwise from :data:`FALLBACK_CALIBRATION`, which holds the same
numbers (``tests/test_advise.py`` checks that they still agree).

It also warns about settings that cost time or change the answer without the case needing them.
"""

from __future__ import annotations

import bisect
import copy
import json
import math
import textwrap
from pathlib import Path

from .case import Case, parameter_default
from .errors import CaseError, load_api, raise_for_status
from .materials import models_where

__all__ = ["advise", "format_advice", "calibration_from_benchmarks", "FALLBACK_CALIBRATION",
           "estimate_seconds", "neighbours_per_particle"]

#: Kernel support radius in units of h (fortran/src/kernel/kernel.f90: cubic spline and
#: Wendland C2 vanish at 2h, the quintic spline at 3h).
KERNEL_SUPPORT = {"cubic_spline": 2.0, "quintic_spline": 3.0, "wendland_c2": 2.0}

#: The benchmark cases whose timings calibrate the model all use the cubic spline with
#: h = 1.3 spacing (cases/taylor_bar_3d.nml, taylor_bar_axisymmetric.nml, oscillating_plate_2d.nml).
_BENCH_KERNEL, _BENCH_H_OVER_DX = "cubic_spline", 1.3

#: Where the committed benchmark results live in a source checkout (bench/ is not installed).
BENCH_RESULTS = Path(__file__).resolve().parent.parent / "bench" / "results"

#: Measured constants, used when bench/results is not at hand.  Derived by
#: :func:`calibration_from_benchmarks` from the committed files (rounded to 4 digits):
#:
#: * ``pair_step[(3, threads)]``: bench/results/taylor_bar.json, every row of "runs" (3D Taylor
#:   bar, 60 steps after impact, solver phase timers): us_per_particle_step / 73.6 neighbours;
#: * ``pair_step[(2, 2)]``: bench/results/taylor_axisymmetric.json, the "runs" rows with
#:   form = "axisymmetric" (full runs, 2 threads): wall_seconds / (particles x steps) / 21.2;
#: * ``pair_step[(2, 1)]``: bench/results/oscillating_plate.json, the "runs" rows of the updated
#:   formulation (``formulation`` "updated" or absent) with correction = "none" (full runs, one
#:   thread each, two at a time): same rule;
#: * ``correction``: the same file, geometric mean over "across" of the time per particle-step
#:   with the linear / quadratic gradient correction over that without;
#: * ``direct_pair_test[threads]``: bench/results/search.json, "lattice" row of the direct
#:   search at the largest n: full seconds / (n^2 / 2) candidate pairs.
#:
#: Each pair_step entry is a list of (particles, seconds per pair-step), interpolated in log(N).
#: The 2D rows for one and for two threads come from different cases (an elastic plate run one
#: thread per job, two jobs sharing the machine; an axisymmetric von Mises bar on two threads),
#: so their ratio is not a measured thread speed-up: for small 2D cases the two-thread estimate
#: can come out slower.
FALLBACK_CALIBRATION = {
    "pair_step": {
        (3, 1): [(2208, 2.589e-08), (4640, 2.516e-08), (10706, 2.566e-08), (28416, 2.619e-08)],
        (3, 2): [(2208, 1.567e-08), (4640, 1.534e-08), (10706, 1.533e-08), (28416, 1.450e-08)],
        (2, 1): [(468, 8.684e-08), (1300, 1.220e-07), (2548, 8.779e-08)],
        (2, 2): [(240, 1.056e-07), (424, 9.017e-08), (814, 8.186e-08), (1712, 6.080e-08),
                 (3840, 5.979e-08)],
    },
    "correction": {"none": 1.0, "linear": 2.354, "quadratic": 3.395},
    "direct_pair_test": {1: 9.160e-09, 2: 4.928e-09},
    "source": "constants in pysph_fortran/advise.py, copied from bench/results/*.json",
}

#: Below this many particles the search method hardly matters (bench/results/search.json: the
#: direct search at n = 1000 takes 5 ms, about 4 times the cell list).
_DIRECT_WARN_MIN_EXTRA_SECONDS = 10.0
#: More output frames than this and writing them can dominate the run (each frame writes every
#: field of every particle to HDF5 and rewrites the XDMF sidecar).
_MAX_FRAMES = 2000
#: A box counts as long when it is this many times longer along one horizontal direction than
#: its largest cross-section size.
_LONG_RATIO = 5.0
_THREADS = (1, 2)


# -- cost model ------------------------------------------------------------------------------

def neighbours_per_particle(dimension: int, kernel: str, h_over_dx: float) -> float:
    """Particles inside the kernel support of a particle in a full lattice (itself included
    approximately): the support's length, area or volume over the lattice cell."""
    reach = KERNEL_SUPPORT.get(kernel, 2.0) * h_over_dx
    if dimension == 1:
        return 2.0 * reach
    if dimension == 2:
        return math.pi * reach**2
    return 4.0 / 3.0 * math.pi * reach**3


def _per_particle_step_to_pair_step(seconds_per_particle_step: float, dimension: int) -> float:
    return seconds_per_particle_step / neighbours_per_particle(dimension, _BENCH_KERNEL, _BENCH_H_OVER_DX)


def calibration_from_benchmarks(results_dir=BENCH_RESULTS) -> dict | None:
    """The cost-model constants read from the committed benchmark JSON in *results_dir*, by the
    rules given at :data:`FALLBACK_CALIBRATION`; ``None`` if a file is missing or unreadable."""
    folder = Path(results_dir)
    try:
        bar = json.loads((folder / "taylor_bar.json").read_text())
        axi = json.loads((folder / "taylor_axisymmetric.json").read_text())
        plate = json.loads((folder / "oscillating_plate.json").read_text())
        search = json.loads((folder / "search.json").read_text())
        pair_step = {}
        for threads in _THREADS:
            rows = [(r["nodes"], _per_particle_step_to_pair_step(1e-6 * r["us_per_particle_step"], 3))
                    for r in bar["runs"] if r["threads"] == threads and r.get("status") == "completed"]
            pair_step[(3, threads)] = sorted(rows)
        if axi.get("threads") != 2:
            return None
        pair_step[(2, 2)] = sorted(
            (r["particles"], _per_particle_step_to_pair_step(r["wall_seconds"] / (r["particles"] * r["steps"]), 2))
            for r in axi["runs"] if r["form"] == "axisymmetric")
        updated = [r for r in plate["runs"] if r.get("formulation", "updated") == "updated"]
        per_step = {(r["correction"], r["across"]): r["wall_seconds"] / (r["particles"] * r["steps"])
                    for r in updated}
        pair_step[(2, 1)] = sorted(
            (r["particles"], _per_particle_step_to_pair_step(per_step[("none", r["across"])], 2))
            for r in updated if r["correction"] == "none")
        correction = {"none": 1.0}
        for kind in ("linear", "quadratic"):
            ratios = [per_step[(kind, a)] / per_step[("none", a)]
                      for (c, a) in per_step if c == kind and ("none", a) in per_step]
            correction[kind] = math.exp(sum(math.log(q) for q in ratios) / len(ratios))
        direct = {}
        for threads in _THREADS:
            rows = [r for r in search["lattice"] if r.get("label") == "direct" and r.get("threads") == threads]
            largest = max(rows, key=lambda r: r["n"])
            direct[threads] = largest["full"] / (largest["n"] ** 2 / 2.0)
    except (OSError, ValueError, KeyError, TypeError, ZeroDivisionError):
        return None
    if any(not rows for rows in pair_step.values()):
        return None
    return {"pair_step": pair_step, "correction": correction, "direct_pair_test": direct,
            "source": f"{_display(folder)}/*.json"}


def _display(folder: Path) -> str:
    """A benchmark folder as the reader knows it: bench/results when it is the repository's."""
    return "bench/results" if folder.parts[-2:] == ("bench", "results") else str(folder)


def calibration(benchmarks=None) -> dict:
    """The cost-model constants: read from the benchmark JSON in the folder *benchmarks* when it
    is given (``pysph-fortran advise --benchmarks bench/results``), else the constants kept in
    this module (:data:`FALLBACK_CALIBRATION`, which a test holds to the committed benchmarks).
    Nothing is looked up implicitly, so the advice does not depend on the working directory."""
    if benchmarks is None:
        return FALLBACK_CALIBRATION
    folder = Path(benchmarks)
    constants = calibration_from_benchmarks(folder)
    if constants is None:
        raise CaseError(f"{folder}: no readable benchmark results (taylor_bar.json and the others of "
                        "bench/results) for the cost model")
    return constants


def _interpolate(rows, n: float) -> float:
    """Piecewise linear in log(N) through (N, value) rows; constant beyond the ends."""
    counts = [r[0] for r in rows]
    if n <= counts[0]:
        return rows[0][1]
    if n >= counts[-1]:
        return rows[-1][1]
    k = bisect.bisect_right(counts, n)
    (n0, v0), (n1, v1) = rows[k - 1], rows[k]
    t = (math.log(n) - math.log(n0)) / (math.log(n1) - math.log(n0))
    return v0 + t * (v1 - v0)


def seconds_per_pair_step(dimension: int, threads: int, particles: int, constants=None) -> float:
    """Calibrated seconds per pair-step; 1D has no benchmark and uses the 2D rows."""
    constants = constants or calibration()
    return _interpolate(constants["pair_step"][(max(dimension, 2), threads)], particles)


def estimate_seconds(particles: int, neighbours: float, steps: int, dimension: int, threads: int,
                     correction: str = "none", direct_searches_per_step: int = 0, constants=None) -> float:
    """Estimated wall seconds of a run: the pair work, times the gradient-correction factor,
    plus ``direct_searches_per_step`` all-pairs searches (N^2/2 tests each) per step."""
    constants = constants or calibration()
    pair_work = particles * neighbours * steps * seconds_per_pair_step(dimension, threads, particles, constants)
    pair_work *= constants["correction"].get(correction, 1.0)
    direct = direct_searches_per_step * steps * 0.5 * particles**2 * constants["direct_pair_test"][threads]
    return pair_work + direct


# -- reading the case ------------------------------------------------------------------------

def _vector(value, dimension: int, default=0.0) -> list:
    """A namelist vector as a list of *dimension* floats (missing components: the default)."""
    if value is None:
        items = []
    elif isinstance(value, (list, tuple)):
        items = list(value)
    else:
        items = [value]
    items = [default if v is None else float(v) for v in items[:dimension]]
    return items + [default] * (dimension - len(items))


def _load(case_or_path) -> tuple[Case, str]:
    """The case, with 'file' generators made absolute so that it can be written elsewhere."""
    if isinstance(case_or_path, Case):
        return case_or_path.copy(), case_or_path.name or "case"
    path = Path(case_or_path)
    if not path.is_file():
        raise CaseError(f"case file not found: {path}")
    case = Case.from_file(path)
    for group in case.particles:
        if str(group.get("shape", "")).lower() == "file" and group.get("file"):
            target = Path(group["file"])
            if not target.is_absolute():
                group["file"] = str((path.parent / target).resolve())
    return case, case.name or path.stem


def _check(case_or_path, case: Case) -> None:
    """Validate with the Fortran reader; a case file is read in place, so that its messages
    name the file and line."""
    if isinstance(case_or_path, Case):
        case.check()
        return
    status, message = load_api().api_check_case(str(case_or_path))
    raise_for_status(status, message)


def _without_reference(case: Case) -> Case:
    trimmed = case.copy()
    trimmed.reference = {}
    return trimmed


def _create(case: Case):
    """Create the case's particles in the solver (no output); return (count, state)."""
    from .simulation import Simulation

    sim = Simulation(_without_reference(case))
    try:
        return sim.info["n_particles"], sim.state()
    finally:
        sim.close()


def _generator_counts(case: Case) -> list[int]:
    """Particles made by each generator (each created on its own)."""
    counts = []
    for group in case.particles:
        single = _without_reference(case)
        single.particles = [copy.deepcopy(group)]
        counts.append(_create(single)[0])
    return counts


def _h_over_dx(case: Case, group: dict) -> float:
    h = float(group.get("h") or 0.0)
    spacing = float(group["spacing"])
    h_factor = case.sph.get("h_factor") or parameter_default("sph", "h_factor")
    return (h if h > 0 else float(h_factor) * spacing) / spacing


def _steps(case: Case, state, dimension: int) -> tuple[int, float]:
    """Number of steps and the (first) time step, by the solver's rules."""
    run = case.run
    t_end, n_steps, fixed_dt = float(run.get("t_end", 0) or 0), int(run.get("n_steps", 0) or 0), \
        float(run.get("dt", 0) or 0)
    if fixed_dt > 0:
        dt = fixed_dt
    else:
        # dt = cfl min_i min(h_i / (c_i + |v_i|), sqrt(h_i / |a_i|)); at the start a = gravity.
        axes = ["vx", "vy", "vz"][:dimension]
        limit = math.inf
        g = math.sqrt(sum(x * x for x in _vector(run.get("gravity"), dimension)))
        for i in range(len(state["h"])):
            speed = state["c"][i] + math.sqrt(sum(state[a][i] ** 2 for a in axes))
            h = state["h"][i]
            if speed > 0:
                limit = min(limit, h / speed)
            if g > 0:
                limit = min(limit, math.sqrt(h / g))
        dt = float(run.get("cfl") or parameter_default("run", "cfl")) * limit
    steps_by_time = math.ceil(t_end / dt * (1 - 1e-9)) if t_end > 0 and math.isfinite(dt) else None
    if n_steps > 0 and steps_by_time is not None:
        return min(n_steps, steps_by_time), dt
    return (n_steps if steps_by_time is None else steps_by_time), dt


def _describe_form(case: Case, label: str, exactness: str, reason: str, constants=None) -> dict:
    """Count, step and time one model form of the scene."""
    dimension = int(case.dimension)
    particles, state = _create(case)
    steps, dt = _steps(case, state, dimension)
    kernel = str(case.sph.get("kernel", "cubic_spline"))
    ratios = [_h_over_dx(case, g) for g in case.particles]
    if len(set(round(r, 9) for r in ratios)) > 1:
        counts = _generator_counts(case)
    else:
        counts = [1] * len(ratios)
    neighbours = sum(c * neighbours_per_particle(dimension, kernel, r) for c, r in zip(counts, ratios)) / sum(counts)
    correction = str(case.sph.get("gradient_correction", "none"))
    direct = (str(case.sph.get("search", "direct")) == "direct") + bool(case.sph.get("search_check", False))
    seconds = {str(t): estimate_seconds(particles, neighbours, steps, dimension, t, correction, direct,
                                        constants=constants)
               for t in _THREADS}
    return {"form": label, "dimension": dimension,
            "geometry": str(case.run.get("geometry", "cartesian")),
            "particles": int(particles), "neighbours": round(neighbours, 1), "steps": int(steps),
            "dt": dt, "seconds": seconds, "exactness": exactness, "reason": reason,
            "case_text": case.to_string()}


# -- symmetry checks -------------------------------------------------------------------------

def _close(a: float, b: float, scale: float) -> bool:
    return abs(a - b) <= 1e-9 * max(scale, 1e-300)


def _shape(group: dict) -> str:
    return str(group.get("shape", "")).lower()


def _axisymmetric_form(case: Case):
    """(alternative case, exactness, reason) for a 3D case symmetric about a z axis, or
    (None, None, why not)."""
    groups, dim = case.particles, 3
    others = [k + 1 for k, g in enumerate(groups) if _shape(g) != "cylinder"]
    if others:
        return None, None, (f"&particles group {others[0]} is a '{_shape(groups[others[0] - 1])}', "
                            "not a cylinder about the axis")
    centres = [_vector(g.get("centre"), dim) for g in groups]
    scale = max(float(g["radius"]) for g in groups)
    axis = centres[0][:2]
    for k, c in enumerate(centres):
        if not (_close(c[0], axis[0], scale) and _close(c[1], axis[1], scale)):
            return None, None, f"the cylinders do not share one axis (group {k + 1} is off it)"
    for k, g in enumerate(groups):
        v = _vector(g.get("velocity"), dim)
        if v[0] != 0 or v[1] != 0:
            return None, None, f"&particles group {k + 1} moves across the axis (velocity {v})"
        if g.get("wall") and any(_vector(g.get("wall_normal"), dim)[:2]):
            return None, None, f"wall particles of group {k + 1} have a normal across the axis"
    gravity = _vector(case.run.get("gravity"), dim)
    if gravity[0] or gravity[1]:
        return None, None, f"gravity {gravity} is not along the axis"
    for k, w in enumerate(case.walls):
        if any(_vector(w.get("normal"), dim)[:2]):
            return None, None, f"&wall {k + 1} is not normal to the axis"

    alt = case.copy()
    alt.run["dimension"] = 2
    alt.run["geometry"] = "axisymmetric"
    if "gravity" in alt.run:
        alt.run["gravity"] = [0.0, gravity[2]]
    notes = []
    if "domain_min" in alt.run or "domain_max" in alt.run:
        lo, hi = _vector(alt.run.get("domain_min"), dim), _vector(alt.run.get("domain_max"), dim)
        reach = min(axis[0] - lo[0], hi[0] - axis[0], axis[1] - lo[1], hi[1] - axis[1])
        alt.run["domain_min"], alt.run["domain_max"] = [0.0, lo[2]], [max(reach, 0.0), hi[2]]
        notes.append("the domain box becomes a cylinder of its smallest half-width")
    if str(alt.sph.get("density", "summation")) != "continuity":
        alt.sph["density"] = "continuity"   # the reader requires it for rings
        notes.append("the axisymmetric form needs continuity density")
    alt.particles = []
    for g, c in zip(groups, centres):
        ring = {k: v for k, v in g.items() if k not in ("shape", "centre", "radius", "inner_radius", "length")}
        ring["shape"] = "rectangle"
        ring["x_min"] = [float(g.get("inner_radius", 0.0) or 0.0), c[2]]
        ring["x_max"] = [float(g["radius"]), c[2] + float(g["length"])]
        if "velocity" in g:
            ring["velocity"] = [0.0, _vector(g["velocity"], dim)[2]]
        if "wall_normal" in g:
            ring["wall_normal"] = [0.0, _vector(g["wall_normal"], dim)[2]]
        alt.particles.append(ring)
    alt.walls = [{"point": [0.0, _vector(w.get("point"), dim)[2]], "normal": [0.0, _vector(w["normal"], dim)[2]]}
                 for w in case.walls]
    exactness = "approximate" if any("domain" in n for n in notes) else "exact"
    reason = ("rotational symmetry about the cylinders' axis: every generator is a cylinder on one "
              "axis, velocities" + (", gravity" if gravity[2] else "") + (" and mirror planes" if case.walls else "")
              + " are along it, so the solution does not depend on the angle; the (r, z) rings solve the "
              "same equations (differences are discretisation only)")
    if notes:
        reason += "; " + "; ".join(notes)
    return alt, exactness, reason


def _box(group: dict, dim: int):
    return _vector(group.get("x_min"), dim), _vector(group.get("x_max"), dim)


def _mirrors_at_both_ends(walls, axis: int, lo: float, hi: float, dim: int, tolerance: float) -> bool:
    """Whether &wall mirror planes normal to *axis* close both ends lo and hi."""
    low = high = False
    for w in walls:
        n, p = _vector(w.get("normal"), dim), _vector(w.get("point"), dim)
        if any(n[k] for k in range(dim) if k != axis):
            continue
        if n[axis] > 0 and abs(p[axis] - lo) <= tolerance:
            low = True
        if n[axis] < 0 and abs(p[axis] - hi) <= tolerance:
            high = True
    return low and high


def _uniform_direction(case: Case, shape: str, axis: int, dim: int):
    """Why the case is not uniform along *axis* (a string), or None if it is: every generator a
    *shape* over the same range along it, nothing moving, pushed or walled across it."""
    groups = case.particles
    for k, g in enumerate(groups):
        if _shape(g) != shape:
            return f"&particles group {k + 1} is a '{_shape(g)}', not a {shape} spanning the domain"
    lo0, hi0 = _box(groups[0], dim)
    span = hi0[axis] - lo0[axis]
    for k, g in enumerate(groups):
        lo, hi = _box(g, dim)
        if not (_close(lo[axis], lo0[axis], span) and _close(hi[axis], hi0[axis], span)):
            return f"&particles group {k + 1} does not span the same range along {'xyz'[axis]}"
        if _vector(g.get("velocity"), dim)[axis]:
            return f"&particles group {k + 1} moves along {'xyz'[axis]}"
        if g.get("wall") and _vector(g.get("wall_normal"), dim)[axis]:
            return f"wall particles of group {k + 1} have a normal with a {'xyz'[axis]} component"
    if _vector(case.run.get("gravity"), dim)[axis]:
        return f"gravity has a {'xyz'[axis]} component"
    for k, w in enumerate(case.walls):
        n = _vector(w.get("normal"), dim)
        if n[axis] and any(n[j] for j in range(dim) if j != axis):
            return f"&wall {k + 1} is oblique to {'xyz'[axis]}"
    return None


def _project(case: Case, keep: list, shape: str) -> Case:
    """The case in the coordinates *keep* (indices of the axes that remain), generators as *shape*."""
    dim = int(case.dimension)
    pick = lambda v: [_vector(v, dim)[k] for k in keep]   # noqa: E731 - a one-line projection
    alt = case.copy()
    alt.run["dimension"] = len(keep)
    for key in ("gravity", "domain_min", "domain_max"):
        if key in alt.run:
            alt.run[key] = pick(alt.run[key])
    for g in alt.particles:
        g["shape"] = shape
        for key in ("x_min", "x_max", "velocity", "wall_normal"):
            if key in g:
                g[key] = pick(g[key])
    dropped = [k for k in range(dim) if k not in keep]
    alt.walls = [{"point": pick(w.get("point")), "normal": pick(w["normal"])} for w in case.walls
                 if not any(_vector(w["normal"], dim)[k] for k in dropped)]
    return alt


def _plane_strain_form(case: Case):
    """A long prismatic 3D box scene as 2D plane strain, or (None, None, why not)."""
    dim = 3
    material = [g for g in case.particles if not g.get("wall")]
    if not material or any(_shape(g) != "box" for g in case.particles):
        return None, None, "not every generator is a box, so the scene is not a prism"
    lows = [min(_box(g, dim)[0][k] for g in material) for k in range(dim)]
    highs = [max(_box(g, dim)[1][k] for g in material) for k in range(dim)]
    sizes = [h - l for l, h in zip(lows, highs)]
    why = "no horizontal direction is much longer than the cross-section"
    for axis in (0, 1):
        across = max(sizes[k] for k in range(dim) if k != axis)
        if sizes[axis] < _LONG_RATIO * across:
            continue
        why = _uniform_direction(case, "box", axis, dim)
        if why:
            continue
        keep = [k for k in range(dim) if k != axis]
        alt = _project(case, keep, "rectangle")
        tolerance = max(float(g["spacing"]) for g in case.particles)
        name = "xyz"[axis]
        if _mirrors_at_both_ends(case.walls, axis, lows[axis], highs[axis], dim, tolerance):
            return alt, "exact", (f"translational symmetry along {name}: the prism is uniform along {name} "
                                  f"and mirror planes at both ends hold the strain along {name} at zero")
        return alt, "approximate", (
            f"the box is {sizes[axis] / across:.0f} times longer along {name} than across and nothing "
            f"varies along {name}; plane strain holds away from its free ends (more than a few "
            f"cross-section sizes), where the strain along {name} is nearly zero; exact only between "
            f"mirror planes at both ends")
    return None, None, why


def _one_dimensional_form(case: Case):
    """A 2D strip uniform along y as a 1D case, or (None, None, why not)."""
    dim = 2
    if str(case.run.get("geometry", "cartesian")) == "axisymmetric":
        return None, None, "axisymmetric: x is the radius, so the rings are not a uniform strip"
    why = _uniform_direction(case, "rectangle", 1, dim)
    if why:
        return None, None, why
    lo, hi = _box(case.particles[0], dim)
    alt = _project(case, [0], "line")
    tolerance = max(float(g["spacing"]) for g in case.particles)
    if _mirrors_at_both_ends(case.walls, 1, lo[1], hi[1], dim, tolerance):
        return alt, "exact", ("translational symmetry along y: the strip is uniform along y and mirror "
                              "planes close both of its sides")
    return alt, "approximate", (
        f"nothing varies along y (every generator spans y = {lo[1]:g} .. {hi[1]:g}, velocities and "
        "gravity along x); but the strip's sides are free surfaces, where the material can expand "
        "sideways and the kernel sums are cut, so 2D matches 1D only in the middle of the strip and "
        "until the side release reaches it; 1D is the strip between mirror planes")


# -- warnings --------------------------------------------------------------------------------

def _warnings(case: Case, current: dict, constants=None) -> list[str]:
    """Settings that cost time or change the answer without the case needing them."""
    found = []
    sph, run = case.sph, case.run
    n, steps, dim = current["particles"], current["steps"], current["dimension"]
    correction = str(sph.get("gradient_correction", "none"))
    base = estimate_seconds(n, current["neighbours"], steps, dim, 1, correction, constants=constants)
    direct_one = estimate_seconds(n, 0.0, steps, dim, 1, "none", 1, constants=constants)
    search = str(sph.get("search", "direct"))
    if search == "direct" and direct_one >= _DIRECT_WARN_MIN_EXTRA_SECONDS:
        given = "" if "search" in sph else " (the default: &sph gives no search)"
        found.append(
            f"search = 'direct'{given} tests all {n * (n - 1) // 2:,} pairs every step: about "
            f"{(base + direct_one) / base:.1f} x the run time with search = 'cell_list' "
            f"({base + direct_one:.3g} s against {base:.3g} s on one thread)")
    if sph.get("search_check"):
        found.append(
            f"search_check = .true. runs a direct search every step to check the pair list (a test "
            f"option): about {direct_one:.3g} s more on one thread "
            f"({(base + direct_one) / base:.1f} x the run time without it)")
    models = {str(m.get("model", "")) for m in case.materials}
    strength = any(m in models_where(strength=True) for m in models)
    if not strength and float(sph.get("artificial_stress", 0) or 0) > 0:
        found.append("artificial_stress acts on the stress of solids (tensile instability); this case "
                     "has only gas, so the solver ignores it")
    if not strength and correction != "none":
        found.append(f"gradient_correction = '{correction}' corrects the velocity gradient and momentum "
                     "equation of solids only; this case has only gas, so it has no effect")
    damping, damping_time = float(run.get("damping", 0) or 0), float(run.get("damping_time", 0) or 0)
    t_end = float(run.get("t_end", 0) or 0)
    if damping > 0 and (damping_time <= 0 or (t_end > 0 and damping_time >= t_end)):
        found.append(f"damping = {damping:g} 1/s acts for the whole run: waves, rebound and flow are "
                     "damped away and the result is a settled (quasi-static) state; if the damping is "
                     "only meant to settle the body first, set damping_time")
    if run.get("allow_unstable"):
        found.append("allow_unstable = .true. runs a fixed dt past the CFL limit (for stability "
                     "studies); the results of such a run are not to be trusted")
    interval = float(run.get("output_interval", 0) or 0)
    if interval > 0:
        span = t_end if t_end > 0 else steps * current["dt"]
        frames = min(int(span / interval), steps)
        if frames > _MAX_FRAMES:
            found.append(f"output_interval = {interval:g} s writes about {frames:,} frames of every "
                         f"particle; writing them may cost more than the {steps:,} steps")
    return found


# -- the advice ------------------------------------------------------------------------------

def advise(case_or_path, benchmarks=None) -> dict:
    """Advice for a case (a :class:`Case` or a case file path).

    Returns a JSON-serialisable dict: ``case`` (name), ``forms`` (the case as given first, then
    each cheaper form: ``form``, ``dimension``, ``geometry``, ``particles``, ``neighbours``,
    ``steps``, ``dt``, ``seconds`` per thread count ("1", "2"), ``exactness``, ``reason``,
    ``speedup`` over the case as given, and ``case_text``, the namelist of that form),
    ``leanest`` (True when no cheaper form was found), ``not_cheaper`` (why each candidate form
    does not apply), ``warnings`` and ``calibration`` (where the constants came from: the folder
    *benchmarks* of benchmark JSON when given, else the constants of this module).
    Raises :class:`CaseError` for a case the reader refuses.
    """
    case, name = _load(case_or_path)
    _check(case_or_path, case)
    dim = int(case.dimension)
    geometry = str(case.run.get("geometry", "cartesian"))
    label = {1: "1D", 2: "2D axisymmetric" if geometry == "axisymmetric" else "2D plane strain", 3: "3D"}[dim]
    constants = calibration(benchmarks)
    current = _describe_form(case, label, "as given", "the case as written", constants)
    candidates = []
    if dim == 3:
        candidates = [("2D axisymmetric", _axisymmetric_form), ("2D plane strain", _plane_strain_form)]
    elif dim == 2:
        candidates = [("1D", _one_dimensional_form)]
    forms, not_cheaper = [current], {}
    for form_label, build in candidates:
        alt, exactness, reason = build(case)
        if alt is None:
            not_cheaper[form_label] = reason
            continue
        alt.run["name"] = f"{case.name or name}_{form_label.split()[-1].lower()}"
        form = _describe_form(alt, form_label, exactness, reason, constants)
        forms.append(form)
    for form in forms:
        form["speedup"] = {t: current["seconds"][t] / form["seconds"][t] for t in current["seconds"]}
    return {"case": name, "forms": forms, "leanest": len(forms) == 1, "not_cheaper": not_cheaper,
            "warnings": _warnings(case, current, constants), "calibration": constants["source"]}


def _seconds(value: float) -> str:
    if value < 60:
        return f"{value:.3g} s"
    if value < 3600:
        return f"{value / 60:.3g} min"
    return f"{value / 3600:.3g} h"


def _wrap(text: str, indent: str = "", width: int = 96) -> list[str]:
    return textwrap.wrap(text, width, initial_indent=indent, subsequent_indent=indent + "  ")


def format_advice(advice: dict) -> str:
    """The advice as text for a terminal."""
    lines = [f"case {advice['case']}"]
    header = f"  {'form':<17} {'particles':>9} {'neighbours':>10} {'steps':>8} {'1 thread':>10} {'2 threads':>10}  speed-up (2 threads)"
    lines += ["", "Model forms (estimated run time):", header]
    for f in advice["forms"]:
        lines.append(f"  {f['form']:<17} {f['particles']:>9,} {f['neighbours']:>10.1f} {f['steps']:>8,} "
                     f"{_seconds(f['seconds']['1']):>10} {_seconds(f['seconds']['2']):>10}  "
                     f"{f['speedup']['2']:.3g} x")
    lines.append("")
    if advice["leanest"]:
        lines.append(f"Already the leanest form ({advice['forms'][0]['form']}).")
        for form, why in advice["not_cheaper"].items():
            lines += _wrap(f"not {form}: {why}", "  ")
        if not advice["not_cheaper"]:
            lines.append("  1D has no cheaper form.")
    else:
        for f in advice["forms"][1:]:
            lines += _wrap(f"{f['form']}: {f['exactness']} - {f['reason']}.")
            lines.append(f"  estimated {f['speedup']['2']:.3g} x cheaper ({_seconds(f['seconds']['2'])} "
                         f"against {_seconds(advice['forms'][0]['seconds']['2'])} on 2 threads)")
        for form, why in advice["not_cheaper"].items():
            lines += _wrap(f"Not {form}: {why}.")
    lines.append("")
    if advice["warnings"]:
        lines.append("Warnings:")
        for warning in advice["warnings"]:
            lines += _wrap(f"- {warning}", "  ")
    else:
        lines.append("No unneeded physics or costly settings found.")
    lines.append("")
    lines += _wrap("Estimates: particles x neighbours x steps x seconds per pair-step, calibrated by "
                   f"the benchmarks ({advice['calibration']}); steps from the initial CFL step, so a run "
                   "whose sound speed rises under compression takes more.")
    return "\n".join(lines) + "\n"
