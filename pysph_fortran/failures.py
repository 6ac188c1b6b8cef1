"""Failure detectors: is a finished run stable, and if not, what went wrong and when.

:func:`classify` looks at a results file and returns the first failure it finds:

``non-finite value`` / ``time step collapse``
    the solver stopped the run itself (its status is ``failed: <reason>``); the time is the one
    the solver reports.
``particles escaping``
    a material particle has moved farther from its start than the body could carry it: half the
    diagonal of the initial bounding box, plus (the fastest initial speed + b c0) t with c0 the
    largest initial sound speed, plus |g| t^2 / 2, plus two smoothing lengths; b = 2 / (gamma - 1)
    for a gas (its front expands into vacuum at up to that many sound speeds), 2 for solids.
``energy growth``
    the total energy sum m (|v|^2 / 2 + e) - m g.x has grown by more than ``energy_bound``
    (default 10 %) of the energy in play: the initial kinetic and internal energy plus the
    potential energy of the initial height range.  The solver's dissipation (artificial
    viscosity, plasticity, friction) only removes energy, so growth means an instability.  Not
    checked when walls move (they do work on the material).
``fragmentation``
    solids only (every material elastic or von Mises): the material falls into more pieces than
    it started with (pieces are the connected parts of the graph of pairs within the kernel
    support); granular material may separate, so it is not checked there.

Otherwise the run is ``stable`` (or ``incomplete`` when it neither finished nor failed).
"""

from __future__ import annotations

import re

import numpy as np

from .materials import models_where
from .results import Results

__all__ = ["classify", "pieces", "total_energy", "SOLVER_FAILURES", "VERSION"]

#: Changes whenever a detector changes, so studies classify their kept runs again.
VERSION = 2

#: How the solver's own failure messages map to the study's reasons.
SOLVER_FAILURES = (("non-finite", "non-finite value"), ("invalid value", "non-finite value"),
                   ("time step", "time step collapse"), ("collapse", "time step collapse"))
_SUPPORT = {"cubic_spline": 2.0, "quintic_spline": 3.0, "wendland_c2": 2.0}


def _vector(frame: dict, prefix: str, dim: int) -> np.ndarray:
    """Positions (prefix '') or velocities (prefix 'v') as an (n, dim) array."""
    return np.stack([frame[prefix + c] for c in "xyz"[:dim]], axis=1)


def _gravity(case, dim: int) -> np.ndarray:
    g = case.run.get("gravity") if case is not None else None
    g = np.zeros(dim) if g is None else np.atleast_1d(np.asarray(g, dtype=float))
    return np.resize(g, dim) if g.size != dim else g


def total_energy(frame: dict, dim: int, gravity) -> float:
    """sum m (|v|^2 / 2 + e) - m g.x over the material particles (type 1)."""
    real = frame["type"] == 1
    m = frame["mass"][real]
    v = _vector(frame, "v", dim)[real]
    x = _vector(frame, "", dim)[real]
    e = frame["e"][real] if "e" in frame else 0.0
    return float(np.sum(m * (0.5 * np.sum(v * v, axis=1) + e)) - np.sum(m * (x @ np.asarray(gravity))))


def pieces(x: np.ndarray, h: np.ndarray, support: float = 2.0) -> int:
    """Number of connected pieces of points ``x`` (n, dim) when two points closer than
    ``support * (h_i + h_j) / 2`` are joined."""
    n = len(x)
    if n == 0:
        return 0
    order = np.argsort(x[:, 0])
    xs, hs = x[order], h[order]
    reach = support * hs.max()
    first, second = [], []
    # sweep along x: each point only against the points ahead of it within the largest reach
    ends = np.searchsorted(xs[:, 0], xs[:, 0] + reach, side="right")
    for i in range(n):
        j = np.arange(i + 1, ends[i])
        if j.size == 0:
            continue
        close = np.sum((xs[j] - xs[i]) ** 2, axis=1) < (support * 0.5 * (hs[i] + hs[j])) ** 2
        first.append(np.full(int(close.sum()), i))
        second.append(j[close])
    label = np.arange(n)
    if first:
        a, b = np.concatenate(first), np.concatenate(second)
        while True:  # propagate the smallest label along the pairs, with pointer jumping
            new = label.copy()
            np.minimum.at(new, a, label[b])
            np.minimum.at(new, b, label[a])
            new = new[new]
            if np.array_equal(new, label):
                break
            label = new
    return int(np.unique(label).size)


def _material_pieces(frame: dict, dim: int, support: float) -> int:
    real = frame["type"] == 1
    return pieces(_vector(frame, "", dim)[real], frame["h"][real], support)


