"""The steady model (5.15) with Table 1's fluxes against one regenerated DEM series: figures 14, 15 and 17.

One comparison for the three pages: the cubic (5.13) and quintic (5.14) models on the series' own z grid and h,
the RMS distance over the runs that are not registered deviations (``dem.catalogue.KNOWN_DEVIATIONS``), and the
surface composition of model and DEM run by run (:func:`bidiseg.fitting.surface_mismatch`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import fitting, model, paper
from .runid import listed

__all__ = ["RMS_BOUND", "KINDS", "Table1Check", "table1_against"]

#: the bound asserted on RMS(model - DEM) at the reduced tiers (a third of the paper's depth, t_c = 0.04): the
#: model depends on z/h only, so the comparison is meaningful, but not expected to be as close as the paper's
RMS_BOUND = 0.15
#: flux kinds compared, with their colours on the pages (blue cubic, red quintic, as the paper's figures)
KINDS = {"cubic": "tab:blue", "quintic": "tab:red"}


@dataclass
class Table1Check:
    """Table 1's models against one (R, theta) series: the models, the runs used and the distances.

    Made by :func:`table1_against`.

    Attributes
    ----------
    ds : xarray.Dataset
        The ``profiles`` series.
    tier : str
        Its tier.
    R : float
        Size ratio of the series.
    theta : float
        Its slope, degrees.
    models : dict
        Flux kind (:data:`KINDS`) -> the steady model (5.15) with Table 1's flux, shaped like ``ds.phi_s``
        (phibar, z).
    known : dict
        The series' registered deviations, phibar -> reason.
    good : ndarray of bool
        Per phibar: used in the quantitative checks (not a registered deviation).
    rms : dict
        Flux kind -> RMS(model - DEM) over the good runs.
    off : dict
        Flux kind -> the surfaces missed by 0.25 or more, phibar -> (model, DEM)
        (:func:`bidiseg.fitting.surface_mismatch`).
    """

    ds: object  # the profiles series (xarray.Dataset)
    tier: str
    R: float
    theta: float
    models: dict[str, np.ndarray]  # kind -> model shaped like ds.phi_s (phibar, z)
    known: dict[float, str]  # registered deviations of the series: phibar -> reason
    good: np.ndarray  # bool per phibar: used in the quantitative checks
    rms: dict[str, float]  # kind -> RMS(model - DEM) over the good runs
    off: dict[str, dict[float, tuple[float, float]]]  # kind -> surfaces missed by 0.25 or more

    def plot(self):
        """One panel per phibar, DEM crosses and both models (:func:`bidiseg.report.plot_model_vs_dem`).

        Returns
        -------
        matplotlib.figure.Figure
            The figure.
        """
        from . import report

        return report.plot_model_vs_dem(self.ds, {f"{k} (Table 1)": (self.models[k], c) for k, c in KINDS.items()})

    def summary(self) -> str:
        """The RMS distances and the runs they are taken over, one line.

        Returns
        -------
        str
            R, theta, the phibar used, the RMS per flux kind and the series' missing phibar.
        """
        used = [float(pb) for pb in self.ds.phibar.values[self.good]]
        return (f"R = {self.R:g}, θ = {self.theta:g}°: RMS(model - DEM) over phibar {used}: "
                + ", ".join(f"{k} {v:.3f}" for k, v in self.rms.items())
                + f"; missing phibar {self.ds.attrs.get('missing_phibar')}")

    def surfaces(self, phibar: float) -> dict[str, float] | None:
        """phi^s at the free surface (the highest height where the DEM profile has data) of one run, DEM and models.

        Parameters
        ----------
        phibar : float
            The run.

        Returns
        -------
        dict or None
            ``{"DEM": ..., "cubic": ..., "quintic": ...}``; None when the series lacks the run.
        """
        hit = np.isclose(self.ds.phibar.values, phibar)
        if not hit.any():
            return None
        k = int(np.flatnonzero(hit)[0])
        dem = self.ds.phi_s.transpose("phibar", "z").values[k]
        ok = np.isfinite(dem)
        return {"DEM": float(dem[ok][-1])} | {kind: float(m[k][ok][-1]) for kind, m in self.models.items()}

    def check(self, exempt: tuple[float, ...] = ()) -> list[str]:
        """Assert the page's checks: RMS below :data:`RMS_BOUND` for both fluxes, and every surface the model
        misses a registered deviation (or in ``exempt``: the paper's own borderline case, figure 15f).

        Parameters
        ----------
        exempt : tuple of float
            phibar whose surface may differ without being registered.

        Returns
        -------
        list of str
            Lines to print: each registered deviation left out, and the surfaces missed.

        Raises
        ------
        AssertionError
            When a check fails.
        """
        assert all(v < RMS_BOUND for v in self.rms.values()), (self.R, self.theta, self.rms)
        allowed = dict(self.known) | dict.fromkeys(exempt, "exempt")
        unexplained = {k: [pb for pb in off if listed(pb, allowed) is None] for k, off in self.off.items()}
        assert not any(unexplained.values()), (self.R, self.theta, self.off, self.known)
        lines = [f"phibar={pb:g} left out of the RMS and surface checks at tier {self.tier}: {why}"
                 for pb, why in self.known.items()]
        return lines + ["surfaces missed by 0.25 or more (phibar: model, DEM), "
                        + ", ".join(f"{k}: {v}" for k, v in self.off.items())]


def table1_against(ds, tier: str) -> Table1Check:
    """Compare Table 1's cubic and quintic models with a regenerated profiles series.

    Parameters
    ----------
    ds : xarray.Dataset
        A ``profiles`` series (attributes ``R`` and ``theta``).
    tier : str
        Its tier (for the registered deviations).

    Returns
    -------
    Table1Check
        The models, the runs used and the distances.
    """
    from .dem.catalogue import deviations

    R, theta = float(ds.attrs["R"]), float(ds.attrs["theta"])
    models = {k: fitting.model_on(ds, model.flux_from_params(k, paper.TABLE1[(int(R), k)])) for k in KINDS}
    known = deviations(tier, R, theta)
    good = np.array([listed(pb, known) is None for pb in ds.phibar.values], dtype=bool)
    rms = {k: fitting.rms(m[good], ds.phi_s.values[good]) for k, m in models.items()}
    off = {k: fitting.surface_mismatch(m, ds) for k, m in models.items()}
    return Table1Check(ds, tier, R, theta, models, known, good, rms, off)
