r"""Large-pair radial distribution function, eq (3.1): g(r) = N(r) / (n^l 4 pi r^2 dr).

Boxes: fully periodic, including sheared (triclinic) Lees–Edwards cells with tilt (LAMMPS vectors
a = (Lx, 0, 0), b = (xy, Ly, 0), c = (xz, yz, Lz)); and the chute slab (periodic in x and y, bounded
by the base and the free surface in z).

Pairs come from scipy's cKDTree in double precision, over the particles and the periodic images that can lie
within r_max of the cell (faster here than cKDTree's toroidal ``boxsize``, and the same code for any tilt).
Normalisation: n^l = N / V over the sampled volume and the ideal count N (N - 1)/V x shell volume
(freud's ``finite_size`` mode); ``shell="exact"`` uses 4/3 pi (r2^3 - r1^3) (as freud),
``shell="paper"`` uses 4 pi r^2 dr at the bin centre (as 3.1).  In the slab the shells of particles near the
base or the surface are cut: by Archimedes' hat-box theorem the fraction of a sphere's surface between two
planes equals the fraction of its height between them, so each reference particle's ideal count is scaled
by ``(min(z_hi, z_i + r) - max(z_lo, z_i - r)) / 2r`` - no edge bias, no guard layer discarded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

__all__ = ["RDF", "compute", "contact_value", "first_peak", "pair_distances", "running_mean", "wrap", "MAX_BINS"]

#: the most r bins :func:`compute` accepts (r_max / dr)
MAX_BINS = 1_000_000
_BLOCK = 4_000_000  # values per block of the slab's per-particle shell fractions (bounds their memory)


@dataclass
class RDF:
    """A radial distribution function g(r) (3.1), from :func:`compute`.

    Attributes
    ----------
    r : ndarray
        Bin centres.
    edges : ndarray
        Bin edges.
    g : ndarray
        g(r) per bin.
    counts : ndarray
        Ordered pair counts per bin, summed over frames.
    n_frames : int
        Frames averaged.
    """

    r: NDArray  # bin centres
    edges: NDArray
    g: NDArray
    counts: NDArray  # ordered pair counts per bin, summed over frames
    n_frames: int


def _check_box(box: dict) -> None:
    """The box's edge lengths Lx, Ly, Lz must be finite and > 0, its tilts and origin finite."""
    if not isinstance(box, dict):
        raise ValueError(f"box must be a dict with Lx, Ly, Lz (and optional tilts xy, xz, yz), got {type(box).__name__}")
    for key in ("Lx", "Ly", "Lz"):
        if key not in box:
            raise ValueError(f"box has no {key!r}: it needs Lx, Ly, Lz (and optional tilts xy, xz, yz)")
        if not (np.isfinite(box[key]) and box[key] > 0):
            raise ValueError(f"box {key} must be finite and > 0, got {box[key]!r}")
    for key in ("xy", "xz", "yz", "xlo", "ylo", "zlo"):
        if not np.isfinite(box.get(key, 0.0)):
            raise ValueError(f"box {key} must be finite, got {box[key]!r}")


def _cell(box: dict) -> tuple[NDArray, NDArray]:
    """Cell matrix (rows a, b, c) and origin of a LAMMPS-style box dict (checked by :func:`_check_box`)."""
    _check_box(box)
    H = np.array([[box["Lx"], 0.0, 0.0], [box.get("xy", 0.0), box["Ly"], 0.0],
                  [box.get("xz", 0.0), box.get("yz", 0.0), box["Lz"]]])
    origin = np.array([box.get("xlo", 0.0), box.get("ylo", 0.0), box.get("zlo", 0.0)])
    return H, origin


def wrap(pos: ArrayLike, box: dict) -> NDArray:
    """Map positions into the (possibly tilted) periodic cell: LAMMPS dumps hold atoms slightly outside it
    between re-neighbourings.  Non-periodic axes are left alone.

    Parameters
    ----------
    pos : array_like
        Positions, shape (N, 3).
    box : dict
        ``Lx, Ly, Lz``, optional tilts ``xy, xz, yz``, origin ``xlo, ylo, zlo`` and ``periodic`` (three bools).

    Returns
    -------
    ndarray
        The wrapped positions, shape (N, 3).
    """
    pos = np.asarray(pos, dtype=float)
    H, origin = _cell(box)
    frac = (pos - origin) @ np.linalg.inv(H)
    periodic = np.array(box.get("periodic", (True, True, True)))
    frac[:, periodic] -= np.floor(frac[:, periodic])
    return frac @ H + origin


