"""The two grain species of a bidisperse scene (§2.1) and their LAMMPS atom types.

Every module that writes or reads atom types (the deck, the placement, the products, :mod:`bidiseg.dumps`) takes
them from :class:`Species`.  The frozen base of a chute is not a species: it holds grains of both types and is
told apart by atom id (the first ``n_base`` atoms of a placement).  Units: d^s = 1, rho_* = 1.
"""

from __future__ import annotations

from enum import IntEnum
from math import pi

__all__ = ["Species", "sphere_mass"]


class Species(IntEnum):
    """LAMMPS atom type of each species: small grains (mean diameter d^s = 1) and large grains (d^l = R)."""

    #: the small grains' atom type
    SMALL = 1
    #: the large grains' atom type
    LARGE = 2

    def diameter(self, R: float) -> float:
        """Mean diameter of the species in d^s.

        Parameters
        ----------
        R : float
            Size ratio d^l / d^s.

        Returns
        -------
        float
            1 for small grains, R for large ones.
        """
        return 1.0 if self is Species.SMALL else R


def sphere_mass(d: float) -> float:
    """Mass of a sphere of diameter ``d`` (d^s) at the intrinsic density rho_* = 1: pi d^3 / 6.

    Parameters
    ----------
    d : float
        Diameter in d^s.

    Returns
    -------
    float
        Mass in rho_* d^s^3.
    """
    return pi / 6 * d**3
