r"""Exact steady concentration profiles: eq (5.15) with the depth-mean constraint (4.11).

.. math::  \frac{d\phi}{dz} = -\frac{f(\phi)}{D_0 (h - z)}, \qquad \frac1h\int_0^h \phi\,dz = \bar\phi .

**Formulation.**  In :math:`s = -\ln(1 - z/h)` the equation is autonomous, :math:`d\phi/ds = -f/D_0`,
so separation of variables gives the inverse profile in closed form,

.. math::  1 - z/h = \exp\{\Lambda(\phi) - \Lambda(\phi_b)\}, \qquad \Lambda(\phi) = D_0 \int \frac{d\phi}{f(\phi)},

where :math:`\Lambda` is written by partial fractions from the roots of ``f``.  A profile lives between two
adjacent roots of ``f`` in [0, 1]: the *surface root* ``r_s`` it runs into at z = h (the pure phase,
or a neutral concentration) and the *base root* ``r_b`` it leaves.  We never form ``phi`` near a root
by subtraction: the state is the logistic coordinate ``u``,
``phi = r_s + (r_b - r_s) sigma(u)``, so ``log|phi - r_s| = log|Delta| - softplus(-u)`` and
``log|phi - r_b| = log|Delta| - softplus(u)`` are exact even when the base value is within
1e-300 of a pure phase (strong segregation).  A root just outside the interval (phi_n -> 1, R ~ 4,
a near-double root) is merged with the endpoint by a divided difference, so phi_n = 1 exactly is a
double root handled by the same formula.

The depth-mean is an integral of the exact inverse profile,
``(phibar - r_s)/Delta = sigma(u_b) - C(u_b)``, ``C(u_b) = int_{-inf}^{u_b} exp(Lambda(u) - Lambda(u_b)) sigma'(u) du``,
tabulated once per flux on panels uniform in ``u + Lambda(u)`` (so each panel is smooth on the unit scale
in both variables) with 8-point Gauss–Legendre; every phibar of that flux then costs one short Newton
solve.  Evaluating the profile at a height is one monotone Newton solve of ``Lambda(u) = Lambda(u_b) + log(1 - z/h)``.

The paper's shooting method (4.13–4.15) is in :mod:`bidiseg.shooting`, used as the baseline.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from . import paper
from .model import Flux

__all__ = ["profile", "solve", "Solver", "SteadySolution", "check_inputs", "HARD_CASES", "SOLVER_CACHE_SIZE"]

#: The stability suite: (name, flux kind, parameters, phibar).  Each must be finite and within 1e-8 of exact.
HARD_CASES: list[tuple[str, str, dict, float]] = [
    ("phibar = phi_n + 1e-7", "cubic", {"A": 0.31, "phi_n": 0.597}, 0.597 + 1e-7),
    ("phibar = phi_n - 1e-7", "cubic", {"A": 0.31, "phi_n": 0.597}, 0.597 - 1e-7),
    ("phibar = 1e-6 (R = 6)", "cubic", {"A": 0.31, "phi_n": 0.597}, 1e-6),
    ("phibar = 1 - 1e-6 (R = 6)", "cubic", {"A": 0.31, "phi_n": 0.597}, 1 - 1e-6),
    ("phibar = 1e-6 (R = 3)", "cubic", {"A": 0.132, "phi_n": 1.28}, 1e-6),
    ("phibar = 1 - 1e-6 (R = 3)", "cubic", {"A": 0.132, "phi_n": 1.28}, 1 - 1e-6),
    ("phi_n = 1 + 1e-9 (near-double root)", "cubic", {"A": 0.2, "phi_n": 1 + 1e-9}, 0.5),
    ("phi_n = 1 - 1e-9 (near-double root)", "cubic", {"A": 0.2, "phi_n": 1 - 1e-9}, 0.5),
    ("very weak, A/D0 = 0.03", "cubic", {"A": 0.0012, "phi_n": 0.597}, 0.3),
    ("very strong, A/D0 = 500 (R = 3)", "cubic", {"A": 20.0, "phi_n": 1.28}, 0.5),
    ("very strong, A/D0 = 500 (R = 6)", "cubic", {"A": 20.0, "phi_n": 0.597}, 0.3),
]

_U_TAB = 40.0  # table range in u: sigma'(u) < 4.3e-18 beyond it
_ROOT_TOL = 1e-14
_MAX_PANELS = 400_000
_LAM_CAP = 2000.0
_NARROW = 1e-9


# --- small stable helpers ----------------------------------------------------------------------------


def _softplus(x: NDArray) -> NDArray:
    """log(1 + e^x) without overflow."""
    return np.logaddexp(0.0, x)


def _sigmoid(x: NDArray) -> NDArray:
    return np.exp(-_softplus(-x))


def _log1p_over_x(x: NDArray) -> NDArray:
    """log(1+x)/x for x >= 0, equal to 1 at x = 0."""
    x = np.asarray(x, dtype=float)
    small = x < 1e-8
    xs = np.where(small, 1.0, x)
    return np.where(small, 1.0 - x / 2.0, np.log1p(xs) / xs)


def _newton_increasing(
    g: Callable[[NDArray, NDArray], tuple[NDArray, NDArray]],
    target: NDArray,
    lo: NDArray,
    hi: NDArray,
    x0: NDArray,
    tol: float = 1e-15,
) -> NDArray:
    """Solve g(x) = target for increasing g on brackets [lo, hi] (vectorised, Newton with bisection guard).

    ``g(x, idx)`` returns value and slope at ``x`` for the elements ``idx`` of the problem: only the elements
    not yet converged are evaluated, so a few slow points do not cost a full evaluation per iteration."""
    x = np.clip(x0, lo, hi).astype(float)
    lo = lo.astype(float).copy()
    hi = hi.astype(float).copy()
    act = np.arange(x.size)
    clipped = np.zeros(x.size, dtype=bool)
    for _ in range(200):
        xa, la, ha = x[act], lo[act], hi[act]
        val, der = g(xa, act)
        r = val - target[act]
        la = np.where(r < 0, xa, la)
        ha = np.where(r > 0, xa, ha)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(der > 0, r / der, 0.0)
        x_new = xa - step
        # a Newton step beyond the bracket goes to the bracket's end once (the root may sit there: z = 0 is
        # u_b itself, or a table break), then falls back to bisection, which reaches an end only linearly
        tiny = (der > 0) & (np.abs(step) <= tol * (1.0 + np.abs(xa)))  # converged (x_new may round onto xa)
        out = ~((x_new > la) & (x_new < ha)) & ~tiny | (der <= 0) | ~np.isfinite(x_new)
        end = np.where(step < 0, ha, la)
        clip = out & ~clipped[act] & (der > 0) & np.isfinite(x_new) & (end != xa)
        x_new = np.where(clip, end, np.where(out, 0.5 * (la + ha), x_new))
        clipped[act] = clip
        done = tiny | (np.abs(x_new - xa) <= tol * (1.0 + np.abs(xa))) | (r == 0) | (ha - la <= 2e-15 * (1.0 + np.abs(xa)))
        x[act] = np.where(r == 0, xa, x_new)
        lo[act], hi[act] = la, ha
        act = act[~done]
        if act.size == 0:
            return x
    raise RuntimeError("steady: Newton iteration did not converge (please report: this is a bug)")


# --- the antiderivative Lambda(u) on one interval ----------------------------------------------------


def _divided_difference(K: float, roots: NDArray, x0: float, x1: float) -> tuple[complex, complex, complex]:
    """P(x0), P(x1), P[x0, x1] for P(x) = K prod(x - roots), by the Leibniz rule (exact when x0 == x1)."""
    v0 = complex(K)
    v1 = complex(K)
    dd = 0j
    for r in roots:
        dd = v0 + dd * (x1 - r)
        v0 = v0 * (x0 - r)
        v1 = v1 * (x1 - r)
    return v0, v1, dd


@dataclass
class _Endpoint:
    r: float  # the root
    side: float  # sign(phi - r) inside the interval
    coef: float = 0.0  # single root: residue c_r
    cluster: float | None = None  # clustered outside root nu (None: single root)
    alpha: float = 0.0
    beta: float = 0.0


@dataclass
class _Interval:
    """Lambda(u) = D0 * int dphi / f on the interval between surface root r_s and base root r_b."""

    flux: Flux
    D0: float
    r_s: float
    r_b: float
    ends: tuple[_Endpoint, _Endpoint] = field(init=False)
    other_roots: NDArray = field(init=False)
    other_coefs: NDArray = field(init=False)
    p_left: float = field(init=False)  # Lambda'(u) as u -> -inf (at the surface root)
    nodes: int = 8  # Gauss-Legendre nodes per panel
    tol: float = 1e-15  # relative Newton tolerance in u
    table: dict = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        self.gl_x, self.gl_w = np.polynomial.legendre.leggauss(self.nodes)
        self.delta = self.r_b - self.r_s
        self.log_abs_delta = float(np.log(abs(self.delta)))
        roots = np.asarray(self.flux.roots, dtype=complex)
        used: set[int] = set()
        ends = []
        for r, side in ((self.r_s, np.sign(self.r_b - self.r_s)), (self.r_b, np.sign(self.r_s - self.r_b))):
            i = int(np.argmin(np.abs(roots - r)))
            used.add(i)
            ends.append(_Endpoint(r=r, side=float(side)))
        cluster_tol = 0.05 * abs(self.delta)
        for e in ends:
            # a real root just outside this endpoint (or coinciding with it): merge by divided difference
            cand = [
                j
                for j in range(len(roots))
                if j not in used and abs(roots[j].imag) < _ROOT_TOL and abs(roots[j].real - e.r) <= cluster_tol
            ]
            if cand:
                j = min(cand, key=lambda j: abs(roots[j].real - e.r))
                used.add(j)
                e.cluster = float(roots[j].real)
        for e in ends:
            extra = [j for j in range(len(roots)) if j not in used and abs(roots[j].imag) < _ROOT_TOL
                     and abs(roots[j].real - e.r) <= cluster_tol]
            if extra:
                raise ValueError(f"steady: the {self.flux.name} flux {self.flux.params} has a root of multiplicity "
                                 f">= 3 at phi = {e.r:.6g}, which the exact solver does not handle")
        others = np.array([roots[j] for j in range(len(roots)) if j not in used], dtype=complex)
        self.other_roots = others
        # residues of 1/f at the simple other roots (c_k = 1/f'(rho_k)); clusters of near-coincident other roots
        # (a double root outside the interval) are summed by a contour integral instead (see _cluster_terms)
        singles, self.clusters = self._group_others(others)
        self.single_roots = others[singles]
        coefs = []
        for rho in self.single_roots:
            prod = complex(self.flux.K)
            for r in np.delete(roots, int(np.argmin(np.abs(roots - rho)))):
                prod *= rho - r
            coefs.append(1.0 / prod)
        self.other_coefs = np.array(coefs, dtype=complex)
        for e in ends:
            if e.cluster is None:
                # residue of 1/f at a simple endpoint root
                prod = complex(self.flux.K)
                for r in roots:
                    if r != e.r:
                        prod *= e.r - r
                e.coef = float((1.0 / prod).real)
                continue
            # 1/f = alpha/((phi-r)(phi-nu)) + beta/(phi-nu) + sum_k c_k/(phi-rho_k), with
            # alpha = 1/P(r), beta = -P[r,nu]/(P(r)P(nu)), P = K prod over the remaining roots
            rest = list(roots)
            rest.remove(min(rest, key=lambda r: abs(r - e.r)))
            rest.remove(min(rest, key=lambda r: abs(r - e.cluster)))
            P0, P1, Pdd = _divided_difference(self.flux.K, np.array(rest, dtype=complex), e.r, e.cluster)
            e.alpha = float((1.0 / P0).real)
            e.beta = float((-Pdd / (P0 * P1)).real)
        self.ends = (ends[0], ends[1])
        if self.ends[0].cluster == self.ends[0].r:  # exact double root at the surface: Lambda ~ -e^{-u}, no slope
            self.p_left = np.inf
        else:
            self.p_left = float(self.dLambda(np.array([-745.0]))[0])
        if not (self.p_left > 0 and self.dLambda(np.array([0.0]))[0] > 0):
            raise RuntimeError("steady: internal orientation error (Lambda must increase towards the base)")

    # -- geometry in u --
    def _dist(self, u: NDArray, which: int) -> tuple[NDArray, NDArray]:
        """(log d, d) where d = |phi - endpoint|; which 0 = surface root, 1 = base root."""
        logd = self.log_abs_delta - _softplus(-u if which == 0 else u)
        return logd, np.exp(logd)

    def phi(self, u: NDArray) -> NDArray:
        u = np.asarray(u, dtype=float)
        near_s = self.r_s + self.delta * _sigmoid(u)
        near_b = self.r_b - self.delta * _sigmoid(-u)
        return np.where(u <= 0, near_s, near_b)

    def _endpoint_term(self, e: _Endpoint, logd: NDArray, d: NDArray) -> NDArray:
        if e.cluster is None:
            return e.coef * logd
        dlt = abs(e.cluster - e.r)
        with np.errstate(over="ignore", divide="ignore"):
            x = dlt / d
        return -e.side * e.alpha * _log1p_over_x(x) / d + e.beta * np.log(d + dlt)

    def Lambda(self, u: NDArray) -> NDArray:
        u = np.asarray(u, dtype=float)
        total = np.zeros(u.shape)
        for which, e in enumerate(self.ends):
            logd, d = self._dist(u, which)
            total = total + self._endpoint_term(e, logd, d)
        if len(self.other_roots):
            ph = self.phi(u)
            acc = np.zeros(u.shape, dtype=complex)
            for c, rho in zip(self.other_coefs, self.single_roots):
                acc = acc + c * np.log((ph - rho).astype(complex))
            for cl in self.clusters:
                acc = acc + self._cluster_term(cl, ph)
            total = total + acc.real
        return self.D0 * total

    def _group_others(self, others: NDArray) -> tuple[NDArray, list[dict]]:
        """Split the other roots into simple ones and clusters (roots closer to each other than a tenth of their
        distance to the interval, where partial fractions would cancel catastrophically, e.g. B2 equal to a root
        of 1 + B3 phi + B4 phi^2).  Each cluster gets a circle (centre, radius) for :meth:`_cluster_term`."""
        lo, hi = min(self.r_s, self.r_b), max(self.r_s, self.r_b)

        def dist_to_interval(z: complex) -> float:
            return float(abs(z - min(max(z.real, lo), hi)))

        n = len(others)
        label = list(range(n))
        for i in range(n):
            for j in range(i + 1, n):
                if abs(others[i] - others[j]) < 0.1 * min(dist_to_interval(others[i]), dist_to_interval(others[j])):
                    old, new = label[j], label[i]
                    label = [new if x == old else x for x in label]
        singles, clusters = [], []
        for lab in sorted(set(label)):
            idx = [k for k in range(n) if label[k] == lab]
            if len(idx) == 1:
                singles.append(idx[0])
                continue
            members = others[idx]
            centre = complex(members.mean())
            spread = float(np.max(np.abs(members - centre)))
            outside = [z for k, z in enumerate(others) if k not in idx]
            far = min([dist_to_interval(centre)] + [abs(z - centre) for z in outside]
                      + [abs(r - centre) for r in (self.r_s, self.r_b)])
            radius = float(np.sqrt(max(spread, far / 64.0) * far))
            if not spread < radius < far:
                raise ValueError(f"steady: the {self.flux.name} flux {self.flux.params} has roots too close to "
                                 f"each other and to the profile's interval to separate")
            clusters.append({"centre": centre, "radius": radius, "right": centre.real > hi})
        return np.array(singles, dtype=int), clusters

    _CONTOUR = np.exp(2j * np.pi * np.arange(64) / 64)

    def _cluster_term(self, cl: dict, ph: NDArray) -> NDArray:
        """Sum over a cluster's roots of Res[log(+-(phi - zeta)) / f(zeta)]: the cluster's part of int dphi / f,
        exact for any multiplicity, by the 64-point trapezoid rule on a circle round the cluster (geometric
        convergence: the integrand is analytic on an annulus of radius ratio >= 8 either side of it).

        The log's branch cut points away from the cluster (it lies on one side of the interval); the other
        branch only shifts Lambda by a constant."""
        zeta = cl["centre"] + cl["radius"] * self._CONTOUR
        fz = np.full(zeta.shape, complex(self.flux.K))
        for r in self.flux.roots:
            fz = fz * (zeta - r)
        diff = zeta[None, :] - ph[..., None] if cl["right"] else ph[..., None] - zeta[None, :]
        return np.mean(np.log(diff) * ((zeta - cl["centre"]) / fz)[None, :], axis=-1)

    def dLambda(self, u: NDArray) -> NDArray:
        """Lambda'(u) = -D0 / (K Delta prod_{rho not r_s, r_b} (phi - rho)): smooth, positive."""
        u = np.asarray(u, dtype=float)
        ph = self.phi(u)
        prod = np.full(u.shape, complex(self.flux.K) * self.delta)
        for rho in self.other_roots:
            prod = prod * (ph - rho)
        for which, e in enumerate(self.ends):
            if e.cluster is not None:
                _, d = self._dist(u, which)
                prod = prod * (e.side * (d + abs(e.cluster - e.r)))
        return -self.D0 / prod.real

    def value_and_slope(self, u: NDArray) -> tuple[NDArray, NDArray]:
        return self.Lambda(u), self.dLambda(u)

    def _g_lambda(self, u: NDArray, idx: NDArray) -> tuple[NDArray, NDArray]:
        return self.Lambda(u), self.dLambda(u)

    # -- the cumulative mean table --
    def _chi_breakpoints(self, u_lo: float, u_hi: float) -> NDArray:
        """Panel ends on [u_lo, u_hi], near-uniform in chi = u + Lambda(u) (unit step; chi' >= 1), placed by
        interpolating a sampled chi(u): panels need not be exactly uniform, only smooth on the unit scale."""
        samples = np.linspace(u_lo, u_hi, max(8, int(np.ceil(4 * (u_hi - u_lo))) + 1))
        chi = samples + self.Lambda(samples)
        # refine where chi jumps by more than 1 between samples (steep Lambda near a double root)
        for _ in range(30):
            jump = np.diff(chi) > 1.0
            if not np.any(jump):
                break
            mids = 0.5 * (samples[1:] + samples[:-1])[jump]
            samples = np.sort(np.concatenate([samples, mids]))
            chi = samples + self.Lambda(samples)
            if len(samples) > _MAX_PANELS:
                raise RuntimeError("steady: too many quadrature panels (please report: this is a bug)")
        n = max(int(np.ceil(chi[-1] - chi[0])), 4)
        u_k = np.interp(np.linspace(chi[0], chi[-1], n + 1), chi, samples)
        u_k[0], u_k[-1] = u_lo, u_hi
        return u_k

    def _panel_integrals(self, u_k: NDArray, lam_ref: NDArray) -> NDArray:
        """int over each panel [u_k, u_k+1] of exp(Lambda(v) - lam_ref) sigma'(v) dv (8-point Gauss-Legendre)."""
        mid = 0.5 * (u_k[1:] + u_k[:-1])
        half = 0.5 * (u_k[1:] - u_k[:-1])
        nodes = mid[:, None] + half[:, None] * self.gl_x[None, :]
        vals = np.exp(self.Lambda(nodes) - lam_ref[:, None]) * _sigmoid(nodes) * _sigmoid(-nodes)
        return np.sum(self.gl_w[None, :] * vals, axis=1) * half

    def _level(self, lam_target: float, lo: float, hi: float) -> float:
        """u in [lo, hi] where Lambda(u) = lam_target (clipped to the ends)."""
        lam_lo, lam_hi = self.Lambda(np.array([lo, hi]))
        if lam_target <= lam_lo:
            return lo
        if lam_target >= lam_hi:
            return hi
        return float(_newton_increasing(self._g_lambda, np.array([lam_target]), np.array([lo]), np.array([hi]),
                                        np.array([0.5 * (lo + hi)]))[0])

    def build_table(self) -> dict:
        """Cumulative C(u) on [U0, U1]: |u| <= 40 and |Lambda(u) - Lambda(0)| <= 2000 (near a double root
        Lambda grows like 1/distance; beyond the cap exp(Lambda(v) - Lambda(u)) underflows for v in the table)."""
        if self.table:
            return self.table
        lam_lo, lam0, lam_hi = self.Lambda(np.array([-_U_TAB, 0.0, _U_TAB]))
        U0 = -_U_TAB if lam_lo >= lam0 - _LAM_CAP else self._level(lam0 - _LAM_CAP, -_U_TAB, 0.0)
        U1 = _U_TAB if lam_hi <= lam0 + _LAM_CAP else self._level(lam0 + _LAM_CAP, 0.0, _U_TAB)
        u_k = self._chi_breakpoints(U0, U1)
        lam_k = self.Lambda(u_k)
        J = self._panel_integrals(u_k, lam_k[1:])
        logI = lam_k[1:] + np.log(np.maximum(J, 1e-300))
        logC0 = np.log(self._C_direct(U0)) + lam_k[0]
        logS = np.logaddexp.accumulate(np.concatenate([[logC0], logI]))
        C_k = np.exp(logS - lam_k)
        self.table = {"u": u_k, "lam": lam_k, "C": C_k, "Y": _sigmoid(u_k) - C_k}
        return self.table

    def _C_direct(self, u: float) -> float:
        """C(u) by direct quadrature over the window that matters: Lambda(v) >= Lambda(u) - 45 and v >= u - 85
        (beyond it the integrand is below e^-45 relative or sigma' < e^-85), plus the tabulated part below U1."""
        lam_u = float(self.Lambda(np.array([u]))[0])
        base_lo = u - 85.0
        C_below = 0.0
        if self.table and u > self.table["u"][-1]:
            U1 = float(self.table["u"][-1])
            C_below = float(self.table["C"][-1] * np.exp(self.table["lam"][-1] - lam_u))
            base_lo = max(base_lo, U1)
        lo = self._level(lam_u - 45.0, base_lo, u)
        if lo >= u:
            return C_below
        if lo == u - 85.0 and not self.table:
            # near-surface tail below the window: C ~ e^v/(1+p) there, exponentially small
            C_below = float(np.exp(lo - np.log1p(self.p_left) + self.Lambda(np.array([lo]))[0] - lam_u))
        u_k = self._chi_breakpoints(lo, u)
        return C_below + float(np.sum(self._panel_integrals(u_k, np.full(len(u_k) - 1, lam_u))))

    def _Y_in_panel(self, u: NDArray, k: NDArray) -> tuple[NDArray, NDArray]:
        """Y(u) = sigma(u) - C(u) and dY/du = Lambda'(u) C(u) for u in table panel k (u >= u_k)."""
        t = self.table
        uk = t["u"][k]
        lam = self.Lambda(u)
        half = 0.5 * (u - uk)
        nodes = (0.5 * (u + uk))[:, None] + half[:, None] * self.gl_x[None, :]
        part = np.sum(self.gl_w * np.exp(self.Lambda(nodes) - lam[:, None]) * _sigmoid(nodes) * _sigmoid(-nodes), axis=1)
        C = t["C"][k] * np.exp(t["lam"][k] - lam) + part * half
        return _sigmoid(u) - C, self.dLambda(u) * C

    def base_coordinate(self, y: NDArray) -> NDArray:
        """u_b such that (phibar - r_s)/Delta = y, vectorised over y in (0, 1)."""
        t = self.build_table()
        y = np.asarray(y, dtype=float)
        out = np.empty_like(y)
        inside = (y >= t["Y"][0]) & (y < t["Y"][-1])
        if np.any(inside):
            k = np.searchsorted(t["Y"], y[inside], side="right") - 1
            k = np.clip(k, 0, len(t["u"]) - 2)
            lo, hi = t["u"][k], t["u"][k + 1]
            guess = lo + (hi - lo) * (y[inside] - t["Y"][k]) / np.maximum(t["Y"][k + 1] - t["Y"][k], 1e-300)
            out[inside] = _newton_increasing(lambda u, i: self._Y_in_panel(u, k[i]), y[inside], lo, hi, guess, self.tol)
        for i in np.flatnonzero(~inside):
            out[i] = self._base_outside(float(y[i]))
        return out

    def _base_outside(self, y: float) -> float:
        """u_b beyond the table (phibar within ~e^-40 of a root, or strong segregation): bracketed brentq."""
        t = self.table

        def Y(u: float) -> float:
            return float(_sigmoid(np.array(u))) - self._C_direct(u)

        if y < t["Y"][0]:
            hi, lo = float(t["u"][0]), float(t["u"][0]) - 1.0
            while Y(lo) > y:
                lo = hi - 2.0 * (hi - lo)
                if lo < -1e4:
                    raise ValueError("phibar is too close to the pure phase at the surface to resolve")
        else:
            lo, hi = float(t["u"][-1]), float(t["u"][-1]) + 1.0
            while Y(hi) < y:
                hi = lo + 2.0 * (hi - lo)
                if hi > 1e4:
                    raise ValueError("phibar is too close to the pure phase at the base to resolve")
        return float(brentq(lambda u: Y(u) - y, lo, hi, xtol=1e-14, rtol=4 * np.finfo(float).eps, maxiter=200))

    def invert(self, target: NDArray, u_b: float | NDArray) -> NDArray:
        """u with Lambda(u) = target (target <= Lambda(u_b)), vectorised (u_b scalar or per target)."""
        t = self.build_table()
        target = np.asarray(target, dtype=float)
        lo = np.empty_like(target)
        hi = np.broadcast_to(np.asarray(u_b, dtype=float), target.shape).copy()
        lam = t["lam"]
        k = np.searchsorted(lam, target, side="right") - 1
        inside = (k >= 0) & (k < len(lam) - 1)
        kk = np.clip(k, 0, len(lam) - 2)
        lo[inside] = t["u"][kk[inside]]
        hi[inside] = np.minimum(t["u"][kk[inside] + 1], hi[inside])
        # beyond the table's surface end Lambda ~ p u: step out until bracketed
        left = k < 0
        lo[left] = t["u"][0] + 1.5 * (target[left] - lam[0]) / self.p_left - 1.0
        hi[left] = np.minimum(t["u"][0], hi[left])
        right = k >= len(lam) - 1
        lo[right] = t["u"][-1]
        for _ in range(64):
            bad = self.Lambda(lo) > target
            if not np.any(bad):
                break
            lo = np.where(bad, lo - 2.0 * (np.abs(lo) + 1.0), lo)
        lo = np.minimum(lo, hi)
        guess = np.where(inside, np.interp(target, lam, t["u"]), 0.5 * (lo + hi))
        return _newton_increasing(self._g_lambda, target, lo, hi, guess, self.tol)


