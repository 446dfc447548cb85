"""The claims ledger: what the paper says about figures 2-19 and Table 1, as data, and a verdict on each from one
tier's data (issue 12).

Each :class:`Claim` carries the paper's words (verbatim, "..." for elisions), what is measured, the test, the null
or alternative it must beat, and the datasets it reads (build-graph labels).  :func:`evaluate` gives one
:class:`Verdict` per claim, with status

* ``reproduced`` -- the test passes and beats its null;
* ``not_reproduced`` -- the data contradict the claim (a valid result, shown as such);
* ``inconclusive`` -- the data cannot decide: a run that did not pass the steady gate, a dataset not regenerated,
  per-sample data missing, an interval spanning the admissible range, or a test whose null passes too.

Rules, applied alike to every run and claim:

* **Steady state is a gate** (:func:`steady_runs`, :func:`snapshot_gate`): a chute run feeds a claim only when
  :func:`bidiseg.steadiness.rate_test` passes on its own per-sample data.  A series archived before those were kept
  has no per-sample data: its runs are not gated in, and their claims are inconclusive.  A snapshot is gated by
  the series its run belongs to, or (a lone run: the R scan, the intruders) by its own frames.
* **Model against DEM** (``_model_claim``): the Table 1 model is reproduced only when its RMS distance to the
  steady profiles beats both nulls -- uniform phibar and the other size ratio's Table 1 fit -- by more than
  ``K_SIGMA`` times the data's own noise (the RMS standard error of the time averages).
* **Fitted parameters** (``_parameter_claim``): reproduced when the paper's value lies inside the fit's 95 %
  interval widened by the paper's rounding (half a unit of its last printed digit); otherwise the distance in
  standard errors is reported.  A fit that does not determine its parameters (flat profiles, no resolved
  segregation, a parameter off its admissible range or with an interval wider than it) is inconclusive for all.
* **Layering and g(r)** compare the layered (late) state with the unlayered (early) one, or with the alternative
  the paper names (a linear velocity profile, randomly oriented neighbours), not with one bare threshold.

To add a claim: write an evaluator ``def _x(ctx) -> Outcome`` and register it with :func:`claim`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from . import paper, rdf, steadiness

__all__ = ["STATUSES", "K_SIGMA", "Claim", "Outcome", "Verdict", "CLAIMS", "claim", "MissingDataError", "Context",
           "run_gate", "steady_runs", "snapshot_gate", "P3", "P6", "MODEL_QUOTE", "ADMISSIBLE", "TABLE1_ROWS",
           "STEP_BLOCK", "STEP_MEASURED", "CONTACT", "G_SMALL", "FIG3_SURFACE", "INTRUDER_R", "SNAPS3", "SNAPS6",
           "flux_points", "evaluate", "counts", "expected_path", "diff_expected", "committed_tiers", "diff_committed",
           "check_page_claim"]

#: the statuses of a verdict
STATUSES = ("reproduced", "not_reproduced", "inconclusive")
#: how many standard errors a test must beat its null by (:data:`bidiseg.steadiness.K_SIGMA`)
K_SIGMA = steadiness.K_SIGMA


@dataclass(frozen=True)
class Claim:
    """One claim of the paper, as registered by :func:`claim` in :data:`CLAIMS`.

    Attributes
    ----------
    id : str
        ``fig<NN>.<what>``, e.g. ``"fig16.R6.root_near_0.6"``.
    figure : str
        The figure (or table) it is about, e.g. ``"fig16"``.
    quote : str
        The paper's words, verbatim and short ("..." for elisions).
    measured : str
        What is measured.
    test : str
        The test the measurement must pass.
    null : str
        The null or alternative the test must beat.
    datasets : tuple of str
        The build-graph labels it reads, e.g. ``"profiles(R=3, theta=25)"``.
    evaluator : callable or None
        ``evaluator(ctx) -> Outcome`` for a :class:`Context` (not compared, not shown in its repr).
    """

    id: str
    figure: str
    quote: str  # the paper's words, verbatim and short ("..." for elisions)
    measured: str
    test: str
    null: str  # the null or alternative the test must beat
    datasets: tuple[str, ...]  # build-graph labels, e.g. "profiles(R=3, theta=25)"
    evaluator: Callable[[Context], Outcome] | None = field(default=None, compare=False, repr=False)


@dataclass
class Outcome:
    """What an evaluator finds for its claim.

    Attributes
    ----------
    status : str
        One of :data:`STATUSES` (anything else raises ValueError).
    measured : object
        The measurement (JSON-ready after :func:`evaluate`), or None.
    expected : object
        What the claim expects.
    reason : str
        Why this status (the runs left out, the null that was as close, ...); may be empty.
    """

    status: str
    measured: object
    expected: object
    reason: str

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")


@dataclass(frozen=True)
class Verdict:
    """One claim's verdict at one tier, as :func:`evaluate` returns it.

    Attributes
    ----------
    id : str
        The claim's id (:class:`Claim`).
    figure : str
        The figure it is about.
    claim : str
        The paper's words (the claim's ``quote``).
    status : str
        One of :data:`STATUSES`.
    measured : object
        As the :class:`Outcome`'s, JSON-ready.
    expected : object
        As the :class:`Outcome`'s, JSON-ready.
    tier : str
        The tier whose data was judged.
    datasets : tuple of str
        The build-graph labels the claim reads.
    reason : str
        Why this status.
    """

    id: str
    figure: str
    claim: str
    status: str
    measured: object
    expected: object
    tier: str
    datasets: tuple[str, ...]
    reason: str

    def to_json(self) -> dict:
        """The verdict as a JSON-ready dict (``datasets`` a list).

        Returns
        -------
        dict
            One key per field.
        """
        d = asdict(self)
        d["datasets"] = list(self.datasets)
        return d


#: the registry of claims, id -> :class:`Claim`, in order of registration (filled by :func:`claim`)
#:
#: :meta hide-value:
CLAIMS: dict[str, Claim] = {}


def claim(id: str, figure: str, quote: str, measured: str, test: str, null: str, datasets: tuple[str, ...]):
    """Register an evaluator as the claim ``id`` (the one extension point of the ledger).

    Used as a decorator on ``def _x(ctx) -> Outcome``, or called on a function: ``claim(...)(fn)``.

    Parameters
    ----------
    id : str
        The claim's id (unique).
    figure : str
        The figure it is about, e.g. ``"fig06"``.
    quote : str
        The paper's words.
    measured, test, null : str
        What is measured, the test and the null it must beat (:class:`Claim`).
    datasets : tuple of str
        Build-graph labels of the datasets it reads.

    Returns
    -------
    callable
        The decorator, which registers the evaluator in :data:`CLAIMS` and returns it unchanged (ValueError when
        ``id`` is already registered).
    """

    def register(fn: Callable[[Context], Outcome]) -> Callable[[Context], Outcome]:
        if id in CLAIMS:
            raise ValueError(f"claim {id!r} registered twice")
        CLAIMS[id] = Claim(id, figure, quote, measured, test, null, datasets, fn)
        return fn

    return register


# --- data access and the steady gate --------------------------------------------------------------------------


class MissingDataError(LookupError):
    """A dataset a claim reads is not in the archive at this tier."""


class Context:
    """One tier's data, loaded once through the build graph's reader (:func:`bidiseg.graph.load_product`).

    Parameters
    ----------
    tier : str
        Fidelity tier.
    root : Path, optional
        The archive (default: the shipped one).
    """

    def __init__(self, tier: str, root: Path | None = None):
        self.tier, self.root, self._cache = tier, root, {}

    def load(self, dataset: str, **sel):
        """A product by its dataset name and selectors, as a page's need (``MissingDataError`` when absent).

        Parameters
        ----------
        dataset : str
            The dataset's name, e.g. ``"profiles"``.
        **sel
            Its selectors, e.g. ``R=6, theta=25``.

        Returns
        -------
        xarray.Dataset or dict
            The product (:func:`bidiseg.graph.load_product`), cached; an absence is cached too.

        Raises
        ------
        MissingDataError
            If it is not in the archive at this tier.
        """
        from . import graph

        key = (dataset, tuple(sorted(sel.items())))
        if key not in self._cache:
            try:
                self._cache[key] = graph.load_product(graph.Need.of(dataset, **sel), self.tier, self.root)
            except LookupError as err:
                self._cache[key] = MissingDataError(str(err))
        got = self._cache[key]
        if isinstance(got, MissingDataError):
            raise got
        return got

    def profiles(self, R: float, theta: float = 25):
        """The steady profile series at (R, theta).

        Parameters
        ----------
        R : float
            Size ratio.
        theta : float
            Slope, degrees.

        Returns
        -------
        xarray.Dataset
            The ``profiles`` series.
        """
        return self.load("profiles", R=R, theta=theta)

    def fits(self, R: float):
        """The fits stored with the 25-degree series at R (the ``fits`` product, :func:`bidiseg.graph.read_fits`).

        Parameters
        ----------
        R : float
            Size ratio.

        Returns
        -------
        dict
            The stored fits.
        """
        return self.load("fits", R=R, theta=paper.FIT_THETA)


def run_gate(ds, phibar: float) -> tuple[bool, str]:
    """The steady gate of one run of a profiles series (:func:`bidiseg.steadiness.series_gate`).

    Parameters
    ----------
    ds : xarray.Dataset
        A ``profiles`` series.
    phibar : float
        The run.

    Returns
    -------
    tuple of (bool, str)
        Whether the run is gated in, and the reason.
    """
    return steadiness.series_gate(ds, phibar)


def steady_runs(ds) -> tuple[list[float], dict[float, str]]:
    """The phibar of a series whose runs pass the gate, and the reason for each one that does not.

    Parameters
    ----------
    ds : xarray.Dataset
        A ``profiles`` series.

    Returns
    -------
    list of float
        The phibar of the runs that pass :func:`run_gate`.
    dict
        phibar (rounded to 6 decimals) -> reason, for the others.
    """
    ok, why = [], {}
    for pb in ds.phibar.values:
        good, reason = run_gate(ds, float(pb))
        if good:
            ok.append(float(pb))
        else:
            why[round(float(pb), 6)] = reason
    return ok, why


def snapshot_gate(ctx: Context, snap, R: float, phibar: float | None = None) -> tuple[bool, str]:
    """The steady gate of the run a snapshot comes from, as for every run: a run of one of the two 25-degree
    series (R = 3, 6; Table 2) is gated by :func:`run_gate` on that series' per-sample data; a lone run (the R scan
    of figure 3, the intruders of figure 4) by its own frames (``_frames_gate``: at least 4 frames over which the
    large grains' centre of mass does not drift, :func:`bidiseg.steadiness.com_drift`).

    Parameters
    ----------
    ctx : Context
        The tier's data (for the series).
    snap : xarray.Dataset
        The ``snapshots`` dataset.
    R : float
        Size ratio of its run.
    phibar : float, optional
        Its phibar (None: an intruder).

    Returns
    -------
    tuple of (bool, str)
        Whether the run is gated in, and the reason.
    """
    if phibar is not None and R in (3, 6) and np.any(np.isclose(phibar, paper.PHIBARS)):
        try:
            ds = ctx.profiles(R, 25)
        except MissingDataError:
            return False, "its profiles series is not in the archive"
        hit = ds.phibar.values[np.isclose(ds.phibar.values, phibar)]
        return run_gate(ds, float(hit[0])) if len(hit) else (False, "its run is not in its profiles series")
    return _frames_gate(snap)


def _frames_gate(snap) -> tuple[bool, str]:
    """A lone run's gate: at least 4 frames over which the large grains' centre of mass does not drift (the 99 %
    test of :func:`bidiseg.steadiness.com_drift`, the first half of the rate test).  The snapshots producer keeps
    one frame per run (the last sample), so such a run is not gated in until it keeps more."""
    n = int(snap.sizes["frame"])
    if n < 4:
        return False, f"{n} frame(s) of a lone run: no per-sample data to gate it"
    big = snap.species.values[0] == 1
    drift, noise, crit = steadiness.com_drift(snap.t.values, snap.z.values[:, big].mean(axis=1))
    if abs(drift) <= crit * noise:
        return True, "steady"
    return False, f"not steady: large-grain centre of mass drifts {drift:+.2f} +- {noise:.2f} d^s over the frames"


def _gate_note(why: dict, label: str = "phibar") -> str:
    if not why:
        return ""
    reasons = sorted(set(why.values()))
    if len(reasons) == 1:
        return f"not gated in: {label} {sorted(why)} ({reasons[0]})"
    return "not gated in: " + "; ".join(f"{label} {k:g}: {r}" for k, r in sorted(why.items()))


def _missing(want, have) -> list:
    """The values of ``want`` with none of ``have`` close to them (the runs a claim needs that are not there)."""
    return [w for w in want if not np.any(np.isclose(w, np.asarray(list(have), float)))]


def _absent(ds, R: float, theta: float) -> list[float]:
    """The phibar Table 2 lists for the series (R, theta) that ``ds`` does not hold (not regenerated yet)."""
    return _missing([r.phibar for r in paper.TABLE2 if r.R == R and r.theta == theta and r.phibar is not None],
                    ds.phibar.values)


def _runs(steady: list) -> str:
    return f"{len(steady)} steady run" + ("" if len(steady) == 1 else "s")


def _coverage_note(absent: list, note: str = "", label: str = "phibar") -> str:
    """``note`` joined with the runs not regenerated (:func:`_absent`)."""
    return "; ".join(x for x in (note, f"not regenerated: {label} {absent}" if absent else "") if x)


def _tally(measured, expected, fails: list, absent: list, why: dict, label: str = "phibar") -> Outcome:
    """One verdict over several runs: not reproduced when a steady run violates the claim; reproduced when every
    run is present, steady and satisfies it; inconclusive otherwise (the reason names the absent, ungated runs)."""
    note = _coverage_note(absent, _gate_note(why, label), label)
    if fails:
        return Outcome("not_reproduced", measured, expected, f"steady runs violating it: {label} {fails}"
                       + (f"; {note}" if note else ""))
    if note:
        return Outcome("inconclusive", measured, expected, note)
    return Outcome("reproduced", measured, expected, "every run present, steady and satisfying it")


def _column(ds, pb: float) -> np.ndarray:
    from . import phase

    return phase.column(ds.phi_s.sel(phibar=pb).values)


def _per_run(ctx: Context, R: float, theta: float, phibars, predicate: Callable[[np.ndarray, float], tuple[bool, object]],
             what) -> Outcome:
    """A claim about every run of a series in ``phibars`` (None: all Table 2 runs of the series): ``predicate(column,
    phibar) -> (holds, value)`` on each steady column, tallied by :func:`_tally`."""
    ds = ctx.profiles(R, theta)
    want = list(phibars if phibars is not None else paper.PHIBARS)
    have = [float(pb) for pb in ds.phibar.values if np.any(np.isclose(pb, want))]
    absent = _missing(want, have)
    steady, why = steady_runs(ds.sel(phibar=have) if have else ds.isel(phibar=[]))
    checks = {pb: predicate(_column(ds, pb), pb) for pb in have}
    values = {f"{pb:g}": v for pb, (_, v) in checks.items()}
    fails = [pb for pb in steady if not checks[pb][0]]
    return _tally(values, what, fails, absent, why)


def _rise(col: np.ndarray) -> float:
    """phi^s at the surface minus phi^s at the base of a column (1.5 d^l up to the free surface), rounded."""
    return round(float(col[-1] - col[0]), 3) if len(col) else float("nan")


def _surface(col: np.ndarray) -> str:
    """Which species forms the free surface of a steady column (§2.3, :func:`bidiseg.phase.surface_phase`)."""
    from . import phase

    return phase.surface_phase(col)


def _model_surface(kind: str, R: int, phibar: float) -> str:
    """The species the steady model (5.15) with Table 1's ``kind`` flux puts at the free surface: the divergence of
    F^s at z = h forces phi^s = 0 (large) or 1 (small) there (§5.3); the profile depends on z / h only."""
    from . import model
    from .steady import Solver

    flux = model.flux_from_params(kind, paper.TABLE1[(R, kind)])
    top = Solver(flux, paper.D0).solve(float(phibar), 1.0).phi(np.array([1.0]))[0]
    return "large" if top < 0.5 else "small"


# --- figure 2 -------------------------------------------------------------------------------------------------

#: the build-graph labels of the two 25-degree series of Table 2 (R = 3, R = 6)
P3, P6 = "profiles(R=3, theta=25)", "profiles(R=6, theta=25)"


@claim("fig02.R3.large_on_top", "fig02", "At R = 3 (figure 2a) the small-particle concentration phi^s decreases with "
       "height over all small-particle fractions, indicating segregation in which the large particles accumulate at "
       "the surface", "phi^s at the surface minus at the base, per run",
       "every steady run: large-particle surface (bidiseg.phase) and phi^s falls by > 0.2 from base to surface",
       "uniform phibar (no fall) or a small-particle surface", (P3,))
def _fig02_r3(ctx):
    return _per_run(ctx, 3, 25, None, lambda c, pb: (_surface(c) == "large" and _rise(c) < -0.2, _rise(c)),
                    "surface - base phi^s < -0.2, large surface, every phibar")


@claim("fig02.R6.large_on_top_below_phi_n", "fig02", "For lower phibar <~ 0.5 the segregation behaviour changes as the "
       "large particles accumulate at the surface, forming a pure layer devoid of small particles",
       "phi^s at the surface minus at the base, phibar 0.1-0.5",
       "every steady run with phibar <= 0.5: large-particle surface", "a small or mixed surface", (P6,))
def _fig02_r6_low(ctx):
    return _per_run(ctx, 6, 25, (0.1, 0.2, 0.3, 0.4, 0.5), lambda c, pb: (_surface(c) == "large", _rise(c)),
                    "large-particle surface")


@claim("fig02.R6.small_on_top_above_phi_n", "fig02", "For phibar >~ 0.7, the large particles are concentrated near "
       "the base of the flow (figure 1b) ... A surface layer of purely small particles forms",
       "phi^s at the surface minus at the base, phibar 0.7-0.9",
       "every steady run with phibar >= 0.7: small-particle surface and phi^s rises by > 0.2",
       "R = 3 behaviour: large surface", (P6,))
def _fig02_r6_high(ctx):
    return _per_run(ctx, 6, 25, (0.7, 0.8, 0.9), lambda c, pb: (_surface(c) == "small" and _rise(c) > 0.2, _rise(c)),
                    "small surface, rise > 0.2")


@claim("fig02.R6.uniform_at_0.6", "fig02", "At phibar = 0.6 the large particles reach the surface and there is an "
       "approximately uniform distribution throughout the depth",
       "range of phi^s over the middle 80 % of the column at phibar 0.6, against phibar 0.5 and 0.7",
       "range at 0.6 < 0.15 and smaller than at both neighbours", "the neighbouring runs' segregated profiles", (P6,))
def _fig02_r6_uniform(ctx):
    ds = ctx.profiles(6, 25)

    def spread(pb):
        c = _column(ds, pb)
        n = len(c)
        return float(np.ptp(c[n // 10: n - n // 10])) if n > 10 else float("nan")

    need = (0.5, 0.6, 0.7)
    have = [pb for pb in need if np.any(np.isclose(ds.phibar.values, pb))]
    if len(have) < 3:
        return Outcome("inconclusive", None, "< 0.15", f"not regenerated: phibar {sorted(set(need) - set(have))}")
    vals = {f"{pb:g}": round(spread(pb), 3) for pb in need}
    steady, why = steady_runs(ds.sel(phibar=list(need)))
    ok = vals["0.6"] < 0.15 and vals["0.6"] < min(vals["0.5"], vals["0.7"])
    if len(steady) < 3:
        return Outcome("inconclusive", vals, "0.6 < 0.15 and below its neighbours", _gate_note(why))
    return Outcome("reproduced" if ok else "not_reproduced", vals, "0.6 < 0.15 and below its neighbours", "")


# --- model against DEM (figures 14, 15, 17) -------------------------------------------------------------------


def _standard_error(samples: np.ndarray) -> np.ndarray:
    """Standard error of one run's time-averaged phi^s per height, from its (sample, z) samples (NaN rows:
    samples the run does not have); NaN everywhere for a run with fewer than two."""
    s = samples[np.any(np.isfinite(samples), axis=1)]
    return steadiness.time_average(s)[1] if len(s) >= 2 else np.full(samples.shape[-1], np.nan)


def _noise(sub) -> float:
    """The data's own noise: the RMS standard error of the time averages of a series' (steady) runs; NaN when no
    height has one.

    A two-sided series (an ``initial_condition`` dimension, §2.1) holds the mean of the starts with a value at each
    height (``phi_s_ic`` finite).  Its standard error there is the larger, over the run's heights in the mean square,
    of two estimates: from within the starts, sqrt(sum of their se^2) / their number (NaN where one of them has a
    single sample), and from between them, their means' sample standard deviation / sqrt(their number) (for two,
    abs(delta phi^s) / 2, which also holds any systematic difference between the starts: the certificate lets them
    differ by up to K_SIGMA of their noise).  The larger of the two is a conservative (upper) estimate: with no
    systematic difference it is on average 1.06 (20 independent heights) to 1.02 (200) times the within-start
    error, more where heights are correlated, as coarse-grained ones are (the between-start
    one alone is unbiased but has one degree of freedom per height); a larger noise only makes a model claim
    inconclusive more often, in either direction."""
    se2 = []
    for pb in sub.phibar.values:
        s = sub.phi_s_samples.sel(phibar=pb)
        if "initial_condition" not in s.dims:
            se2.append(_standard_error(s.values) ** 2)
            continue
        se2.append(_two_start_se2(s, sub.phi_s_ic.sel(phibar=pb)))
    se2 = np.concatenate(se2) if se2 else np.array([np.nan])  # no run: no noise estimate
    return float(np.sqrt(np.nanmean(se2))) if np.isfinite(se2).any() else float("nan")


def _two_start_se2(samples, means) -> np.ndarray:
    """Squared standard error per height of the mean of a run's starts (see :func:`_noise`): the within-start or
    the between-start estimate, whichever is larger in the mean over the heights where both exist (where only one
    start has a value, its own)."""
    ics = samples.initial_condition.values
    per = np.array([_standard_error(samples.sel(initial_condition=ic).values) for ic in ics])
    m = means.transpose("initial_condition", "z").values
    n = np.sum(np.isfinite(m), axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        have = np.isfinite(m)  # the starts in the mean at each height, each needing its standard error there
        within = np.where((n > 0) & np.all(~have | np.isfinite(per), axis=0),
                          np.nansum(np.where(have, per**2, 0.0), axis=0) / np.maximum(n, 1) ** 2, np.nan)
        mean = np.nansum(m, axis=0) / np.maximum(n, 1)
        var = np.nansum((m - mean) ** 2, axis=0) / np.maximum(n - 1, 1)
        between = np.where(n >= 2, var / np.maximum(n, 1), np.nan)
    both = np.isfinite(within) & np.isfinite(between)
    if both.any() and np.mean(between[both]) > np.mean(within[both]):
        return np.where(np.isfinite(between), between, within)  # a single start's heights keep its own
    return within


def _model_claim(ctx, R: int, theta: float, kind: str) -> Outcome:
    """The steady model (5.15) with Table 1's ``kind`` flux against the steady profiles at ``theta`` (§6):
    reproduced when its RMS distance beats both nulls by more than K_SIGMA times the noise."""
    ds = ctx.profiles(R, theta)
    steady, why = steady_runs(ds)
    if not steady:  # measured on every run for information; the verdict stays inconclusive
        return _ungated_rms(ds, R, kind, why)
    sub = ds.sel(phibar=steady)
    rms = _rms_against(sub, R, kind)
    noise = _noise(sub)
    meas = rms | {"noise": round(noise, 4), "n_runs": len(steady)}
    expected = "model beats both nulls by > 2 noise"
    absent = _absent(ds, R, theta)
    note = _coverage_note(absent, _gate_note(why))
    if not np.isfinite(noise):
        return Outcome("inconclusive", meas, expected, "no noise estimate" + (f"; {note}" if note else ""))
    if absent:  # part of the series: only a run the model misses (a null closer by > 2 noise on it) refutes
        worse = [pb for pb in steady if _null_beats_model(sub.sel(phibar=[pb]), R, kind)]
        if worse:
            return Outcome("not_reproduced", meas | {"null_closer_at": worse}, expected,
                           f"a null is closer than the model by > {K_SIGMA:g} noise at phibar {worse}; {note}")
        return Outcome("inconclusive", meas, expected, f"no steady run refutes it; {note}")
    r_model, nulls = rms["rms_model"], [v for k, v in rms.items() if k != "rms_model"]
    if not r_model + K_SIGMA * noise < min(nulls):
        return Outcome("not_reproduced", meas, expected,
                       f"a null is as close as the model on the {_runs(steady)}" + (f"; {note}" if note else ""))
    if note:
        return Outcome("inconclusive", meas, expected, f"beats both nulls on the {_runs(steady)}; {note}")
    return Outcome("reproduced", meas, expected, f"on all {len(steady)} runs")


def _null_beats_model(one, R: int, kind: str) -> bool:
    """On one steady run: is a null (uniform, or the other size ratio's Table 1 model) closer to it than the Table 1
    model by more than K_SIGMA times the run's noise?"""
    rms = _rms_against(one, R, kind)
    return min(v for k, v in rms.items() if k != "rms_model") + K_SIGMA * _noise(one) < rms["rms_model"]


def _rms_against(sub, R: int, kind: str) -> dict:
    from . import fitting, model

    data = sub.phi_s.values
    other = 6 if R == 3 else 3
    m = fitting.model_on(sub, model.flux_from_params(kind, paper.TABLE1[(R, kind)]))
    m_other = fitting.model_on(sub, model.flux_from_params(kind, paper.TABLE1[(other, kind)]))
    uniform = np.where(np.isfinite(data), sub.phibar.values[:, None], np.nan)
    return {"rms_model": round(fitting.rms(m, data), 4), "rms_uniform": round(fitting.rms(uniform, data), 4),
            f"rms_R{other}_model": round(fitting.rms(m_other, data), 4)}


def _ungated_rms(ds, R: int, kind: str, why: dict) -> Outcome:
    """No run passed the gate: the RMS distances on every run, reported (ungated) with an inconclusive verdict."""
    meas = _rms_against(ds, R, kind) | {"ungated": True, "n_runs": int(ds.sizes["phibar"])}
    return Outcome("inconclusive", meas, f"RMS(Table 1 {kind}) + {K_SIGMA:g} noise < both nulls",
                   (_gate_note(why) or "no runs") + "; RMS shown over all runs, ungated, without a noise estimate")


#: §6 and §7 on figures 14, 15 and 17, per flux ("cubic", "quintic"; 17 for figure 17)
MODEL_QUOTE = {
    "cubic": "Remarkably, the simple cubic flux function, with only two free parameters, is sufficient to "
             "quantitatively reproduce the range of segregation behaviours observed across both size ratios",
    "quintic": "The model is in good quantitative agreement with the results of the DEM simulations at R = 3 and "
               "R = 6 over the full range of small-particle fractions (figures 14 and 15)",
    17: "As shown in figure 17, the model continues to capture the concentration profiles across a range of "
        "small-particle fractions phibar for both R = 3 and R = 6",
}


def _register_model_claims() -> None:
    eq = {"cubic": "5.13", "quintic": "5.14"}
    for R, fig in ((3, 14), (6, 15)):
        for kind in ("cubic", "quintic"):
            claim(f"fig{fig}.R{R}.{kind}_model", f"fig{fig}", MODEL_QUOTE[kind],
                  f"RMS distance of the Table 1 {kind} ({eq[kind]}) model to the steady 25-degree R = {R} profiles",
                  f"RMS(model) + {K_SIGMA:g} x noise < RMS of both nulls",
                  f"uniform phibar; the R = {6 if R == 3 else 3} Table 1 {kind}",
                  (f"profiles(R={R}, theta=25)",))(lambda ctx, R=R, kind=kind: _model_claim(ctx, R, 25, kind))
    for R in (3, 6):
        for th in (23, 27):
            for kind in ("cubic", "quintic"):
                claim(f"fig17.R{R}.theta{th}.{kind}", "fig17", MODEL_QUOTE[17],
                      f"RMS distance of the Table 1 {kind} ({eq[kind]}) model, fitted at 25 degrees, to the steady "
                      f"R = {R} profiles at {th} degrees",
                      f"RMS(model) + {K_SIGMA:g} x noise < RMS of both nulls",
                      f"uniform phibar; the R = {6 if R == 3 else 3} Table 1 {kind}",
                      (f"profiles(R={R}, theta={th})",))(
                    lambda ctx, R=R, th=th, kind=kind: _model_claim(ctx, R, th, kind))


_register_model_claims()


def _quintic_improves(ctx, R: int) -> Outcome:
    """§6: with Table 1's parameters the quintic (5.14) lies closer to the steady profiles than the cubic (5.13),
    by more than K_SIGMA times the data's noise."""
    from . import fitting, model

    ds = ctx.profiles(R, 25)
    steady, why = steady_runs(ds)
    sub = ds.sel(phibar=steady) if steady else ds
    rms = {f"rms_{kind}": round(fitting.rms(fitting.model_on(sub, model.flux_from_params(
        kind, paper.TABLE1[(R, kind)])), sub.phi_s.values), 4) for kind in ("cubic", "quintic")}
    expected = f"RMS(quintic) + {K_SIGMA:g} noise < RMS(cubic)"
    if not steady:
        return Outcome("inconclusive", rms | {"ungated": True}, expected,
                       (_gate_note(why) or "no runs") + "; RMS shown over all runs, ungated")
    noise = _noise(sub)
    meas = rms | {"noise": round(noise, 4), "n_runs": len(steady)}
    absent = _absent(ds, R, 25)
    note = _coverage_note(absent, _gate_note(why))
    closer = rms["rms_quintic"] + K_SIGMA * noise < rms["rms_cubic"]
    if not np.isfinite(noise):
        return Outcome("inconclusive", meas, expected, "no noise estimate" + (f"; {note}" if note else ""))
    if absent:  # a claim about the fit to the whole series: a part of it neither shows nor refutes it
        return Outcome("inconclusive", meas, expected,
                       f"the quintic is {'' if closer else 'no '}closer on the {_runs(steady)}; {note}")
    if not closer:
        return Outcome("not_reproduced", meas, expected, "the quintic is no closer than the cubic"
                       + (f"; {note}" if note else ""))
    return Outcome("inconclusive" if why else "reproduced", meas, expected, note)


def _register_quintic_improves() -> None:
    for R, fig in ((3, 14), (6, 15)):
        claim(f"fig{fig}.R{R}.quintic_improves", f"fig{fig}", "The quintic model, which introduces two additional "
              "fitting parameters, is qualitatively unchanged, but provides an improved fit, as expected",
              f"RMS distances of the Table 1 quintic and cubic models to the steady 25-degree R = {R} profiles",
              f"RMS(quintic) + {K_SIGMA:g} x noise < RMS(cubic)",
              "profiles the cubic describes as well (the cubic's own)",
              (f"profiles(R={R}, theta=25)",))(lambda ctx, R=R: _quintic_improves(ctx, R))


_register_quintic_improves()


# --- the surface at phibar = 0.6 (figure 15f) -------------------------------------------------------------------


@claim("fig15f.R6.large_surface_at_0.6", "fig15", "The model places small particles at the surface, consistent with "
       "phi_n = 0.597 < 0.6, while the DEM shows large particles on top",
       "surface phase (bidiseg.phase) of the steady R = 6 run at phibar = 0.6",
       "the DEM surface is large, where the Table 1 cubic (phi_n = 0.597 < 0.6) puts small particles",
       "a small or mixed surface at 0.6 (what the cubic predicts)", (P6,))
def _fig15f(ctx):
    models = {kind: _model_surface(kind, 6, 0.6) for kind in ("cubic", "quintic")}
    return _per_run(ctx, 6, 25, (0.6,), lambda c, pb: (_surface(c) == "large", _surface(c)),
                    {"dem": "large", "cubic_model": models["cubic"], "quintic_model": models["quintic"]})


@claim("fig15.R6.quintic_surfaces", "fig15", "the quintic model uses the parameter B_2 ... has a fitted value of "
       "B_2 = 0.632 > 0.6; it therefore correctly predicts the composition at the free surface in all of the "
       "simulations", "surface phase of every steady R = 6 run, and of the Table 1 quintic (5.14) at its phibar",
       "the same phase in every run", "surfaces the quintic misses (the cubic's small surface at 0.6, a mixed one)",
       (P6,))
def _fig15_quintic_surfaces(ctx):
    expect = {f"{pb:g}": _model_surface("quintic", 6, pb) for pb in paper.PHIBARS}
    return _per_run(ctx, 6, 25, None, lambda c, pb: (_surface(c) == expect[f"{pb:g}"], _surface(c)), expect)


# --- Table 1: fitted parameters ------------------------------------------------------------------------------

#: admissible ranges of the fitted parameters (an interval wider than this says nothing)
ADMISSIBLE = {"A": (0.0, 2.0), "phi_n": (0.0, 2.0), "B1": (-5.0, 5.0), "B2": (-5.0, 5.0), "B3": (-20.0, 20.0),
              "B4": (-20.0, 20.0)}

#: Table 1 as printed, one row per parameter: (flux, label, R = 3 column, R = 6 column); the printed digits set
#: the rounding (0.310 and 0.600 carry three decimals, which their floats do not)
TABLE1_ROWS = {"A": ("f_3 cubic", "A", "0.132", "0.310"), "phi_n": ("f_3 cubic", "phi_n", "1.28", "0.597"),
               "B1": ("f_5 quintic", "B_1", "0.600", "0.600"), "B2": ("f_5 quintic", "B_2", "1.14", "0.632"),
               "B3": ("f_5 quintic", "B_3", "-2.94", "-3.61"), "B4": ("f_5 quintic", "B_4", "2.66", "4.75")}


def _printed(name: str, R: int) -> str:
    return TABLE1_ROWS[name][2 if R == 3 else 3]


def _half_unit(printed: str) -> float:
    """Half a unit in the last printed digit of a Table 1 entry ("0.597" -> 0.0005, "1.28" -> 0.005)."""
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    return 0.5 * 10.0 ** (-decimals)


def _fit(ctx, R: int, kind: str):
    from . import fitting

    key = ("fit", R, kind)
    if key not in ctx._cache:
        ds = ctx.profiles(R, paper.FIT_THETA)
        steady, why = steady_runs(ds)
        res = None
        if not steady:  # ungated, for information only: the series' stored fit (the fits product)
            res = _stored_fit(ctx, R, kind)
        elif len(steady) >= len(fitting.PARAM_NAMES[kind]):
            try:
                res = fitting.fit_profiles(ds.sel(phibar=steady), flux=kind, x0=paper.TABLE1.get((R, kind)))
            except (RuntimeError, ValueError) as err:  # not identifiable, or the search left the solvable fluxes
                res = RuntimeError(str(err))
        ctx._cache[key] = (res, steady, why, _absent(ds, R, paper.FIT_THETA))
    return ctx._cache[key]


@dataclass
class _StoredFit:
    params: dict
    stderr: dict
    n_profiles: int


def _stored_fit(ctx, R: int, kind: str):
    """The fit stored with a series by ``bidiseg archive`` (all its runs but the registered deviations), or None."""
    try:
        f = ctx.fits(R)["fits"].get(kind, {})
    except MissingDataError:
        return None
    if "failed" in f:
        return RuntimeError(f["failed"])
    if "params" in f:
        return _StoredFit(f["params"], f["stderr"], f["n_profiles"])
    return None


def _undetermined(res) -> str:
    """Why a fit determines none of its parameters (empty when it does): a failed fit (NaN: flat profiles or
    phi^s outside [0, 1]); a strength (A of 5.13, B1 of 5.14) within two standard errors of zero, which leaves the
    neutral concentration free; or a parameter off its admissible range or with a 95 % interval wider than it --
    the fit ran along a ridge (e.g. the quintic with B1 -> 0, B3, B4 -> infinity) and its values are correlated,
    so none of them is a measurement."""
    if not all(np.isfinite(v) for v in res.params.values()):
        return getattr(res, "message", "") or "the fit failed (parameters NaN)"
    strength = "B1" if "B1" in res.params else "A"
    if not res.params[strength] > 2 * res.stderr[strength]:
        return f"no resolved segregation: {strength} = {res.params[strength]:.3g} +- {res.stderr[strength]:.2g}"
    for name, v in res.params.items():
        se, (lo, hi) = res.stderr[name], ADMISSIBLE[name]
        if not np.isfinite(se):
            return f"{name} has no standard error"
        if not lo <= v <= hi:
            return f"{name} = {v:.3g} lies off its admissible range [{lo:g}, {hi:g}] (a ridge)"
        if 2 * 1.96 * se > hi - lo:
            return f"the 95 % interval of {name} ({v:.3g} +- {1.96 * se:.2g}) is wider than its admissible range"
    return ""


def _parameter_claim(ctx, R: int, kind: str, name: str) -> Outcome:
    res, steady, why, absent = _fit(ctx, R, kind)
    paper_value = paper.TABLE1[(R, kind)][name]
    note = f"; {_coverage_note(absent, _gate_note(why))}" if why or absent else ""
    if res is None:
        return Outcome("inconclusive", None, paper_value, f"{len(steady)} steady profiles: too few to fit{note}")
    if isinstance(res, RuntimeError):
        return Outcome("inconclusive", None, paper_value, f"fit not identifiable: {res}{note}")
    v, se = res.params[name], res.stderr[name]
    meas = {"value": round(v, 4), "stderr": round(se, 4),
            "n_profiles": len(steady) if steady else res.n_profiles}
    if not steady:
        meas["ungated"] = "stored fit of all runs but the registered deviations (fits.json)"
    undetermined = _undetermined(res)
    if undetermined:
        return Outcome("inconclusive", meas, paper_value, f"fit undetermined: {undetermined}{note}")
    tol = 1.96 * se + _half_unit(_printed(name, R))
    dist = abs(v - paper_value) / se if se > 0 else float("inf")
    meas["distance_in_stderr"] = round(dist, 2)
    if not steady:
        return Outcome("inconclusive", meas, paper_value, f"the stored fit, ungated ({dist:.1f} standard errors "
                       f"from the paper's value){note}")
    if absent:  # Table 1 is a fit to the whole series: one to part of it is another estimate
        return Outcome("inconclusive", meas, paper_value, f"a fit to part of the series ({dist:.1f} standard "
                       f"errors from the paper's value){note}")
    if abs(v - paper_value) <= tol:
        return Outcome("inconclusive" if why else "reproduced", meas, paper_value,
                       "inside the 95 % interval (widened by the paper's rounding)" + note)
    return Outcome("not_reproduced", meas, paper_value, f"{dist:.1f} standard errors away" + note)


def _register_parameter_claims() -> None:
    for (R, kind), params in paper.TABLE1.items():
        for name in params:
            claim(f"table1.R{R}.{kind}.{name}", "table1", " ".join(TABLE1_ROWS[name]),
                  f"{name} of the {kind} flux fitted to the steady 25-degree R = {R} profiles of this tier "
                  f"(the R = {R} column: {_printed(name, R)})",
                  "the paper's value inside the fit's 95 % interval widened by half its last printed digit",
                  "a series made with other parameters (not reproduced); a fit that does not determine its "
                  "parameters (inconclusive)",
                  (f"profiles(R={R}, theta=25)",))(lambda ctx, R=R, kind=kind, name=name: _parameter_claim(ctx, R, kind, name))


_register_parameter_claims()


@claim("table1.R3.phi_n_above_one", "table1", "For size ratio R = 3, the fitted value phi_n = 1.28 exceeds one, "
       "indicating that large particles tend to accumulate near the surface",
       "phi_n of the cubic (5.13) fit to the steady R = 3 profiles", "phi_n - 1.96 stderr > 1 (5.3)",
       "phi_n < 1: a bidirectional flux, reversal predicted at R = 3 (5.4)", (P3,))
def _phi_n_above_one(ctx):
    res, steady, why, absent = _fit(ctx, 3, "cubic")
    if res is None or isinstance(res, RuntimeError):
        return Outcome("inconclusive", None, "> 1", f"no fit from {len(steady)} steady profiles; {_gate_note(why)}")
    v, se = res.params["phi_n"], res.stderr["phi_n"]
    meas = {"phi_n": round(v, 3), "stderr": round(se, 3)} | ({} if steady else {"ungated": "stored fit (fits.json)"})
    undetermined = _undetermined(res)
    if undetermined:
        return Outcome("inconclusive", meas, "> 1", f"fit undetermined: {undetermined}")
    if not steady:
        return Outcome("inconclusive", meas, "> 1", _gate_note(why) + "; the stored fit, ungated")
    if absent:
        return Outcome("inconclusive", meas, "> 1", "a fit to part of the series; "
                       + _coverage_note(absent, _gate_note(why)))
    if v + 1.96 * se < 1:
        return Outcome("not_reproduced", meas, "> 1", "the fitted flux changes sign inside (0, 1)")
    if v - 1.96 * se > 1 and not why:
        return Outcome("reproduced", meas, "> 1", "")
    return Outcome("inconclusive", meas, "> 1", _gate_note(why) or "the interval contains 1")


# --- layering, velocity steps and chains in simple shear (figures 6-8) ----------------------------------------------


def _layer_counts(st, R: float, window: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """§3.1 layer count of each frame of a space-time run (``window``-frame averages), frames with a count only."""
    from . import layers

    count = layers.count_over_time(st.z.values, st.phi_s.values, None, d_l=R, window=window)
    t = st.t.values
    return t[count >= 0], count[count >= 0]


@claim("fig07.layers_form", "fig07", "Despite starting in a random, unlayered configuration, once a shear velocity "
       "profile has been imposed, the grains transition into a layered state",
       "§3.1 layer count (c = 0.2 d^s, 5-strain averages) at strain <= 10 and over the last 10 strain units, "
       "Phi = 0.63", "median early count < 2 <= median late count",
       "a run layered from the start, or never layered", ("spacetime(Phi=0.63, R=6)",))
def _fig07(ctx):
    st = ctx.load("spacetime", R=6, Phi=0.63)
    t, n = _layer_counts(st, float(st.attrs["R"]))
    early, late = n[t <= 10], n[t >= t[-1] - 10]
    if not len(early) or not len(late):
        return Outcome("inconclusive", None, "early < 2 <= late", "no counted frame at strain <= 10")
    meas = {"early_median": float(np.median(early)), "late_median": float(np.median(late)), "strain_end": float(t[-1])}
    ok = np.median(early) < 2 <= np.median(late)
    return Outcome("reproduced" if ok else "not_reproduced", meas, "early < 2 <= late", "")


#: frames averaged into one block of the stepped-velocity test (one frame's layers flicker, as in count_over_time)
STEP_BLOCK = 5


def _shear_in_bands(z: np.ndarray, phi_fine: np.ndarray, u: np.ndarray, d_l: float) -> float:
    """Mean shear rate du/dz in the small-particle bands (phi^s above its mean) between the lowest and the highest
    §3.1 layer, over the mean shear rate there: 1 for a linear u(z) (or one whose steps ignore the layers), > 1
    when u steps across the bands between layers that move as rigid rows (figures 6a, 7b).  NaN below two layers."""
    from . import layers

    ok = np.isfinite(phi_fine) & np.isfinite(u)
    if ok.sum() < 3:
        return float("nan")
    found = layers.classify(z[ok], phi_fine[ok], phi_fine[ok], d_l=d_l).z
    if len(found) < 2:
        return float("nan")
    rate = np.gradient(u, z)
    region = ok & np.isfinite(rate) & (z >= found[0]) & (z <= found[-1])
    band = region & (phi_fine > np.mean(phi_fine[region]))
    mean_rate = float(np.mean(rate[region]))
    if not band.any() or not mean_rate > 0:
        return float("nan")
    return float(np.mean(rate[band]) / mean_rate)


def _stepped(st) -> Outcome:
    """Figures 6(a), 7(b): over the second half of a space-time run, the band / mean shear-rate ratio
    (:func:`_shear_in_bands`) of each layered STEP_BLOCK-frame block; reproduced when its mean exceeds 1, the linear
    (unstepped) profile, by more than K_SIGMA standard errors of the blocks."""
    R, t, z = float(st.attrs["R"]), st.t.values, st.z.values
    start = int(np.argmax(t >= t[0] + (t[-1] - t[0]) / 2))
    ratios = np.array([_shear_in_bands(z, st.phi_s.values[i:i + STEP_BLOCK].mean(axis=0),
                                       st.u.values[i:i + STEP_BLOCK].mean(axis=0), R)
                       for i in range(start, len(t) - STEP_BLOCK + 1, STEP_BLOCK)])
    layered = ratios[np.isfinite(ratios)]
    meas = {"n_blocks": len(ratios), "n_layered_blocks": len(layered)}
    expected = f"band / mean shear rate > 1 + {K_SIGMA:g} standard errors (1: a linear profile)"
    if len(layered) < 3:
        return Outcome("inconclusive", meas, expected, "fewer than three layered blocks in the second half of the run: "
                       "no layers for the steps to follow")
    mean, se = float(layered.mean()), float(layered.std(ddof=1) / np.sqrt(len(layered)))
    meas |= {"ratio": round(mean, 3), "stderr": round(se, 3)}
    return Outcome("reproduced" if mean - K_SIGMA * se > 1 else "not_reproduced", meas, expected, "")


#: what the stepped-velocity claims of figures 6 and 7 measure
STEP_MEASURED = ("du/dz in the small-particle bands between the §3.1 layers over its mean across the layered region "
                 f"(c = 0.2 d^s, {STEP_BLOCK}-frame blocks over the second half of the run)")

claim("fig06.stepped_velocity", "fig06", "After layering occurs, the velocity profiles acquire a stepped structure, "
      "with each step corresponding to one layer", STEP_MEASURED,
      f"mean block ratio > 1 + {K_SIGMA:g} standard errors",
      "a linear u(z) across the layers (ratio 1); steps out of phase with the layers (< 1)",
      ("spacetime(R=6, phibar=0.4, theta=25)",))(lambda ctx: _stepped(ctx.load("spacetime", R=6, theta=25, phibar=0.4)))

claim("fig07.stepped_velocity", "fig07", "the velocity profile becomes stepped around the overall linear variation "
      "(figure 7b). Each step corresponds to a single large-particle layer", STEP_MEASURED + ", Phi = 0.63",
      f"mean block ratio > 1 + {K_SIGMA:g} standard errors",
      "the imposed linear profile without steps (ratio 1); steps out of phase with the layers (< 1)",
      ("spacetime(Phi=0.63, R=6)",))(lambda ctx: _stepped(ctx.load("spacetime", R=6, Phi=0.63)))


def _in_layer_pairs(x: np.ndarray, y: np.ndarray, z: np.ndarray, Lx: float, Ly: float, d_l: float) -> np.ndarray:
    """In-plane separations (dx, dy), periodic in x and y, of the pairs of large grains in one layer: |dz| < d^l / 2
    (adjacent layers are d^l + d^s apart, §3.1) and in-plane distance < 1.3 d^l (the first neighbour shell, whose
    g(r) peak is at d^l + d^s, figure 9)."""
    from scipy.spatial import cKDTree

    pts = np.column_stack([np.mod(x, Lx), np.mod(y, Ly), z - z.min()]).astype(float)
    pts[:, 0][pts[:, 0] >= Lx] = 0.0  # float rounding of mod
    pts[:, 1][pts[:, 1] >= Ly] = 0.0
    tree = cKDTree(pts, boxsize=[Lx, Ly, pts[:, 2].max() + 4 * d_l])  # periodic in x, y; not in z
    pairs = tree.query_pairs(1.4 * d_l, output_type="ndarray")
    sep = pts[pairs[:, 1]] - pts[pairs[:, 0]]
    sep[:, 0] -= Lx * np.round(sep[:, 0] / Lx)
    sep[:, 1] -= Ly * np.round(sep[:, 1] / Ly)
    keep = (np.abs(sep[:, 2]) < d_l / 2) & (np.hypot(sep[:, 0], sep[:, 1]) < 1.3 * d_l)
    return sep[keep, :2]


@claim("fig08.chains_along_flow", "fig08", "Within each layer of large particles, large particles are arranged into "
       "straight lines parallel to the flow direction (figure 8)",
       "of the in-layer neighbour pairs of large grains in the last snapshot (|dz| < d^l/2, in-plane separation "
       "< 1.3 d^l, periodic in x and y), the fraction within 30 degrees of the flow direction x",
       f"fraction > 1/3 + {K_SIGMA:g} binomial standard errors",
       "randomly oriented neighbours (a third within 30 degrees); chains across the flow (fewer)",
       ("snapshots(Phi=0.63, R=6)",))
def _fig08(ctx):
    snap = ctx.load("snapshots", R=6, Phi=0.63)
    s, d_l = snap.isel(frame=-1), float(snap.attrs["R"])
    big = s.species.values == 1
    sep = _in_layer_pairs(s.x.values[big], s.y.values[big], s.z.values[big], float(snap.attrs["Lx"]),
                          float(snap.attrs["Ly"]), d_l)
    expected = "> 1/3 (random orientation)"
    if len(sep) < 10:
        return Outcome("inconclusive", {"n_pairs": len(sep)}, expected, "fewer than 10 in-layer neighbour pairs")
    along = np.degrees(np.arctan2(np.abs(sep[:, 1]), np.abs(sep[:, 0]))) < 30
    frac, se = float(along.mean()), float(np.sqrt(1 / 3 * 2 / 3 / len(sep)))  # pairs taken as independent
    meas = {"fraction_along_x": round(frac, 3), "stderr_random": round(se, 3), "n_pairs": len(sep)}
    return Outcome("reproduced" if frac - K_SIGMA * se > 1 / 3 else "not_reproduced", meas, expected, "")


# --- g(r) of the large pairs (figures 9, 10) --------------------------------------------------------------------

#: half-width of the window around contact r = d^l where g(r) is read (the soft contacts of §2.1 sit just below)
CONTACT = 0.1
#: the paper's "g(r) < 0.1" (§3.2): an RDF this low means pairs (almost) never found there
G_SMALL = 0.1


def _rdf_states(ctx, Phi: float):
    g = ctx.load("rdf", R=6, Phi=Phi)
    return g, g.r.values, float(g.attrs["R"])


def _contact(r: np.ndarray, g: np.ndarray, d_l: float) -> float:
    """g(r) at contact: its mean over |r - d^l| < CONTACT (the peak at r = d^l of figures 9, 10)."""
    return rdf.contact_value(r, g, d_l=d_l, below=CONTACT, above=CONTACT)


@claim("fig09.contact_peak_vanishes", "fig09", "once layering has occurred, the peak at r = d^l vanishes, and "
       "g(r = d^l) ~ 0, indicating that large particles no longer make direct contact",
       f"mean g over |r - d^l| < {CONTACT:g} d^s in the late (layered) state, and in the early (unlayered) one beside "
       "the trough d^l + 0.2 < r < d^l + 0.6 after it, Phi = 0.63",
       f"late contact value < {G_SMALL:g}, where the early state has a contact peak (contact > trough)",
       "a late state that keeps a contact peak (must fail)", ("rdf(Phi=0.63, R=6)",))
def _fig09_contact(ctx):
    g, r, R = _rdf_states(ctx, 0.63)
    if g.sizes["state"] < 2:
        return Outcome("inconclusive", None, f"late < {G_SMALL:g}", "one state only")
    early_g, late_g = (g.g.isel(state=k).values for k in (0, -1))
    trough = (r > R + 0.2) & (r < R + 0.6)
    meas = {"early": round(_contact(r, early_g, R), 3), "early_trough": round(float(early_g[trough].mean()), 3),
            "late": round(_contact(r, late_g, R), 3)}
    if not meas["early"] > meas["early_trough"]:
        return Outcome("inconclusive", meas, f"late < {G_SMALL:g}", "the early state has no contact peak either: no "
                       "discrimination")
    return Outcome("reproduced" if meas["late"] < G_SMALL else "not_reproduced", meas, f"late < {G_SMALL:g}", "")


@claim("fig09.no_pairs_below_6.7", "fig09", "In fact, g(r) < 0.1 for r < 6.7d^s showing that large particles rarely "
       "approach each other at separations much smaller than one small-particle diameter",
       "max of g (0.1 d^s running mean, windows inside r < d^l + 0.7) in the late and early states, Phi = 0.63",
       f"late max < {G_SMALL:g} while the early state's is not", "the unlayered state (must fail the same threshold)",
       ("rdf(Phi=0.63, R=6)",))
def _fig09_gap(ctx):
    g, r, R = _rdf_states(ctx, 0.63)
    inside = r < R + 0.7
    vals = [float(rdf.running_mean(r[inside], g.g.isel(state=k).values[inside], 0.1, mode="valid").max())
            for k in (0, -1)]
    meas = {"early_max": round(vals[0], 3), "late_max": round(vals[1], 3)}
    if vals[1] < G_SMALL and vals[0] >= G_SMALL:
        return Outcome("reproduced", meas, "late < 0.1 <= early", "")
    if vals[1] < G_SMALL:
        return Outcome("inconclusive", meas, "late < 0.1 <= early", "the early state passes too: no discrimination")
    return Outcome("not_reproduced", meas, "late < 0.1 <= early", "large pairs still come closer in the late state")


@claim("fig09.first_peak_at_dl_plus_ds", "fig09", "they are kept apart by thin regions of small particles, evidenced "
       "by the peak in simulation at r ~ d^l + d^s",
       "position and height (over the far-field level) of the highest peak of g (0.2 d^s running mean, d^l - 0.2 < r "
       "< 2 d^l) in the late (layered) state, Phi = 0.63; the early state's for information",
       "late peak within 0.5 d^s of d^l + d^s = 7 d^s and at least twice the far-field level",
       "no preferred separation (flat g); pairs in contact (the peak at r = d^l)", ("rdf(Phi=0.63, R=6)",))
def _fig09_peak(ctx):
    g, r, R = _rdf_states(ctx, 0.63)
    (early, _), (late, height) = (rdf.first_peak(r, g.g.isel(state=k).values, R) for k in (0, -1))
    meas = {"late_peak": round(late, 2), "late_height": round(height, 2), "early_peak": round(early, 2)}
    ok = abs(late - (R + 1)) < 0.5 and height >= 2
    return Outcome("reproduced" if ok else "not_reproduced", meas, "late peak at 7 +- 0.5, height >= 2", "")


@claim("fig10.contact_falls_with_Phi", "fig10", "At the lowest solids volume fraction of Phi = 0.54, there is a "
       "pronounced peak at r = d^l ... As Phi increases, this peak diminishes then disappears",
       f"late g at contact (|r - d^l| < {CONTACT:g} d^s) at each Phi present",
       "strictly decreasing over Phi = 0.54, 0.57, 0.60, 0.63", "no trend, or a rising contact peak",
       tuple(f"rdf(Phi={p:g}, R=6)" for p in paper.LEES_EDWARDS_PHI))
def _fig10_contact(ctx):
    vals = {}
    for Phi in paper.LEES_EDWARDS_PHI:
        try:
            g, r, R = _rdf_states(ctx, Phi)
        except MissingDataError:
            continue
        vals[Phi] = _contact(r, g.g.isel(state=-1).values, R)
    meas = {f"{p:g}": round(v, 3) for p, v in vals.items()}
    ps = sorted(vals)
    falls = all(vals[a] > vals[b] for a, b in zip(ps, ps[1:]))
    if len(ps) < 2 or not falls:
        return Outcome("not_reproduced" if len(ps) >= 2 else "inconclusive", meas, "decreasing", "")
    missing = [p for p in paper.LEES_EDWARDS_PHI if p not in vals]
    return Outcome("inconclusive" if missing else "reproduced", meas, "decreasing",
                   f"Phi {missing} not regenerated" if missing else "")


def _late_layers(ctx, Phi: float) -> float:
    st = ctx.load("spacetime", R=6, Phi=Phi)
    t, n = _layer_counts(st, float(st.attrs["R"]))
    return float(np.median(n[t >= t[-1] - 10]))


@claim("fig10.no_layering_at_0.54", "fig10", "At Phi = 0.54, the flow is largely disordered and layering does not "
       "occur", "median §3.1 layer count over the last 10 strain units at Phi = 0.54, against Phi = 0.63",
       "count at 0.54 < 2 while 0.63 is layered (>= 2)",
       "the layered Phi = 0.63 run", ("spacetime(Phi=0.54, R=6)", "spacetime(Phi=0.63, R=6)"))
def _fig10_dilute(ctx):
    lo, hi = _late_layers(ctx, 0.54), _late_layers(ctx, 0.63)
    meas = {"0.54": lo, "0.63": hi}
    if hi < 2:
        return Outcome("inconclusive", meas, "0.54 < 2 <= 0.63", "the Phi = 0.63 run is not layered either")
    return Outcome("reproduced" if lo < 2 else "not_reproduced", meas, "0.54 < 2 <= 0.63", "")


@claim("fig10.layering_grows_with_Phi", "fig10", "layering not only depends on R and phi^s, but also on the solids "
       "volume fraction Phi, with layering less likely in more dilute flows",
       "median late layer count at the lowest and highest Phi present", "count(Phi max) > count(Phi min)",
       "no Phi dependence", tuple(f"spacetime(Phi={p:g}, R=6)" for p in paper.LEES_EDWARDS_PHI))
def _fig10_trend(ctx):
    vals = {}
    for Phi in paper.LEES_EDWARDS_PHI:
        try:
            vals[Phi] = _late_layers(ctx, Phi)
        except MissingDataError:
            continue
    if len(vals) < 2:
        return Outcome("inconclusive", vals, "increasing", "fewer than two Phi regenerated")
    ps = sorted(vals)
    return Outcome("reproduced" if vals[ps[-1]] > vals[ps[0]] else "not_reproduced",
                   {f"{p:g}": v for p, v in vals.items()}, "increasing", "")


# --- layering in the chute (figures 5, 12, 19) -----------------------------------------------------------------


def _steady_layers(ctx, R: int):
    from . import layers

    scan, prof = ctx.load("cgscan", R=R, theta=25), ctx.profiles(R, 25)
    steady, why = steady_runs(prof)
    out = {}
    for pb in prof.phibar.values:
        if np.any(np.isclose(scan.phibar.values, pb)):
            out[round(float(pb), 6)] = layers.of_steady_run(scan, prof, float(pb))
    # the series' runs Table 2 lists that lack a profile or a cgscan here
    absent = _missing(paper.PHIBARS, out)
    return out, steady, why, absent


def _range_claim(ctx, R: int) -> Outcome:
    """§3.1: the local (broad, c = 0.8 d^l) phi^s at the layers of the steady runs spans the paper's range.  No
    layer in any steady run contradicts the claim (layering absent); no steady run leaves it open."""
    lo_p, hi_p = paper.LAYERING_RANGE[R]
    res, steady, why, absent = _steady_layers(ctx, R)
    use = steady or list(res)  # no steady run: every run, for information (ungated)
    vals = np.concatenate([L.phi_s for pb, L in res.items() if pb in use] or [np.array([])])
    meas = None if not len(vals) else {"min": round(float(vals.min()), 3), "max": round(float(vals.max()), 3)}
    if meas and not steady:
        meas["ungated"] = True
    if not steady:
        return Outcome("inconclusive", meas, [lo_p, hi_p], _coverage_note(absent, _gate_note(why)) or "no runs")
    note = _coverage_note(absent, _gate_note(why))
    if not len(vals):  # no layer in the runs present: a part of the series may lack the concentrations that layer
        return Outcome("inconclusive" if note else "not_reproduced", meas, [lo_p, hi_p],
                       "no §3.1 layer in any steady run" + (f"; {note}" if note else ""))
    ok = abs(vals.min() - lo_p) <= 0.05 and abs(vals.max() - hi_p) <= 0.05
    if absent:  # a part of the series can narrow the range it spans, not widen it: only a layer outside refutes
        outside = vals.min() < lo_p - 0.05 or vals.max() > hi_p + 0.05
        return Outcome("not_reproduced" if outside else "inconclusive", meas, [lo_p, hi_p], note)
    return Outcome("inconclusive" if why else ("reproduced" if ok else "not_reproduced"), meas, [lo_p, hi_p],
                   _gate_note(why))


claim("fig19.layering_range_R6", "fig19", "for R = 6, layering emerges within the range 0.28 <~ phi^s <~ 0.86",
      "local phi^s (c = 0.8 d^l) at the §3.1 layers of the steady runs", "min and max within 0.05 of the paper's range",
      "the other size ratio's range; no layers at all", ("cgscan(R=6, theta=25)", P6))(lambda ctx: _range_claim(ctx, 6))
claim("fig19.layering_range_R3", "fig19", "the layering appears over a narrower range of concentrations, approximately "
      "0.32 <~ phi^s <~ 0.76 at this size ratio", "local phi^s (c = 0.8 d^l) at the §3.1 layers of the steady runs",
      "min and max within 0.05 of the paper's range", "the other size ratio's range; no layers at all",
      ("cgscan(R=3, theta=25)", P3))(lambda ctx: _range_claim(ctx, 3))


@claim("fig12.layer_spacing", "fig12", "The separation between layers, measured as the distance between "
       "large-particle centres in adjacent layers, is approximately constant and is equal to d^s + d^l",
       "median spacing of the §3.1 layers of the steady R = 6 runs", "within 1 d^s of d^l + d^s = 7 d^s",
       "another spacing inside §3.1's window d^l <= dz <= 1.5 d^l; no layers at all",
       ("cgscan(R=6, theta=25)", P6))
def _fig12_spacing(ctx):
    res, steady, why, absent = _steady_layers(ctx, 6)
    use = steady or list(res)
    sp = np.concatenate([L.spacing[np.isfinite(L.spacing)] for pb, L in res.items() if pb in use] or [np.array([])])
    meas = {"median_spacing": round(float(np.median(sp)), 2), "n": len(sp)} if len(sp) else None
    if not steady:
        return Outcome("inconclusive", meas and meas | {"ungated": True}, 7.0,
                       _coverage_note(absent, _gate_note(why)) or "no runs")
    note = _coverage_note(absent, _gate_note(why))  # a median over part of the series neither shows nor refutes it
    if not len(sp):
        return Outcome("inconclusive" if note else "not_reproduced", None, 7.0,
                       "no layered steady run" + (f"; {note}" if note else ""))
    ok = abs(meas["median_spacing"] - 7.0) <= 1.0
    return Outcome("inconclusive" if note else ("reproduced" if ok else "not_reproduced"), meas, 7.0, note)


@claim("fig05.no_layers_before_120", "fig05", "no layering is apparent after a short time ... With continued flow, "
       "however, the system transitions into a layered structure",
       "§3.1 layer count (5-frame averages) of the R = 6, phibar = 0.4 space-time run at t = 120 and over its last "
       "100 time units", "count < 2 at t = 120 and median >= 2 late", "an always-layered (or never-layered) run",
       ("spacetime(R=6, phibar=0.4, theta=25)",))
def _fig05(ctx):
    st = ctx.load("spacetime", R=6, theta=25, phibar=0.4)
    t, count = _layer_counts(st, float(st.attrs["R"]), window=5)
    if not len(t) or abs(t - 120.0).min() > 10:
        return Outcome("inconclusive", None, "< 2 at 120, >= 2 late", "no counted frame within 10 of t = 120")
    i120 = int(np.argmin(abs(t - 120.0)))
    meas = {"at_120": int(count[i120]), "late_median": float(np.median(count[t >= t[-1] - 100]))}
    ok = meas["at_120"] < 2 <= meas["late_median"]
    return Outcome("reproduced" if ok else "not_reproduced", meas, "< 2 at 120, >= 2 late", "")


# --- the R scan, intruders and the surface at every phibar (figures 3, 4, 18) --------------------------------------


def _snapshot_phase(snap) -> str:
    """Surface phase (§2.3) of the last frame of a snapshot, coarse-grained as the steady profiles (Appendix B)."""
    from . import phase

    return phase.surface_phase(phase.snapshot_column(snap))


#: §2.2 on figure 3 (phibar = 0.7): a surface layer of large grains thinning with R up to R = 5, both species at the
#: surface at R = 5.4, large grains absent from it at R = 6 and 7 (R = 5.2, 5.6 are shown but not described)
FIG3_SURFACE = {2: "large", 3: "large", 4: "large", 5: "large", 5.4: "neither", 6: "small", 7: "small"}


@claim("fig03.surface_flips_with_R", "fig03", "increasing R from 2 progressively reduces the thickness of the surface "
       "layer of large ... At R = 5.4, there is no longer a distinct surface layer of large particles, with both "
       "small and large particles lying at the surface ... (to 6 and 7) the large particles are concentrated towards "
       "the flow base, and are entirely absent from the surface",
       "surface phase (bidiseg.phase) of the last snapshot of each phibar = 0.7 run, each run gated",
       "large for R <= 5, neither at 5.4, small for R = 6, 7", "one phase for every R; the scan flipped",
       tuple(f"snapshots(R={R:g}, phibar=0.7, theta=25)" for R in FIG3_SURFACE))
def _fig03(ctx):
    got, why, fails = {}, {}, []
    for R, want in FIG3_SURFACE.items():
        try:
            snap = ctx.load("snapshots", R=R, theta=25, phibar=0.7)
        except MissingDataError:
            continue
        got[R] = _snapshot_phase(snap)
        steady, reason = snapshot_gate(ctx, snap, R, 0.7)
        if not steady:
            why[R] = reason
        elif got[R] != want:
            fails.append(R)
    absent = [R for R in FIG3_SURFACE if R not in got]
    return _tally({f"{R:g}": s for R, s in got.items()}, {f"{R:g}": s for R, s in FIG3_SURFACE.items()}, fails,
                  absent, why, label="R")


#: the size ratios of Table 2's single-intruder runs (figure 4)
INTRUDER_R = tuple(sorted({r.R for r in paper.TABLE2 if r.intruder}))


def _intruder_height(snap) -> float:
    """Height of the single large grain over the flow depth (99th percentile of the grains' heights), frame mean."""
    big = snap.species.values[0] == 1
    z = snap.z.values
    return float(np.mean(z[:, big].mean(axis=1) / np.percentile(z, 99, axis=1)))


@claim("fig04.intruders_sink_above_4", "fig04", "the intruder remains at or just below the surface for R <= 3.8 and "
       "sinks towards the base for R >= 4",
       "height of the single intruder above the base over the flow depth (frame mean), per R, each run gated",
       "above mid-depth for R <= 3.8, below it for R >= 4", "every intruder near the surface (the R = 3 behaviour)",
       tuple(f"snapshots(R={R:g}, intruder=1, theta=25)" for R in INTRUDER_R))
def _fig04(ctx):
    heights, why, fails = {}, {}, []
    for R in INTRUDER_R:
        try:
            snap = ctx.load("snapshots", R=R, theta=25, intruder=1)
        except MissingDataError:
            continue
        heights[R] = _intruder_height(snap)
        steady, reason = snapshot_gate(ctx, snap, R)
        if not steady:
            why[R] = reason
        elif (heights[R] > 0.5) != (R < 4):
            fails.append(R)
    absent = [R for R in INTRUDER_R if R not in heights]
    return _tally({f"{R:g}": round(v, 2) for R, v in heights.items()}, "above 0.5 for R <= 3.8, below for R >= 4",
                  fails, absent, why, label="R")


def _series_snapshots(ctx, R: int) -> tuple[dict, dict, list]:
    """Surface phase of the last snapshot of each run of the 25-degree series at R (figures 1, 18), the runs not
    gated in (:func:`snapshot_gate`) and the phibar not regenerated."""
    got, why = {}, {}
    for pb in paper.PHIBARS:
        try:
            snap = ctx.load("snapshots", R=R, theta=25, phibar=pb)
        except MissingDataError:
            continue
        got[pb] = _snapshot_phase(snap)
        steady, reason = snapshot_gate(ctx, snap, R, pb)
        if not steady:
            why[pb] = reason
    return got, why, [pb for pb in paper.PHIBARS if pb not in got]


#: the build-graph labels of the snapshots of the 25-degree runs at R = 3 and R = 6 (figure 18)
SNAPS3 = tuple(f"snapshots(R=3, phibar={pb:g}, theta=25)" for pb in paper.PHIBARS)
SNAPS6 = tuple(f"snapshots(R=6, phibar={pb:g}, theta=25)" for pb in paper.PHIBARS)


@claim("fig18.R3.large_surface_everywhere", "fig18", "For R = 3, both the DEM snapshots and the continuum solution "
       "(figure 18a,b) show large particles consistently accumulating at the surface across all values of phi^s",
       "surface phase of the last snapshot of every R = 3 run (gated by its series), beside the Table 1 cubic's",
       "large at every phibar, as the cubic (phi_n = 1.28 > 1)", "a small or mixed surface at some phibar",
       SNAPS3 + (P3,))
def _fig18_r3(ctx):
    got, why, absent = _series_snapshots(ctx, 3)
    model = {f"{pb:g}": _model_surface("cubic", 3, pb) for pb in paper.PHIBARS}
    fails = [pb for pb, s in got.items() if pb not in why and s != "large"]
    return _tally({f"{pb:g}": s for pb, s in got.items()}, {"dem": "large", "cubic_model": model}, fails, absent, why)


@claim("fig18.R6.surface_switches", "fig18", "at R = 6, red and grey triangles appear in the top left and right "
       "corners, respectively (figure 18c,d), indicating that either large or small particles accumulate at the "
       "surface depending on phi^s",
       "surface phase of the last snapshot of every R = 6 run (gated by its series), in order of phibar",
       "large at the lowest phibar, small at the highest, no large surface above a small one (one switch, as the "
       "Table 1 cubic between 0.5 and 0.6)", "one phase throughout (the R = 3 behaviour); the switch reversed",
       SNAPS6 + (P6,))
def _fig18_r6(ctx):
    got, why, absent = _series_snapshots(ctx, 6)
    meas = {f"{pb:g}": s for pb, s in got.items()}
    model = {f"{pb:g}": _model_surface("cubic", 6, pb) for pb in paper.PHIBARS}
    expected = {"dem": "large ... small, one switch", "cubic_model": model}
    seq = [got[pb] for pb in sorted(got) if pb not in why]  # the steady runs, in order of phibar
    reversed_ = [i for i, s in enumerate(seq) if s == "large" and "small" in seq[:i]]
    if reversed_:
        return Outcome("not_reproduced", meas, expected, "a large surface above a small one in phibar")
    note = "; ".join(x for x in (_gate_note(why), f"not regenerated: phibar {absent}" if absent else "") if x)
    if note:
        return Outcome("inconclusive", meas, expected, note)
    if seq[0] != "large" or seq[-1] != "small":
        return Outcome("not_reproduced", meas, expected, "no switch from a large to a small surface")
    return Outcome("reproduced", meas, expected, "")


# --- the extracted flux (figure 16) ----------------------------------------------------------------------------


def flux_points(ds, phibar: float) -> np.ndarray:
    """(phi^s, f) points of the flux (6.1)-(6.2) read off one steady run (figure 16's crosses): f = -D0 (h - z)
    dphi^s/dz by the centred difference of step d^s, at points spaced as §6 (3 d^s at R = 3, 5 d^s at R = 6).

    Parameters
    ----------
    ds : xarray.Dataset
        A profiles series (attribute ``R``).
    phibar : float
        The run.

    Returns
    -------
    ndarray, shape (n, 2)
        phi^s and f at each point.
    """
    from . import fitting

    h = float(ds.h.sel(phibar=phibar))
    # data at z <= h only, as the fit takes it (fitting.select): a two-start series' phi_s, the mean of its starts,
    # runs on above its mean h where one start's surface is higher (deep R = 3, phibar = 0.5: to 100.2 at h 99.9)
    p = np.where(ds.z.values <= h, ds.phi_s.sel(phibar=phibar).values, np.nan)
    f = fitting.extract_flux(ds.z.values, p, h, D0=paper.D0, dz=1.0)
    keep = np.isfinite(f) & np.isfinite(p)
    sel = fitting.thin(ds.z.values[keep], paper.FIT_SPACING[int(ds.attrs["R"])])
    return np.column_stack([p[keep][sel], f[keep][sel]])


def _extracted(ctx, R: int) -> tuple[np.ndarray, str, bool]:
    """(phi^s, f) points of the flux (6.1)-(6.2) extracted from the steady runs (:func:`flux_points`); every run,
    ungated, when none is steady.  Also the note of the runs left out or not regenerated (empty: the whole series,
    steady) and whether the points are ungated."""
    ds = ctx.profiles(R, 25)
    steady, why = steady_runs(ds)
    pts = [flux_points(ds, pb) for pb in steady or [float(p) for p in ds.phibar.values]]  # none steady: all, ungated
    note = _coverage_note(_absent(ds, R, 25), _gate_note(why))
    return (np.vstack(pts) if pts else np.zeros((0, 2))), note, not steady


@claim("fig16.R6.root_near_0.6", "fig16", "For R = 6, both functions exhibit a root near phi^s ~ 0.6, matching the "
       "reversal point observed in figure 16(b)",
       "sign of the extracted f (6.1) for 0.05 < phi^s < 0.5 and 0.7 < phi^s < 0.95, steady R = 6 runs",
       "mean f > 0 below (small grains down, as at R = 3) and < 0 above (small grains pushed up)",
       "one sign throughout (the R = 3 flux)", (P6,))
def _fig16_root(ctx):
    e, note, ungated = _extracted(ctx, 6)
    below, above = e[(e[:, 0] > 0.05) & (e[:, 0] < 0.5)], e[(e[:, 0] > 0.7) & (e[:, 0] < 0.95)]
    if len(below) < 3 or len(above) < 3:
        return Outcome("inconclusive", None, "f > 0 below, < 0 above", note or "too few points")
    meas = {"mean_f_below": round(float(below[:, 1].mean()), 4), "mean_f_above": round(float(above[:, 1].mean()), 4)}
    if ungated:
        meas["ungated"] = True
    ok = below[:, 1].mean() > 0 > above[:, 1].mean()
    return Outcome("inconclusive" if note else ("reproduced" if ok else "not_reproduced"), meas,
                   "f > 0 below, < 0 above", note)


@claim("fig16.R3.larger_magnitude", "fig16", "the magnitude of the flux is significantly larger for R = 3 than for "
       "R = 6 (figure 16), indicating weaker segregation at higher size ratios",
       "mean |f| of the extracted flux (6.1) over 0.1 < phi^s < 0.9 at R = 3 and R = 6 (steady runs), with the "
       "standard error of each mean over its (spaced) points",
       f"mean |f| at R = 3 - at R = 6 > {K_SIGMA:g} standard errors of the difference", "equal magnitudes", (P3, P6))
def _fig16_magnitude(ctx):
    (e3, note3, ungated3), (e6, note6, ungated6) = _extracted(ctx, 3), _extracted(ctx, 6)
    inner = [np.abs(e[(e[:, 0] > 0.1) & (e[:, 0] < 0.9), 1]) for e in (e3, e6)]
    expected = f"R = 3 > R = 6 by > {K_SIGMA:g} standard errors"
    if min(len(x) for x in inner) < 3:
        return Outcome("inconclusive", None, expected, "too few points")
    (m3, s3), (m6, s6) = ((float(x.mean()), float(x.std(ddof=1) / np.sqrt(len(x)))) for x in inner)
    diff, se = m3 - m6, float(np.hypot(s3, s6))
    meas = {"mean_abs_f_R3": round(m3, 4), "mean_abs_f_R6": round(m6, 4), "difference": round(diff, 4),
            "stderr": round(se, 4)}
    if note3 or note6:
        return Outcome("inconclusive", meas | ({"ungated": True} if ungated3 or ungated6 else {}), expected,
                       "; ".join(f"R = {R}: {n}" for R, n in ((3, note3), (6, note6)) if n))
    return Outcome("reproduced" if diff > K_SIGMA * se else "not_reproduced", meas, expected, "")


# --- the ledger --------------------------------------------------------------------------------------------------


def evaluate(tier: str, root: Path | None = None, only: list[str] | None = None) -> list[Verdict]:
    """Every registered claim's verdict (or those in ``only``) from ``tier``'s data only (``root``: the archive,
    default the shipped one).  A claim whose datasets are absent is inconclusive, naming them.

    Parameters
    ----------
    tier : str
        Fidelity tier.
    root : Path, optional
        The archive.
    only : list of str, optional
        Claim ids to evaluate (default: all of :data:`CLAIMS`).

    Returns
    -------
    list of Verdict
        In order of registration.

    Raises
    ------
    KeyError
        If ``only`` names an unregistered claim.
    """
    unknown = sorted(set(only or ()) - set(CLAIMS))
    if unknown:
        raise KeyError(f"unknown claim ids {unknown}")
    ctx = Context(tier, root)
    out = []
    for c in CLAIMS.values():
        if only is not None and c.id not in only:
            continue
        try:
            o = c.evaluator(ctx)
        except MissingDataError as err:
            o = Outcome("inconclusive", None, None, f"dataset not in the archive at this tier: {err}")
        out.append(Verdict(c.id, c.figure, c.quote, o.status, _plain(o.measured), _plain(o.expected), tier, c.datasets,
                           o.reason))
    return out


def counts(verdicts: list[Verdict]) -> dict[str, int]:
    """How many verdicts have each status.

    Parameters
    ----------
    verdicts : list of Verdict
        The ledger (:func:`evaluate`).

    Returns
    -------
    dict
        Status -> count, for every one of :data:`STATUSES`.
    """
    return {s: sum(v.status == s for v in verdicts) for s in STATUSES}


def _plain(x):
    """JSON-ready values (numpy scalars and tuples to Python)."""
    return json.loads(json.dumps(x, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


def expected_path(tier: str, source: str = "regenerated", root: Path | None = None) -> Path:
    """The committed file of expected verdicts for one source and tier (``data/<tier>/verdicts_<source>.json``).

    Parameters
    ----------
    tier : str
        Fidelity tier.
    source : str
        ``"regenerated"`` (or the name of another source of data).
    root : Path, optional
        The archive (default: :func:`bidiseg.data.archive_root`).

    Returns
    -------
    Path
        ``<root>/<tier>/verdicts_<source>.json``; it need not exist.
    """
    from . import data

    return Path(root or data.archive_root()) / tier / f"verdicts_{source}.json"


def diff_expected(verdicts: list[Verdict], expected: dict[str, str]) -> list[str]:
    """Claims whose status differs from the committed expectation, one line each.

    Parameters
    ----------
    verdicts : list of Verdict
        The ledger (:func:`evaluate`).
    expected : dict
        Claim id -> expected status (the committed file's content).

    Returns
    -------
    list of str
        ``"<id>: expected <status>, got <status>"`` for each id in either whose status differs, sorted by id.
    """
    now = {v.id: v.status for v in verdicts}
    lines = [f"{k}: expected {expected.get(k)}, got {now.get(k)}" for k in sorted(set(now) | set(expected))
             if now.get(k) != expected.get(k)]
    return lines


def committed_tiers(tiers: tuple[str, ...] = ("mini", "midi", "smoke", "deep"), root: Path | None = None) -> list[str]:
    """The tiers, of ``tiers``, with a committed file of expected verdicts (:func:`expected_path`).

    Parameters
    ----------
    tiers : tuple of str
        The tiers to look for, in the order wanted.
    root : Path, optional
        The archive.

    Returns
    -------
    list of str
        Those with expectations.
    """
    return [t for t in tiers if expected_path(t, root=root).exists()]


def diff_committed(verdicts: list[Verdict], tier: str, root: Path | None = None) -> list[str]:
    """:func:`diff_expected` against the committed expectations of a tier (the build fails when non-empty).

    Parameters
    ----------
    verdicts : list of Verdict
        The ledger at ``tier`` (:func:`evaluate`).
    tier : str
        Fidelity tier.
    root : Path, optional
        The archive.

    Returns
    -------
    list of str
        One line per claim whose status differs from ``data/<tier>/verdicts_regenerated.json``.
    """
    return diff_expected(verdicts, json.loads(expected_path(tier, root=root).read_text()))


def check_page_claim(tier: str, claim: str, run, holds: bool, measured=None) -> str:
    """A page's check of one of its claims against the registry of claim deviations: the claim must fail exactly
    when :func:`bidiseg.dem.catalogue.claim_deviation` registers it for this run (so a better tier that cures it
    fails the build until the entry is removed).

    Parameters
    ----------
    tier : str
        Fidelity tier.
    claim : str
        The claim, as registered.
    run : RunId
        The run (or series) it is about.
    holds : bool
        Whether the page's measurement satisfies the claim.
    measured : object, optional
        What was measured, for the error message.

    Returns
    -------
    str
        ``"paper: <claim>: holds"`` or ``"...: does not hold at tier <tier>: <registered reason>"``, to print.

    Raises
    ------
    AssertionError
        When the claim fails unregistered, or holds though registered.
    """
    from .dem.catalogue import claim_deviation

    why = claim_deviation(tier, claim, run)
    if bool(holds) != (why is None):
        raise AssertionError(f"{claim!r} on {run} at tier {tier}: holds={bool(holds)}, registered deviation={why!r}, "
                             f"measured {measured!r}")
    return f"paper: {claim}: " + ("holds" if holds else f"does not hold at tier {tier}: {why}")
