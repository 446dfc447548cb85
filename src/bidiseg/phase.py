"""Which species forms the free surface (§2.3, figures 2-4), read off a steady phi^s(z) column.

The paper's definition: a large-particle surface when phi^s moves towards 0 as z -> h, a small-particle surface
when it moves towards 1.  On a noisy regenerated column (a time average of 10 snapshots) "moves towards" is
read with a margin: the top value lies more than ``margin`` below (above) the base value, or is already pure
(within ``pure`` of 0 or 1).  Anything else is ``"neither"`` (the well-mixed, suppressed state near phi_n).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from . import paper

__all__ = ["column", "decreasing", "large_surface_layer", "largest_rise", "snapshot_column", "surface_phase"]


def column(phi_s: ArrayLike) -> np.ndarray:
    """The finite part of a profile (from the base offset up to the free surface), base first.

    Parameters
    ----------
    phi_s : array_like
        A 1-D phi^s profile, NaN where there is no material.

    Returns
    -------
    ndarray
        Its finite values, base first.

    Raises
    ------
    ValueError
        If the profile is not 1-D or has fewer than two finite values.
    """
    p = np.asarray(phi_s, dtype=float)
    if p.ndim != 1:
        raise ValueError("a phi_s column must be 1-D")
    p = p[np.isfinite(p)]
    if len(p) < 2:
        raise ValueError("a phi_s column needs at least two finite values")
    return p


def largest_rise(phi_s: ArrayLike) -> float:
    """The largest increase of phi^s going up, ``max_j (p_j - min_{i <= j} p_i)``; 0 for a non-increasing column.

    Parameters
    ----------
    phi_s : array_like
        A 1-D phi^s profile, base first.

    Returns
    -------
    float
        The largest rise.
    """
    p = column(phi_s)
    return float(np.max(p - np.minimum.accumulate(p)))


def decreasing(phi_s: ArrayLike, fall: float = 0.2, noise: float = 0.05) -> bool:
    """Whether phi^s decreases with height (figure 2a: large particles on top), read on a noisy column.

    Parameters
    ----------
    phi_s : array_like
        The column, base first (the finite part is used, :func:`column`).
    fall : float
        The top value must lie at least this far below the base value.
    noise : float
        The column may rise by at most this much going up (:func:`largest_rise`): the mini tier's profiles are
        time averages of 10 snapshots and carry that much noise.

    Returns
    -------
    bool
        True for a decreasing column.
    """
    p = column(phi_s)
    return bool(p[-1] < p[0] - fall and largest_rise(p) <= noise)


def surface_phase(phi_s: ArrayLike, margin: float = 0.1, pure: float = 0.02) -> str:
    """``"large"``, ``"small"`` or ``"neither"``: the species at the free surface of a steady column (§2.3).

    Parameters
    ----------
    phi_s : array_like
        A 1-D phi^s profile, base first.
    margin : float
        How far the top value must lie below (above) the base value.
    pure : float
        A top value within this of 0 (1) is a pure large (small) surface.

    Returns
    -------
    str
        The surface phase.
    """
    p = column(phi_s)
    base, top = p[0], p[-1]
    if top <= pure or top < base - margin:
        return "large"
    if top >= 1 - pure or top > base + margin:
        return "small"
    return "neither"


def large_surface_layer(z: ArrayLike, phi_s: ArrayLike, h: float, below: float = 0.05) -> float:
    """Thickness of the large-particle surface layer (§2.3: "the uppermost part of the flow is composed solely of
    large particles"): h minus the highest height z <= h where phi^s >= ``below``; 0 when phi^s >= ``below`` at the
    surface, NaN when the column has no value.

    Parameters
    ----------
    z : array_like
        Heights (d^s), ascending.
    phi_s : array_like
        phi^s on ``z``; NaN where there is no value.
    h : float
        Free-surface height (d^s).
    below : float
        phi^s below which a height counts as large particles only.

    Returns
    -------
    float
        The thickness (d^s).
    """
    z, p = np.asarray(z, float), np.asarray(phi_s, float)
    if not np.isfinite(h):
        raise ValueError(f"h must be finite, got {h}")
    ok = np.isfinite(p) & (z <= h)
    if not ok.any():
        return float("nan")
    mixed = z[ok][p[ok] >= below]
    return float(h - mixed.max()) if len(mixed) else float(h - z[ok].min())


def snapshot_column(snap, frame: int = -1, dz: float = 0.1) -> np.ndarray:
    """phi^s(z) of one frame of a ``snapshots`` dataset, coarse-grained as the steady profiles (Appendix B:
    c = 0.8 d^l, from 1.5 d^l above the base up to where Phi falls below 0.1).

    Parameters
    ----------
    snap : xarray.Dataset
        A ``snapshots`` dataset.
    frame : int
        Which frame.
    dz : float
        Grid spacing in d^s.

    Returns
    -------
    ndarray
        phi^s, base first.
    """
    from . import coarse

    s = snap.isel(frame=frame)
    R = float(snap.attrs["R"])
    z = np.arange(0.0, float(s.z.max()) + 3 * R, dz)
    p = coarse.profile_1d(s.z.values, s.d.values, s.species.values, snap.attrs["Lx"], snap.attrs["Ly"], z,
                          paper.c_broad(R))
    h = coarse.free_surface(z, p.Phi, 0.1)
    return p.phi_s[(z >= 1.5 * R) & (z <= h)]