# --- public API ---------------------------------------------------------------------------------------


def check_inputs(phibar: float, h: float, D0: float) -> tuple[float, float, float]:
    """Validate the arguments of a steady solve: phibar in (0, 1), h > 0, D0 > 0, all finite.

    Parameters
    ----------
    phibar : float
        Depth-mean small-particle concentration (4.11).
    h : float
        Flow depth.
    D0 : float
        Dimensionless diffusivity.

    Returns
    -------
    tuple of float
        ``(phibar, h, D0)`` as floats.

    Raises
    ------
    ValueError
        Naming the first argument out of range.
    """
    for name, v in (("phibar", phibar), ("h", h), ("D0", D0)):
        if not np.isfinite(float(v)):
            raise ValueError(f"{name} must be finite, got {v!r}")
    if not 0.0 < float(phibar) < 1.0:
        raise ValueError(f"phibar must lie in (0, 1), got {phibar!r}")
    if float(h) <= 0:
        raise ValueError(f"h must be > 0, got {h!r}")
    if float(D0) <= 0:
        raise ValueError(f"D0 must be > 0, got {D0!r}")
    return float(phibar), float(h), float(D0)


def _check_z(z: ArrayLike, h: float) -> NDArray:
    z = np.asarray(z, dtype=float)
    if not np.all(np.isfinite(z)):
        raise ValueError("z must be finite")
    if np.any(z < 0) or np.any(z > h):
        raise ValueError(f"z must lie in [0, h] = [0, {h}], got values in [{z.min()}, {z.max()}]")
    return z


