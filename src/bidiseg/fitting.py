"""Fitting the flux parameters to steady DEM profiles (§6, Table 1), and extracting the flux (6.1)-(6.2).

``fit_profiles`` fits all profiles of one size ratio at once, as the paper does: least squares between
the model steady state (5.15) and the DEM profile at points spaced 3 d^s (R = 3) or 5 d^s (R = 6), first
by Nelder–Mead (MATLAB's fminsearch) and then polished by a gradient method (trust-region least squares),
whose Jacobian gives the standard errors.  Optional residual bootstrap gives percentile intervals.

The paper's spacing rule is "each point separated by more than one coarse-graining width": with c = 0.8 d^l
that is 3 d^s at R = 3 (c = 2.4 d^s) and 5 d^s at R = 6 (c = 4.8 d^s), the smallest whole number of d^s
above c.  :func:`default_spacing` applies the same rule to any c (``attrs["c"]``), so profiles at other R or
other widths need no ``spacing=``.

A fit is reported as failed (``success`` False, ``message`` saying why, parameters NaN) without being run when
the data cannot determine the flux: phi^s outside [0, 1] (not a concentration), or every profile flat (no
segregation: any A -> 0 fits, and phi_n is undetermined).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import xarray as xr
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares, minimize

from . import paper
from .model import Flux, flux_from_params
from .steady import Solver

__all__ = ["FitResult", "FitPoints", "fit_profiles", "extract_flux", "fit_points", "thin", "model_on", "rms",
           "surface_mismatch", "PARAM_NAMES", "default_spacing", "FLAT_TOL", "RANGE_TOL", "IDENTIFIABLE_RCOND"]

#: the parameters of each flux, in the order of the fit's parameter vector
PARAM_NAMES = {"cubic": ("A", "phi_n"), "quintic": ("B1", "B2", "B3", "B4"), "quadratic": ("A",)}
_DEFAULT_X0 = {
    "cubic": {"A": 0.2, "phi_n": 0.8},
    "quintic": {"B1": 0.6, "B2": 0.8, "B3": -3.0, "B4": 3.5},
    "quadratic": {"A": 0.2},
}


@dataclass
class FitPoints:
    """The data the fit sees: per profile, its phibar, h, the chosen heights and values.

    Attributes
    ----------
    phibar : ndarray
        Depth-mean concentration of each profile.
    h : ndarray
        Flow depth of each profile.
    z : list of ndarray
        Per profile, the fit points' heights.
    phi : list of ndarray
        Per profile, phi^s at those heights.
    """

    phibar: NDArray
    h: NDArray
    z: list[NDArray]
    phi: list[NDArray]

    @property
    def n(self) -> int:
        """The number of fit points over all profiles."""
        return int(sum(len(z) for z in self.z))


@dataclass
class FitResult:
    """A fit of one flux to a set of profiles (made by :func:`fit_profiles`).

    Attributes
    ----------
    flux_kind : str
        ``"cubic"``, ``"quintic"`` or ``"quadratic"``.
    params : dict
        Fitted parameters by the paper's names (NaN for a failed fit).
    stderr : dict
        Their linearised standard errors.
    cov : ndarray
        Covariance of the parameters, in the order of :data:`PARAM_NAMES`.
    rss : float
        Residual sum of squares.
    n : int
        Number of fit points.
    D0 : float
        The diffusivity the model used.
    success : bool
        Whether both stages converged and the segregation strength is resolved (> 2 standard errors).
    nfev : int
        Model evaluations.
    nelder_mead : dict
        The Nelder-Mead stage's parameters, before polishing.
    points : FitPoints
        The data fitted.
    bootstrap : dict
        Parameter -> (2.5 %, 97.5 %) residual-bootstrap percentiles, if asked for.
    message : str
        Why the fit failed (empty when it succeeded).
    """

    flux_kind: str
    params: dict[str, float]
    stderr: dict[str, float]
    cov: NDArray
    rss: float
    n: int
    D0: float
    success: bool
    nfev: int
    nelder_mead: dict[str, float]
    points: FitPoints
    bootstrap: dict[str, tuple[float, float]] = field(default_factory=dict)
    message: str = ""  # why the fit failed (empty when it succeeded)

    @property
    def flux(self) -> Flux:
        """The fitted flux function."""
        return flux_from_params(self.flux_kind, self.params)

    @property
    def rms(self) -> float:
        """Root-mean-square residual, ``sqrt(rss / n)``."""
        return float(np.sqrt(self.rss / self.n))


def thin(z: NDArray, spacing: float) -> NDArray:
    """Indices of ``z`` taken greedily from the first so consecutive points are at least ``spacing`` apart.

    Parameters
    ----------
    z : ndarray
        Increasing heights.
    spacing : float
        Smallest separation, in the units of ``z``.

    Returns
    -------
    ndarray of int
        The kept indices.
    """
    keep = []
    last = -np.inf
    for i, zi in enumerate(z):
        if zi - last >= spacing - 1e-9:
            keep.append(i)
            last = zi
    return np.array(keep, dtype=int)


def fit_points(ds: xr.Dataset, spacing: float) -> FitPoints:
    """Pick the fit points: finite phi_s with 0 <= z < h, thinned to ``spacing`` (§6).

    Parameters
    ----------
    ds : xarray.Dataset
        ``phi_s(phibar, z)`` and ``h(phibar)``.
    spacing : float
        Smallest separation of fit points, in the units of z (d^s).

    Returns
    -------
    FitPoints
        Per profile, the chosen heights and values.

    Raises
    ------
    ValueError
        If ``ds`` lacks ``phi_s`` or ``h``, or an ``h`` is not finite and > 0.
    """
    if "phi_s" not in ds or "h" not in ds:
        raise ValueError("dataset must hold phi_s(phibar, z) and h(phibar)")
    if set(ds["phi_s"].dims) != {"phibar", "z"}:
        raise ValueError(f"phi_s must have dims (phibar, z), got {ds['phi_s'].dims}")
    phi = ds["phi_s"].transpose("phibar", "z").values
    zc = ds["z"].values
    hs = ds["h"].values
    pbs = ds["phibar"].values
    Z, P = [], []
    for i, (pb, h) in enumerate(zip(pbs, hs)):
        if not (np.isfinite(h) and h > 0):
            raise ValueError(f"h must be finite and > 0 (phibar={pb}), got {h}")
        ok = np.isfinite(phi[i]) & (zc >= 0) & (zc < h)
        zi, pi = zc[ok], phi[i][ok]
        idx = thin(zi, spacing)
        Z.append(zi[idx])
        P.append(pi[idx])
    return FitPoints(np.asarray(pbs, float), np.asarray(hs, float), Z, P)


#: a profile whose phi^s varies by less than this over its fit points is flat (no segregation to fit)
FLAT_TOL = 0.01
#: how far beyond [0, 1] a phi^s may stray and still be a noisy concentration (sampling noise ~0.01)
RANGE_TOL = 0.05


def default_spacing(ds: xr.Dataset) -> float:
    """The paper's fit-point spacing (§6): the smallest whole number of d^s larger than the coarse-graining width
    ``attrs["c"]`` (3 d^s for c = 2.4 d^s, 5 d^s for c = 4.8 d^s); without ``c``, Table 1's spacing for R = 3, 6.

    Parameters
    ----------
    ds : xarray.Dataset
        A profiles dataset with ``attrs["c"]`` or ``attrs["R"]``.

    Returns
    -------
    float
        The spacing in d^s.

    Raises
    ------
    ValueError
        If ``ds`` has no usable ``c`` and its ``R`` is not 3 or 6.
    """
    c = ds.attrs.get("c")
    if c is not None and np.isfinite(float(c)) and float(c) > 0:
        return float(np.floor(float(c)) + 1.0)
    R = ds.attrs.get("R")
    if R is None or R not in paper.FIT_SPACING:
        raise ValueError("give spacing= (the dataset has no attrs['c'] and no attrs['R'] in 3 or 6 to take the "
                         "paper's spacing from)")
    return paper.FIT_SPACING[R]


def _unfittable(pts: FitPoints) -> str:
    """Why these fit points cannot determine a flux ("" if they can)."""
    data = np.concatenate(pts.phi)
    outside = (data < -RANGE_TOL) | (data > 1 + RANGE_TOL)
    if outside.any():
        return (f"phi_s outside [0, 1] (by more than {RANGE_TOL}) at {int(outside.sum())} of {len(data)} fit points "
                f"(range {data.min():.3g} to "
                f"{data.max():.3g}): not a concentration")
    spread = max(float(np.ptp(p)) if len(p) else 0.0 for p in pts.phi)
    if spread < FLAT_TOL:
        return (f"every profile is flat (phi_s varies by at most {spread:.2g} < {FLAT_TOL} over its fit points): no "
                "segregation to fit, phi_n (and A) undetermined")
    return ""


def _failed(flux: str, pts: FitPoints, D0: float, message: str) -> FitResult:
    names = PARAM_NAMES[flux]
    nan = dict.fromkeys(names, float("nan"))
    return FitResult(flux_kind=flux, params=dict(nan), stderr=dict(nan), cov=np.full((len(names),) * 2, np.nan),
                     rss=float("nan"), n=pts.n, D0=D0, success=False, nfev=0, nelder_mead=dict(nan), points=pts,
                     message=message)


def _model(kind: str, x: NDArray, pts: FitPoints, D0: float) -> NDArray:
    params = dict(zip(PARAM_NAMES[kind], map(float, x)))
    return np.concatenate(Solver(flux_from_params(kind, params), D0).profiles(pts.phibar, pts.z, pts.h))


def _residuals(kind: str, x: NDArray, pts: FitPoints, data: NDArray, D0: float) -> NDArray:
    return _model(kind, x, pts, D0) - data


def fit_profiles(
    ds: xr.Dataset,
    flux: str = "cubic",
    D0: float = paper.D0,
    spacing: float | None = None,
    x0: dict[str, float] | None = None,
    bootstrap: int = 0,
    seed: int = 0,
) -> FitResult:
    """Fit ``flux`` ("cubic" 5.13 or "quintic" 5.14) to every profile in ``ds`` at once.

    ``ds`` holds ``phi_s(phibar, z)`` (NaN where there is no data), ``h(phibar)`` and, for the default
    spacing (:func:`default_spacing`), ``attrs["c"]`` or ``attrs["R"]`` (3 d^s at R = 3, 5 d^s at R = 6, as
    in §6).  Data that cannot determine the flux (phi^s outside [0, 1], every profile flat) give a result with
    ``success`` False and the reason in ``message``, without fitting.

    Parameters
    ----------
    ds : xarray.Dataset
        The profiles to fit, all of one size ratio.
    flux : {"cubic", "quintic", "quadratic"}
        The flux form.
    D0 : float
        Dimensionless diffusivity of the model, > 0 (default :data:`bidiseg.paper.D0`).
    spacing : float, optional
        Fit-point spacing in d^s (default :func:`default_spacing`).
    x0 : dict, optional
        Starting values of some parameters, by name.
    bootstrap : int
        Residual-bootstrap replicates (0: none).
    seed : int
        Seed of the bootstrap's random generator.

    Returns
    -------
    FitResult
        Parameters, standard errors, residuals and the points fitted.

    Raises
    ------
    ValueError
        An unknown flux, D0 or spacing not finite and > 0, or no fit points.
    RuntimeError
        If no admissible parameters are found, least squares does not converge, or the parameters are not
        identifiable (a flat direction of the cost).
    """
    if flux not in PARAM_NAMES:
        raise ValueError(f"flux must be one of {sorted(PARAM_NAMES)}, got {flux!r}")
    if not (np.isfinite(D0) and D0 > 0):
        raise ValueError(f"D0 must be finite and > 0, got {D0!r}")
    if spacing is None:
        spacing = default_spacing(ds)
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be finite and > 0, got {spacing!r}")
    pts = fit_points(ds, spacing)
    if pts.n == 0:
        raise ValueError("no fit points: phi_s has no finite value with 0 <= z < h")
    why = _unfittable(pts)
    if why:
        return _failed(flux, pts, D0, why)
    data = np.concatenate(pts.phi)
    names = PARAM_NAMES[flux]
    start = dict(_DEFAULT_X0[flux])
    if x0:
        start.update(x0)
    x_start = np.array([start[k] for k in names], dtype=float)

    def cost(x: NDArray) -> float:
        try:
            r = _residuals(flux, x, pts, data, D0)
        except ValueError:  # outside the admissible parameter set (A <= 0, phi_n <= 0, ...)
            return np.inf
        return float(r @ r)

    nm = minimize(cost, x_start, method="Nelder-Mead",
                  options={"xatol": 1e-5, "fatol": 1e-12, "maxiter": 4000, "maxfev": 8000, "adaptive": True})
    if not np.isfinite(nm.fun):
        raise RuntimeError("fit_profiles: Nelder-Mead found no admissible parameters")
    # trust-region reflective with bounds: A, B1 > 0 and phi_n, B2 > 0 (the flux rejects other values)
    lower = np.array([1e-12 if k in ("A", "B1", "phi_n", "B2") else -np.inf for k in names])
    x_nm = np.maximum(nm.x, lower * 10)
    lsq = least_squares(lambda x: _residuals(flux, x, pts, data, D0), x_nm, method="trf", bounds=(lower, np.inf),
                        xtol=1e-14, ftol=1e-15, gtol=1e-15, diff_step=1e-7)
    if lsq.status <= 0:
        last = ", ".join(f"{k} = {v:.3g}" for k, v in zip(names, lsq.x))
        raise RuntimeError(f"fit_profiles: least squares did not converge ({lsq.message} after {lsq.nfev} evaluations; "
                           f"last iterate {last}): the parameters are not determined by these profiles")
    x = lsq.x
    r = lsq.fun
    n, p = len(r), len(x)
    rss = float(r @ r)
    cov = _covariance(lsq.jac, x, rss / max(n - p, 1), names)
    res = FitResult(
        flux_kind=flux,
        params=dict(zip(names, map(float, x))),
        stderr=dict(zip(names, map(float, np.sqrt(np.diag(cov))))),
        cov=cov,
        rss=rss,
        n=n,
        D0=D0,
        success=bool(lsq.success and nm.success),
        nfev=int(nm.nfev + lsq.nfev),
        nelder_mead=dict(zip(names, map(float, nm.x))),
        points=pts,
        message="" if lsq.success and nm.success else f"not converged: {nm.message}; {lsq.message}",
    )
    _check_strength(res)
    if bootstrap:
        res.bootstrap = _bootstrap(flux, x, pts, data, r, D0, bootstrap, seed)
    return res


def _check_strength(res: FitResult) -> None:
    """Mark ``res`` failed when its segregation strength (A, or B1 of the quintic) is within two standard errors of
    zero: the profiles show no segregation the fit can resolve, and the neutral concentration is undetermined."""
    key = "B1" if res.flux_kind == "quintic" else "A"
    a, s = res.params[key], res.stderr[key]
    if not a > 2 * s:
        res.success = False
        neutral = {"cubic": "phi_n", "quintic": "B2"}.get(res.flux_kind, "the flux")
        res.message = (f"no resolved segregation: {key} = {a:.3g} +- {s:.2g} is within two standard errors of 0, so "
                       f"{neutral} is undetermined")


#: smallest singular value of the parameter-scaled Jacobian, relative to the largest, below which a fit's
#: parameters are declared not identifiable (a ridge in the cost: e.g. the quintic with B1 -> 0, B3, B4 -> inf)
IDENTIFIABLE_RCOND = 1e-7


def _covariance(J: NDArray, x: NDArray, s2: float, names: list[str]) -> NDArray:
    """Linearised covariance s^2 (J^T J)^-1, computed in parameter-scaled form; raises when J is (numerically)
    rank-deficient -- a pseudo-inverse would silently drop the unidentified direction and report tiny errors."""
    scale = np.where(x != 0, np.abs(x), 1.0)
    U, sv, Vt = np.linalg.svd(J * scale, full_matrices=False)
    if sv[-1] <= IDENTIFIABLE_RCOND * sv[0]:
        worst = dict(zip(names, np.round(Vt[-1], 3).tolist()))
        raise RuntimeError(f"fit_profiles: parameters not identifiable from these profiles (scaled Jacobian "
                           f"condition {sv[0] / sv[-1]:.1e}; the flat direction is {worst})")
    cov_scaled = s2 * (Vt.T / sv**2) @ Vt
    return cov_scaled * np.outer(scale, scale)


def _bootstrap(kind, x, pts, data, resid, D0, B, seed) -> dict[str, tuple[float, float]]:
    """Residual bootstrap: refit to model + resampled residuals B times; 2.5–97.5 % percentile intervals."""
    rng = np.random.default_rng(seed)
    fitted = data + resid  # the model at the fit points (resid = model - data)
    draws = []
    for _ in range(B):
        y = fitted + rng.choice(resid, size=len(resid), replace=True)
        lower = np.array([1e-12 if k in ("A", "B1", "phi_n", "B2") else -np.inf for k in PARAM_NAMES[kind]])
        sol = least_squares(lambda xx, y=y: _model(kind, xx, pts, D0) - y, x, method="trf", bounds=(lower, np.inf),
                            xtol=1e-12, ftol=1e-12)
        draws.append(sol.x)
    draws = np.array(draws)
    lo, hi = np.percentile(draws, [2.5, 97.5], axis=0)
    return {k: (float(a), float(b)) for k, a, b in zip(PARAM_NAMES[kind], lo, hi)}


def extract_flux(z: ArrayLike, phi_s: ArrayLike, h: float, D0: float = paper.D0, dz: float = 1.0
                 ) -> NDArray[np.float64]:
    """The flux read off a steady profile, (6.1): ``f = -D0 (h - z) dphi/dz``, with the centred
    difference (6.2) of step ``dz`` (d^s in the paper), interpolating phi at z +- dz.  NaN where z +- dz
    leaves the data.

    ``z`` must be increasing and the data (finite ``phi_s``) must lie at z <= h: above the free surface
    (h - z) changes sign and (6.1) has no meaning.  NaN in ``phi_s`` is no data (e.g. the grid above h).

    Parameters
    ----------
    z : array_like
        Strictly increasing heights.
    phi_s : array_like
        The steady profile at ``z`` (NaN: no data).
    h : float
        Flow depth, > 0.
    D0 : float
        Dimensionless diffusivity, > 0 (default :data:`bidiseg.paper.D0`).
    dz : float
        Step of the centred difference, > 0.

    Returns
    -------
    ndarray
        ``f`` at each ``z``.
    """
    z = np.asarray(z, dtype=float)
    phi_s = np.asarray(phi_s, dtype=float)
    if z.shape != phi_s.shape or z.ndim != 1:
        raise ValueError("z and phi_s must be 1-D arrays of the same length")
    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"h must be finite and > 0, got {h!r}")
    if not (np.isfinite(dz) and dz > 0):
        raise ValueError(f"dz must be finite and > 0, got {dz!r}")
    if not (np.isfinite(D0) and D0 > 0):
        raise ValueError(f"D0 must be finite and > 0, got {D0!r}")
    if not np.all(np.isfinite(z)) or np.any(np.diff(z) <= 0):
        raise ValueError("z must be finite and strictly increasing (sort the profile by height)")
    above = np.isfinite(phi_s) & (z > h)
    if above.any():
        raise ValueError(f"z must not exceed h = {h:g} where phi_s is given (data at z up to {z[above].max():g})")
    ok = np.isfinite(phi_s)
    zs, ps = z[ok], phi_s[ok]
    up = np.interp(z + dz, zs, ps, left=np.nan, right=np.nan)
    dn = np.interp(z - dz, zs, ps, left=np.nan, right=np.nan)
    return -D0 * (h - z) * (up - dn) / (2.0 * dz)


def model_on(ds: xr.Dataset, flux: Flux, D0: float = paper.D0) -> NDArray[np.float64]:
    """The steady model (5.15) for every phibar of ``ds`` on its z grid and h, NaN where ``ds`` has no data:
    the curves of figures 14, 15 and 17.

    Parameters
    ----------
    ds : xarray.Dataset
        Profiles ``phi_s(phibar, z)`` and ``h(phibar)``.
    flux : Flux
        The flux function.
    D0 : float
        Dimensionless diffusivity (default :data:`bidiseg.paper.D0`).

    Returns
    -------
    ndarray
        The model, shape ``(phibar, z)`` like ``ds.phi_s``.
    """
    phi = ds["phi_s"].transpose("phibar", "z").values
    z = ds["z"].values
    out = np.full(phi.shape, np.nan)
    for i, (pb, h) in enumerate(zip(ds["phibar"].values, ds["h"].values)):
        if not np.isfinite(h):  # a run without a free surface (not run): no model either
            continue
        ok = np.isfinite(phi[i]) & (z <= h)
        out[i, ok] = Solver(flux, D0).solve(float(pb), float(h)).phi(z[ok])
    return out


def rms(a: NDArray, b: NDArray) -> float:
    """Root-mean-square difference over the points where both are finite.

    Parameters
    ----------
    a, b : ndarray
        Arrays of one shape.

    Returns
    -------
    float
        ``sqrt(mean((a - b)^2))`` over the finite pairs.
    """
    ok = np.isfinite(a) & np.isfinite(b)
    return float(np.sqrt(np.mean((a[ok] - b[ok]) ** 2)))


def surface_mismatch(model: NDArray, ds: xr.Dataset, tol: float = 0.25) -> dict[float, tuple[float, float]]:
    """The runs whose free-surface composition (the highest point with data) the model misses by ``tol`` or
    more (figures 14, 15, 17; figure 15f is the paper's own case).

    Parameters
    ----------
    model : ndarray
        The model on the profiles' grid (:func:`model_on`).
    ds : xarray.Dataset
        The DEM profiles.
    tol : float
        Smallest miss that counts.

    Returns
    -------
    dict
        phibar -> (model, DEM) surface phi^s of each run missed.

    Raises
    ------
    ValueError
        If the shapes differ, or a run has no height where both are defined.
    """
    dem = ds["phi_s"].transpose("phibar", "z").values
    if model.shape != dem.shape:
        raise ValueError(f"model shape {model.shape} does not match the profiles' {dem.shape}")
    out = {}
    for pb, m_row, d_row in zip(ds["phibar"].values, model, dem):
        ok = np.isfinite(m_row) & np.isfinite(d_row)
        if not ok.any():
            raise ValueError(f"phibar={pb:g}: no height where both the model and the DEM profile are defined")
        m_top, d_top = m_row[ok][-1], d_row[ok][-1]
        if abs(m_top - d_top) >= tol:
            out[round(float(pb), 6)] = (float(m_top), float(d_top))
    return out
