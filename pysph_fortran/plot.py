"""Plots of results files, rendered off-screen with matplotlib's Agg backend.

* 1-D: four panels (density, velocity, pressure, internal energy against
  ``x``), optionally with an exact solution drawn behind the particles.
* 2-D: particle positions ``(x, y)`` coloured by a field.
* 3-D: the ``(x, z)`` projection (a side view; ``z`` is usually the vertical),
  drawn back to front so that particles with the smallest ``y`` are on top.

No pyplot state or GUI is involved, so this is safe in scripts and threads.
"""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .case import Case
from .results import Results

__all__ = ["plot_results", "shock_tube_exact", "SHOCK_TUBE_NAMES"]

#: Case names (``run.name``) that are always treated as shock tubes.
SHOCK_TUBE_NAMES = ("shock_tube", "sod")

# (particle field, exact-solution key, axis label) for the 1-D panels.
_PANELS_1D = (
    ("rho", "rho", "density"),
    ("vx", "u", "velocity"),
    ("p", "p", "pressure"),
    ("e", "e", "internal energy"),
)


def _marker_size(n: int) -> float:
    return float(np.clip(2.0e4 / max(n, 1), 1.0, 20.0))


def _values(data: dict, field: str) -> np.ndarray:
    """A stored field, or ``'speed'`` computed from the velocity components."""
    if field == "speed":
        return np.sqrt(sum(data[v] ** 2 for v in ("vx", "vy", "vz") if v in data))
    if field not in data:
        raise KeyError(f"no field {field!r} (available: {', '.join(sorted(data))}, speed)")
    return data[field]


def plot_results(results, path, frame: int = -1, field: str = "rho", exact=None):
    """Plot one frame of a results file to an image file and return *path*.

    Parameters
    ----------
    results:
        A :class:`Results` or the path of a results file.
    path:
        Output image; the format follows the suffix (``.png``, ``.pdf``...).
    frame:
        Frame index, negative counting from the end (``-1`` = last).
    field:
        Colour field of 2-D/3-D plots (any stored field, or ``'speed'``).
    exact:
        1-D only: callable ``exact(x, t)`` returning a dict with ``rho``,
        ``u``, ``p`` and ``e`` arrays, drawn as lines behind the particles.
    """
    if not isinstance(results, Results):
        with Results(results) as opened:
            return plot_results(opened, path, frame=frame, field=field, exact=exact)

    data = results.frame(frame)
    t = results.time(frame)
    dim = results.dimension
    fig = Figure(figsize=(10, 7.5) if dim == 1 else (8, 6.5), layout="constrained")
    FigureCanvasAgg(fig)
    step = results.steps[frame]
    fig.suptitle(f"{results.name}    t = {t:.5g}    (step {step})")

    if dim == 1:
        _plot_1d(fig, data, t, exact)
    else:
        _plot_nd(fig, data, field, dim)
    fig.savefig(path, dpi=120)
    return path


def _plot_1d(fig, data, t, exact) -> None:
    x = data["x"]
    solution = None
    if exact is not None and len(x):
        x_line = np.linspace(np.min(x), np.max(x), 1000)
        solution = exact(x_line, t)
    axes = fig.subplots(2, 2, sharex=True).ravel()
    size = _marker_size(len(x))
    for ax, (name, key, label) in zip(axes, _PANELS_1D):
        if solution is not None:
            ax.plot(x_line, solution[key], color="black", lw=1.2, zorder=1, label="exact")
        if name in data:
            ax.scatter(x, data[name], s=size, color="tab:blue", zorder=2, label="SPH")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for ax in axes[2:]:
        ax.set_xlabel("x")
    if solution is not None:
        axes[0].legend(loc="best", fontsize="small")


def _plot_nd(fig, data, field, dim) -> None:
    values = np.asarray(_values(data, field), dtype=float)
    horizontal, vertical, depth = ("x", "y", None) if dim == 2 else ("x", "z", "y")
    order = np.argsort(-data[depth]) if depth else slice(None)
    ax = fig.subplots()
    points = ax.scatter(
        data[horizontal][order], data[vertical][order], c=values[order],
        s=_marker_size(len(values)), cmap="viridis", linewidths=0,
    )
    fig.colorbar(points, ax=ax, label=field)
    ax.set_xlabel(horizontal)
    ax.set_ylabel(vertical)
    ax.set_aspect("equal")


def _first(value, default=0.0) -> float:
    """First component of a scalar-or-list parameter."""
    if value is None:
        return default
    return float(np.atleast_1d(np.asarray(value, dtype=float))[0])


def shock_tube_exact(case: Case | None):
    """Return ``exact(x, t)`` for a 1-D Riemann-problem case, else ``None``.

    A case qualifies when it is 1-D, has exactly two particle generators and
    both use the same ``ideal_gas`` material, and either its name is one of
    :data:`SHOCK_TUBE_NAMES` or both initial velocities are zero.  The left
    and right states come from the generators' ``density``, ``velocity`` and
    ``energy`` (``p = (gamma - 1) rho e``); the diaphragm is at the left
    generator's ``x_max``.  The solver lives in :mod:`pysph_fortran.riemann`.
    """
    if case is None or case.dimension is None or int(case.dimension) != 1:
        return None
    if len(case.particles) != 2:
        return None
    left, right = sorted(case.particles, key=lambda g: _first(g.get("x_min")))
    materials = [case.material(g.get("material")) for g in (left, right)]
    if any(m is None or str(m.get("model", "")).lower() != "ideal_gas" for m in materials):
        return None
    gammas = {float(m["gamma"]) for m in materials if m.get("gamma") is not None}
    if len(gammas) != 1:
        return None
    gamma = gammas.pop()
    states = []
    for generator in (left, right):
        rho = _first(generator.get("density"), np.nan)
        u = _first(generator.get("velocity"))
        p = (gamma - 1.0) * rho * _first(generator.get("energy"), np.nan)
        states.append((rho, u, p))
    if not np.all(np.isfinite(states)):
        return None
    still = all(u == 0.0 for _, u, _ in states)
    if not (still or str(case.name or "").lower() in SHOCK_TUBE_NAMES):
        return None
    x0 = _first(left.get("x_max"))

    def exact(x, t):
        if t <= 0.0:  # the initial discontinuity itself
            x = np.asarray(x, dtype=float)
            side = np.where(x < x0, 0, 1)
            rho, u, p = (np.array([s[i] for s in states])[side] for i in range(3))
            return {"rho": rho, "u": u, "p": p, "e": p / ((gamma - 1.0) * rho)}
        from .riemann import exact_solution  # imported lazily

        return exact_solution(x, t, states[0], states[1], gamma, x0)

    return exact
