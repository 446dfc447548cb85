"""Independent high-precision reference for the steady profile (5.15) + (4.11) in mpmath (slow).

Independent of bidiseg.steady, whose code it shares none of: the roots come from mpmath.polyroots of the
expanded polynomial (not the factored form), the inverse profile is the naive product of powers exp(D0 * sum c_k log(phi - rho_k))
evaluated at 40+ digits (no log-space or divided-difference tricks: the working precision absorbs the
cancellation), the mean is mpmath.quad (tanh-sinh), the base value comes from mpmath.findroot, and
profile values from plain bisection.
"""

from __future__ import annotations

import mpmath as mp

from . import paper

__all__ = ["poly_coeffs", "Reference"]


def _mul(a, b):
    out = [mp.mpf(0)] * (len(a) + len(b) - 1)
    for i, ai in enumerate(a):
        for j, bj in enumerate(b):
            out[i + j] += ai * bj
    return out


def poly_coeffs(kind: str, p: dict) -> list:
    """Coefficients of f(phi) written out from the paper's formulas (4.6, 5.13, 5.14), in mpmath.

    Parameters
    ----------
    kind : {"quadratic", "cubic", "quintic"}
        The flux form.
    p : dict
        Its parameters by the paper's names.

    Returns
    -------
    list of mpmath.mpf
        The coefficients, lowest power first, trailing zeros dropped.
    """
    base = _mul([mp.mpf(0), mp.mpf(1)], [mp.mpf(1), mp.mpf(-1)])  # phi (1 - phi), lowest first
    if kind == "quadratic":
        c = [mp.mpf(p["A"]) * v for v in base]
    elif kind == "cubic":
        c = [mp.mpf(p["A"]) * v for v in _mul(base, [mp.mpf(p["phi_n"]), mp.mpf(-1)])]
    elif kind == "quintic":
        c = _mul(_mul(base, [mp.mpf(p["B2"]), mp.mpf(-1)]), [mp.mpf(1), mp.mpf(p["B3"]), mp.mpf(p["B4"])])
        c = [mp.mpf(p["B1"]) * v for v in c]
    else:
        raise ValueError(kind)
    while abs(c[-1]) == 0:
        c.pop()
    return c  # lowest power first


class Reference:
    """The steady profile of one flux at ``dps`` decimal digits, for checking :mod:`bidiseg.steady`.

    Parameters
    ----------
    kind : {"quadratic", "cubic", "quintic"}
        The flux form.
    params : dict
        Its parameters by the paper's names.
    D0 : float
        Dimensionless diffusivity (default :data:`bidiseg.paper.D0`).
    dps : int
        Working precision in decimal digits.
    """

    def __init__(self, kind: str, params: dict, D0: float = paper.D0, dps: int = 40):
        self.dps = dps
        with mp.workdps(dps):
            self.coeffs = poly_coeffs(kind, params)
            self.roots = mp.polyroots(self.coeffs, maxsteps=500, extraprec=4 * dps, asc=True)
            lead = self.coeffs[-1]
            self.res = []
            for k, rk in enumerate(self.roots):
                prod = lead
                for j, rj in enumerate(self.roots):
                    if j != k:
                        prod *= rk - rj
                self.res.append(1 / prod)
            self.D0 = mp.mpf(D0)

    def f(self, phi):
        """f(phi) from the expanded polynomial."""
        return mp.polyval(self.coeffs, phi, asc=True)

    def logE(self, phi):
        """Lambda(phi) = D0 sum_k c_k log(phi - rho_k), real part (conjugate pairs sum to a real)."""
        s = 0
        for c, r in zip(self.res, self.roots):
            s += c * mp.log(phi - r)
        return self.D0 * mp.re(s)

    def zeta(self, phi, phib):
        """z/h at concentration phi for base value phib: 1 - exp(Lambda(phi) - Lambda(phib))."""
        return 1 - mp.exp(self.logE(phi) - self.logE(phib))

    def interval(self, phibar):
        """(surface root, base root) of the profile with mean ``phibar``: the roots of f around it."""
        tiny = mp.mpf(10) ** (-self.dps // 2)
        real = sorted({mp.re(r) for r in self.roots if abs(mp.im(r)) < tiny} | {mp.mpf(0), mp.mpf(1)})
        real = [r for r in real if 0 <= r <= 1]
        for a, b in zip(real[:-1], real[1:]):
            if a < phibar < b:
                return (a, b) if self.f((a + b) / 2) > 0 else (b, a)
        raise ValueError("phibar on a root")

    def mean(self, phib, r_s):
        """phibar = r_s + int_{r_s}^{phib} zeta(phi) dphi (the area under the inverse profile)."""
        fr = (0, mp.mpf(1) / 2, 1 - mp.mpf(10) ** -3, 1 - mp.mpf(10) ** -8, 1)
        return r_s + mp.quad(lambda p: self.zeta(p, phib), [r_s + (phib - r_s) * t for t in fr])

    def base_value(self, phibar):
        """phi_b, parametrised by t = log|phi_b - r_b| so that gaps like 1e-40 are resolved."""
        with mp.workdps(self.dps):
            phibar = mp.mpf(phibar)
            r_s, r_b = self.interval(phibar)
            sgn = 1 if r_s < r_b else -1

            def phib_of(t):
                return r_b - sgn * mp.exp(t)

            def g(t):
                return self.mean(phib_of(t), r_s) - phibar

            hi = mp.log(abs(r_b - r_s)) - mp.mpf(10) ** -30
            lo = mp.mpf(-1)
            while g(lo) * sgn < 0:
                lo *= 2
                if lo < -5000:
                    raise RuntimeError("no bracket")
            t = mp.findroot(g, (lo, hi), solver="illinois", tol=mp.mpf(10) ** (-self.dps // 2), maxsteps=400, verify=False)
            return phib_of(t), t, r_s, r_b

    def phi_at_zeta(self, zeta_targets, phib, r_s):
        """phi at each z/h: zeta(phi) decreases from 1 at r_s to 0 at phib; plain bisection."""
        out = []
        with mp.workdps(self.dps):
            for zt in zeta_targets:
                zt = mp.mpf(zt)
                if zt == 0:
                    out.append(phib)
                    continue
                if zt == 1:
                    out.append(r_s)
                    continue
                lo, hi = r_s, phib
                for _ in range(int(3.4 * self.dps) + 10):
                    mid = (lo + hi) / 2
                    if self.zeta(mid, phib) > zt:
                        lo = mid
                    else:
                        hi = mid
                out.append((lo + hi) / 2)
        return out
