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

__all__ = ["Layers", "classify", "of_chute_profile", "count_over_time", "held_fraction", "stack_drift", "lanes", "layering_range",
           "of_steady_run", "stripes", "wholly_within", "chain_alignment", "STRIPE_WIDTH_MM", "SMALL_DIAMETER_MM"]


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


def of_chute_profile(
    z_fine: ArrayLike, phi_s_fine: ArrayLike, z_broad: ArrayLike, phi_s_broad: ArrayLike, h: float, d_l: float
) -> Layers:
    """§3.1 layers of a chute profile below its free surface: the fine (c = 0.2 d^s) phi^s profile, masked above
    ``h``, against the broad (c = 0.8 d^l) one (:func:`classify`).  One reading for a time-averaged window (figures
    12, 19), a single sample (figure 5c counts layers over time) or a user's own profiles.

    The two profiles share their grid from the base up; a profile's grid reaches ~3c above the top grain, so they may
    end apart, and both are cut at the shorter.

    Parameters
    ----------
    z_fine, phi_s_fine : array_like
        Grid and fine phi^s (NaN where there is no material).
    z_broad, phi_s_broad : array_like
        Grid and broad phi^s.
    h : float
        Free surface (``inf``: the fine profile is already cut there).
    d_l : float
        Large diameter in the units of ``z``.

    Returns
    -------
    Layers
        The layers found.

    Raises
    ------
    ValueError
        If a grid and its profile differ in shape, the grids differ where they overlap, or ``h`` is NaN.
    """
    zf, ff, zb, fb = (np.asarray(a, dtype=float) for a in (z_fine, phi_s_fine, z_broad, phi_s_broad))
    if zf.shape != ff.shape or zb.shape != fb.shape:
        raise ValueError("z_fine and phi_s_fine, z_broad and phi_s_broad must have equal shapes")
    if np.isnan(h):
        raise ValueError("h must not be NaN")
    n = min(zf.size, zb.size)
    if not np.allclose(zf[:n], zb[:n]):
        raise ValueError("the fine and broad profiles are not on one z grid")
    z = zf[:n]
    return classify(z, np.where(z <= h, ff[:n], np.nan), fb[:n], d_l=d_l)