@dataclass
class SteadySolution:
    """One steady profile: phi(z) on [0, h] with depth-mean ``phibar``.

    Made by :meth:`Solver.solve` or :func:`solve`; evaluate it with :meth:`phi`.  ``log_base_gap`` is
    ``log|phi(0) - r_b|``, exact even where the gap underflows a double.

    Attributes
    ----------
    phibar : float
        The depth-mean (4.11).
    h : float
        Flow depth.
    D0 : float
        Dimensionless diffusivity.
    uniform : bool
        True when the profile is ``phi = phibar`` throughout (phibar on a root of ``f``).
    surface_value : float
        The root of ``f`` the profile runs into at z = h (the surface root ``r_s``).
    base_root : float
        The root ``r_b`` the profile leaves at the base (phi(0) lies between phibar and it).
    u_b : float
        The logistic coordinate of the base value.
    """

    phibar: float
    h: float
    D0: float
    uniform: bool
    surface_value: float
    base_root: float
    u_b: float = 0.0
    _interval: _Interval | None = None

    @property
    def base_value(self) -> float:
        """phi(0), the concentration at the base."""
        return float(self.phi(np.array([0.0]))[0])

    @property
    def log_base_gap(self) -> float:
        """``log|phi(0) - r_b|`` (``-inf`` for a uniform profile), exact where the gap underflows."""
        if self.uniform or self._interval is None:
            return -np.inf
        return float(self._interval.log_abs_delta - _softplus(np.array(self.u_b)))

    def phi(self, z: ArrayLike) -> NDArray[np.float64]:
        """The concentration phi^s(z).

        Parameters
        ----------
        z : array_like
            Heights in [0, h].

        Returns
        -------
        ndarray
            phi^s shaped like ``z``; ``surface_value`` at z = h.
        """
        z = _check_z(z, self.h)
        if self.uniform or self._interval is None:
            return np.full(z.shape, self.phibar)
        zeta = z / self.h
        out = np.full(z.shape, self.surface_value)
        live = zeta < 1.0
        if np.any(live):
            target = self._interval.Lambda(np.array([self.u_b]))[0] + np.log1p(-zeta[live])
            out[live] = self._interval.phi(self._interval.invert(target, self.u_b))
        return out