def _expansion_factor(case) -> float:
    """How many sound speeds a free front can reach: 2 / (gamma - 1) for a gas expanding into
    vacuum (the largest over the case's gases), 2 for solids and granular material."""
    factor = 2.0
    for material in (case.materials if case is not None else []):
        if str(material.get("model", "")).lower() == "ideal_gas":
            gamma = float(material.get("gamma") or 1.4)
            factor = max(factor, 2.0 / max(gamma - 1.0, 1e-3))
    return factor


def _solver_reason(status: str) -> tuple:
    message = status.split(":", 1)[1].strip() if ":" in status else status
    reason = next((r for key, r in SOLVER_FAILURES if key in message), "solver stopped")
    match = re.search(r"time ([-+0-9.eEdD]+)", message)
    time = float(match.group(1).replace("d", "e").replace("D", "e")) if match else None
    return reason, time, message


def classify(results: Results, energy_bound: float = 0.1, case=None) -> dict:
    """Classify a run: ``{"outcome": "stable" | "failed" | "incomplete", "reason", "time",
    "detail"}``; ``time`` is when the failure was first seen (the solver's time, or the first
    frame that shows it)."""
    case = case if case is not None else results.case
    dim = results.dimension
    status = results.status
    if status.startswith("failed"):
        reason, time, message = _solver_reason(status)
        return {"outcome": "failed", "reason": reason, "time": time if time is not None else results.time(-1),
                "detail": message}
    first = results.frame(0)
    real0 = first["type"] == 1
    ids0 = first["id"][real0]
    x0 = _vector(first, "", dim)[real0]
    speed0 = float(np.sqrt(np.sum(_vector(first, "v", dim)[real0] ** 2, axis=1)).max()) if real0.any() else 0.0
    diagonal = float(np.linalg.norm(np.ptp(x0, axis=0))) if len(x0) else 0.0
    sound = float(first["c"][real0].max()) if "c" in first and real0.any() else 0.0
    speed0 += _expansion_factor(case) * sound
    gravity = _gravity(case, dim)
    g = float(np.linalg.norm(gravity))

    moving_walls = case is not None and any(
        g_.get("wall") and np.any(np.asarray(g_.get("velocity") or 0.0, dtype=float) != 0.0) for g_ in case.particles)
    energy0 = total_energy(first, dim, gravity)
    height = float(np.ptp(x0 @ (gravity / g))) if g > 0 and len(x0) else 0.0
    v0 = _vector(first, "v", dim)[real0]
    in_play = float(np.sum(first["mass"][real0] * (0.5 * np.sum(v0 * v0, axis=1) + np.abs(first["e"][real0])))
                    + g * height * np.sum(first["mass"][real0]))

    solid = case is not None and case.materials and all(
        str(m.get("model", "")).lower() in models_where(strength=True, granular=False) for m in case.materials)
    support = _SUPPORT.get(str((case.sph if case is not None else {}).get("kernel", "cubic_spline")), 2.0)
    pieces0 = _material_pieces(first, dim, support) if solid else 0

    for k in range(1, len(results)):
        frame, t = results.frame(k), results.time(k)
        real = frame["type"] == 1
        # follow the particles by id (removed ones are gone; new ids cannot appear)
        index = np.searchsorted(ids0, frame["id"][real])
        moved = np.sqrt(np.sum((_vector(frame, "", dim)[real] - x0[index]) ** 2, axis=1))
        allowed = 0.5 * diagonal + speed0 * t + 0.5 * g * t * t + 2.0 * float(frame["h"][real].max())
        if moved.size and moved.max() > allowed:
            return {"outcome": "failed", "reason": "particles escaping", "time": t,
                    "detail": f"a particle moved {moved.max():.4g} m, more than the {allowed:.4g} m the body allows"}
        if not moving_walls and in_play > 0.0:
            growth = total_energy(frame, dim, gravity) - energy0
            if growth > energy_bound * in_play:
                return {"outcome": "failed", "reason": "energy growth", "time": t,
                        "detail": f"total energy grew by {growth / in_play:.3g} of the {in_play:.4g} J in play"}
        if solid:
            count = _material_pieces(frame, dim, support)
            if count > pieces0:
                return {"outcome": "failed", "reason": "fragmentation", "time": t,
                        "detail": f"{count} pieces, {pieces0} at the start"}
    if status != "completed":
        return {"outcome": "incomplete", "reason": f"status {status!r}", "time": results.time(-1), "detail": ""}
    return {"outcome": "stable", "reason": "", "time": results.time(-1), "detail": ""}
