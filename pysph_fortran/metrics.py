"""Error metrics: how far a finished run is from the reference its case declares.

A case names its metric in the ``&reference`` group (checked by the solver when the case is
read); :func:`evaluate` computes the measured value and the error from a results file:

``riemann_l1``
    mean absolute density error against the exact Riemann solution over ``window`` at the last
    frame (1-D shock tubes; the states come from the two particle generators).
``tip_period``
    period of the transverse displacement of the free end's mid-thickness particle, from the
    upward zero crossings about its mean (the oscillating plate); error ``|T / value - 1|``.
``length_ratio``
    final length over initial length along the impact axis (z in 3-D, the axial y in 2-D and
    axisymmetric cases), measured between the outer particle surfaces (the Taylor bar).
``runout_ratio``, ``height_ratio``
    a collapsed column's run-out over its initial width, and its final height at the wall over
    its initial height (the granular column collapse).

For the scalar metrics the error is the relative difference from ``value``.
"""

from __future__ import annotations

import math

import numpy as np

from .case import Case
from .results import Results

__all__ = ["METRICS", "VERSION", "evaluate", "measure", "reference_of"]

#: Changes whenever a metric's definition changes, so studies evaluate their kept runs again.
VERSION = 2

#: metric name -> what it measures (for messages and chart labels)
METRICS = {
    "riemann_l1": "L1 density error against the exact Riemann solution",
    "tip_period": "period of the tip displacement (s)",
    "length_ratio": "final / initial length",
    "runout_ratio": "run-out / initial width",
    "height_ratio": "final / initial height at the wall",
}


def reference_of(case: Case) -> dict:
    """The case's ``&reference`` group, or a ``ValueError`` saying it has none."""
    reference = {k: v for k, v in case.reference.items() if v is not None}
    if "metric" not in reference:
        raise ValueError(f"case {case.name!r} declares no &reference metric; one of: {', '.join(METRICS)}")
    if reference["metric"] not in METRICS:
        raise ValueError(f"unknown metric {reference['metric']!r}; one of: {', '.join(METRICS)}")
    return reference


def _material_spacing(case: Case) -> float:
    """Spacing of the first generator of free material (not walls, not fixed)."""
    for group in case.particles:
        if not group.get("wall") and not group.get("fixed"):
            return float(group["spacing"])
    return float(case.particles[0]["spacing"])


def _material(frame: dict) -> np.ndarray:
    return frame["type"] == 1


def _riemann_l1(results: Results, case: Case, reference: dict) -> float:
    from .riemann import shock_tube_exact

    exact = shock_tube_exact(case)
    if exact is None:
        raise ValueError("riemann_l1 needs a 1-D case with two ideal-gas generators (left and right states)")
    lo, hi = (float(v) for v in reference["window"])
    frame = results.frame(-1)
    order = np.argsort(frame["x"])
    # the integral form of riemann.l1_density_error: the particles' piecewise-linear density
    # against the exact one on a fine uniform grid over the window
    samples = np.linspace(lo, hi, 20001)
    interpolated = np.interp(samples, frame["x"][order], frame["rho"][order])
    difference = np.abs(interpolated - exact(samples, results.time(-1))["rho"])
    trapezoid = getattr(np, "trapezoid", None) or np.trapz   # numpy < 2 has only trapz
    return float(trapezoid(difference, samples) / (hi - lo))


def _tip_period(results: Results, case: Case, reference: dict) -> float:
    first = results.frame(0)
    free = _material(first)
    x, y, ids = first["x"][free], first["y"][free], first["id"][free]
    mid = 0.5 * (y.max() + y.min())
    tip_id = ids[np.argmin((x - x.max()) ** 2 + (y - mid) ** 2)]
    times, tip = [], []
    for k in range(len(results)):
        frame = results.frame(k)
        where = np.nonzero(frame["id"] == tip_id)[0]
        if where.size == 0:
            break
        times.append(results.time(k))
        tip.append(frame["y"][where[0]])
    t, d = np.array(times), np.array(tip) - np.mean(tip)
    ups = [t[i] - d[i] * (t[i + 1] - t[i]) / (d[i + 1] - d[i]) for i in range(len(d) - 1) if d[i] < 0.0 <= d[i + 1]]
    if len(ups) < 2:
        raise ValueError(f"the tip crossed its mean upward {len(ups)} time(s); a period needs two crossings")
    return float(np.diff(ups).mean())


