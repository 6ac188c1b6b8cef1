"""Exact Riemann solver for the one-dimensional Euler equations of an ideal gas.

The solver follows the method described in chapter 4 of

    E. F. Toro, "Riemann Solvers and Numerical Methods for Fluid Dynamics:
    A Practical Introduction", 3rd ed., Springer (2009), chapter 4
    ("The Riemann Problem for the Euler Equations").

Outline (equation numbers refer to Toro, ch. 4):

* The star-region pressure ``p*`` is the root of
  ``f(p) = f_L(p) + f_R(p) + (u_R - u_L) = 0`` (eq. 4.5), where each
  pressure function ``f_K`` uses the shock (Rankine-Hugoniot) branch for
  ``p > p_K`` and the isentropic rarefaction branch for ``p <= p_K``
  (eqs. 4.6-4.8).
* The root is found by Newton-Raphson iteration (sec. 4.3.2) started from
  Toro's adaptive initial guess (sec. 4.3.2 / 9.5.1): the primitive-variable
  (PVRS) estimate when the data are mild, otherwise the two-rarefaction or
  two-shock approximation.
* The star velocity follows from eq. 4.9, the star densities from the shock
  relation (eqs. 4.50 / 4.57) or the isentropic law (eqs. 4.53 / 4.60).
* The self-similar solution ``W(x/t)`` is sampled as in sec. 4.5, including
  the interior of rarefaction fans (eqs. 4.56 and 4.63).

States are given as ``(rho, u, p)`` tuples.  Only numpy is required.
"""

import numpy as np

__all__ = [
    "shock_tube_exact",
    "SHOCK_TUBE_NAMES",
    "star_state",
    "exact_solution",
    "wave_positions",
    "l1_density_error",
]

# Newton iteration controls.  The tolerance is close to machine precision so
# that downstream identities (e.g. Rankine-Hugoniot conditions evaluated from
# p*) hold to ~1e-12; Newton converges quadratically, so this costs only a
# couple of extra iterations.
_PRESSURE_TOL = 1.0e-14
_MAX_ITERATIONS = 100


# ---------------------------------------------------------------------------
# Input validation
# ---------------------------------------------------------------------------

def _validate_state(state, side):
    """Return (rho, u, p) as floats, rejecting non-physical values."""
    try:
        rho, u, p = (float(v) for v in state)
    except (TypeError, ValueError):
        raise ValueError(
            f"{side} state must be a (rho, u, p) triple of numbers, got {state!r}"
        ) from None
    if not np.isfinite([rho, u, p]).all():
        raise ValueError(f"{side} state contains non-finite values: {state!r}")
    if rho <= 0.0:
        raise ValueError(f"{side} density must be positive, got rho={rho}")
    if p <= 0.0:
        raise ValueError(f"{side} pressure must be positive, got p={p}")
    return rho, u, p


def _validate_gamma(gamma):
    gamma = float(gamma)
    if not np.isfinite(gamma) or gamma <= 1.0:
        raise ValueError(f"ratio of specific heats gamma must be > 1, got {gamma}")
    return gamma


def _sound_speed(rho, p, gamma):
    return np.sqrt(gamma * p / rho)


def _check_no_vacuum(uL, cL, uR, cR, gamma):
    """Pressure positivity condition (Toro eq. 4.40).

    If the initial data violate it, the two rarefactions separate and a
    vacuum forms between them; the star-region equations then have no
    positive root, so this solver refuses such data.
    """
    critical_velocity = 2.0 * (cL + cR) / (gamma - 1.0)
    if critical_velocity <= uR - uL:
        raise ValueError(
            "initial data generate vacuum: pressure positivity condition "
            f"2(cL+cR)/(gamma-1) = {critical_velocity:.6g} > uR-uL = "
            f"{uR - uL:.6g} is violated"
        )


# ---------------------------------------------------------------------------
# Pressure functions (Toro sec. 4.2-4.3)
# ---------------------------------------------------------------------------

