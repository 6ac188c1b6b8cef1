"""Single material points and homogeneous blocks (a material model is checked "on a
single solid element", thesis Paper C, and then on an SPH block that should deform the same way).

`krieg_point` drives the solver's own Krieg update (the Fortran point routine, no SPH) along a
sequence of velocity gradients. `region_path` follows a group of particles of a run and fits the
homogeneous deformation x = F X + c to their positions in every frame; `velocity_gradients` turns
that path back into the velocity gradients that drive a point, so a block and a point can be
compared along the same strain path.
"""
from __future__ import annotations

import numpy as np

__all__ = ["elastic_moduli", "krieg_point", "region_path", "velocity_gradients"]


def elastic_moduli(material: dict) -> tuple[float, float]:
    """(shear modulus G, bulk modulus K) of a &material group given either pair of constants."""
    if "shear_modulus" in material and "bulk_modulus" in material:
        return float(material["shear_modulus"]), float(material["bulk_modulus"])
    young, poisson = float(material["youngs_modulus"]), float(material["poisson_ratio"])
    return young / (2.0 * (1.0 + poisson)), young / (3.0 * (1.0 - 2.0 * poisson))


def _values(material: dict, key: str) -> np.ndarray:
    value = material[key]
    return np.atleast_1d(np.asarray(value, dtype=float))


def krieg_point(material: dict, gradients, dt: float, leapfrog: bool = False) -> dict:
    """One Krieg material point along velocity gradients L[k] (shape (n, 3, 3)), a step dt each.

    Explicit steps (after k steps the exact sum of k strain increments), or with `leapfrog` the
    solver's own time integration: what a particle of a run fed the same gradients gets, bit for bit.

    `material` is the &material group as a dict (`Case.material(id)`), with the quadratic yield
    surface J2 = a0 + a1 p + a2 p^2 (a tabulated yield stress is not available at the point).
    Returns the deviatoric stress (n, 6 in xx, yy, zz, xy, yz, zx), pressure and eps_v after each step.
    """
    from . import _core

    if str(material.get("model", "")).strip("'\"") != "krieg":
        raise ValueError(f"krieg_point needs a Krieg material, not {material.get('model')!r}")
    if "yield_pressure" in material:
        raise ValueError("krieg_point takes the quadratic yield surface (yield_a0, yield_a1, yield_a2), "
                         "not a tabulated yield stress")
    shear, bulk = elastic_moduli(material)
    gradients = np.asarray(gradients, dtype=float)
    if gradients.ndim != 3 or gradients.shape[1:] != (3, 3):
        raise ValueError(f"gradients must have shape (n, 3, 3), not {gradients.shape}")
    stress, pressure, eps_v, status = _core.pysph_api.api_krieg_point(
        shear, bulk, float(material.get("yield_a0", 0.0)), float(material.get("yield_a1", 0.0)),
        float(material.get("yield_a2", 0.0)), float(material.get("pressure_cutoff", 0.0)),
        _values(material, "loading_strain"), _values(material, "loading_pressure"), float(dt),
        np.asfortranarray(np.moveaxis(gradients, 0, -1)), leapfrog=int(leapfrog))
    if status != 0:
        raise RuntimeError(f"the Krieg point update failed (status {status})")
    return {"stress": np.asarray(stress).T.copy(), "p": np.asarray(pressure), "volume_strain": np.asarray(eps_v)}


def region_path(results, inside, fields=("p", "sxx", "syy", "szz", "sxy", "von_mises", "volume_strain",
                                         "plastic_strain")) -> dict:
    """Follow the material particles selected in the first frame through every frame.

    `inside(x, y[, z])` returns a mask over the first frame's real particles (coordinates as
    arrays). Per frame: the time, the deformation gradient F (3 x 3; the third axis untouched in
    2D, plane strain) fitted by least squares to x - mean(x) = F (X - mean(X)), the largest
    residual of that fit (how far from homogeneous the region deforms), and the region's mean and
    standard deviation of each of `fields` that the run wrote.
    """
    first = results.frame(0)
    dim = results.dimension
    axes = ("x", "y", "z")[:dim]
    real = first["type"] == 1
    start = np.stack([first[a][real] for a in axes], axis=1)
    chosen = np.asarray(inside(*start.T), dtype=bool)
    if chosen.sum() <= dim:
        raise ValueError(f"the region holds {int(chosen.sum())} particles: too few to fit a deformation")
    ids = first["id"][real][chosen]
    reference = start[chosen] - start[chosen].mean(axis=0)
    order = np.argsort(ids)
    out = {"time": [], "F": [], "residual": [], "ids": ids[order], "dimension": dim}
    for name in fields:
        out[name] = []
        out[name + "_std"] = []
    for k in range(len(results)):
        frame = results.frame(k)
        rows = np.searchsorted(frame["id"], ids[order])
        if np.any(rows >= len(frame["id"])) or np.any(frame["id"][np.minimum(rows, len(frame["id"]) - 1)] != ids[order]):
            raise ValueError(f"frame {k}: particles of the region have left the run")
        current = np.stack([frame[a][rows] for a in axes], axis=1)
        current = current - current.mean(axis=0)
        fit = np.linalg.lstsq(reference[order], current, rcond=None)[0].T
        gradient = np.eye(3)
        gradient[:dim, :dim] = fit
        out["time"].append(results.time(k))
        out["F"].append(gradient)
        out["residual"].append(np.abs(current - reference[order] @ fit.T).max())
        for name in fields:
            if name in frame:
                out[name].append(frame[name][rows].mean())
                out[name + "_std"].append(frame[name][rows].std())
    return {key: value if key == "dimension" else np.asarray(value)
            for key, value in out.items() if not (isinstance(value, list) and not value)}


def velocity_gradients(times, F, dt: float, volume_strain=None, dimension: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Velocity gradients that take a point, in steps of dt, along the deformation path F(t)
    given at frame times.

    Over each frame interval L = dF/dt F^-1 (the rate at the interval's midpoint, F linear in
    between), applied for round(interval / dt) steps and scaled so that those steps span the
    interval exactly. With `volume_strain` (eps_v = -ln(V/V0) per frame, as a block integrates it
    from its own SPH divergence), the diagonal of L along the run's `dimension` axes (the others
    are held: uniaxial strain in 1D, plane strain in 2D) is shifted equally so that -tr L follows
    it: the point then sees the volume change the particles saw, and the fitted F supplies the
    rest of the path.
    Returns (L of shape (n, 3, 3), ends): after step ends[k] - 1 (0-based) the point is at frame k
    (ends[0] = 0: frame 0 is the starting state).
    """
    times = np.asarray(times, dtype=float)
    F = np.asarray(F, dtype=float)
    diagonal = np.diag([1.0] * dimension + [0.0] * (3 - dimension))
    gradients, ends = [], [0]
    for k in range(len(times) - 1):
        span = times[k + 1] - times[k]
        count = int(round(span / dt)) if span > 0 else 0
        if count > 0:
            L = (F[k + 1] - F[k]) / span @ np.linalg.inv(0.5 * (F[k + 1] + F[k]))
            if volume_strain is not None:
                wanted = -(volume_strain[k + 1] - volume_strain[k]) / span
                L = L + (wanted - np.trace(L)) / dimension * diagonal
            gradients.extend([L * span / (count * dt)] * count)
        ends.append(ends[-1] + count)
    return np.asarray(gradients), np.asarray(ends)
