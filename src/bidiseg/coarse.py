r"""Coarse-graining particle data into continuum fields, Appendix B (B1)-(B5)::

  (B1)  Phi^v(z) = 1/(Lx Ly) sum_{i in S^v} V_i  exp(-(z - z_i)^2 / 2c^2) / (sqrt(2 pi) c)  H(3c - |z - z_i|)
  (B2)  phi^v = Phi^v / Phi,  Phi = Phi^s + Phi^l        (NaN where Phi = 0: no material there)
  (B3)  Phi^v(y, z) = 1/Lx sum V_i exp(-r_i^2/2c^2) / (2 pi c^2) H(3c - r_i),  r_i^2 = (y - y_i)^2 + (z - z_i)^2  (periodic in y)
  (B5)  u(z) = 1/(Lx Ly Phi(z)) sum_i V_i u_i exp(-(z - z_i)^2/2c^2) / (sqrt(2 pi) c) H(3c - |z - z_i|)

Each particle touches only the grid points within 3c of it, so the cost is linear in the number of
particles (``N * 6c/dz`` kernel evaluations on a uniform grid, or for wide kernels a convolution no longer than
the grid and the particles' extent); the result equals the direct double sum over particles and grid points.
A width c more than ``MAX_SPANS`` times the extent of the grid and the particles is refused: such a kernel is
flat over everything and resolves nothing.  Lengths are in d^s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Profile1D", "profile_1d", "velocity_1d", "field_2d", "free_surface", "time_average", "plateau_deviation",
           "SPECIES", "MAX_SPANS"]

#: species codes: 0 = small, 1 = large
SPECIES = {"s": 0, "l": 1}
#: the largest c accepted, in units of the extent of the grid and the particles
MAX_SPANS = 100


def _validate(z_i: NDArray, d_i: NDArray, species: NDArray, c: float, grid: NDArray) -> None:
    """Check the particles, the grid and the width ``c`` of one coordinate; raise ValueError naming the culprit."""
    if c is None or not np.isfinite(c) or c <= 0:
        raise ValueError(f"coarse-graining width c must be finite and > 0, got {c!r}")
    if z_i.ndim != 1 or d_i.shape != z_i.shape or species.shape != z_i.shape:
        raise ValueError("z_i, d_i and species must be 1-D arrays of equal length")
    if not (np.all(np.isfinite(z_i)) and np.all(np.isfinite(d_i))):
        raise ValueError("particle positions and diameters must be finite")
    if np.any(d_i <= 0):
        raise ValueError("particle diameters must be > 0")
    if not np.all(np.isin(species, (0, 1))):
        raise ValueError("species must be 0 (small) or 1 (large)")
    if grid.ndim != 1 or len(grid) < 2 or not np.all(np.isfinite(grid)):
        raise ValueError("the output grid must be a finite 1-D array of at least 2 points")
    steps = np.diff(grid)
    if np.any(steps <= 0) or not np.allclose(steps, steps[0], rtol=1e-9, atol=0):
        raise ValueError("the output grid must be uniform and increasing")
    points = np.concatenate([grid, z_i])
    span = float(points.max() - points.min())
    if c > MAX_SPANS * span:
        raise ValueError(f"c = {c:g} is larger than {MAX_SPANS}x the span {span:g} of the grid and particles: "
                         "the kernel would be flat over all of them")


def _check_lengths(**lengths: float) -> None:
    """The box lengths (Lx, Ly) must be finite and > 0."""
    for name, value in lengths.items():
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be finite and > 0, got {value!r}")


def _gauss_sum_1d(z_i: NDArray, weights: NDArray, grid: NDArray, c: float) -> NDArray:
    """sum_i w_i g_c(z_j - z_i) H(3c - |z_j - z_i|) on a uniform grid: direct for narrow kernels, by bin moments
    for wide ones (both exact to rounding)."""
    dz = grid[1] - grid[0]
    x = 3 * dz / c + (dz / c) ** 2  # largest |2 alpha m f| of the moment expansion
    if 6 * c / dz > 24 and x <= 0.5:
        return _gauss_sum_moments(z_i, weights, grid, c)
    return _gauss_sum_direct(z_i, weights, grid, c)


def _gauss_sum_moments(z_i: NDArray, weights: NDArray, grid: NDArray, c: float) -> NDArray:
    """The same sum in O(N P + B K P).  Write z_i = z_0 + (k_i + f_i) dz with integer k_i and f_i in [0, 1), and
    alpha = dz^2 / 2c^2; a grid point j = k_i + m gets w_i exp(-alpha (m - f_i)^2)
    = w_i e^{-alpha f_i^2} e^{-alpha m^2} sum_p (2 alpha m f_i)^p / p!.  So per bin k the moments
    M_p[k] = sum_{i in k} w_i e^{-alpha f_i^2} f_i^p, convolved with e^{-alpha m^2} (2 alpha m)^p / p!, give every
    point whose inclusion (|m - f| <= 3c/dz) holds for all f; the two edge offsets whose inclusion depends on f_i
    are added particle by particle.  P is chosen so the truncated series is exact to 1e-17 relative.  The
    convolution runs over the B occupied bins and the K offsets that join them to the grid, so its cost is bounded
    by the extent of the grid and the particles, however wide the kernel."""
    z0, dz = grid[0], grid[1] - grid[0]
    n = len(grid)
    C = 3.0 * c / dz
    alpha = dz * dz / (2.0 * c * c)
    t = (z_i - z0) / dz
    k = np.floor(t).astype(np.int64)
    f = t - k
    m_lo, m_hi = int(np.ceil(1.0 - C)), int(np.floor(C))
    xmax = 2 * alpha * max(abs(m_lo), abs(m_hi))
    P, term = 1, 1.0
    while term > 1e-17:
        term *= xmax / P
        P += 1
    out = np.zeros(n)
    keep = (k >= -m_hi) & (k <= n - 1 - m_lo)  # bins whose interior offsets reach the grid
    if keep.any():
        k_first, k_last = int(k[keep].min()), int(k[keep].max())
        m = np.arange(max(m_lo, -k_last), min(m_hi, n - 1 - k_first) + 1)  # offsets from these bins to the grid
        kk, ff = k[keep] - k_first, f[keep]
        a = weights[keep] * np.exp(-alpha * ff * ff)
        base = np.exp(-alpha * m * m)
        coef = np.ones_like(m, dtype=float)
        fp = np.ones_like(ff)
        for p in range(P):
            M_p = np.bincount(kk, weights=a * fp, minlength=k_last - k_first + 1)
            # entry q of the convolution is bin kk and offset index s with q = kk + s: grid j = q + k_first + m[0]
            _add_shifted(out, np.convolve(M_p, base * coef), k_first + int(m[0]))
            fp = fp * ff
            coef = coef * (2 * alpha * m) / (p + 1)
    # the two f-dependent edge offsets, particle by particle
    for e in (m_lo - 1, m_hi + 1):
        j = k + e
        inside = (np.abs(e - f) * dz <= 3.0 * c) & (j >= 0) & (j < n)
        out += np.bincount(j[inside], weights=weights[inside] * np.exp(-alpha * (e - f[inside]) ** 2), minlength=n)
    return out / (np.sqrt(2.0 * np.pi) * c)


def _add_shifted(out: NDArray, values: NDArray, start: int) -> None:
    """out[start + q] += values[q] for the q that land inside ``out``."""
    lo, hi = max(start, 0), min(start + len(values), len(out))
    if lo < hi:
        out[lo:hi] += values[lo - start : hi - start]


def _gauss_sum_direct(z_i: NDArray, weights: NDArray, grid: NDArray, c: float) -> NDArray:
    """The sum by looping over the grid offsets a particle can reach (each touches only points within 3c)."""
    z0, dz = grid[0], grid[1] - grid[0]
    n = len(grid)
    cut = 3.0 * c
    first = np.ceil((z_i - cut - z0) / dz).astype(np.int64)
    width = int(np.floor(2 * cut / dz)) + 2
    out = np.zeros(n)
    norm = 1.0 / (np.sqrt(2.0 * np.pi) * c)
    for k in range(width):
        j = first + k
        ok = (j >= 0) & (j < n)
        jj = j[ok]
        r = grid[jj] - z_i[ok]
        inside = np.abs(r) <= cut
        w = weights[ok][inside] * norm * np.exp(-0.5 * (r[inside] / c) ** 2)
        out += np.bincount(jj[inside], weights=w, minlength=n)
    return out


@dataclass
class Profile1D:
    """Volume fractions of the two species on a grid of heights (B1), from :func:`profile_1d`.

    Attributes
    ----------
    z : ndarray
        The grid.
    Phi_s : ndarray
        Volume fraction Phi^s(z) of the small grains (B1).
    Phi_l : ndarray
        Volume fraction Phi^l(z) of the large grains.
    """

    z: NDArray
    Phi_s: NDArray
    Phi_l: NDArray

    @property
    def Phi(self) -> NDArray:
        """The total solids fraction Phi = Phi^s + Phi^l (B2)."""
        return self.Phi_s + self.Phi_l

    @property
    def phi_s(self) -> NDArray:
        """(B2): phi^s = Phi^s / Phi, NaN where there is no material."""
        Phi = self.Phi
        out = np.full_like(Phi, np.nan)
        np.divide(self.Phi_s, Phi, out=out, where=Phi > 0)
        return out


def _check_species(species: NDArray, allow_empty: bool) -> None:
    if len(species) == 0:
        raise ValueError("no particles")
    if not allow_empty and (np.all(species == 0) or np.all(species == 1)):
        which = "large" if np.all(species == 0) else "small"
        raise ValueError(f"the {which} species is empty: pass allow_empty=True if a monodisperse snapshot is meant")


def profile_1d(
    z_i: ArrayLike, d_i: ArrayLike, species: ArrayLike, Lx: float, Ly: float, z: ArrayLike, c: float,
    allow_empty: bool = False,
) -> Profile1D:
    """(B1)-(B2): volume fractions Phi^s(z), Phi^l(z) of one snapshot on the uniform grid ``z``.

    An empty species raises (a silent zero field hides a selection bug) unless ``allow_empty``; so do a width
    ``c`` that is not finite and > 0 or exceeds ``MAX_SPANS`` times the extent of ``z`` and ``z_i``, and box
    lengths ``Lx``, ``Ly`` that are not finite and > 0 (ValueError naming the argument).

    Parameters
    ----------
    z_i, d_i : array_like
        Heights and diameters of the particles.
    species : array_like
        0 (small) or 1 (large) per particle (:data:`SPECIES`).
    Lx, Ly : float
        Box lengths in x and y (the area the fractions are per).
    z : array_like
        Uniform, increasing output grid.
    c : float
        Coarse-graining width (the Gaussian is cut at 3c).
    allow_empty : bool
        Accept a snapshot holding one species only.

    Returns
    -------
    Profile1D
        Phi^s(z) and Phi^l(z); ``.phi_s`` is (B2).
    """
    z_i, d_i, species, z = (np.asarray(a, dtype=float) for a in (z_i, d_i, species, z))
    _validate(z_i, d_i, species, c, z)
    _check_lengths(Lx=Lx, Ly=Ly)
    _check_species(species, allow_empty)
    V = np.pi / 6.0 * d_i**3
    area = Lx * Ly
    small = species == 0
    Phi_s = _gauss_sum_1d(z_i[small], V[small], z, c) / area
    Phi_l = _gauss_sum_1d(z_i[~small], V[~small], z, c) / area
    return Profile1D(z, Phi_s, Phi_l)


def velocity_1d(
    z_i: ArrayLike, d_i: ArrayLike, u_i: ArrayLike, Lx: float, Ly: float, z: ArrayLike, c: float
) -> NDArray:
    """(B5): volume-weighted coarse-grained velocity u(z) (NaN where Phi = 0).

    Parameters
    ----------
    z_i, d_i, u_i : array_like
        Heights, diameters and velocities of the particles.
    Lx, Ly : float
        Box lengths in x and y.
    z : array_like
        Uniform, increasing output grid.
    c : float
        Coarse-graining width.

    Returns
    -------
    ndarray
        u on ``z``.
    """
    z_i, d_i, u_i, z = (np.asarray(a, dtype=float) for a in (z_i, d_i, u_i, z))
    _validate(z_i, d_i, np.zeros_like(z_i), c, z)
    _check_lengths(Lx=Lx, Ly=Ly)
    if u_i.shape != z_i.shape or not np.all(np.isfinite(u_i)):
        raise ValueError("u_i must be finite and shaped like z_i")
    V = np.pi / 6.0 * d_i**3
    num = _gauss_sum_1d(z_i, V * u_i, z, c)
    den = _gauss_sum_1d(z_i, V, z, c)
    out = np.full_like(num, np.nan)
    np.divide(num, den, out=out, where=den > 0)
    return out


def field_2d(
    y_i: ArrayLike,
    z_i: ArrayLike,
    d_i: ArrayLike,
    species: ArrayLike,
    Lx: float,
    Ly: float,
    y: ArrayLike,
    z: ArrayLike,
    c: float,
    allow_empty: bool = False,
) -> tuple[NDArray, NDArray]:
    """(B3)-(B4): Phi^s(y, z), Phi^l(y, z) with the 2-D Gaussian, periodic in y (period Ly).

    The radial cut-off H(3c - r) couples y and z, so the sum runs per particle over the (y, z) points
    of its 3c square and keeps those inside the disc.

    Parameters
    ----------
    y_i, z_i, d_i : array_like
        Positions and diameters of the particles.
    species : array_like
        0 (small) or 1 (large) per particle.
    Lx, Ly : float
        Box lengths (``Ly`` is the period in y; 6c must not exceed it).
    y, z : array_like
        Uniform, increasing output grids.
    c : float
        Coarse-graining width.
    allow_empty : bool
        Accept a snapshot holding one species only.

    Returns
    -------
    tuple of ndarray
        Phi^s(y, z) and Phi^l(y, z), each of shape ``(len(y), len(z))``.
    """
    y_i, z_i, d_i, species, y, z = (np.asarray(a, dtype=float) for a in (y_i, z_i, d_i, species, y, z))
    _validate(z_i, d_i, species, c, z)
    _validate(y_i, d_i, species, c, y)
    _check_lengths(Lx=Lx, Ly=Ly)
    _check_species(species, allow_empty)
    if 6 * c > Ly:
        raise ValueError(f"c = {c:g} is too large for the periodic width Ly = {Ly:g} (6c > Ly)")
    V = np.pi / 6.0 * d_i**3
    out = []
    y0, dy, ny = y[0], y[1] - y[0], len(y)
    z0, dzz, nz = z[0], z[1] - z[0], len(z)
    cut = 3 * c
    norm = 1.0 / (2 * np.pi * c**2 * Lx)
    for sp in (0, 1):
        m = species == sp
        yi, zi, Vi = y_i[m], z_i[m], V[m]
        acc = np.zeros(ny * nz)
        fy = np.ceil((yi - cut - y0) / dy).astype(np.int64)
        fz = np.ceil((zi - cut - z0) / dzz).astype(np.int64)
        wy = int(np.floor(2 * cut / dy)) + 2
        wz = int(np.floor(2 * cut / dzz)) + 2
        for a in range(wy):
            jy = fy + a
            ry = y0 + jy * dy - yi
            jy_wrapped = np.mod(jy, ny) if np.isclose(ny * dy, Ly) else jy
            for b in range(wz):
                jz = fz + b
                rz = z[np.clip(jz, 0, nz - 1)] - zi
                r2 = ry**2 + rz**2
                ok = (jz >= 0) & (jz < nz) & (r2 <= cut**2) & (jy_wrapped >= 0) & (jy_wrapped < ny)
                flat = jy_wrapped[ok] * nz + jz[ok]
                acc += np.bincount(flat, weights=Vi[ok] * norm * np.exp(-0.5 * r2[ok] / c**2), minlength=ny * nz)
        out.append(acc.reshape(ny, nz))
    return out[0], out[1]


def free_surface(z: ArrayLike, Phi: ArrayLike, threshold: float = 0.1) -> float:
    """Height where the (time-averaged) solids fraction Phi first falls below ``threshold`` going up from
    its maximum (Appendix B: 0.1; figure 5c uses 0.2 with c = 4.8 d^l), linearly interpolated.

    Parameters
    ----------
    z : array_like
        Increasing heights.
    Phi : array_like
        Solids fraction at ``z``.
    threshold : float
        The value that marks the surface.

    Returns
    -------
    float
        The free-surface height h.

    Raises
    ------
    ValueError
        If Phi never falls below ``threshold`` above its maximum.
    """
    z, Phi = np.asarray(z, float), np.asarray(Phi, float)
    top = int(np.argmax(Phi))
    above = np.flatnonzero(Phi[top:] < threshold)
    if len(above) == 0:
        raise ValueError("Phi never falls below the threshold: the grid does not reach the free surface")
    j = top + above[0]
    z0, z1, p0, p1 = z[j - 1], z[j], Phi[j - 1], Phi[j]
    return float(z0 + (p0 - threshold) * (z1 - z0) / (p0 - p1))


def time_average(profiles: list[Profile1D]) -> Profile1D:
    """Average Phi^s and Phi^l over snapshots (phi^s is then taken from the averaged fractions).

    Parameters
    ----------
    profiles : list of Profile1D
        Snapshots on one grid.

    Returns
    -------
    Profile1D
        The averaged fractions.
    """
    if not profiles:
        raise ValueError("no snapshots to average")
    return Profile1D(
        profiles[0].z,
        np.mean([p.Phi_s for p in profiles], axis=0),
        np.mean([p.Phi_l for p in profiles], axis=0),
    )


def plateau_deviation(c: ArrayLike, phi_s_of_c: ArrayLike, c_star: float, factor: float = 1.5) -> NDArray:
    """Figure 19: ``max |phi_s(c) - phi_s(c_star)|`` over ``c_star / factor <= c <= c_star * factor``, per row.

    Small on a plateau of insensitivity to the coarse-graining width.

    Parameters
    ----------
    c : array_like
        Increasing coarse-graining widths.
    phi_s_of_c : array_like
        phi^s against ``c``, one row per run (runs x widths).
    c_star : float
        The width judged; phi_s(c_star) is interpolated in log c.
    factor : float
        Half-width of the window, as a factor on ``c_star``.

    Returns
    -------
    ndarray
        The largest deviation per run.
    """
    c, rows = np.asarray(c, dtype=float), np.atleast_2d(np.asarray(phi_s_of_c, dtype=float))
    ref = np.array([np.interp(np.log(c_star), np.log(c), row) for row in rows])
    window = (c >= c_star / factor) & (c <= c_star * factor)
    if not window.any():
        raise ValueError(f"no width within a factor {factor} of c_star = {c_star}")
    return np.max(np.abs(rows[:, window] - ref[:, None]), axis=1)