def of_steady_run(cgscan, profiles, phibar: float) -> Layers:
    """§3.1 layers of one steady chute run: the fine (c = 0.2 d^s) profile ``phi_s_fine`` of its ``cgscan``
    dataset (cut at the free surface) against the broad (c = 0.8 d^l) profile of its ``profiles`` dataset (figures
    12, 19), by :func:`of_chute_profile`.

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
    try:
        return of_chute_profile(cgscan.z.values, cgscan.phi_s_fine.sel(phibar=phibar).values, profiles.z.values,
                                profiles.phi_s.sel(phibar=phibar).values, np.inf, d_l=float(cgscan.attrs["R"]))
    except ValueError as err:
        if "one z grid" in str(err):
            raise ValueError("the cgscan and profiles datasets must share their z grid") from None
        raise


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
    t = np.asarray(tol)
    if not (t.ndim == 0 and t.dtype.kind in "iuf" and np.isfinite(t) and t > 0):  # a real number, not a bool or str
        raise ValueError(f"tol must be a finite number > 0, got {tol!r}")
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


def stack_drift(frames: list[ArrayLike], t: ArrayLike, centres: ArrayLike, reach: float) -> dict:
    """How fast a stack of layers moves: one rate for all its layers, fitted to their heights over time.

    Per centre, each frame's layer nearest to it within ``reach`` (a frame with none there is skipped for that
    centre); then z = a_c + b t by least squares, with an intercept a_c per centre and one slope b.  ``reach`` should
    be about half the spacing, so that a layer that moves stays with its centre.  The standard error is clustered by
    frame (the layers of one frame share its fluctuations: the CR1 sandwich over frames); frames close in time that
    share their fluctuations still make it too small.

    Parameters
    ----------
    frames : list of array_like
        Each frame's layer heights.
    t : array_like
        Each frame's time.
    centres : array_like
        Heights of the layers followed (e.g. those in most frames).
    reach : float
        Largest distance of a frame's layer from its centre, > 0.

    Returns
    -------
    dict
        ``rate`` (b, height per unit time), ``se`` (its standard error, clustered by frame), ``se_points`` (the one
        that treats every height as independent, smaller), ``points`` (the heights fitted), ``frames`` (the frames
        they come from) and, per centre, ``per_centre``: its own slope and the number of frames with a layer there.

    Raises
    ------
    ValueError
        If ``t`` does not match ``frames``, ``reach`` is not > 0, or there are too few points or frames to fit.
    """
    t = np.asarray(t, dtype=float).ravel()
    if len(frames) != t.size:
        raise ValueError(f"t must hold one time per frame: {t.size} times, {len(frames)} frames")
    if not (np.isfinite(reach) and reach > 0):
        raise ValueError(f"reach must be finite and > 0, got {reach!r}")
    tt, zz, kk, per = [], [], [], []
    for c in np.asarray(centres, dtype=float).ravel():
        ti, zi, ki = [], [], []
        for k, (f, tk) in enumerate(zip(frames, t)):
            f = np.asarray(f, dtype=float).ravel()
            if f.size and np.min(np.abs(f - c)) <= reach:
                ti.append(tk)
                zi.append(f[np.argmin(np.abs(f - c))])
                ki.append(k)
        ti, zi = np.array(ti), np.array(zi)
        if ti.size >= 2 and np.ptp(ti) > 0:
            tt.append(ti - ti.mean())
            zz.append(zi - zi.mean())
            kk.append(np.array(ki))
            per.append({"centre": float(c), "frames": int(ti.size),
                        "rate": float(np.sum(tt[-1] * zz[-1]) / np.sum(tt[-1] ** 2))})
    n = sum(a.size for a in tt)
    T, Z, K = (np.concatenate(a) if a else np.empty(0) for a in (tt, zz, kk))
    used = np.unique(K)
    if n - len(tt) - 1 < 1 or used.size < 3:
        raise ValueError("too few layer heights to fit a rate: need more frames with layers near the centres")
    sxx = float(np.sum(T**2))
    b = float(np.sum(T * Z) / sxx)
    e = Z - b * T
    se_points = float(np.sqrt(np.sum(e**2) / (n - len(tt) - 1) / sxx))
    score = np.array([np.sum(T[K == k] * e[K == k]) for k in used])  # each frame's share of the fit
    g = used.size
    se = float(np.sqrt(g / (g - 1) * (n - 1) / (n - len(tt) - 1) * np.sum(score**2)) / sxx)
    return {"rate": b, "se": se, "se_points": se_points, "points": int(n), "frames": int(g), "per_centre": per}


def lanes(y: ArrayLike, Ly: float, gap: float) -> int:
    """How many lanes across the slope the grains at positions ``y`` form in a box periodic over ``Ly``: the gaps
    wider than ``gap`` between neighbouring positions around the period (the last to the first through the
    boundary).  One grain is one lane; grains spread around the period with no such gap form none (0: no lane
    structure).  Applied to the large grains of one layer: in a box only a few large diameters wide, a layer can
    be a row of lanes pinned by the periodic images.

    Parameters
    ----------
    y : array_like
        Cross-slope positions.
    Ly : float
        The period, > 0.
    gap : float
        Smallest gap between lanes, 0 < gap < Ly.

    Returns
    -------
    int
        The number of lanes.
    """
    if not (np.isfinite(Ly) and Ly > 0):
        raise ValueError(f"Ly must be finite and > 0, got {Ly!r}")
    if not (np.isfinite(gap) and 0 < gap < Ly):
        raise ValueError(f"gap must lie between 0 and Ly = {Ly:g}, got {gap!r}")
    y = np.sort(np.mod(np.asarray(y, dtype=float).ravel(), Ly))
    if y.size < 2:
        return int(y.size)
    return int(np.sum(np.diff(np.r_[y, y[0] + Ly]) > gap))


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