def _axis(results: Results) -> str:
    return "z" if results.dimension == 3 else ("y" if results.dimension == 2 else "x")


def _length_ratio(results: Results, case: Case, reference: dict) -> float:
    spacing = _material_spacing(case)
    axis = _axis(results)
    length = lambda f: np.ptp(f[axis][_material(f)]) + spacing
    return float(length(results.frame(-1)) / length(results.frame(0)))


def _column(frame: dict, spacing: float, wall_x: float, floor_y: float):
    """Run-out from the side wall (the front, ignoring the outermost 0.2 % of particles) and
    height above the floor next to the wall (within two spacings), both to the particle surface."""
    real = _material(frame)
    x, y = frame["x"][real], frame["y"][real]
    run_out = np.percentile(x, 99.8) + 0.5 * spacing - wall_x
    at_wall = y[x - wall_x < 2.0 * spacing].max() + 0.5 * spacing - floor_y
    return run_out, at_wall


def _column_ratios(results: Results, case: Case):
    spacing = _material_spacing(case)
    first = results.frame(0)
    # the side wall and the floor: where the initial column's particle surfaces are
    wall_x = first["x"][_material(first)].min() - 0.5 * spacing
    floor_y = first["y"][_material(first)].min() - 0.5 * spacing
    _, height = _column(first, spacing, wall_x, floor_y)
    # the initial front: all particles, not the 99.8th percentile
    width = first["x"][_material(first)].max() + 0.5 * spacing - wall_x
    run_out, at_wall = _column(results.frame(-1), spacing, wall_x, floor_y)
    return run_out / width, at_wall / height


_MEASURES = {
    "riemann_l1": _riemann_l1,
    "tip_period": _tip_period,
    "length_ratio": _length_ratio,
    "runout_ratio": lambda r, c, ref: float(_column_ratios(r, c)[0]),
    "height_ratio": lambda r, c, ref: float(_column_ratios(r, c)[1]),
}


def measure(results: Results, metric: str, case: Case | None = None, options: dict | None = None) -> float:
    """The value of one metric of a finished run, whatever the case's ``&reference`` says;
    ``options`` are the metric's settings (``window`` for ``riemann_l1``)."""
    if metric not in _MEASURES:
        raise ValueError(f"unknown metric {metric!r}; one of: {', '.join(METRICS)}")
    case = case if case is not None else results.case
    value = _MEASURES[metric](results, case, dict(options or {}))
    if not math.isfinite(value):
        raise ValueError(f"{metric} is not finite ({value})")
    return float(value)


def evaluate(results: Results, case: Case | None = None) -> dict:
    """Measure a finished run against its case's reference.

    Returns ``{"metric", "measured", "reference", "error"}``: for ``riemann_l1`` the measured
    value is the L1 error itself (its reference is the exact solution, 0); otherwise the error is
    ``|measured / reference - 1|``.  Raises ``ValueError`` when the metric cannot be evaluated
    (e.g. too few oscillations recorded).
    """
    case = case if case is not None else results.case
    reference = reference_of(case)
    metric = reference["metric"]
    measured = _MEASURES[metric](results, case, reference)
    if not math.isfinite(measured):
        raise ValueError(f"{metric} is not finite ({measured})")
    if metric == "riemann_l1":
        return {"metric": metric, "measured": measured, "reference": 0.0, "error": measured}
    value = float(reference["value"])
    return {"metric": metric, "measured": measured, "reference": value, "error": abs(measured / value - 1.0)}
