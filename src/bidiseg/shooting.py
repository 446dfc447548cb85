"""The paper's way to solve (5.15): shooting on the two-point problem (4.12)-(4.15), and solve_bvp.

These are the *baselines* that :mod:`bidiseg.steady` is measured against (``benchmarks/steady.py``).
Both stop short of the singular surface, at z = h (1 - eps), as a shooting code must.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_bvp, solve_ivp
from scipy.optimize import brentq

from . import paper
from .model import Flux
from .steady import Solver, check_inputs

__all__ = ["shooting_profile", "bvp_profile"]


def _rhs(f: Flux, h: float, D0: float):
    def rhs(z, y):
        phi = y[0]
        return np.array([-f(np.atleast_1d(phi))[0] / (D0 * (h - z)), phi / h])

    return rhs


def shooting_profile(
    f: Flux, phibar: float, z: ArrayLike, h: float, D0: float = paper.D0, rtol: float = 1e-8, eps: float = 1e-6
) -> NDArray[np.float64]:
    """Shooting (4.13)-(4.15): RK45 for (phi, psi) from z = 0 to h(1 - eps), brentq on phi(0) so psi(h) = phibar.

    Values above h(1 - eps) are the last integrated value (the method cannot reach the surface).

    Parameters
    ----------
    f : Flux
        The flux function.
    phibar : float
        Depth-mean concentration (4.11), in (0, 1).
    z : array_like
        Heights in [0, h].
    h : float
        Flow depth, > 0.
    D0 : float
        Dimensionless diffusivity (default :data:`bidiseg.paper.D0`).
    rtol : float
        Relative tolerance of RK45.
    eps : float
        Where the integration stops, ``z = h (1 - eps)``.

    Returns
    -------
    ndarray
        phi^s shaped like ``z``.
    """
    phibar, h, D0 = check_inputs(phibar, h, D0)
    z = np.asarray(z, dtype=float)
    key = Solver(f, D0).interval_for(phibar)
    if key is None:
        return np.full(z.shape, phibar)
    r_s, r_b = key
    z_end = h * (1.0 - eps)
    rhs = _rhs(f, h, D0)

    def shoot(phib: float, dense: bool = False):
        return solve_ivp(rhs, (0.0, z_end), [phib, 0.0], method="RK45", rtol=rtol, atol=rtol * 1e-3, dense_output=dense)

    def miss(phib: float) -> float:
        sol = shoot(phib)
        if sol.status != 0:
            raise RuntimeError(f"shooting: solve_ivp failed: {sol.message}")
        phi_end, psi_end = sol.y[:, -1]
        return psi_end + eps * phi_end - phibar

    lo, hi = sorted((phibar, r_b))
    span = hi - lo
    phib = brentq(miss, lo + 1e-15 * span, hi - 1e-15 * span, xtol=1e-15, rtol=1e-15, maxiter=200)
    sol = shoot(phib, dense=True)
    zz = np.minimum(z, z_end)
    return sol.sol(zz)[0]


def bvp_profile(
    f: Flux, phibar: float, z: ArrayLike, h: float, D0: float = paper.D0, tol: float = 1e-6, eps: float = 1e-8
) -> NDArray[np.float64]:
    """scipy.integrate.solve_bvp on (4.12) + (4.14), posed in s = -ln(1 - z/h) on [0, -ln eps].

    Posed in z, solve_bvp fails here with a singular Jacobian (the 1/(h - z) singularity); in s the
    problem is autonomous, d phi/ds = -f/D0, d psi/ds = phi e^{-s}, psi(0) = 0, psi(S) + eps phi(S) = phibar.

    Parameters
    ----------
    f : Flux
        The flux function.
    phibar : float
        Depth-mean concentration (4.11), in (0, 1).
    z : array_like
        Heights in [0, h].
    h : float
        Flow depth, > 0.
    D0 : float
        Dimensionless diffusivity (default :data:`bidiseg.paper.D0`).
    tol : float
        solve_bvp's tolerance.
    eps : float
        Where the domain stops, ``z = h (1 - eps)``.

    Returns
    -------
    ndarray
        phi^s shaped like ``z``.

    Raises
    ------
    RuntimeError
        If solve_bvp does not converge.
    """
    phibar, h, D0 = check_inputs(phibar, h, D0)
    z = np.asarray(z, dtype=float)
    S = -np.log(eps)
    mesh = np.linspace(0.0, S, 200)

    def fun(s, y):
        return np.vstack([-f(y[0]) / D0, y[0] * np.exp(-s)])

    def bc(ya, yb):
        return np.array([ya[1], yb[1] + eps * yb[0] - phibar])

    # solve_bvp diverges from a uniform guess for most Table 1 cases: seed it with a coarse shot (rtol 1e-3),
    # whose cost is part of this method's time
    z_mesh = h * -np.expm1(-mesh)
    phi0 = shooting_profile(f, phibar, z_mesh, h, D0, rtol=1e-3, eps=eps)
    psi0 = np.concatenate([[0.0], np.cumsum(0.5 * (phi0[1:] + phi0[:-1]) * np.diff(z_mesh))]) / h
    y0 = np.vstack([phi0, psi0])
    sol = solve_bvp(fun, bc, mesh, y0, tol=tol, max_nodes=500_000)
    if sol.status != 0:
        raise RuntimeError(f"solve_bvp failed: {sol.message}")
    zeta = np.minimum(z / h, 1.0 - eps)
    return sol.sol(-np.log1p(-zeta))[0]