class Solver:
    """Steady solver for one flux and D0; caches the per-interval mean table across phibar and h.

    The profile scales with h (it depends on z/h only), so one table serves every run of a series.

    Parameters
    ----------
    f : Flux
        The flux function (5.13, 5.14).
    D0 : float
        Dimensionless diffusivity, finite and > 0 (default :data:`bidiseg.paper.D0`).
    nodes : int
        Gauss-Legendre points per panel of the mean table.
    tol : float
        Relative tolerance of the Newton solves.
    """

    def __init__(self, f: Flux, D0: float = paper.D0, nodes: int = 8, tol: float = 1e-15):
        if not np.isfinite(D0) or D0 <= 0:
            raise ValueError(f"D0 must be finite and > 0, got {D0!r}")
        self.f = f
        self.D0 = float(D0)
        self.nodes, self.tol = int(nodes), float(tol)
        self._intervals: dict[tuple[float, float], _Interval] = {}
        real = f.roots[np.abs(f.roots.imag) < _ROOT_TOL].real
        self._roots01 = np.unique(np.concatenate([[0.0, 1.0], real[(real > 0) & (real < 1)]]))

    def interval_for(self, phibar: float) -> tuple[float, float] | None:
        """(surface root, base root) of the profile with this mean, or None for a uniform profile."""
        r = self._roots01
        if np.any(r == phibar):
            return None
        i = int(np.searchsorted(r, phibar))
        a, b = float(r[i - 1]), float(r[i])
        if b - a <= _NARROW:
            return None  # an interval narrower than 1e-9: phi = phibar is exact to within b - a
        fm = float(self.f(np.array([0.5 * (a + b)]))[0])
        return (a, b) if fm > 0 else (b, a)  # f > 0: phi decreases up to a (large on top)

    def _interval(self, key: tuple[float, float]) -> _Interval:
        if key not in self._intervals:
            self._intervals[key] = _Interval(self.f, self.D0, key[0], key[1], self.nodes, self.tol)
        return self._intervals[key]

    def solve(self, phibar: float, h: float = 1.0) -> SteadySolution:
        """The steady profile with depth-mean ``phibar`` on a layer of depth ``h`` (see :func:`solve`)."""
        phibar, h, _ = check_inputs(phibar, h, self.D0)
        key = self.interval_for(phibar)
        if key is None:
            return SteadySolution(phibar, h, self.D0, True, phibar, phibar)
        iv = self._interval(key)
        y = (phibar - iv.r_s) / iv.delta
        u_b = float(iv.base_coordinate(np.array([y]))[0])
        return SteadySolution(phibar, h, self.D0, False, iv.r_s, iv.r_b, u_b, iv)

    def solve_many(self, phibars: ArrayLike, h: ArrayLike = 1.0) -> list[SteadySolution]:
        """Vectorised over phibar: one Newton solve for every phibar sharing an interval."""
        phibars = np.atleast_1d(np.asarray(phibars, dtype=float))
        hs = np.broadcast_to(np.asarray(h, dtype=float), phibars.shape)
        for pb, hh in zip(phibars, hs):
            check_inputs(pb, hh, self.D0)
        out: list[SteadySolution | None] = [None] * len(phibars)
        groups: dict[tuple[float, float] | None, list[int]] = {}
        for i, pb in enumerate(phibars):
            groups.setdefault(self.interval_for(float(pb)), []).append(i)
        for key, idx in groups.items():
            if key is None:
                for i in idx:
                    out[i] = SteadySolution(float(phibars[i]), float(hs[i]), self.D0, True, phibars[i], phibars[i])
                continue
            iv = self._interval(key)
            y = (phibars[idx] - iv.r_s) / iv.delta
            u_b = iv.base_coordinate(y)
            for i, ub in zip(idx, u_b):
                out[i] = SteadySolution(float(phibars[i]), float(hs[i]), self.D0, False, iv.r_s, iv.r_b, float(ub), iv)
        return out  # type: ignore[return-value]


    def profiles(self, phibars: ArrayLike, zs: list[ArrayLike], h: ArrayLike = 1.0) -> list[NDArray[np.float64]]:
        """phi(z) for many profiles at once: one Newton inversion per interval for all their heights."""
        sols = self.solve_many(phibars, h)
        out = [np.empty(0)] * len(sols)
        groups: dict[int, list[int]] = {}
        for i, s in enumerate(sols):
            if s.uniform or s._interval is None:
                out[i] = np.full(np.shape(zs[i]), s.phibar)
            else:
                groups.setdefault(id(s._interval), []).append(i)
        for idx in groups.values():
            iv = sols[idx[0]]._interval
            zeta = [_check_z(zs[i], sols[i].h) / sols[i].h for i in idx]
            ub = np.concatenate([np.full(len(zt), sols[i].u_b) for i, zt in zip(idx, zeta)])
            zt_all = np.concatenate(zeta)
            vals = np.full(zt_all.shape, iv.r_s)
            live = zt_all < 1.0
            lam_b = iv.Lambda(ub[live])
            vals[live] = iv.phi(iv.invert(lam_b + np.log1p(-zt_all[live]), ub[live]))
            pos = np.cumsum([0] + [len(zt) for zt in zeta])
            for j, i in enumerate(idx):
                out[i] = vals[pos[j] : pos[j + 1]]
        return out