def _pressure_function(p, rhoK, pK, cK, gamma):
    """Return f_K(p) and its derivative f_K'(p) (Toro eqs. 4.6, 4.7, 4.37)."""
    if p > pK:
        # Shock branch: from the Rankine-Hugoniot conditions.
        A = 2.0 / ((gamma + 1.0) * rhoK)
        B = (gamma - 1.0) / (gamma + 1.0) * pK
        root = np.sqrt(A / (p + B))
        f = (p - pK) * root
        df = root * (1.0 - 0.5 * (p - pK) / (B + p))
    else:
        # Rarefaction branch: from the isentropic law and the generalised
        # Riemann invariant across the fan.
        ratio = p / pK
        f = 2.0 * cK / (gamma - 1.0) * (ratio ** ((gamma - 1.0) / (2.0 * gamma)) - 1.0)
        df = 1.0 / (rhoK * cK) * ratio ** (-(gamma + 1.0) / (2.0 * gamma))
    return f, df


def _initial_pressure_guess(rhoL, uL, pL, cL, rhoR, uR, pR, cR, gamma):
    """Toro's adaptive initial guess for p* (sec. 9.5.1, used in sec. 4.3.2).

    A good guess matters: Newton on f(p) is robust (f is monotone and
    concave) but a poor start on strong problems costs many iterations or,
    for near-vacuum data, can step to negative pressure.
    """
    # Primitive-variable (linearised) estimate, eq. 9.28.
    rho_bar = 0.5 * (rhoL + rhoR)
    c_bar = 0.5 * (cL + cR)
    p_pvrs = max(0.0, 0.5 * (pL + pR) - 0.5 * (uR - uL) * rho_bar * c_bar)

    p_min = min(pL, pR)
    p_max = max(pL, pR)
    if p_max / p_min <= 2.0 and p_min <= p_pvrs <= p_max:
        # Mild data: the linearised solution is already accurate.
        return max(p_pvrs, _PRESSURE_TOL)

    if p_pvrs < p_min:
        # Two rarefactions expected: the two-rarefaction approximation is
        # exact for that wave pattern (eq. 4.46).
        z = (gamma - 1.0) / (2.0 * gamma)
        numerator = cL + cR - 0.5 * (gamma - 1.0) * (uR - uL)
        denominator = cL / pL ** z + cR / pR ** z
        return max((numerator / denominator) ** (1.0 / z), _PRESSURE_TOL)

    # Two shocks expected: two-shock approximation (eq. 4.47) seeded with
    # the PVRS value.
    gL = np.sqrt((2.0 / ((gamma + 1.0) * rhoL))
                 / (p_pvrs + (gamma - 1.0) / (gamma + 1.0) * pL))
    gR = np.sqrt((2.0 / ((gamma + 1.0) * rhoR))
                 / (p_pvrs + (gamma - 1.0) / (gamma + 1.0) * pR))
    p_ts = (gL * pL + gR * pR - (uR - uL)) / (gL + gR)
    return max(p_ts, _PRESSURE_TOL)


def _solve_star(left, right, gamma):
    """Validated inputs -> (p*, u*, rho*_L, rho*_R, derived quantities)."""
    gamma = _validate_gamma(gamma)
    rhoL, uL, pL = _validate_state(left, "left")
    rhoR, uR, pR = _validate_state(right, "right")
    cL = _sound_speed(rhoL, pL, gamma)
    cR = _sound_speed(rhoR, pR, gamma)
    _check_no_vacuum(uL, cL, uR, cR, gamma)

    du = uR - uL
    p = _initial_pressure_guess(rhoL, uL, pL, cL, rhoR, uR, pR, cR, gamma)
    for _ in range(_MAX_ITERATIONS):
        fL, dfL = _pressure_function(p, rhoL, pL, cL, gamma)
        fR, dfR = _pressure_function(p, rhoR, pR, cR, gamma)
        p_new = p - (fL + fR + du) / (dfL + dfR)
        if p_new < 0.0:
            # f is monotone increasing, so a negative Newton step means p*
            # lies below p; halve towards zero instead of leaving the domain.
            p_new = 0.5 * p
        change = abs(p_new - p) / (0.5 * (p_new + p))
        p = p_new
        if change < _PRESSURE_TOL:
            break
    else:
        raise RuntimeError("Newton iteration for p* did not converge")

    fL, _ = _pressure_function(p, rhoL, pL, cL, gamma)
    fR, _ = _pressure_function(p, rhoR, pR, cR, gamma)
    # Eq. 4.9: average of the two expressions u* = uL - fL = uR + fR, which
    # agree at the root.
    u = 0.5 * (uL + uR) + 0.5 * (fR - fL)

    gm = (gamma - 1.0) / (gamma + 1.0)
    rho_star = []
    for rhoK, pK in ((rhoL, pL), (rhoR, pR)):
        ratio = p / pK
        if p > pK:
            # Shock: density ratio from the Rankine-Hugoniot conditions.
            rho_star.append(rhoK * (ratio + gm) / (gm * ratio + 1.0))
        else:
            # Rarefaction: isentropic compression/expansion.
            rho_star.append(rhoK * ratio ** (1.0 / gamma))

    return {
        "gamma": gamma,
        "rhoL": rhoL, "uL": uL, "pL": pL, "cL": cL,
        "rhoR": rhoR, "uR": uR, "pR": pR, "cR": cR,
        "p_star": p, "u_star": u,
        "rho_star_L": rho_star[0], "rho_star_R": rho_star[1],
    }


