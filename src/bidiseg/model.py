"""The continuum segregation model of §4–§5: flux functions, segregation velocities and flow dependence.

Every flux function here is a polynomial in the small-particle concentration ``phi`` (``phi_s``)
that vanishes at ``phi = 0`` and ``phi = 1``, stored in factored form ``f(phi) = K * prod(phi - rho_k)``.
The factored form is what the exact steady solver (:mod:`bidiseg.steady`) needs: its partial
fractions come straight from the roots.

Sign convention (eq 5.11): ``F^s = gammadot dbar^2 (dp/dz) / p * f``.  On an inclined plane
``dp/dz < 0``, so ``f > 0`` means small particles move down (large particles rise).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import paper

__all__ = [
    "Flux",
    "QuadraticFlux",
    "CubicFlux",
    "QuinticFlux",
    "flux_from_params",
    "w_seg_small",
    "w_seg_large",
    "mean_diameter",
    "diffusivity",
    "hydrostatic_pressure",
    "segregation_flux",
]


def _finite_positive(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if value <= 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return value


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


@dataclass(frozen=True)
class Flux:
    """A polynomial flux ``f(phi) = K * prod_k (phi - roots[k])`` with roots 0 and 1 among ``roots``.

    Subclasses give the paper's forms (:class:`QuadraticFlux`, :class:`CubicFlux` 5.13, :class:`QuinticFlux` 5.14);
    ``params`` keeps the paper's parameter names.  Calling a flux evaluates ``f(phi)`` elementwise.

    Attributes
    ----------
    K : float
        Leading factor of the factored form.
    roots : ndarray of complex
        Every root of ``f``, including 0 and 1 (complex pairs for the quintic's quadratic factor).
    params : dict
        The paper's parameters, e.g. ``{"A": 0.310, "phi_n": 0.597}``.
    name : str
        ``"quadratic"``, ``"cubic"`` or ``"quintic"``.
    """

    K: float
    roots: NDArray[np.complex128]
    params: dict[str, float] = field(default_factory=dict)
    name: str = "flux"

    def __call__(self, phi: ArrayLike) -> NDArray[np.float64]:
        """f(phi), elementwise, shaped like ``phi``."""
        phi = np.asarray(phi, dtype=float)
        out = np.full(phi.shape, self.K, dtype=complex)
        for r in self.roots:
            out = out * (phi - r)
        return out.real

    def derivative(self, phi: ArrayLike) -> NDArray[np.float64]:
        """df/dphi, from the product rule on the factored form."""
        phi = np.asarray(phi, dtype=float)
        total = np.zeros(phi.shape, dtype=complex)
        for k in range(len(self.roots)):
            term = np.full(phi.shape, self.K, dtype=complex)
            for j, r in enumerate(self.roots):
                if j != k:
                    term = term * (phi - r)
            total = total + term
        return total.real

    def _without(self, root: float, phi: ArrayLike) -> NDArray[np.float64]:
        """f(phi) / (phi - root) evaluated without dividing (root must be one of ``roots``)."""
        phi = np.asarray(phi, dtype=float)
        idx = int(np.argmin(np.abs(self.roots - root)))
        out = np.full(phi.shape, self.K, dtype=complex)
        for j, r in enumerate(self.roots):
            if j != idx:
                out = out * (phi - r)
        return out.real

    def over_phi(self, phi: ArrayLike) -> NDArray[np.float64]:
        """f(phi)/phi, exact at phi = 0 (the root at 0 is divided out analytically)."""
        return self._without(0.0, phi)

    def over_one_minus_phi(self, phi: ArrayLike) -> NDArray[np.float64]:
        """f(phi)/(1 - phi), exact at phi = 1."""
        return -self._without(1.0, phi)

    @property
    def neutral(self) -> float | None:
        """The neutral concentration parameter (phi_n for the cubic, B2 for the quintic), or None."""
        return None

    @property
    def interior_roots(self) -> NDArray[np.float64]:
        """Real roots strictly inside (0, 1): the concentrations where segregation reverses."""
        real = self.roots[np.abs(self.roots.imag) <= 1e-14 * (1 + np.abs(self.roots.real))].real
        return np.sort(real[(real > 0) & (real < 1)])


def _check_phi_n(name: str, phi_n: float) -> float:
    phi_n = _finite(name, phi_n)
    if phi_n <= 0:
        raise ValueError(f"{name} must be > 0 (the neutral concentration), got {phi_n!r}")
    return phi_n


class QuadraticFlux(Flux):
    """The symmetric flux of Dolgunin & Ukolov (eq 4.6 form): ``f = A phi (1 - phi)``.

    Parameters
    ----------
    A : float
        Segregation strength, finite and > 0.
    """

    def __init__(self, A: float):
        A = _finite_positive("A", A)
        super().__init__(K=-A, roots=np.array([0.0, 1.0], dtype=complex), params={"A": A}, name="quadratic")


class CubicFlux(Flux):
    """The bidirectional cubic flux (eq 5.13): ``f3 = A phi (1 - phi) (phi_n - phi)``.

    Parameters
    ----------
    A : float
        Segregation strength, finite and > 0 (Table 1: 0.132 at R = 3, 0.310 at R = 6).
    phi_n : float
        Neutral concentration where segregation reverses, finite and > 0; ``phi_n >= 1`` gives no reversal in
        (0, 1) (Table 1: 1.28 at R = 3, 0.597 at R = 6).
    """

    def __init__(self, A: float, phi_n: float):
        A = _finite_positive("A", A)
        phi_n = _check_phi_n("phi_n", phi_n)
        super().__init__(
            K=A, roots=np.array([0.0, 1.0, phi_n], dtype=complex), params={"A": A, "phi_n": phi_n}, name="cubic"
        )

    @property
    def neutral(self) -> float:
        """phi_n, the neutral concentration."""
        return self.params["phi_n"]


def _quadratic_roots(a: float, b: float, c: float) -> NDArray[np.complex128]:
    """Roots of a x^2 + b x + c (a != 0), a double root made exact when the discriminant is at rounding level.

    ``np.roots`` splits an exact double root into a pair ~1e-8 apart (often complex), which would turn a
    double zero of the flux inside (0, 1) into a tiny complex pair that a steady profile crosses."""
    disc = b * b - 4.0 * a * c
    if abs(disc) <= 64 * np.finfo(float).eps * max(b * b, abs(4.0 * a * c)):
        r = -b / (2.0 * a)
        return np.array([r, r], dtype=complex)
    if disc > 0:
        q = -0.5 * (b + np.copysign(np.sqrt(disc), b))  # no cancellation (Numerical Recipes 5.6)
        return np.array([q / a, c / q], dtype=complex)
    re, im = -b / (2.0 * a), np.sqrt(-disc) / (2.0 * abs(a))
    return np.array([re + 1j * im, re - 1j * im], dtype=complex)


class QuinticFlux(Flux):
    """The quintic flux (eq 5.14): ``f5 = B1 phi (1 - phi) (B2 - phi) (1 + B3 phi + B4 phi^2)``.

    Parameters
    ----------
    B1 : float
        Segregation strength, finite and > 0.
    B2 : float
        Neutral concentration (the cubic's phi_n), finite and > 0.
    B3, B4 : float
        Coefficients of the quadratic factor ``1 + B3 phi + B4 phi^2``, finite (its roots may be complex).
    """

    def __init__(self, B1: float, B2: float, B3: float, B4: float):
        B1 = _finite_positive("B1", B1)
        B2 = _check_phi_n("B2", B2)
        B3 = _finite("B3", B3)
        B4 = _finite("B4", B4)
        # K prod(phi - r): (1 - phi)(B2 - phi) = (phi - 1)(phi - B2); 1 + B3 phi + B4 phi^2 = B4 (phi - r+)(phi - r-)
        if B4 != 0.0:
            quad_roots = _quadratic_roots(B4, B3, 1.0)
            K = B1 * B4
        elif B3 != 0.0:
            quad_roots = np.array([-1.0 / B3], dtype=complex)
            K = B1 * B3
        else:
            quad_roots = np.array([], dtype=complex)
            K = B1
        roots = np.concatenate([np.array([0.0, 1.0, B2], dtype=complex), quad_roots])
        super().__init__(K=K, roots=roots, params={"B1": B1, "B2": B2, "B3": B3, "B4": B4}, name="quintic")

    @property
    def neutral(self) -> float:
        """B2, the neutral concentration."""
        return self.params["B2"]


def flux_from_params(kind: str, params: dict[str, float]) -> Flux:
    """Build a flux from its name and the paper's parameters.

    Parameters
    ----------
    kind : {"quadratic", "cubic", "quintic"}
        The flux form: (4.6), (5.13) or (5.14).
    params : dict
        Its parameters by the paper's names: ``A``; ``A, phi_n``; ``B1, B2, B3, B4``.

    Returns
    -------
    Flux
        A :class:`QuadraticFlux`, :class:`CubicFlux` or :class:`QuinticFlux`.

    Raises
    ------
    ValueError
        An unknown ``kind``, or a parameter out of range (e.g. ``A <= 0``).
    """
    kinds = {"quadratic": QuadraticFlux, "cubic": CubicFlux, "quintic": QuinticFlux}
    if kind not in kinds:
        raise ValueError(f"flux must be one of {sorted(kinds)}, got {kind!r}")
    return kinds[kind](**params)


# --- segregation velocities (5.5), (5.6) ------------------------------------------------------------


def w_seg_small(F: Flux, phi: ArrayLike) -> NDArray[np.float64]:
    """Small-particle segregation velocity (5.5): ``w^s_seg = F^s / phi^s``, with ``F^s = F(phi)``.

    ``F`` is the small-particle flux itself (e.g. ``q phi (1-phi)(phi_n - phi)`` with q < 0, figure 13);
    the root at 0 is divided out exactly, so the small-intruder limit phi -> 0+ is finite.

    Parameters
    ----------
    F : Flux
        The small-particle flux ``F^s`` as a function of phi^s.
    phi : array_like
        Small-particle concentration(s) phi^s in [0, 1].

    Returns
    -------
    ndarray
        ``w^s_seg``, shaped like ``phi``.
    """
    return F.over_phi(phi)


def w_seg_large(F: Flux, phi: ArrayLike) -> NDArray[np.float64]:
    """Large-particle segregation velocity (5.6): ``w^l_seg = -F^s / (1 - phi^s)``, exact at phi -> 1-.

    Parameters
    ----------
    F : Flux
        The small-particle flux ``F^s`` as a function of phi^s.
    phi : array_like
        Small-particle concentration(s) phi^s in [0, 1].

    Returns
    -------
    ndarray
        ``w^l_seg``, shaped like ``phi``.
    """
    return -F.over_one_minus_phi(phi)


# --- flow dependence (5.9)–(5.12) -------------------------------------------------------------------


def mean_diameter(phi_s: ArrayLike, d_s: float = 1.0, d_l: float = 2.0) -> NDArray[np.float64]:
    """Volume-weighted mean diameter (5.9): ``dbar = phi^s d^s + phi^l d^l``.

    Parameters
    ----------
    phi_s : array_like
        Small-particle concentration phi^s (``phi^l = 1 - phi^s``).
    d_s, d_l : float
        Small and large diameters (``d_l / d_s = R``).

    Returns
    -------
    ndarray
        ``dbar``, shaped like ``phi_s``.
    """
    phi_s = np.asarray(phi_s, dtype=float)
    return phi_s * d_s + (1.0 - phi_s) * d_l


def diffusivity(
    phi_s: ArrayLike, gammadot: ArrayLike, d_s: float = 1.0, d_l: float = 2.0, D0: float = paper.D0
) -> NDArray[np.float64]:
    """Binary diffusion coefficient (5.10): ``D = D0 gammadot dbar^2``.

    Parameters
    ----------
    phi_s : array_like
        Small-particle concentration phi^s.
    gammadot : array_like
        Shear rate, broadcast against ``phi_s``.
    d_s, d_l : float
        Small and large diameters.
    D0 : float
        Dimensionless diffusivity, > 0 (default :data:`bidiseg.paper.D0`).

    Returns
    -------
    ndarray
        ``D``, the broadcast shape of ``phi_s`` and ``gammadot``.
    """
    _finite_positive("D0", D0)
    return D0 * np.asarray(gammadot, dtype=float) * mean_diameter(phi_s, d_s, d_l) ** 2


def hydrostatic_pressure(
    z: ArrayLike, h: float, theta_deg: float, Phi: float = 0.6, rho: float = 1.0, g: float = 1.0
) -> NDArray[np.float64]:
    """Hydrostatic pressure (5.12): ``p = rho_* Phi g cos(theta) (h - z)``.

    Parameters
    ----------
    z : array_like
        Height above the base.
    h : float
        Flow depth (free-surface height), > 0.
    theta_deg : float
        Slope angle in degrees.
    Phi : float
        Solids volume fraction.
    rho, g : float
        Intrinsic grain density rho_* and gravity.

    Returns
    -------
    ndarray
        ``p``, shaped like ``z``.
    """
    _finite_positive("h", h)
    return rho * Phi * g * np.cos(np.deg2rad(theta_deg)) * (h - np.asarray(z, dtype=float))


def segregation_flux(
    f: Flux,
    phi_s: ArrayLike,
    z: ArrayLike,
    h: float,
    gammadot: ArrayLike,
    d_s: float = 1.0,
    d_l: float = 2.0,
) -> NDArray[np.float64]:
    """Small-particle segregation flux with its flow dependence (5.11) under hydrostatic pressure (5.12).

    ``F^s = gammadot dbar^2 (dp/dz)/p f(phi) = -gammadot dbar^2 f(phi) / (h - z)``; the prefactors
    rho_* Phi g cos(theta) cancel in (dp/dz)/p.  Diverges as 1/(h - z) at the free surface.

    Parameters
    ----------
    f : Flux
        The flux function ``f(phi)`` (5.13, 5.14).
    phi_s : array_like
        Small-particle concentration phi^s at the heights ``z``.
    z : array_like
        Heights, below ``h``.
    h : float
        Flow depth, > 0.
    gammadot : array_like
        Shear rate at ``z``.
    d_s, d_l : float
        Small and large diameters.

    Returns
    -------
    ndarray
        ``F^s``, the broadcast shape of the inputs.
    """
    _finite_positive("h", h)
    phi_s = np.asarray(phi_s, dtype=float)
    z = np.asarray(z, dtype=float)
    return -np.asarray(gammadot, dtype=float) * mean_diameter(phi_s, d_s, d_l) ** 2 * f(phi_s) / (h - z)