#: solvers built by :func:`solve`, by (flux, D0), least recently used dropped beyond SOLVER_CACHE_SIZE
_SOLVERS: OrderedDict = OrderedDict()
#: the most solvers :func:`solve` keeps
SOLVER_CACHE_SIZE = 64


def _solver(f: Flux, D0: float) -> Solver:
    """A cached :class:`Solver` for ``f`` and ``D0``: a loop of :func:`profile` calls builds its table once."""
    key = (type(f).__name__, float(f.K), tuple(complex(r) for r in np.asarray(f.roots).ravel()), float(D0))
    hit = _SOLVERS.get(key)
    if hit is None:
        hit = _SOLVERS[key] = Solver(f, D0)
        while len(_SOLVERS) > SOLVER_CACHE_SIZE:
            _SOLVERS.popitem(last=False)
    else:
        _SOLVERS.move_to_end(key)
    return hit


def solve(f: Flux, phibar: float, h: float = 1.0, D0: float = paper.D0) -> SteadySolution:
    """The steady solution of (5.15) with depth-mean (4.11).

    Solvers are cached by (flux, D0), at most ``SOLVER_CACHE_SIZE`` of them, so a loop over phibar or h builds
    each flux's table once.

    Parameters
    ----------
    f : Flux
        The flux function (5.13, 5.14).
    phibar : float
        Depth-mean small-particle concentration, in (0, 1).
    h : float
        Flow depth, > 0.
    D0 : float
        Dimensionless diffusivity, > 0 (default :data:`bidiseg.paper.D0`).

    Returns
    -------
    SteadySolution
        The profile; ``.phi(z)`` evaluates it.

    Raises
    ------
    ValueError
        An argument out of range (:func:`check_inputs`).
    """
    return _solver(f, D0).solve(phibar, h)


def profile(f: Flux, phibar: float, z: ArrayLike, h: float, D0: float = paper.D0) -> NDArray[np.float64]:
    """phi^s(z) of eq (5.15) with depth-mean phibar (4.11).

    Parameters
    ----------
    f : Flux
        The flux function (5.13, 5.14).
    phibar : float
        Depth-mean small-particle concentration, in (0, 1).
    z : array_like
        Heights in [0, h].
    h : float
        Flow depth, > 0.
    D0 : float
        Dimensionless diffusivity, > 0 (default :data:`bidiseg.paper.D0`).

    Returns
    -------
    ndarray
        phi^s shaped like ``z``.
    """
    phibar, h, D0 = check_inputs(phibar, h, D0)
    z = _check_z(z, h)
    return solve(f, phibar, h, D0).phi(z)