def _wave_speeds(s):
    """Characteristic speeds of the wave pattern, from a _solve_star dict."""
    g = s["gamma"]
    p, u = s["p_star"], s["u_star"]
    speeds = {"contact": u}

    if p > s["pL"]:
        # Left shock speed, Toro eq. 4.52.
        speeds["left_shock"] = s["uL"] - s["cL"] * np.sqrt(
            (g + 1.0) / (2.0 * g) * p / s["pL"] + (g - 1.0) / (2.0 * g))
    else:
        # Left fan: head travels with uL - cL, tail with u* - c*L (eq. 4.55).
        c_star = s["cL"] * (p / s["pL"]) ** ((g - 1.0) / (2.0 * g))
        speeds["left_head"] = s["uL"] - s["cL"]
        speeds["left_tail"] = u - c_star

    if p > s["pR"]:
        # Right shock speed, Toro eq. 4.59.
        speeds["right_shock"] = s["uR"] + s["cR"] * np.sqrt(
            (g + 1.0) / (2.0 * g) * p / s["pR"] + (g - 1.0) / (2.0 * g))
    else:
        # Right fan (eq. 4.62).
        c_star = s["cR"] * (p / s["pR"]) ** ((g - 1.0) / (2.0 * g))
        speeds["right_head"] = s["uR"] + s["cR"]
        speeds["right_tail"] = u + c_star
    return speeds


# ---------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------

def star_state(left, right, gamma):
    """Solve for the star region between the left and right waves.

    Parameters
    ----------
    left, right : tuple of float
        Initial states ``(rho, u, p)`` either side of the interface.
    gamma : float
        Ratio of specific heats (> 1).

    Returns
    -------
    (p_star, u_star, rho_star_left, rho_star_right) : tuple of float
        Pressure and velocity in the star region and the densities either
        side of the contact discontinuity.

    Raises
    ------
    ValueError
        For non-positive density or pressure, gamma <= 1, or initial data
        that generate vacuum (Toro eq. 4.40).
    """
    s = _solve_star(left, right, gamma)
    return s["p_star"], s["u_star"], s["rho_star_L"], s["rho_star_R"]


def wave_positions(t, left, right, gamma, x0=0.0):
    """Positions at time ``t`` of the waves in the exact solution.

    Returns a dict containing ``'contact'`` plus, for the left wave, either
    ``'left_shock'`` or ``'left_head'`` and ``'left_tail'`` (rarefaction), and
    for the right wave either ``'right_shock'`` or ``'right_head'`` and
    ``'right_tail'``.  Positions are ``x0 + speed * t``.
    """
    s = _solve_star(left, right, gamma)
    t = float(t)
    return {name: x0 + speed * t for name, speed in _wave_speeds(s).items()}


