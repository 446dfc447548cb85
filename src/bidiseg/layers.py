"""Layer classification of §3.1.

A minimum of the fine (c = 0.2 d^s) phi_s profile is a large-particle layer when (i) its amplitude to both
adjacent maxima exceeds 0.3 and (ii) the separation to a neighbouring such minimum lies in
d^l <= dz <= 1.5 d^l.  "Adjacent maxima" are taken as scipy's peak prominence (the higher of the two
side maxima reached before a deeper minimum), so noise spikes below the threshold neither count as layers
nor hide one.  A minimum at the domain edge has no maximum on one side and is never a layer; an isolated
qualifying minimum (a single layer) fails (ii), which needs successive minima.  The concentration of a
layer is the broad (c = 0.8 d^l) profile at its height.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import find_peaks

__all__ = ["Layers", "classify", "count_over_time", "held_fraction", "layering_range", "of_steady_run", "stripes",
           "wholly_within", "chain_alignment", "STRIPE_WIDTH_MM", "SMALL_DIAMETER_MM"]


@dataclass
class Layers:
    """The §3.1 layers of one phi^s profile, from :func:`classify`.

    Attributes
    ----------
    z : ndarray
        Heights of the layers (minima of the fine phi^s profile).
    spacing : ndarray
        Distance to the next layer above (NaN for the top one).
    phi_s : ndarray
        The broad-profile phi^s at each layer.
    candidates : ndarray
        Heights of the minima passing the amplitude test (i) only.
    """

    z: NDArray  # heights of the layers (minima of phi_s fine)
    spacing: NDArray  # distance to the next layer above (NaN for the top one)
    phi_s: NDArray  # broad-profile phi_s at each layer
    candidates: NDArray  # minima passing (i) only


def classify(
    z: ArrayLike, phi_s_fine: ArrayLike, phi_s_broad: ArrayLike, d_l: float, amplitude: float = 0.3
) -> Layers:
    """The large-particle layers of one profile by the §3.1 criteria (i) amplitude and (ii) spacing.

    Parameters
    ----------
    z : array_like
        Strictly increasing heights.
    phi_s_fine : array_like
        phi^s at the fine width (c = 0.2 d^s, :data:`bidiseg.paper.C_FINE`); NaN where there is no material.
    phi_s_broad : array_like
        phi^s at the broad width (c = 0.8 d^l), which gives each layer's concentration.
    d_l : float
        Large diameter in the units of ``z``; successive layers lie d^l to 1.5 d^l apart.
    amplitude : float
        Smallest prominence of a minimum.

    Returns
    -------
    Layers
        The layers found (empty arrays for none).
    """
    z, fine, broad = (np.asarray(a, dtype=float) for a in (z, phi_s_fine, phi_s_broad))
    if z.ndim != 1 or fine.shape != z.shape or broad.shape != z.shape:
        raise ValueError("z, phi_s_fine and phi_s_broad must be 1-D arrays of equal length")
    if not (np.isfinite(d_l) and d_l > 0):
        raise ValueError(f"d_l must be finite and > 0, got {d_l!r}")
    if np.any(np.diff(z) <= 0):
        raise ValueError("z must be strictly increasing")
    ok = np.isfinite(fine)
    # NaN (no material) breaks the profile: classify the finite part only
    zf, ff = z[ok], fine[ok]
    if len(zf) < 3:
        return Layers(np.array([]), np.array([]), np.array([]), np.array([]))
    idx, _ = find_peaks(-ff, prominence=amplitude)
    cand = zf[idx]
    dz = np.diff(cand)
    good_pair = (dz >= d_l - 1e-12) & (dz <= 1.5 * d_l + 1e-12)
    is_layer = np.zeros(len(cand), dtype=bool)
    is_layer[:-1] |= good_pair
    is_layer[1:] |= good_pair
    zl = cand[is_layer]
    spacing = np.append(np.diff(zl), np.nan) if len(zl) else np.array([])
    return Layers(zl, spacing, np.interp(zl, z[np.isfinite(broad)], broad[np.isfinite(broad)]), cand)


def of_steady_run(cgscan, profiles, phibar: float) -> Layers:
    """§3.1 layers of one steady chute run: the fine (c = 0.2 d^s) profile ``phi_s_fine`` of its ``cgscan``
    dataset against the broad (c = 0.8 d^l) profile of its ``profiles`` dataset (figures 12, 19).  Both are on
    the same z grid from the base; the longer is trimmed to the shorter.

    Parameters
    ----------
    cgscan : xarray.Dataset
        The run's ``cgscan`` dataset (``phi_s_fine``, ``attrs["R"]``).
    profiles : xarray.Dataset
        The run's ``profiles`` dataset (``phi_s``).
    phibar : float
        The run within both.

    Returns
    -------
    Layers
        Its layers.
    """
    if not np.allclose(cgscan.z.values[:2], profiles.z.values[:2]):
        raise ValueError("the cgscan and profiles datasets must share their z grid")
    fine = cgscan.phi_s_fine.sel(phibar=phibar).values
    broad = profiles.phi_s.sel(phibar=phibar).values
    n = min(len(fine), len(broad))
    return classify(cgscan.z.values[:n], fine[:n], broad[:n], d_l=float(cgscan.attrs["R"]))


def layering_range(results: list[Layers]) -> tuple[float, float]:
    """Range of local (broad) phi_s over which layers occur, across a set of runs (§3.1).

    Parameters
    ----------
    results : list of Layers
        The layers of each run.

    Returns
    -------
    tuple of float
        The smallest and largest phi^s of any layer.

    Raises
    ------
    ValueError
        If no run has a layer.
    """
    vals = np.concatenate([r.phi_s for r in results if len(r.phi_s)]) if results else np.array([])
    if len(vals) == 0:
        raise ValueError("no layers in any run")
    return float(vals.min()), float(vals.max())


def count_over_time(
    z: ArrayLike, phi_s_tz: ArrayLike, phi_s_broad: ArrayLike | None, d_l: float, window: int = 1
) -> NDArray:
    """Number of §3.1 layers in each frame of a space-time field phi_s(t, z) (figures 5, 7, 10).

    Each frame is first averaged over a centred window of ``window`` frames (a single frame's layers flicker);
    a height where any frame of the window is NaN stays NaN, and a frame whose window is incomplete or empty
    counts -1.  ``phi_s_broad`` gives each layer's concentration; ``None`` takes each frame's mean (a box of
    uniform composition, as the Lees-Edwards runs).

    Parameters
    ----------
    z : array_like
        Strictly increasing heights.
    phi_s_tz : array_like
        phi^s at the fine width, shape ``(n_t, len(z))``.
    phi_s_broad : array_like or None
        The broad profile giving each layer's concentration, or None.
    d_l : float
        Large diameter in the units of ``z``.
    window : int
        Frames averaged per count, between 1 and ``n_t``.

    Returns
    -------
    ndarray of int
        Layers per frame (-1 where the window is incomplete or empty).
    """
    z = np.asarray(z, dtype=float)
    field = np.asarray(phi_s_tz, dtype=float)
    if field.ndim != 2 or field.shape[1] != z.shape[0]:
        raise ValueError(f"phi_s_tz must have shape (n_t, {z.shape[0]}), got {field.shape}")
    if not (isinstance(window, int) and 1 <= window <= field.shape[0]):
        raise ValueError(f"window must be an integer between 1 and the number of frames, got {window!r}")
    counts = np.full(field.shape[0], -1, dtype=int)
    half = window // 2
    for i in range(half, field.shape[0] - (window - 1 - half)):
        row = field[i - half: i - half + window].mean(axis=0)  # NaN where any frame of the window is NaN
        if not np.isfinite(row).any():
            continue
        broad = np.full_like(row, np.nanmean(row)) if phi_s_broad is None else phi_s_broad
        counts[i] = len(classify(z, row, broad, d_l=d_l).z)
    return counts


def held_fraction(a: list[ArrayLike], b: list[ArrayLike], tol: float) -> float:
    """How far two sets of frames share their layer heights: the mean, over every pair of a frame of ``a`` and a
    frame of ``b``, of the fraction of the two frames' layers that lie within ``tol`` of a layer of the other.

    1 when every layer of each frame has a partner in every frame of the other (layers held at their heights);
    about ``2 tol / spacing`` for two unrelated stacks of one spacing over the same heights; 0 for stacks shifted by
    half a spacing (with ``tol`` below half of that shift).  Within one run (its first half of frames against its
    second) it says whether its layers hold their place; between two runs over the same heights, whether they hold
    the same places (over different heights it only restates that they differ).

    Parameters
    ----------
    a, b : list of array_like
        Each frame's layer heights (e.g. the ``z`` of each sample's :class:`Layers`).
    tol : float
        Largest distance of a layer from its partner, in the units of the heights.

    Returns
    -------
    float
        The fraction; NaN when no pair of frames has a layer.

    Raises
    ------
    ValueError
        If ``tol`` is not finite and > 0, or ``a`` or ``b`` holds no frame.
    """
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be finite and > 0, got {tol!r}")
    if not len(a) or not len(b):
        raise ValueError("a and b must each hold at least one frame")
    fa = [np.asarray(f, dtype=float).ravel() for f in a]
    fb = [np.asarray(f, dtype=float).ravel() for f in b]
    fractions = []
    for za in fa:
        for zb in fb:
            n = za.size + zb.size
            if n == 0:
                continue
            if za.size == 0 or zb.size == 0:
                fractions.append(0.0)
                continue
            d = np.abs(za[:, None] - zb[None, :])
            fractions.append(float((np.sum(d.min(axis=1) <= tol) + np.sum(d.min(axis=0) <= tol)) / n))
    return float(np.mean(fractions)) if fractions else float("nan")


# --- the stripe method of figure 12(c) -----------------------------------------------------------------------

#: figure 12(c): bands 1.9 mm high; with the experiment's mean small diameter 0.25 mm (200-300 um) that is
#: 7.6 d^s, about d^l plus one or two d^s at R = 6 (§3.3)
STRIPE_WIDTH_MM = 1.9
#: the experiment's mean small-grain diameter, mm (200-300 um, §3.3)
SMALL_DIAMETER_MM = 0.25


def stripes(top: float, width: float, n: int = 8) -> NDArray:
    """Edges of ``n`` equal bands of height ``width`` laid down from ``top`` (figure 12c), top first.

    Parameters
    ----------
    top : float
        Height of the top edge.
    width : float
        Height of each band, > 0.
    n : int
        Number of bands, >= 1.

    Returns
    -------
    ndarray
        ``n + 1`` decreasing edges.
    """
    if not (np.isfinite(top) and np.isfinite(width) and width > 0 and n >= 1):
        raise ValueError("top and width must be finite, width > 0 and n >= 1")
    return top - width * np.arange(n + 1)


def wholly_within(z: ArrayLike, d: ArrayLike, edges: ArrayLike) -> NDArray:
    """For each grain (centre z, diameter d), whether it lies wholly inside one band of ``edges``.

    Parameters
    ----------
    z, d : array_like
        Centres and diameters of the grains.
    edges : array_like
        Band edges (any order, e.g. from :func:`stripes`).

    Returns
    -------
    ndarray of bool
        One per grain.
    """
    z, d, edges = (np.asarray(a, dtype=float) for a in (z, d, edges))
    lo, hi = np.sort(edges)[:-1], np.sort(edges)[1:]
    inside = (z[:, None] - d[:, None] / 2 >= lo[None, :]) & (z[:, None] + d[:, None] / 2 <= hi[None, :])
    return inside.any(axis=1)


def chain_alignment(x: ArrayLike, y: ArrayLike, Lx: float, Ly: float, cutoff: float, within: float = 30.0) -> tuple[float, int]:
    """Figure 8(c): of the in-plane neighbour pairs (separation < ``cutoff``, periodic in x and y) of one layer's
    large grains, the fraction whose separation lies within ``within`` degrees of the flow direction x (1/3 for
    isotropic neighbours at 30 degrees), and the number of pairs.

    Parameters
    ----------
    x, y : array_like
        In-plane positions of one layer's large grains.
    Lx, Ly : float
        Periods in x and y.
    cutoff : float
        Largest separation of a neighbour pair.
    within : float
        Angle to the flow direction, in degrees, that counts as along it.

    Returns
    -------
    tuple
        (fraction along the flow, number of pairs); (NaN, 0) without pairs.
    """
    xy = np.column_stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)])
    d = xy[:, None, :] - xy[None, :, :]
    d[..., 0] -= Lx * np.round(d[..., 0] / Lx)
    d[..., 1] -= Ly * np.round(d[..., 1] / Ly)
    sep = d[np.triu_indices(len(xy), 1)]
    near = np.hypot(sep[:, 0], sep[:, 1]) < cutoff
    if not near.any():
        return float("nan"), 0
    angle = np.degrees(np.arctan2(np.abs(sep[near, 1]), np.abs(sep[near, 0])))
    return float(np.mean(angle < within)), int(near.sum())
