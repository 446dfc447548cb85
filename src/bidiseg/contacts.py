"""Contacts through two periodic images of one grain, which LAMMPS's contact history cannot tell apart.

A granular pair style with history (``pair granular ... tangential linear_history``, the paper's contact law)
keeps each contact's tangential spring per neighbour-list entry, and at every list rebuild carries it over by the
partner's atom ID: ``FixNeighHistory::post_neighbor`` gives each new entry the first stored history whose partner
tag matches.  When grain i touches two images of grain j (one periodic side shorter than twice their contact
distance r_i + r_j), both contacts get one contact's history at every rebuild, so their tangential forces are
wrong and the trajectory depends on when lists are rebuilt (measured: ``tests/test_contacts.py``).  In a box two
large diameters wide, two large grains in a row along that side touch each other on both sides.

This module is geometry only: the largest contact distance a mixture can have (:func:`largest_contact`), the
narrowest side that rules it out (:func:`history_safe_side`) and a count of such contacts in one configuration
(:func:`image_contacts`), for this package's runs and for users' dumps alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

__all__ = ["largest_contact", "history_safe_side", "exposed_sides", "ImageContacts", "image_contacts"]


def largest_contact(R: float, poly_l: float, poly_s: float, intruder: bool = False) -> float:
    """The largest contact distance max(r_i + r_j) of a bidisperse mixture, in d^s.

    Parameters
    ----------
    R : float
        Size ratio d^l / d^s.
    poly_l, poly_s : float
        The diameters' relative spread (+-) of the large and the small grains.
    intruder : bool
        A single large grain: no two large grains meet, the largest contact is small-large.

    Returns
    -------
    float
        R (1 + poly_l) for two large grains; (1 + poly_s + R (1 + poly_l)) / 2 with one large intruder.
    """
    d_l, d_s = R * (1 + poly_l), 1 + poly_s
    return 0.5 * (d_s + d_l) if intruder else d_l


def history_safe_side(reach: float) -> float:
    """The shortest periodic side on which no grain can touch two images of another: twice the largest contact
    distance, 2 max(r_i + r_j).

    Parameters
    ----------
    reach : float
        The largest contact distance (:func:`largest_contact`; for two equal grains, their diameter).

    Returns
    -------
    float
        The side length, in the units of ``reach``.

    Raises
    ------
    ValueError
        If ``reach`` is not a finite positive number.
    """
    if not (np.isfinite(reach) and reach > 0):
        raise ValueError(f"reach must be a finite contact distance > 0, got {reach!r}")
    return 2.0 * float(reach)


def exposed_sides(lengths: ArrayLike, reach: float) -> list[int]:
    """The periodic axes (0 = x, 1 = y, ...) shorter than :func:`history_safe_side`.

    Parameters
    ----------
    lengths : array_like
        The periodic side lengths, one per periodic axis, in the units of ``reach``.
    reach : float
        The largest contact distance.

    Returns
    -------
    list of int
        The indices of the exposed sides (empty: no contact can go through two images).
    """
    safe = history_safe_side(reach)
    return [k for k, L in enumerate(np.atleast_1d(np.asarray(lengths, float))) if L < safe]


@dataclass(frozen=True)
class ImageContacts:
    """Contacts of one configuration, and those through two periodic images of one grain.

    Attributes
    ----------
    contacts : int
        Overlapping pairs (i, j), counted once per pair of grains (pairs of two frozen grains left out).
    double : ndarray of int, shape (k, 2)
        The pairs (i < j) where i overlaps two or more images of j: their contact history is shared.
    """

    contacts: int
    double: NDArray[np.int64]

    @property
    def n_double(self) -> int:
        """The number of pairs in ``double``."""
        return len(self.double)

    @property
    def fraction(self) -> float:
        """``n_double / contacts`` (0 when there are no contacts)."""
        return self.n_double / self.contacts if self.contacts else 0.0


def image_contacts(positions: ArrayLike, diameters: ArrayLike, lengths: ArrayLike,
                   frozen: ArrayLike | None = None) -> ImageContacts:
    """Find the contacts of spheres in a box periodic along its first ``len(lengths)`` axes, and those through two
    periodic images of one grain.

    Parameters
    ----------
    positions : array_like, shape (N, 3)
        Centres (wrapped or not); axes beyond the periodic ones are not periodic (a chute's z).
    diameters : array_like, shape (N,)
        Grain diameters.
    lengths : array_like, shape (P,)
        Periodic side lengths of the first P axes (P = 2 for a chute, 3 for a closed orthogonal box).
    frozen : array_like of bool, shape (N,), optional
        Grains of a frozen base: a pair of two is never computed (``neigh_modify exclude group base base``), so it
        is left out; a frozen grain's contact with a moving one counts.

    Returns
    -------
    ImageContacts
        Contacts (overlaps r < r_i + r_j) and the double-image pairs.

    Raises
    ------
    ValueError
        If the shapes disagree, a value is not finite, a diameter is not positive, or a side is not longer than
        the largest contact distance (then a grain could touch its own image: not a box a granular run can have).
    """
    x = np.asarray(positions, float)
    d = np.asarray(diameters, float)
    L = np.atleast_1d(np.asarray(lengths, float))
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3), got {x.shape}")
    if d.shape != (len(x),):
        raise ValueError(f"diameters must have shape ({len(x)},) like positions, got {d.shape}")
    fz = np.zeros(len(x), bool) if frozen is None else np.asarray(frozen, bool)
    if fz.shape != (len(x),):
        raise ValueError(f"frozen must have shape ({len(x)},) like positions, got {fz.shape}")
    if not (1 <= len(L) <= 3):
        raise ValueError(f"lengths must give 1 to 3 periodic sides, got {len(L)}")
    if not (np.isfinite(x).all() and np.isfinite(d).all() and np.isfinite(L).all()):
        raise ValueError("positions, diameters and lengths must be finite")
    if len(d) == 0:
        return ImageContacts(0, np.zeros((0, 2), np.int64))
    if (d <= 0).any():
        raise ValueError("diameters must be > 0")
    reach = float(d.max())  # the largest contact distance, max(r_i + r_j)
    if (L <= reach).any():
        raise ValueError(f"lengths must each exceed the largest contact distance {reach:g}, got {L.tolist()}")
    p = x.copy()
    P = len(L)
    p[:, :P] %= L
    p[:, :P] = np.where(p[:, :P] >= L, 0.0, p[:, :P])  # x % L can round up to L itself
    p[:, P:] -= p[:, P:].min(axis=0)
    box = np.r_[L, np.full(3 - P, p[:, P:].max() + 2 * reach + 1.0)] if P < 3 else L
    pairs = cKDTree(p, boxsize=box).query_pairs(reach, output_type="ndarray")
    pairs = pairs[~(fz[pairs[:, 0]] & fz[pairs[:, 1]])] if len(pairs) else pairs
    if len(pairs) == 0:
        return ImageContacts(0, np.zeros((0, 2), np.int64))
    i, j = pairs[:, 0], pairs[:, 1]
    dv = p[j] - p[i]
    dv[:, :P] -= L * np.round(dv[:, :P] / L)  # the nearest image
    rs = 0.5 * (d[i] + d[j])
    touch = np.einsum("ij,ij->i", dv, dv) < rs**2
    double = np.zeros(len(i), bool)
    for shift in product((-1, 0, 1), repeat=P):  # every other image within one box of the nearest
        if any(shift):
            s = np.r_[np.asarray(shift, float) * L, np.zeros(3 - P)]
            e = dv + s
            double |= touch & (np.einsum("ij,ij->i", e, e) < rs**2)
    return ImageContacts(int(touch.sum()), np.sort(pairs[double], axis=1).astype(np.int64))
