"""One name for one DEM run of the paper: :class:`RunId`.

A chute run of Appendix A, Table 2 is (R, theta, phibar), with ``phibar=None`` for the single intruder the paper
writes as phibar = 1^-; a Lees–Edwards run of §3.2 is (R, Phi), its solids fraction, without a slope.  Registries
keyed by runs (``paper.TABLE2``, ``dem.catalogue.KNOWN_DEVIATIONS``, ``dem.catalogue.CLAIM_DEVIATIONS``) all use
it, so no two of them order the fields differently.  A leaf: imports nothing of the package.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, fields

__all__ = ["TOL", "RunId", "listed"]

#: tolerance of :meth:`RunId.matches` on every float field (phibar = 0.1 + 0.2 is the run at 0.3)
TOL = 1e-9

_PART = re.compile(r"^(R|theta|phibar|Phi)(-?[0-9.eE+-]+)$")


@dataclass(frozen=True)
class RunId:
    """A DEM run by the paper's parameters.

    Parameters
    ----------
    R : float
        Size ratio d^l / d^s.
    theta : float or None
        Slope angle in degrees of an inclined-plane (chute) run; None for a Lees–Edwards box.
    phibar : float or None
        Depth-averaged small-particle fraction of a chute run; None for the single intruder (Table 2's 1^-),
        or, as a key of a claim deviation, for a claim about the whole (R, theta) series.
    Phi : float or None
        Solids fraction of a Lees–Edwards run (§3.2); None on a chute.  As a key of a claim deviation, a
        Lees–Edwards id without Phi stands for the whole Phi series at R.
    """

    R: float
    theta: float | None = None
    phibar: float | None = None
    Phi: float | None = None

    @property
    def intruder(self) -> bool:
        """True for a chute run of a single large grain (phibar = 1^-)."""
        return self.theta is not None and self.phibar is None

    def matches(self, other: RunId) -> bool:
        """The same run, floats compared to within :data:`TOL` (None only matches None).

        Parameters
        ----------
        other : RunId
            The run to compare with.

        Returns
        -------
        bool
            True when every field agrees.
        """
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if (a is None) != (b is None) or (a is not None and abs(a - b) > TOL):
                return False
        return True

    def __str__(self) -> str:
        parts = [f"R{self.R:g}"]
        if self.theta is not None:
            parts.append(f"theta{self.theta:g}")
        if self.phibar is not None:
            parts.append(f"phibar{self.phibar:g}")
        if self.Phi is not None:
            parts.append(f"Phi{self.Phi:g}")
        return "_".join(parts)

    @classmethod
    def parse(cls, text: str) -> RunId:
        """The inverse of ``str``: ``"R6_theta25_phibar0.4"``, ``"R4_theta25"`` (an intruder, or a series),
        ``"R6_Phi0.63"``.

        Parameters
        ----------
        text : str
            Underscore-separated ``<field><number>`` parts, ``R`` first.

        Returns
        -------
        RunId
            The run it names.

        Raises
        ------
        ValueError
            When a part is not one of the fields followed by a number, or R is missing.
        """
        values: dict[str, float] = {}
        for part in text.split("_"):
            m = _PART.match(part)
            if not m or m[1] in values:
                raise ValueError(f"not a run id: {text!r} (part {part!r})")
            values[m[1]] = float(m[2])
        if "R" not in values or not text.startswith("R"):
            raise ValueError(f"not a run id: {text!r} (no size ratio R first)")
        return cls(**values)


def listed(phibar: float, known: dict[float, str]) -> str | None:
    """Whether a run of a series is among its registered deviations (``dem.catalogue.deviations``).

    The one way to match a run's phibar (a float from a dataset's coordinate) against registry keys.

    Parameters
    ----------
    phibar : float
        The run's depth-averaged small-particle fraction.
    known : dict
        phibar -> reason, as :func:`bidiseg.dem.catalogue.deviations` returns.

    Returns
    -------
    str or None
        The registered reason, or None when the run is not a registered deviation.
    """
    return next((why for pb, why in known.items() if pb is not None and abs(float(phibar) - pb) <= TOL), None)
