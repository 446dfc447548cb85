r"""Transient segregation–diffusion, eq (4.8) with no-flux conditions (4.9), flux (5.11) and diffusion (5.10).

.. math:: \partial_t\phi + \partial_z J = 0,\qquad J = F^s - D\,\partial_z\phi,\qquad
          F^s = -\dot\gamma\,\bar d^2 f(\phi)/(h - z),\quad D = D_0\dot\gamma\,\bar d^2,\qquad J(0) = J(h) = 0.

**Scheme.** Conservative finite volumes: the face flux telescopes, so the discrete mass
``sum(dz_i phi_i)`` is a linear invariant, and BDF (whose Newton steps preserve linear invariants of a
conservative right-hand side) keeps it to rounding.  The segregation velocity diverges as 1/(h - z) at the
surface; an explicit scheme's CFL step would collapse there.  Instead the grid is graded so the
cell width near the surface is a fixed fraction of the distance to it (``dz <= grading (h - z)``),
which bounds the cell Péclet number ``|f'| dz / (D0 (h - z))`` and lets central face values be used
without oscillation, and time is integrated implicitly (scipy BDF with a tridiagonal Jacobian).
The steady state of the scheme converges to :func:`bidiseg.steady.profile` at second order.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp
from scipy.sparse import diags

from .model import Flux, mean_diameter

__all__ = ["TransientSolution", "solve", "graded_faces", "bagnold_shear_rate"]


def bagnold_shear_rate(z: NDArray, h: float) -> NDArray:
    """Bagnold shear rate, ``gammadot = (1 - z/h)^(1/2)`` (time in units of the basal shear time)."""
    return np.sqrt(np.clip(1.0 - z / h, 0.0, None))


def graded_faces(h: float, n_cells: int = 200, grading: float = 0.05, zeta_min: float = 1e-7) -> NDArray:
    """Cell faces on [0, h]: uniform spacing h/n_cells, refined so dz <= grading (h - z) near the surface,
    down to a top cell of relative thickness ~zeta_min."""
    if n_cells < 4 or not (0 < grading < 1):
        raise ValueError("n_cells must be >= 4 and grading in (0, 1)")
    faces = [0.0]
    zeta = 0.0
    while 1.0 - zeta > zeta_min:
        zeta = zeta + min(1.0 / n_cells, grading * (1.0 - zeta))
        faces.append(zeta)
    faces[-1] = 1.0
    return h * np.array(faces)


@dataclass
class TransientSolution:
    t: NDArray  # output times
    z: NDArray  # cell centres
    faces: NDArray
    phi: NDArray  # (len(t), len(z))
    mass: NDArray  # sum(dz phi) / h at each output time: the depth-mean (4.11)
    nfev: int
    message: str

    def relative_mass_drift(self) -> float:
        return float(np.max(np.abs(self.mass - self.mass[0])) / abs(self.mass[0]))


def solve(
    f: Flux,
    phi0: ArrayLike | Callable[[NDArray], NDArray],
    h: float,
    t: ArrayLike,
    R: float = 2.0,
    D0: float = 0.04,
    gammadot: Callable[[NDArray, float], NDArray] | None = None,
    n_cells: int = 200,
    grading: float = 0.05,
    rtol: float = 1e-8,
    atol: float = 1e-11,
) -> TransientSolution:
    """Integrate (4.8)-(4.9) from ``phi0`` (values at the cell centres, or a callable of z) to each time in ``t``.

    ``R`` = d^l/d^s enters through the mean diameter (5.9); lengths are in d^s.  ``gammadot(z, h)``
    defaults to :func:`bagnold_shear_rate`.  Raises RuntimeError if the integrator fails.
    """
    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"h must be finite and > 0, got {h!r}")
    if not (np.isfinite(D0) and D0 > 0):
        raise ValueError(f"D0 must be finite and > 0, got {D0!r}")
    if not (np.isfinite(R) and R >= 1):
        raise ValueError(f"R must be finite and >= 1, got {R!r}")
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) < 1 or np.any(np.diff(t) <= 0) or t[0] < 0 or not np.all(np.isfinite(t)):
        raise ValueError("t must be a finite, strictly increasing 1-D array of times >= 0")
    faces = graded_faces(h, n_cells, grading)
    zc = 0.5 * (faces[1:] + faces[:-1])
    dz = np.diff(faces)
    y0 = np.asarray(phi0(zc) if callable(phi0) else phi0, dtype=float)
    if y0.shape != zc.shape:
        raise ValueError(f"phi0 must have one value per cell ({len(zc)}), got shape {y0.shape}")
    if not np.all(np.isfinite(y0)) or np.any(y0 < 0) or np.any(y0 > 1):
        raise ValueError("phi0 must be finite and within [0, 1]")
    gd = (gammadot or bagnold_shear_rate)(faces[1:-1], h)
    zf = faces[1:-1]
    dzc = np.diff(zc)
    seg_coef = -gd / (h - zf)  # F = seg_coef * dbar^2 f(phi)

    def rhs(_t: float, y: NDArray) -> NDArray:
        phi_f = 0.5 * (y[1:] + y[:-1])
        dbar2 = mean_diameter(phi_f, 1.0, R) ** 2
        J = seg_coef * dbar2 * f(phi_f) - D0 * gd * dbar2 * np.diff(y) / dzc
        Jall = np.concatenate([[0.0], J, [0.0]])
        return -np.diff(Jall) / dz

    def jac(_t: float, y: NDArray):
        """Analytic tridiagonal Jacobian.  Each face derivative enters its two cells with opposite signs, so
        the dz-weighted column sums vanish and every BDF Newton step conserves mass to rounding."""
        phi_f = 0.5 * (y[1:] + y[:-1])
        dbar = mean_diameter(phi_f, 1.0, R)
        dbar2 = dbar**2
        ddbar2 = 2.0 * dbar * (1.0 - R)  # d(dbar^2)/dphi
        grad = np.diff(y) / dzc
        dF = seg_coef * (ddbar2 * f(phi_f) + dbar2 * f.derivative(phi_f))  # dF/dphi_f
        dDg = D0 * gd * ddbar2 * grad  # d(D)/dphi_f * grad
        dJ_left = 0.5 * (dF - dDg) + D0 * gd * dbar2 / dzc  # dJ_{i+1/2}/dy_i
        dJ_right = 0.5 * (dF - dDg) - D0 * gd * dbar2 / dzc  # dJ_{i+1/2}/dy_{i+1}
        # rhs_i = -(J_{i+1/2} - J_{i-1/2}) / dz_i
        main = np.zeros(len(y))
        main[:-1] -= dJ_left / dz[:-1]
        main[1:] += dJ_right / dz[1:]
        upper = -dJ_right / dz[:-1]  # d rhs_i / d y_{i+1}
        lower = dJ_left / dz[1:]  # d rhs_{i+1} / d y_i
        return diags([lower, main, upper], [-1, 0, 1], format="csc")

    t_span = (0.0 if t[0] > 0 else t[0], t[-1])
    sol = solve_ivp(rhs, t_span, y0, method="BDF", t_eval=t, rtol=rtol, atol=atol, jac=jac)
    if sol.status != 0:
        raise RuntimeError(f"transient: BDF integration failed: {sol.message}")
    phi = sol.y.T
    if not np.all(np.isfinite(phi)):
        raise RuntimeError("transient: non-finite concentration")
    mass = phi @ dz / h
    return TransientSolution(sol.t, zc, faces, phi, mass, int(sol.nfev), sol.message)