def exact_solution(x, t, left, right, gamma, x0=0.0):
    """Sample the exact solution of the Riemann problem (Toro sec. 4.5).

    Parameters
    ----------
    x : array_like
        Positions at which to evaluate the solution.
    t : float
        Time, must be > 0.
    left, right : tuple of float
        Initial states ``(rho, u, p)`` for ``x < x0`` and ``x > x0``.
    gamma : float
        Ratio of specific heats.
    x0 : float, optional
        Initial position of the interface.

    Returns
    -------
    dict
        numpy arrays ``'rho'``, ``'u'``, ``'p'`` and ``'e'`` (specific
        internal energy ``p / ((gamma - 1) rho)``) of the same shape as ``x``.
        A point exactly on the contact takes the left star state.
    """
    t = float(t)
    if not t > 0.0:
        raise ValueError(f"time must be positive to sample the solution, got t={t}")
    s = _solve_star(left, right, gamma)
    speeds = _wave_speeds(s)
    g = s["gamma"]

    x = np.asarray(x, dtype=float)
    xi = (x - x0) / t  # similarity variable: the solution depends on x/t only

    rho = np.empty_like(xi)
    u = np.empty_like(xi)
    p = np.empty_like(xi)

    def assign(mask, rho_val, u_val, p_val):
        rho[mask] = rho_val if np.isscalar(rho_val) else rho_val[mask]
        u[mask] = u_val if np.isscalar(u_val) else u_val[mask]
        p[mask] = p_val if np.isscalar(p_val) else p_val[mask]

    left_side = xi <= s["u_star"]
    right_side = ~left_side

    # --- left of the contact -------------------------------------------
    rhoL, uL, pL, cL = s["rhoL"], s["uL"], s["pL"], s["cL"]
    if "left_shock" in speeds:
        ahead = left_side & (xi < speeds["left_shock"])
        assign(ahead, rhoL, uL, pL)
        assign(left_side & ~ahead, s["rho_star_L"], s["u_star"], s["p_star"])
    else:
        ahead = left_side & (xi < speeds["left_head"])
        behind = left_side & (xi > speeds["left_tail"])
        fan = left_side & ~ahead & ~behind
        assign(ahead, rhoL, uL, pL)
        assign(behind, s["rho_star_L"], s["u_star"], s["p_star"])
        # Inside the fan: Toro eq. 4.56 (the left-facing characteristic
        # through the origin has speed xi = u - c).
        base = (2.0 / (g + 1.0)
                + (g - 1.0) / ((g + 1.0) * cL) * (uL - xi[fan]))
        rho[fan] = rhoL * base ** (2.0 / (g - 1.0))
        u[fan] = 2.0 / (g + 1.0) * (cL + 0.5 * (g - 1.0) * uL + xi[fan])
        p[fan] = pL * base ** (2.0 * g / (g - 1.0))

    # --- right of the contact ------------------------------------------
    rhoR, uR, pR, cR = s["rhoR"], s["uR"], s["pR"], s["cR"]
    if "right_shock" in speeds:
        ahead = right_side & (xi > speeds["right_shock"])
        assign(ahead, rhoR, uR, pR)
        assign(right_side & ~ahead, s["rho_star_R"], s["u_star"], s["p_star"])
    else:
        ahead = right_side & (xi > speeds["right_head"])
        behind = right_side & (xi < speeds["right_tail"])
        fan = right_side & ~ahead & ~behind
        assign(ahead, rhoR, uR, pR)
        assign(behind, s["rho_star_R"], s["u_star"], s["p_star"])
        # Inside the fan: Toro eq. 4.63 (xi = u + c).
        base = (2.0 / (g + 1.0)
                - (g - 1.0) / ((g + 1.0) * cR) * (uR - xi[fan]))
        rho[fan] = rhoR * base ** (2.0 / (g - 1.0))
        u[fan] = 2.0 / (g + 1.0) * (-cR + 0.5 * (g - 1.0) * uR + xi[fan])
        p[fan] = pR * base ** (2.0 * g / (g - 1.0))

    e = p / ((g - 1.0) * rho)
    return {"rho": rho, "u": u, "p": p, "e": e}