def _check(pos: NDArray, box: dict, r_max: float) -> NDArray:
    pos = np.asarray(pos, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError("positions must have shape (N, 3)")
    if not np.all(np.isfinite(pos)):
        raise ValueError("positions must be finite")
    if not (np.isfinite(r_max) and r_max > 0):
        raise ValueError(f"r_max must be finite and > 0, got {r_max!r}")
    H, origin = _cell(box)
    frac = (pos - origin) @ np.linalg.inv(H)
    if np.any((frac < -1e-9) | (frac > 1 + 1e-9)):
        raise ValueError("particles outside the box: wrap positions into the (tilted) cell first")
    return pos


def _ghosts(pos: NDArray, box: dict, r_max: float) -> NDArray:
    """Periodic images that can lie within r_max of the cell.  A fractional coordinate changes by at most
    distance / (perpendicular width), so it suffices to keep images whose fractional coordinates are within
    r_max / width of [0, 1] on each periodic axis."""
    H, origin = _cell(box)
    frac = (pos - origin) @ np.linalg.inv(H)
    vol = abs(np.linalg.det(H))
    widths = vol / np.linalg.norm(np.cross(H[[1, 2, 0]], H[[2, 0, 1]]), axis=1)
    periodic = np.array(box.get("periodic", (True, True, True)))
    if np.any(2 * r_max > widths[periodic]):
        raise ValueError(f"r_max = {r_max:g} is more than half the smallest perpendicular width "
                         f"{widths[periodic].min():g} of the periodic box")
    w = r_max / widths
    out = []
    offs = [(-1, 0, 1) if p else (0,) for p in periodic]
    for i in offs[0]:
        for j in offs[1]:
            for k in offs[2]:
                if (i, j, k) == (0, 0, 0):
                    continue
                f = frac + np.array([i, j, k])
                keep = np.all(((f >= -w) & (f <= 1 + w)) | ~periodic, axis=1)
                out.append(f[keep] @ H + origin)
    return np.vstack(out) if out else np.zeros((0, 3))


def pair_distances(pos: ArrayLike, box: dict, r_max: float) -> tuple[NDArray, NDArray]:
    """(distances, weights) of the ordered pairs i != j closer than r_max, nearest images included.

    Each returned distance stands for ``weight`` ordered pairs (2 for a pair found once as i < j, 1 for a
    particle-image pair, which is found once from each end).

    Parameters
    ----------
    pos : array_like
        Positions inside the box, shape (N, 3).
    box : dict
        The (possibly tilted) cell, as for :func:`wrap`.
    r_max : float
        Largest distance, at most half the smallest periodic width.

    Returns
    -------
    tuple of ndarray
        (distances, weights).
    """
    pos = _check(pos, box, r_max)
    tree = cKDTree(pos)
    inner = tree.query_pairs(r_max, output_type="ndarray")
    d_in = np.linalg.norm(pos[inner[:, 0]] - pos[inner[:, 1]], axis=1)
    ghosts = _ghosts(pos, box, r_max)
    if len(ghosts) == 0:
        return d_in, np.full(len(d_in), 2.0)
    d_out = tree.sparse_distance_matrix(cKDTree(ghosts), r_max, output_type="ndarray")["v"]
    return np.concatenate([d_in, d_out]), np.concatenate([np.full(len(d_in), 2.0), np.ones(len(d_out))])


def _as_frames(frames: ArrayLike | list) -> list[NDArray]:
    """One (N, 3) array, an (F, N, 3) array, or a list of (N_f, 3) arrays -> a non-empty list of frames."""
    if isinstance(frames, (list, tuple)) and len(frames) > 0 and np.ndim(frames[0]) == 2:
        out = [np.asarray(f, dtype=float) for f in frames]  # frames may hold different numbers of particles
    else:
        arr = np.asarray(frames, dtype=float)
        out = [arr] if arr.ndim == 2 else list(arr) if arr.ndim == 3 else []
        if arr.ndim not in (2, 3) and arr.size > 0:
            raise ValueError(f"frames must be an (N, 3) array or a list of them, got shape {arr.shape}")
    if not out:
        raise ValueError("frames is empty: g(r) needs at least one frame")
    return out


def _as_boxes(box: dict | list[dict], n_frames: int) -> list[dict]:
    """One box for all frames, or exactly one per frame."""
    if not isinstance(box, (list, tuple)):
        return [box] * n_frames
    if len(box) != n_frames:
        raise ValueError(f"box is a list of {len(box)} boxes for {n_frames} frames: give one box, or one per frame")
    return list(box)


def _bins(r_max: float, dr: float) -> NDArray:
    """Edges 0, dr, 2 dr, ... up to r_max (rounded to a multiple of dr), at most MAX_BINS bins."""
    if not (np.isfinite(dr) and dr > 0):
        raise ValueError(f"dr must be finite and > 0, got {dr!r}")
    if not (np.isfinite(r_max) and r_max > 0):
        raise ValueError(f"r_max must be finite and > 0, got {r_max!r}")
    if dr > r_max:
        raise ValueError(f"dr = {dr:g} is larger than r_max = {r_max:g}: no bins")
    if r_max / dr > MAX_BINS:
        raise ValueError(f"r_max / dr = {r_max:g} / {dr:g} = {r_max / dr:.3g} bins (more than MAX_BINS = {MAX_BINS}): "
                         "use a larger dr")
    return np.arange(0.0, r_max + 0.5 * dr, dr)


def _check_slab(slab: tuple[float, float]) -> tuple[float, float]:
    """``slab`` as finite (z_lo, z_hi) with z_hi > z_lo."""
    try:
        z_lo, z_hi = (float(v) for v in slab)
    except (TypeError, ValueError):
        raise ValueError(f"slab must be (z_lo, z_hi), got {slab!r}") from None
    if not (np.isfinite(z_lo) and np.isfinite(z_hi) and z_hi > z_lo):
        raise ValueError(f"slab must be (z_lo, z_hi) finite with z_hi > z_lo, got {slab!r}")
    return z_lo, z_hi


def _slab_shell_fraction(z: NDArray, r: NDArray, z_lo: float, z_hi: float) -> NDArray:
    """Sum over particles at heights ``z`` of the fraction of the sphere of radius r (per bin) inside the slab:
    (min(z_hi, z_i + r) - max(z_lo, z_i - r)) / 2r (hat-box theorem), in blocks of bounded memory."""
    total = np.zeros(len(r))
    step = max(_BLOCK // len(r), 1)
    for i in range(0, len(z), step):
        zi = z[i : i + step, None]
        frac = (np.minimum(z_hi, zi + r) - np.maximum(z_lo, zi - r)) / (2 * r)
        total += np.clip(frac, 0, 1).sum(axis=0)
    return total


def compute(
    frames: ArrayLike | list,
    box: dict | list[dict],
    r_max: float,
    dr: float = 0.01,
    shell: str = "paper",
    slab: tuple[float, float] | None = None,
) -> RDF:
    """g(r) of one (N, 3) array of positions, or time-averaged over a list of frames (with one box or a
    box per frame).  ``slab=(z_lo, z_hi)`` selects the chute normalisation (periodic in x and y only).

    Raises ValueError for: no frames; a list of boxes not one per frame; a box length Lx, Ly or Lz not finite
    and > 0; r_max or dr not finite and > 0, dr > r_max, more than MAX_BINS bins, or r_max above half a
    periodic width; a slab whose z range does not hold every particle; a frame of fewer than two particles or
    with particles outside its box.

    Parameters
    ----------
    frames : array_like or list
        One (N, 3) array of positions, an (F, N, 3) array, or a list of (N_f, 3) arrays.
    box : dict or list of dict
        One box for all frames or one per frame, as for :func:`wrap`.
    r_max : float
        Largest r.
    dr : float
        Bin width.
    shell : {"paper", "exact"}
        Shell volume ``4 pi r^2 dr`` at the bin centre (3.1) or the exact ``4/3 pi (r2^3 - r1^3)``.
    slab : tuple of float, optional
        ``(z_lo, z_hi)``: the chute's normalisation, periodic in x and y only.

    Returns
    -------
    RDF
        g(r) averaged over the frames.
    """
    if shell not in ("paper", "exact"):
        raise ValueError("shell must be 'paper' or 'exact'")
    edges = _bins(r_max, dr)
    frames = _as_frames(frames)
    boxes = _as_boxes(box, len(frames))
    z_lo, z_hi = _check_slab(slab) if slab is not None else (None, None)
    centres = 0.5 * (edges[1:] + edges[:-1])
    if shell == "exact":
        shell_vol = 4 / 3 * np.pi * (edges[1:] ** 3 - edges[:-1] ** 3)
    else:
        shell_vol = 4 * np.pi * centres**2 * dr
    counts = np.zeros(len(centres))
    ideal = np.zeros(len(centres))
    for n, (pos, bx) in enumerate(zip(frames, boxes)):
        if len(pos) < 2:
            raise ValueError(f"frame {n}: need at least two particles for g(r), got {len(pos)}")
        if slab is not None:
            bx = dict(bx, periodic=(True, True, False))
        d, w = pair_distances(pos, bx, float(edges[-1]))
        idx = np.floor(d / dr).astype(np.int64)  # uniform bins: index directly (as np.histogram, without its overhead)
        ok = idx < len(centres)
        counts += np.bincount(idx[ok], weights=w[ok], minlength=len(centres))
        N = len(pos)
        if slab is None:
            V = bx["Lx"] * bx["Ly"] * bx["Lz"]
            ideal += N * (N - 1) / V * shell_vol
        else:
            zmin, zmax = pos[:, 2].min(), pos[:, 2].max()
            if zmin < z_lo or zmax > z_hi:
                raise ValueError(f"slab = ({z_lo:g}, {z_hi:g}) does not hold the particles of frame {n} "
                                 f"(z from {zmin:g} to {zmax:g})")
            V = bx["Lx"] * bx["Ly"] * (z_hi - z_lo)
            ideal += (N - 1) / V * shell_vol * _slab_shell_fraction(pos[:, 2], centres, z_lo, z_hi)
    g = np.zeros_like(counts)
    np.divide(counts, ideal, out=g, where=ideal > 0)
    return RDF(centres, edges, g, counts, len(frames))


def contact_value(r: ArrayLike, g: ArrayLike, d_l: float, below: float = 0.1, above: float = 0.3) -> float:
    """Mean g(r) over d^l - ``below`` < r < d^l + ``above`` (in d^s): how many large pairs touch (figures 9, 10;
    the paper's peak at r = d^l).

    Parameters
    ----------
    r, g : array_like
        Bin centres and g(r).
    d_l : float
        Large diameter, in the units of r.
    below, above : float
        The window around d^l.

    Returns
    -------
    float
        The mean g in the window.

    Raises
    ------
    ValueError
        If r and g differ in shape or no bin lies in the window.
    """
    r, g = np.asarray(r, dtype=float), np.asarray(g, dtype=float)
    window = (r > d_l - below) & (r < d_l + above)
    if r.shape != g.shape or not window.any():
        raise ValueError(f"need r and g of equal shape with bins in ({d_l - below:g}, {d_l + above:g})")
    return float(g[window].mean())


def running_mean(r: ArrayLike, g: ArrayLike, width: float, mode: str = "same") -> NDArray:
    """Running mean of g(r) over ``width`` (in d^s, rounded to a whole number of bins, at least one).

    Parameters
    ----------
    r : array_like
        Bin centres, evenly spaced (the median spacing is used).
    g : array_like
        g(r) on those bins.
    width : float
        Width of the window in d^s.
    mode : {"same", "valid"}
        As ``numpy.convolve``: ``"same"`` keeps one value per bin (windows at the ends run past the data,
        counted as zeros); ``"valid"`` keeps only the windows inside the given r.

    Returns
    -------
    ndarray
        The smoothed g.
    """
    r = np.asarray(r, dtype=float)
    n = max(1, int(round(width / float(np.median(np.diff(r))))))
    return np.convolve(np.asarray(g, dtype=float), np.ones(n) / n, mode=mode)


def first_peak(r: ArrayLike, g: ArrayLike, d_l: float, width: float = 0.2) -> tuple[float, float]:
    """The nearest-neighbour peak of the large pairs (figure 9: at r ~ d^l + d^s once layered).

    The highest point of g (a ``width`` running mean, :func:`running_mean`) in d^l - 0.2 < r < 2 d^l, and its
    height over the uncorrelated level (mean g over 1.5 d^l < r < 2 d^l, 1 for independent positions).

    Parameters
    ----------
    r : array_like
        Bin centres in d^s, evenly spaced, reaching past 1.5 d^l.
    g : array_like
        g(r) on those bins.
    d_l : float
        Large diameter in d^s (R).
    width : float
        Smoothing window in d^s.

    Returns
    -------
    position : float
        r at the peak, in d^s.
    height : float
        Smoothed g at the peak over the far-field level.
    """
    r, g = np.asarray(r, dtype=float), np.asarray(g, dtype=float)
    smooth = running_mean(r, g, width)
    w, far = (r > d_l - 0.2) & (r < 2 * d_l), (r > 1.5 * d_l) & (r < 2 * d_l)
    if not w.any() or not far.any():
        raise ValueError(f"need bins in ({d_l - 0.2:g}, {2 * d_l:g}) and in ({1.5 * d_l:g}, {2 * d_l:g})")
    i = int(np.argmax(smooth[w]))
    return float(r[w][i]), float(smooth[w][i] / g[far].mean())
