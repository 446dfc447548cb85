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

from . import paper
from .model import Flux, mean_diameter

__all__ = ["TransientSolution", "solve", "graded_faces", "bagnold_shear_rate"]

#: bounds on the work an argument can ask for: cells of the graded grid, stored values len(t) x cells, and
#: right-hand-side evaluations x cells (~50 s at the ~0.25 us per cell evaluation measured here; the stiffest
#: problem of the tests uses 1.2e7)
MAX_CELLS = 20_000
MAX_OUTPUT = 10_000_000
WORK_BUDGET = 2e8


class _OverBudgetError(Exception):
    """Raised inside the right-hand side when the integrator has used up WORK_BUDGET."""


def _positive(name: str, value: float) -> float:
    """``value`` as a float, or ValueError naming ``name`` if it is not finite and > 0."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}") from None
    if not (np.isfinite(x) and x > 0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return x


def bagnold_shear_rate(z: NDArray, h: float) -> NDArray:
    """Bagnold shear rate, ``gammadot = (1 - z/h)^(1/2)`` (time in units of the basal shear time).

    Parameters
    ----------
    z : ndarray
        Heights in [0, h].
    h : float
        Flow depth.

    Returns
    -------
    ndarray
        ``gammadot`` shaped like ``z`` (0 at and above the surface).
    """
    return np.sqrt(np.clip(1.0 - z / h, 0.0, None))


def _graded_cell_count(n_cells: int, grading: float, zeta_min: float) -> float:
    """Cells :func:`graded_faces` makes: a uniform part up to 1 - zeta = 1/(n_cells grading), then a geometric part
    shrinking 1 - zeta by (1 - grading) per cell down to zeta_min."""
    top = min(1.0, 1.0 / (n_cells * grading))
    return max(n_cells * (1.0 - top), 0.0) + np.log(max(top / zeta_min, 1.0)) / -np.log1p(-grading) + 1


def graded_faces(h: float, n_cells: int = 200, grading: float = 0.05, zeta_min: float = 1e-7) -> NDArray:
    """Cell faces on [0, h]: uniform spacing h/n_cells, refined so dz <= grading (h - z) near the surface.

    Parameters
    ----------
    h : float
        Flow depth, finite and > 0.
    n_cells : int
        Cells of the uniform part, in [4, MAX_CELLS].
    grading : float
        Largest cell width relative to the distance to the surface, in (0, 1).
    zeta_min : float
        Relative thickness ``1 - z/h`` of the top cell, in (0, 1).

    Returns
    -------
    ndarray
        Increasing faces from 0 to h.

    Raises
    ------
    ValueError
        An argument out of range, or a grid of more than MAX_CELLS cells.
    """
    h = _positive("h", h)
    if not (isinstance(n_cells, (int, np.integer)) or (isinstance(n_cells, float) and n_cells.is_integer())):
        raise ValueError(f"n_cells must be an integer, got {n_cells!r}")
    if not 4 <= n_cells <= MAX_CELLS:
        raise ValueError(f"n_cells must be in [4, {MAX_CELLS}], got {n_cells!r}")
    if not (np.isfinite(grading) and 0 < grading < 1):
        raise ValueError(f"grading must be in (0, 1), got {grading!r}")
    if not (np.isfinite(zeta_min) and 0 < zeta_min < 1):
        raise ValueError(f"zeta_min must be in (0, 1), got {zeta_min!r}")
    cells = _graded_cell_count(int(n_cells), grading, zeta_min)
    if cells > MAX_CELLS:
        raise ValueError(f"grading = {grading!r} with n_cells = {n_cells} and zeta_min = {zeta_min!r} makes "
                         f"~{cells:.3g} cells (more than MAX_CELLS = {MAX_CELLS}): use fewer n_cells or a larger grading")
    faces = [0.0]
    zeta = 0.0
    while 1.0 - zeta > zeta_min:
        zeta = zeta + min(1.0 / n_cells, grading * (1.0 - zeta))
        faces.append(zeta)
    faces[-1] = 1.0
    return h * np.array(faces)


@dataclass
class TransientSolution:
    """The concentration of a transient run at its output times (made by :func:`solve`).

    Attributes
    ----------
    t : ndarray
        Output times.
    z : ndarray
        Cell centres.
    faces : ndarray
        Cell faces (``len(z) + 1``).
    phi : ndarray
        phi^s, shape ``(len(t), len(z))``.
    mass : ndarray
        ``sum(dz phi) / h`` at each output time: the depth-mean (4.11), conserved to rounding.
    nfev : int
        Right-hand-side evaluations of the integrator.
    message : str
        The integrator's message.
    """

    t: NDArray  # output times
    z: NDArray  # cell centres
    faces: NDArray
    phi: NDArray  # (len(t), len(z))
    mass: NDArray  # sum(dz phi) / h at each output time: the depth-mean (4.11)
    nfev: int
    message: str

    def relative_mass_drift(self) -> float:
        """Largest relative change of the depth-mean ``mass`` from its initial value."""
        return float(np.max(np.abs(self.mass - self.mass[0])) / abs(self.mass[0]))


def _initial_state(phi0: ArrayLike | Callable[[NDArray], NDArray], zc: NDArray) -> NDArray:
    """phi0 at the cell centres ``zc``: finite, within [0, 1], and holding both species (0 < phibar < 1)."""
    y0 = np.asarray(phi0(zc) if callable(phi0) else phi0, dtype=float)
    if y0.shape != zc.shape:
        raise ValueError(f"phi0 must have one value per cell ({len(zc)}), got shape {y0.shape}")
    if not np.all(np.isfinite(y0)) or np.any(y0 < 0) or np.any(y0 > 1):
        raise ValueError("phi0 must be finite and within [0, 1]")
    if np.all(y0 == 0) or np.all(y0 == 1):  # depth-mean phibar = sum(dz phi0) / h is 0 or 1
        raise ValueError(f"phi0 has depth-mean phibar = {y0[0]:g}: one species only, phibar must be in (0, 1)")
    return y0


def _check_flux(f: Flux) -> None:
    """f and its derivative must be finite on [0, 1] (they are evaluated at face values within it)."""
    phi = np.linspace(0.0, 1.0, 65)
    try:
        ok = np.all(np.isfinite(f(phi))) and np.all(np.isfinite(f.derivative(phi)))
    except (AttributeError, TypeError) as err:
        raise ValueError(f"f must be a Flux (callable with .derivative), got {f!r}: {err}") from None
    if not ok:
        raise ValueError(f"f = {f!r} is not finite on [0, 1]")


def _shear_rate(gammadot: Callable[[NDArray, float], NDArray], zf: NDArray, h: float) -> NDArray:
    """gammadot at the interior faces ``zf``: finite and > 0 (a zero or negative rate makes D <= 0, ill-posed)."""
    gd = np.broadcast_to(np.asarray(gammadot(zf, h), dtype=float), zf.shape)
    bad = ~(np.isfinite(gd) & (gd > 0))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"the shear rate gammadot(z, h) must be finite and > 0 at every interior face, got "
                         f"{gd[i]:g} at z = {zf[i]:g} ({int(bad.sum())} of {len(zf)} faces)")
    return np.array(gd)


def solve(
    f: Flux,
    phi0: ArrayLike | Callable[[NDArray], NDArray],
    h: float,
    t: ArrayLike,
    R: float = 2.0,
    D0: float = paper.D0,
    gammadot: Callable[[NDArray, float], NDArray] | None = None,
    n_cells: int = 200,
    grading: float = 0.05,
    rtol: float = 1e-8,
    atol: float = 1e-11,
) -> TransientSolution:
    """Integrate (4.8)-(4.9) from ``phi0`` (values at the cell centres, or a callable of z) to each time in ``t``.

    ``R`` = d^l/d^s enters through the mean diameter (5.9); lengths are in d^s.  ``gammadot(z, h)``
    defaults to :func:`bagnold_shear_rate`.

    Parameters
    ----------
    f : Flux
        The flux function (5.13, 5.14), finite on [0, 1].
    phi0 : array_like or callable
        Initial phi^s at the cell centres, or a function of z giving it; within [0, 1], with both species present.
    h : float
        Flow depth, > 0.
    t : array_like
        Output times: finite, strictly increasing, >= 0, ending after 0.
    R : float
        Size ratio d^l/d^s, >= 1.
    D0 : float
        Dimensionless diffusivity, > 0 (default :data:`bidiseg.paper.D0`).
    gammadot : callable, optional
        ``gammadot(z, h)``, the shear rate, finite and > 0 at every interior face.
    n_cells, grading : int, float
        The grid (:func:`graded_faces`).
    rtol, atol : float
        Tolerances of the BDF integrator, > 0.

    Returns
    -------
    TransientSolution
        phi^s at each time in ``t`` and the depth-mean history.

    Raises
    ------
    ValueError
        Naming the argument, for: h, D0, rtol or atol not finite and > 0; R < 1; t not a finite increasing array of
        times >= 0 ending after 0, or asking for more than MAX_OUTPUT stored values; a grid of more than MAX_CELLS
        cells; phi0 outside [0, 1] or with depth-mean phibar not in (0, 1); f not finite on [0, 1]; a shear rate
        gammadot(z, h) not finite and > 0 at every interior face.
    RuntimeError
        If the integrator fails or needs more than WORK_BUDGET right-hand-side cell evaluations.
    """
    h, D0, rtol, atol = (_positive(k, v) for k, v in (("h", h), ("D0", D0), ("rtol", rtol), ("atol", atol)))
    if not (np.isfinite(R) and R >= 1):
        raise ValueError(f"R must be finite and >= 1, got {R!r}")
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) < 1 or np.any(np.diff(t) <= 0) or t[0] < 0 or not np.all(np.isfinite(t)):
        raise ValueError("t must be a finite, strictly increasing 1-D array of times >= 0")
    if t[-1] <= 0:
        raise ValueError(f"t must end at a time > 0, got t = {t.tolist()}")
    faces = graded_faces(h, n_cells, grading)
    zc = 0.5 * (faces[1:] + faces[:-1])
    dz = np.diff(faces)
    if len(t) * len(zc) > MAX_OUTPUT:
        raise ValueError(f"t has {len(t)} times x {len(zc)} cells = {len(t) * len(zc):.3g} stored values "
                         f"(more than MAX_OUTPUT = {MAX_OUTPUT:.0e}): ask for fewer output times")
    y0 = _initial_state(phi0, zc)
    _check_flux(f)
    zf = faces[1:-1]
    gd = _shear_rate(gammadot or bagnold_shear_rate, zf, h)
    dzc = np.diff(zc)
    seg_coef = -gd / (h - zf)  # F = seg_coef * dbar^2 f(phi)
    max_nfev = max(int(WORK_BUDGET / len(zc)), 1)
    nfev = 0

    def rhs(_t: float, y: NDArray) -> NDArray:
        nonlocal nfev
        nfev += 1
        if nfev > max_nfev:
            raise _OverBudgetError(_t)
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
    try:
        sol = solve_ivp(rhs, t_span, y0, method="BDF", t_eval=t, rtol=rtol, atol=atol, jac=jac)
    except _OverBudgetError as stop:
        raise RuntimeError(f"transient: BDF gave up at t = {stop.args[0]:.3g} < t_end = {t[-1]:g} after {max_nfev} "
                           f"right-hand-side evaluations on {len(zc)} cells (WORK_BUDGET = {WORK_BUDGET:.0e}): "
                           "the problem is too stiff or ill-posed for these arguments") from None
    if not sol.success or sol.status != 0:
        raise RuntimeError(f"transient: BDF integration failed: {sol.message}")
    phi = sol.y.T
    if not np.all(np.isfinite(phi)):
        raise RuntimeError("transient: non-finite concentration")
    mass = phi @ dz / h
    return TransientSolution(sol.t, zc, faces, phi, mass, int(sol.nfev), sol.message)