def l1_density_error(x, rho, t, left, right, gamma, x0, lo, hi,
                     n_samples=20001):
    """Mean absolute density error of particle data against the exact solution.

    Computes ::

        L1 = 1/(hi - lo) * integral_{lo}^{hi} |rho_interp(x) - rho_exact(x)| dx

    where ``rho_interp`` is the piecewise-linear interpolant through the
    particle values ``(x, rho)`` after sorting by ``x`` (beyond the first and
    last particle it is held constant at the end values, as ``numpy.interp``
    does).  The integral is evaluated with the trapezoidal rule on
    ``n_samples`` (default 20001) uniformly spaced points spanning
    ``[lo, hi]``; the result is therefore a sampled approximation whose
    resolution is ``(hi - lo) / (n_samples - 1)``.

    Parameters
    ----------
    x, rho : array_like
        Particle positions and densities (any order).
    t, left, right, gamma, x0
        Riemann problem definition, as for :func:`exact_solution`.
    lo, hi : float
        Integration window, ``lo < hi``.
    n_samples : int, optional
        Number of uniform sample points used for the integral.
    """
    x = np.asarray(x, dtype=float).ravel()
    rho = np.asarray(rho, dtype=float).ravel()
    if x.shape != rho.shape or x.size == 0:
        raise ValueError("x and rho must be non-empty arrays of equal length")
    if not hi > lo:
        raise ValueError(f"integration window must satisfy lo < hi, got [{lo}, {hi}]")
    if int(n_samples) < 2:
        raise ValueError("n_samples must be at least 2")

    order = np.argsort(x, kind="stable")
    x_sorted, rho_sorted = x[order], rho[order]

    x_fine = np.linspace(lo, hi, int(n_samples))
    rho_interp = np.interp(x_fine, x_sorted, rho_sorted)
    rho_exact = exact_solution(x_fine, t, left, right, gamma, x0)["rho"]
    diff = np.abs(rho_interp - rho_exact)

    # Trapezoidal rule on the uniform grid, written out so it does not depend
    # on the numpy version (trapz vs trapezoid).
    dx = x_fine[1] - x_fine[0]
    integral = dx * (diff.sum() - 0.5 * (diff[0] + diff[-1]))
    return integral / (hi - lo)


#: Case names taken as shock tubes even when a side starts moving.
SHOCK_TUBE_NAMES = ("shock_tube", "sod")


def _first(value, default=0.0) -> float:
    """First component of a scalar-or-list parameter."""
    if value is None:
        return default
    return float(np.atleast_1d(np.asarray(value, dtype=float))[0])


def shock_tube_exact(case):
    """Return ``exact(x, t)`` for a 1-D Riemann-problem case, else ``None``.

    A case qualifies when it is 1-D, has exactly two particle generators and
    both use the same ``ideal_gas`` material, and either its name is one of
    :data:`SHOCK_TUBE_NAMES` or both initial velocities are zero.  The left
    and right states come from the generators' ``density``, ``velocity`` and
    ``energy`` (``p = (gamma - 1) rho e``); the diaphragm is at the left
    generator's ``x_max``.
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
    ends = (_first(left.get("x_min")), _first(right.get("x_max")))
    speeds = [np.sqrt(gamma * p / rho) for rho, _, p in states]
    reference = case.reference or {}
    window = reference.get("window") if str(reference.get("metric", "")) == "riemann_l1" else None

    def valid_range(t):
        """Where the solution of the infinite tube holds at time t: the particles' free ends
        send disturbances inward along the characteristics dx/dt = u +- c of the gas at rest."""
        t = max(float(t), 0.0)
        low = ends[0] + (states[0][1] + speeds[0]) * t
        high = ends[1] + (states[1][1] - speeds[1]) * t
        return (low, high) if low < high else ends

    def exact(x, t):
        if t <= 0.0:  # the initial discontinuity itself
            x = np.asarray(x, dtype=float)
            side = np.where(x < x0, 0, 1)
            rho, u, p = (np.array([s[i] for s in states])[side] for i in range(3))
            return {"rho": rho, "u": u, "p": p, "e": p / ((gamma - 1.0) * rho)}
        return exact_solution(x, t, states[0], states[1], gamma, x0)

    exact.valid_range = valid_range
    exact.window = None if window is None else tuple(float(w) for w in window)
    return exact
