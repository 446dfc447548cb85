"""The claims ledger: what the paper says about figures 2-19 and Table 1, as data, and a verdict on each from one
tier's data (issue 12).

Each :class:`Claim` carries the paper's words, what is measured, the test, the null or alternative it must beat,
and the datasets it reads (build-graph labels).  :func:`evaluate` gives one :class:`Verdict` per claim, with status

* ``reproduced`` -- the test passes and beats its null;
* ``not_reproduced`` -- the data contradict the claim (a valid result, shown as such);
* ``inconclusive`` -- the data cannot decide: a run that did not pass the steady gate, a dataset not regenerated,
  per-sample data missing, an interval spanning the admissible range, or a test whose null passes too.

Rules, applied alike to every run and claim:

* **Steady state is a gate** (:func:`steady_runs`): a chute run feeds a claim only when
  :func:`bidiseg.steadiness.rate_test` passes on its own per-sample data.  A series archived before those were kept
  has no per-sample data: its runs are not gated in, and their claims are inconclusive.
* **Model against DEM** (:func:`_model_claim`): the Table 1 model is reproduced only when its RMS distance to the
  steady profiles beats both nulls -- uniform phibar and the other size ratio's Table 1 fit -- by more than
  ``K_SIGMA`` times the data's own noise (the RMS standard error of the time averages).
* **Fitted parameters** (:func:`_parameter_claim`): reproduced when the paper's value lies inside the fit's 95 %
  interval widened by the paper's rounding (half a unit of its last printed digit); otherwise the distance in
  standard errors is reported; an interval wider than the parameter's admissible range is inconclusive.
* **Layering and g(r)** compare the layered (late) state with the unlayered (early) one, not one threshold.

To add a claim: write an evaluator ``def _x(ctx) -> Outcome`` and register it with :func:`claim`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from . import paper, steadiness

STATUSES = ("reproduced", "not_reproduced", "inconclusive")
K_SIGMA = steadiness.K_SIGMA


@dataclass(frozen=True)
class Claim:
    id: str
    figure: str
    quote: str  # the paper's words, short
    measured: str
    test: str
    null: str  # the null or alternative the test must beat
    datasets: tuple[str, ...]  # build-graph labels, e.g. "profiles(R=3, theta=25)"
    evaluator: Callable[[Context], Outcome] | None = field(default=None, compare=False, repr=False)


@dataclass
class Outcome:
    status: str
    measured: object
    expected: object
    reason: str

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")


@dataclass(frozen=True)
class Verdict:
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
        d = asdict(self)
        d["datasets"] = list(self.datasets)
        return d


CLAIMS: dict[str, Claim] = {}


def claim(id: str, figure: str, quote: str, measured: str, test: str, null: str, datasets: tuple[str, ...]):
    """Register an evaluator as the claim ``id`` (the one extension point of the ledger)."""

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
    """One tier's data, loaded once through the build graph's selectors."""

    def __init__(self, tier: str, root: Path | None = None):
        self.tier, self.root, self._cache = tier, root, {}

    def load(self, dataset: str, **sel):
        from . import data

        key = (dataset, tuple(sorted(sel.items())))
        if key not in self._cache:
            try:
                self._cache[key] = data.load(dataset, source="shipped", root=self.root, tier=self.tier, **sel)
            except LookupError as err:
                self._cache[key] = MissingDataError(str(err))
        got = self._cache[key]
        if isinstance(got, MissingDataError):
            raise got
        return got

    def profiles(self, R: float, theta: float = 25):
        return self.load("profiles", R=R, theta=theta)


def run_gate(ds, phibar: float) -> tuple[bool, str]:
    """The steady gate of one run of a profiles series (:func:`bidiseg.steadiness.series_gate`)."""
    return steadiness.series_gate(ds, phibar)


def steady_runs(ds) -> tuple[list[float], dict[float, str]]:
    """The phibar of a series whose runs pass the gate, and the reason for each one that does not."""
    ok, why = [], {}
    for pb in ds.phibar.values:
        good, reason = run_gate(ds, float(pb))
        if good:
            ok.append(float(pb))
        else:
            why[round(float(pb), 6)] = reason
    return ok, why


def _gate_note(why: dict[float, str]) -> str:
    if not why:
        return ""
    reasons = sorted(set(why.values()))
    if len(reasons) == 1:
        return f"not gated in: phibar {sorted(why)} ({reasons[0]})"
    return "not gated in: " + "; ".join(f"{pb:g}: {r}" for pb, r in sorted(why.items()))


def _column(ds, pb: float) -> np.ndarray:
    from . import phase

    return phase.column(ds.phi_s.sel(phibar=pb).values)


def _per_run(ctx: Context, R: float, theta: float, phibars, predicate: Callable[[np.ndarray], tuple[bool, float]],
             what: str) -> Outcome:
    """A claim about every run of a series in ``phibars`` (None: all Table 2 runs of the series): reproduced when
    all are present, steady and satisfy ``predicate(column) -> (holds, value)``; not reproduced when a steady run
    violates it; inconclusive otherwise."""
    ds = ctx.profiles(R, theta)
    want = [pb for pb in (phibars if phibars is not None else paper.PHIBARS)]
    have = [float(pb) for pb in ds.phibar.values if any(abs(pb - w) < 1e-9 for w in want)]
    absent = [w for w in want if not any(abs(w - h) < 1e-9 for h in have)]
    steady, why = steady_runs(ds.sel(phibar=have) if have else ds.isel(phibar=[]))
    values = {f"{pb:g}": round(predicate(_column(ds, pb))[1], 3) for pb in have}
    fails = [pb for pb in steady if not predicate(_column(ds, pb))[0]]
    note = "; ".join(x for x in (_gate_note(why), f"not regenerated: phibar {absent}" if absent else "") if x)
    if fails:
        return Outcome("not_reproduced", values, what, f"steady runs violating it: phibar {fails}" + (
            f"; {note}" if note else ""))
    if not absent and not why and steady:
        return Outcome("reproduced", values, what, f"all {len(steady)} runs steady and satisfy it")
    return Outcome("inconclusive", values, what, note or "no run to test")


def _rise(col: np.ndarray) -> float:
    """phi^s at the surface minus phi^s at the base of a column (1.5 d^l up to the free surface)."""
    return float(col[-1] - col[0]) if len(col) else float("nan")


def _surface(col: np.ndarray) -> str:
    from . import phase

    return phase.surface_phase(col)


# --- figure 2 -------------------------------------------------------------------------------------------------

P3, P6 = "profiles(R=3, theta=25)", "profiles(R=6, theta=25)"


@claim("fig02.R3.large_on_top", "fig02", "At R = 3 the large particles always rise and accumulate at the surface, "
       "irrespective of phibar", "phi^s at the surface minus at the base, per run",
       "every steady run: large-particle surface (bidiseg.phase) and phi^s falls by > 0.2 from base to surface",
       "uniform phibar (no fall) or a small-particle surface", (P3,))
def _fig02_r3(ctx):
    return _per_run(ctx, 3, 25, None, lambda c: (_surface(c) == "large" and _rise(c) < -0.2, _rise(c)),
                    "surface - base phi^s < -0.2, large surface, every phibar")


@claim("fig02.R6.large_on_top_below_phi_n", "fig02", "For lower phibar <~ 0.5 ... the large particles accumulate at "
       "the surface", "phi^s at the surface minus at the base, phibar 0.1-0.5",
       "every steady run with phibar <= 0.5: large-particle surface", "a small or mixed surface", (P6,))
def _fig02_r6_low(ctx):
    return _per_run(ctx, 6, 25, (0.1, 0.2, 0.3, 0.4, 0.5),
                    lambda c: (_surface(c) == "large", _rise(c)), "large-particle surface")


@claim("fig02.R6.small_on_top_above_phi_n", "fig02", "For phibar >~ 0.7, the large particles are concentrated near "
       "the base ... a surface layer of purely small particles forms", "phi^s at the surface minus at the base, "
       "phibar 0.7-0.9", "every steady run with phibar >= 0.7: small-particle surface and phi^s rises by > 0.2",
       "R = 3 behaviour: large surface", (P6,))
def _fig02_r6_high(ctx):
    return _per_run(ctx, 6, 25, (0.7, 0.8, 0.9),
                    lambda c: (_surface(c) == "small" and _rise(c) > 0.2, _rise(c)), "small surface, rise > 0.2")


@claim("fig02.R6.uniform_at_0.6", "fig02", "At phibar = 0.6 ... an approximately uniform distribution throughout the "
       "depth", "range of phi^s over the middle 80 % of the column at phibar 0.6, against phibar 0.5 and 0.7",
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


def _model_claim(ctx, R: int, theta: float, kind: str) -> Outcome:

    ds = ctx.profiles(R, theta)
    steady, why = steady_runs(ds)
    if not steady:  # measured on every run for information; the verdict stays inconclusive
        return _ungated_rms(ds, R, kind, why)
    sub = ds.sel(phibar=steady)
    rms = _rms_against(sub, R, kind)
    se = np.array([steadiness.time_average(sub.phi_s_samples.sel(phibar=pb).values[
        np.any(np.isfinite(sub.phi_s_samples.sel(phibar=pb).values), axis=1)])[1] for pb in steady])
    noise = float(np.sqrt(np.nanmean(se**2)))
    meas = rms | {"noise": round(noise, 4), "n_runs": len(steady)}
    r_model, nulls = rms["rms_model"], [v for k, v in rms.items() if k != "rms_model"]
    beats = r_model + K_SIGMA * noise < min(nulls)
    note = _gate_note(why)
    if not beats:
        return Outcome("not_reproduced", meas, "model beats both nulls by > 2 noise",
                       "a null is as close as the model" + (f"; {note}" if note else ""))
    if why:
        return Outcome("inconclusive", meas, "model beats both nulls by > 2 noise",
                       f"beats both nulls on the {len(steady)} steady runs; {note}")
    return Outcome("reproduced", meas, "model beats both nulls by > 2 noise", f"on all {len(steady)} runs")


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


def _register_model_claims() -> None:
    text = {14: "the model ... with the cubic and quintic flux functions and the parameters of table 1",
            15: "the model shows good quantitative agreement", 17: "the model continues to capture the "
            "concentration profiles across a range of small-particle fractions"}
    for R, fig in ((3, 14), (6, 15)):
        for kind in ("cubic", "quintic"):
            claim(f"fig{fig}.R{R}.{kind}_model", f"fig{fig}", text[fig] + f" (R = {R}, {kind})",
                  "RMS distance of the Table 1 model to the steady 25-degree profiles",
                  f"RMS(model) + {K_SIGMA:g} x noise < RMS of both nulls",
                  f"uniform phibar; the R = {6 if R == 3 else 3} Table 1 {kind}",
                  (f"profiles(R={R}, theta=25)",))(lambda ctx, R=R, kind=kind: _model_claim(ctx, R, 25, kind))
    for R in (3, 6):
        for th in (23, 27):
            claim(f"fig17.R{R}.theta{th}", "fig17", text[17] + f" (R = {R}, {th} degrees, cubic)",
                  "RMS distance of the Table 1 cubic model to the steady profiles at this angle",
                  f"RMS(model) + {K_SIGMA:g} x noise < RMS of both nulls",
                  f"uniform phibar; the R = {6 if R == 3 else 3} Table 1 cubic",
                  (f"profiles(R={R}, theta={th})",))(lambda ctx, R=R, th=th: _model_claim(ctx, R, th, "cubic"))


_register_model_claims()


# --- Table 1: fitted parameters ------------------------------------------------------------------------------

#: admissible ranges of the fitted parameters (an interval wider than this says nothing)
ADMISSIBLE = {"A": (0.0, 2.0), "phi_n": (0.0, 2.0), "B1": (-5.0, 5.0), "B2": (-5.0, 5.0), "B3": (-20.0, 20.0),
              "B4": (-20.0, 20.0)}


def _half_unit(value: float) -> float:
    """Half a unit in the last printed digit of a Table 1 value (0.597 -> 0.0005, 1.28 -> 0.005)."""
    text = repr(value)
    decimals = len(text.split(".")[1]) if "." in text else 0
    return 0.5 * 10.0 ** (-decimals)


def _fit(ctx, R: int, kind: str):
    from . import fitting

    key = ("fit", R, kind)
    if key not in ctx._cache:
        ds = ctx.profiles(R, paper.FIT_THETA)
        steady, why = steady_runs(ds)
        res = None
        if not steady:  # ungated, for information only: the series' stored fit (data/<tier>/fits.json)
            res = _stored_fit(ctx, R, kind)
        elif len(steady) >= len(fitting.PARAM_NAMES[kind]):
            try:
                res = fitting.fit_profiles(ds.sel(phibar=steady), flux=kind, x0=paper.TABLE1.get((R, kind)))
            except RuntimeError as err:
                res = err
        ctx._cache[key] = (res, steady, why)
    return ctx._cache[key]


@dataclass
class _StoredFit:
    params: dict
    stderr: dict
    n_profiles: int


def _stored_fit(ctx, R: int, kind: str):
    """The fit stored with a series by ``bidiseg archive`` (all its runs but the registered deviations), or None."""
    from . import data

    path = Path(ctx.root or data.archive_root()) / ctx.tier / "fits.json"
    if not path.exists():
        return None
    for entry in json.loads(path.read_text()).values():
        sel = entry["selectors"]
        if sel.get("R") == R and sel.get("theta") == paper.FIT_THETA:
            f = entry["fits"].get(kind, {})
            if "failed" in f:
                return RuntimeError(f["failed"])
            if "params" in f:
                return _StoredFit(f["params"], f["stderr"], f["n_profiles"])
    return None


def _parameter_claim(ctx, R: int, kind: str, name: str) -> Outcome:
    res, steady, why = _fit(ctx, R, kind)
    paper_value = paper.TABLE1[(R, kind)][name]
    if res is None:
        return Outcome("inconclusive", None, paper_value,
                       f"{len(steady)} steady profiles: too few to fit" + (f"; {_gate_note(why)}" if why else ""))
    if isinstance(res, RuntimeError):
        return Outcome("inconclusive", None, paper_value, f"fit not identifiable: {res}")
    v, se = res.params[name], res.stderr[name]
    lo, hi = ADMISSIBLE[name]
    meas = {"value": round(v, 4), "stderr": round(se, 4),
            "n_profiles": len(steady) if steady else res.n_profiles}
    if not steady:
        meas["ungated"] = "stored fit of all runs but the registered deviations (fits.json)"
    if not np.isfinite(se) or 2 * 1.96 * se > hi - lo:
        return Outcome("inconclusive", meas, paper_value, f"95 % interval wider than the admissible range [{lo}, {hi}]")
    tol = 1.96 * se + _half_unit(paper_value)
    dist = abs(v - paper_value) / se if se > 0 else float("inf")
    meas["distance_in_stderr"] = round(dist, 2)
    note = f"; {_gate_note(why)}" if why else ""
    if not steady:
        return Outcome("inconclusive", meas, paper_value, f"the stored fit, ungated ({dist:.1f} standard errors "
                       f"from the paper's value){note}")
    if abs(v - paper_value) <= tol:
        return Outcome("inconclusive" if why else "reproduced", meas, paper_value,
                       "inside the 95 % interval (widened by the paper's rounding)" + note)
    return Outcome("not_reproduced", meas, paper_value, f"{dist:.1f} standard errors away" + note)


def _register_parameter_claims() -> None:
    for (R, kind), params in paper.TABLE1.items():
        for name in params:
            claim(f"table1.R{R}.{kind}.{name}", "table1", f"Table 1: {name} = {params[name]} ({kind}, R = {R})",
                  f"{name} of the {kind} flux fitted to the steady 25-degree R = {R} profiles of this tier",
                  "the paper's value inside the fit's 95 % interval widened by half its last digit",
                  "an interval spanning the admissible range (inconclusive)",
                  (f"profiles(R={R}, theta=25)",))(lambda ctx, R=R, kind=kind, name=name: _parameter_claim(ctx, R, kind, name))


_register_parameter_claims()


@claim("table1.R3.phi_n_above_one", "table1", "the case with phi_n > 1, where F^s is always negative to ensure small "
       "particles are transported towards the base (R = 3)", "phi_n of the cubic fit to the steady R = 3 profiles",
       "phi_n - 1.96 stderr > 1", "phi_n < 1: a bidirectional flux, reversal predicted at R = 3", (P3,))
def _phi_n_above_one(ctx):
    res, steady, why = _fit(ctx, 3, "cubic")
    if res is None or isinstance(res, RuntimeError):
        return Outcome("inconclusive", None, "> 1", f"no fit from {len(steady)} steady profiles; {_gate_note(why)}")
    v, se = res.params["phi_n"], res.stderr["phi_n"]
    meas = {"phi_n": round(v, 3), "stderr": round(se, 3)} | ({} if steady else {"ungated": "stored fit (fits.json)"})
    if not steady:
        return Outcome("inconclusive", meas, "> 1", _gate_note(why) + "; the stored fit, ungated")
    if v + 1.96 * se < 1:
        return Outcome("not_reproduced", meas, "> 1", "the fitted flux changes sign inside (0, 1)")
    if v - 1.96 * se > 1 and not why:
        return Outcome("reproduced", meas, "> 1", "")
    return Outcome("inconclusive", meas, "> 1", _gate_note(why) or "the interval contains 1")


# --- layering and g(r) in simple shear (figures 7-10) ----------------------------------------------------------


def _layer_counts(st, R: float) -> tuple[np.ndarray, np.ndarray]:
    from . import layers

    count = layers.count_over_time(st.z.values, st.phi_s.values, None, d_l=R, window=10)
    t = st.t.values
    return t[count >= 0], count[count >= 0]


@claim("fig07.layers_form", "fig07", "no layers at first, layered by strain 60", "§3.1 layer count (c = 0.2 d^s, "
       "5-strain averages) at strain <= 10 and over the last 10 strain units, Phi = 0.63",
       "median late count >= 2 and above the early median", "the unlayered start (early window)",
       ("spacetime(Phi=0.63, R=6)",))
def _fig07(ctx):
    st = ctx.load("spacetime", R=6, Phi=0.63)
    t, n = _layer_counts(st, 6.0)
    early, late = n[t <= 10], n[t >= t[-1] - 10]
    meas = {"early_median": float(np.median(early)), "late_median": float(np.median(late)), "strain_end": float(t[-1])}
    ok = np.median(late) >= 2 and np.median(late) > np.median(early)
    return Outcome("reproduced" if ok else "not_reproduced", meas, "late >= 2 > early", "")


def _rdf_states(ctx, Phi: float):
    g = ctx.load("rdf", R=6, Phi=Phi)
    return g, g.r.values, float(g.attrs["R"])


@claim("fig09.contact_peak_vanishes", "fig09", "the peak at contact r = d^l vanishes in the layered state",
       "mean g over d^l - 0.1 < r < d^l + 0.3, early (unlayered) and late state, Phi = 0.63",
       "late contact value < half the early one", "the unlayered state's contact peak", ("rdf(Phi=0.63, R=6)",))
def _fig09_contact(ctx):
    from . import rdf

    g, r, R = _rdf_states(ctx, 0.63)
    if g.sizes["state"] < 2:
        return Outcome("inconclusive", None, "late < early / 2", "one state only")
    early, late = (rdf.contact_value(r, g.g.isel(state=k).values, d_l=R) for k in (0, -1))
    meas = {"early": round(early, 3), "late": round(late, 3)}
    return Outcome("reproduced" if late < 0.5 * early else "not_reproduced", meas, "late < early / 2", "")


@claim("fig09.no_pairs_below_6.7", "fig09", "g(r) < 0.1 for r < 6.7 d^s in the layered state: adjacent large "
       "particles do not touch", "max g(r) for r < d^l + 0.7 in the late and early states, Phi = 0.63",
       "late max < 0.1 while the early state's is not", "the unlayered state (must fail the same threshold)",
       ("rdf(Phi=0.63, R=6)",))
def _fig09_gap(ctx):
    g, r, R = _rdf_states(ctx, 0.63)
    vals = [float(g.g.isel(state=k).values[r < R + 0.7].max()) for k in (0, -1)]
    meas = {"early_max": round(vals[0], 3), "late_max": round(vals[1], 3)}
    if vals[1] < 0.1 and vals[0] >= 0.1:
        return Outcome("reproduced", meas, "late < 0.1 <= early", "")
    if vals[1] < 0.1:
        return Outcome("inconclusive", meas, "late < 0.1 <= early", "the early state passes too: no discrimination")
    return Outcome("not_reproduced", meas, "late < 0.1 <= early", "large pairs still touch in the late state")


@claim("fig09.first_peak_at_dl_plus_ds", "fig09", "the first peak of g(r) moves to r = d^l + d^s = 7 d^s",
       "position of the first peak (0.2 d^s running mean, d^l < r < 2 d^l), early and late",
       "late peak within 0.5 of 7 d^s, early peak nearer contact (6) than 7", "the unlayered state's peak position",
       ("rdf(Phi=0.63, R=6)",))
def _fig09_peak(ctx):
    g, r, R = _rdf_states(ctx, 0.63)

    def peak(k):
        smooth = np.convolve(g.g.isel(state=k).values, np.ones(21) / 21, mode="same")
        w = (r > R - 0.2) & (r < 2 * R)
        return float(r[w][np.argmax(smooth[w])])

    early, late = peak(0), peak(-1)
    meas = {"early_peak": round(early, 2), "late_peak": round(late, 2)}
    if abs(late - (R + 1)) < 0.5 and abs(early - R) < abs(early - (R + 1)):
        return Outcome("reproduced", meas, "late ~ 7, early ~ 6", "")
    if abs(late - (R + 1)) < 0.5:
        return Outcome("inconclusive", meas, "late ~ 7, early ~ 6", "the early state peaks near 7 too: no discrimination")
    return Outcome("not_reproduced", meas, "late ~ 7, early ~ 6", "")


@claim("fig10.contact_falls_with_Phi", "fig10", "the contact peak of g(r) at r = d^l diminishes as Phi increases",
       "late contact value of g at each Phi present", "strictly decreasing over Phi = 0.54, 0.57, 0.60, 0.63",
       "no trend", tuple(f"rdf(Phi={p:g}, R=6)" for p in paper.LEES_EDWARDS_PHI))
def _fig10_contact(ctx):
    from . import rdf

    vals = {}
    for Phi in paper.LEES_EDWARDS_PHI:
        try:
            g, r, R = _rdf_states(ctx, Phi)
        except MissingDataError:
            continue
        vals[Phi] = rdf.contact_value(r, g.g.isel(state=-1).values, d_l=R)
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


@claim("fig10.no_layering_at_0.54", "fig10", "no layering at Phi = 0.54", "median §3.1 layer count over the last 10 "
       "strain units at Phi = 0.54, against Phi = 0.63", "count at 0.54 < 2 while 0.63 is layered (>= 2)",
       "the layered Phi = 0.63 run", ("spacetime(Phi=0.54, R=6)", "spacetime(Phi=0.63, R=6)"))
def _fig10_dilute(ctx):
    lo, hi = _late_layers(ctx, 0.54), _late_layers(ctx, 0.63)
    meas = {"0.54": lo, "0.63": hi}
    if hi < 2:
        return Outcome("inconclusive", meas, "0.54 < 2 <= 0.63", "the Phi = 0.63 run is not layered either")
    return Outcome("reproduced" if lo < 2 else "not_reproduced", meas, "0.54 < 2 <= 0.63", "")


@claim("fig10.layering_grows_with_Phi", "fig10", "layering is less likely in more dilute flows", "median late layer "
       "count at the lowest and highest Phi present", "count(Phi max) > count(Phi min)", "no Phi dependence",
       tuple(f"spacetime(Phi={p:g}, R=6)" for p in paper.LEES_EDWARDS_PHI))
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
    return out, steady, why


def _range_claim(ctx, R: int) -> Outcome:
    lo_p, hi_p = paper.LAYERING_RANGE[R]
    res, steady, why = _steady_layers(ctx, R)
    use = steady or list(res)  # no steady run: every run, for information (ungated)
    vals = np.concatenate([L.phi_s for pb, L in res.items() if pb in use] or [np.array([])])
    meas = None if not len(vals) else {"min": round(float(vals.min()), 3), "max": round(float(vals.max()), 3)}
    if meas and not steady:
        meas["ungated"] = True
    if not len(vals) or not steady:
        return Outcome("inconclusive", meas, [lo_p, hi_p], _gate_note(why) or "no layers in the steady runs")
    ok = abs(vals.min() - lo_p) <= 0.05 and abs(vals.max() - hi_p) <= 0.05
    return Outcome("inconclusive" if why else ("reproduced" if ok else "not_reproduced"), meas, [lo_p, hi_p],
                   _gate_note(why))


claim("fig19.layering_range_R6", "fig19", "layers form for 0.28 < phi^s < 0.86 at R = 6", "local phi^s (c = 0.8 d^l) "
      "at the §3.1 layers of the steady runs", "min and max within 0.05 of the paper's range",
      "the other size ratio's range", ("cgscan(R=6, theta=25)", P6))(lambda ctx: _range_claim(ctx, 6))
claim("fig19.layering_range_R3", "fig19", "layers form for 0.32 < phi^s < 0.76 at R = 3", "local phi^s (c = 0.8 d^l) "
      "at the §3.1 layers of the steady runs", "min and max within 0.05 of the paper's range",
      "the other size ratio's range", ("cgscan(R=3, theta=25)", P3))(lambda ctx: _range_claim(ctx, 3))


@claim("fig12.layer_spacing", "fig12", "the layers are separated by about d^l + d^s", "median spacing of the §3.1 "
       "layers of the steady R = 6 runs", "within 1 d^s of d^l + d^s = 7 d^s", "a random placement (no fixed "
       "spacing)", ("cgscan(R=6, theta=25)", P6))
def _fig12_spacing(ctx):
    res, steady, why = _steady_layers(ctx, 6)
    use = steady or list(res)
    sp = np.concatenate([L.spacing[np.isfinite(L.spacing)] for pb, L in res.items() if pb in use] or [np.array([])])
    if not len(sp):
        return Outcome("inconclusive", None, 7.0, _gate_note(why) or "no layered steady run")
    med = float(np.median(sp))
    if not steady:
        return Outcome("inconclusive", {"median_spacing": round(med, 2), "n": len(sp), "ungated": True}, 7.0,
                       _gate_note(why))
    ok = abs(med - 7.0) <= 1.0
    return Outcome("inconclusive" if why else ("reproduced" if ok else "not_reproduced"),
                   {"median_spacing": round(med, 2), "n": len(sp)}, 7.0, _gate_note(why))


@claim("fig05.no_layers_before_120", "fig05", "the large particles are not layered at t = 120, layered later",
       "§3.1 layer count of the R = 6, phibar = 0.4 space-time run at t = 120 and over its last 100 time units",
       "count < 2 at t = 120 and median >= 2 late", "an always-layered (or never-layered) run",
       ("spacetime(R=6, phibar=0.4, theta=25)", P6))
def _fig05(ctx):
    from . import layers

    st = ctx.load("spacetime", R=6, theta=25, phibar=0.4)
    prof = ctx.profiles(6, 25)
    if not np.any(np.isclose(prof.phibar.values, 0.4)):
        return Outcome("inconclusive", None, "none at 120, >= 2 late", "phibar 0.4 not in the profiles series")
    p = prof.sel(phibar=0.4)
    n = min(len(st.z), len(p.z))
    count = layers.count_over_time(st.z.values[:n], st.phi_s.values[:, :n], p.phi_s.values[:n], d_l=6.0, window=5)
    t = st.t.values
    i120 = int(np.argmin(abs(t - 120.0)))
    late = count[(t >= t[-1] - 100) & (count >= 0)]
    meas = {"at_120": int(count[i120]), "late_median": float(np.median(late))}
    ok = count[i120] < 2 <= np.median(late)
    return Outcome("reproduced" if ok else "not_reproduced", meas, "< 2 at 120, >= 2 late", "")


# --- the R scan and intruders (figures 3, 4) ----------------------------------------------------------------------


def _snapshot_surface(ctx, R: float, **sel) -> str:
    from . import phase

    snap = ctx.load("snapshots", R=R, theta=25, **sel)
    return phase.surface_phase(phase.snapshot_column(snap))


@claim("fig03.surface_flips_with_R", "fig03", "At fixed phibar = 0.7, increasing R ... large particles at the surface "
       "for R <= 5, both at R = 5.4, and entirely absent from the surface at R = 6 and 7",
       "surface phase (bidiseg.phase) of the last snapshot of each phibar = 0.7 run",
       "large for R <= 5, small for R >= 6", "one phase for every R",
       tuple(f"snapshots(R={R:g}, phibar=0.7, theta=25)" for R in paper.FIGURE3_R))
def _fig03(ctx):
    got = {}
    for R in paper.FIGURE3_R:
        try:
            got[R] = _snapshot_surface(ctx, R, phibar=0.7)
        except MissingDataError:
            pass
    expect = {R: ("large" if R <= 5 else "small") for R in paper.FIGURE3_R if R <= 5 or R >= 6}
    wrong = [R for R in got if R in expect and got[R] != expect[R]]
    meas = {f"{R:g}": s for R, s in got.items()}
    missing = [R for R in paper.FIGURE3_R if R not in got]
    if wrong:
        return Outcome("not_reproduced", meas, {f"{R:g}": s for R, s in expect.items()}, f"R {wrong} differ")
    if missing:
        return Outcome("inconclusive", meas, {f"{R:g}": s for R, s in expect.items()}, f"R {missing} not regenerated")
    return Outcome("reproduced", meas, {f"{R:g}": s for R, s in expect.items()}, "")


@claim("fig04.intruders_sink_above_4", "fig04", "For R >~ 4 isolated large particles (intruders) sink towards the "
       "base", "height of the single intruder above the base over the flow depth, last sample, per R",
       "below mid-depth for R >= 4.4, above for R <= 3.8", "every intruder at the surface (the R = 3 behaviour)",
       tuple(f"snapshots(R={R:g}, intruder=1, theta=25)" for R, pb, _ in dict.fromkeys(paper.TABLE2) if pb is None))
def _fig04(ctx):
    heights = {}
    for R in sorted({R for R, pb, _ in paper.TABLE2 if pb is None}):
        try:
            snap = ctx.load("snapshots", R=R, theta=25, intruder=1)
        except MissingDataError:
            continue
        s = snap.isel(frame=-1)
        big = s.species.values == 1
        heights[R] = float(s.z.values[big].mean() / np.percentile(s.z.values, 99))
    meas = {f"{R:g}": round(v, 2) for R, v in heights.items()}
    wrong = [R for R, v in heights.items() if (R >= 4.4 and v > 0.5) or (R <= 3.8 and v < 0.5)]
    all_R = sorted({R for R, pb, _ in paper.TABLE2 if pb is None})
    if wrong:
        return Outcome("not_reproduced", meas, "sink for R >= 4.4, rise for R <= 3.8", f"R {wrong}")
    if len(heights) < len(all_R):
        return Outcome("inconclusive", meas, "sink for R >= 4.4, rise for R <= 3.8",
                       f"R {[R for R in all_R if R not in heights]} not regenerated")
    return Outcome("reproduced", meas, "sink for R >= 4.4, rise for R <= 3.8", "")


# --- the extracted flux (figure 16) ----------------------------------------------------------------------------


def _extracted(ctx, R: int) -> tuple[np.ndarray, dict]:
    from . import fitting

    ds = ctx.profiles(R, 25)
    steady, why = steady_runs(ds)
    pts = []
    for pb in steady or [float(p) for p in ds.phibar.values]:  # no steady run: all runs, ungated
        p = ds.phi_s.sel(phibar=pb).values
        f = fitting.extract_flux(ds.z.values, p, float(ds.h.sel(phibar=pb)), D0=paper.D0, dz=1.0)
        keep = np.isfinite(f) & np.isfinite(p)
        sel = fitting.thin(ds.z.values[keep], paper.FIT_SPACING[R])
        pts.append(np.column_stack([p[keep][sel], f[keep][sel]]))
    return (np.vstack(pts) if pts else np.zeros((0, 2))), why


@claim("fig16.R6.root_near_0.6", "fig16", "the measured flux changes sign close to phi_n ~ 0.6 at R = 6",
       "sign of the extracted f (6.1) for 0.05 < phi^s < 0.5 and 0.7 < phi^s < 0.95, steady R = 6 runs",
       "mean f > 0 below (small grains down, as at R = 3) and < 0 above (small grains pushed up)",
       "one sign throughout (the R = 3 flux)",
       (P6,))
def _fig16_root(ctx):
    e, why = _extracted(ctx, 6)
    below, above = e[(e[:, 0] > 0.05) & (e[:, 0] < 0.5)], e[(e[:, 0] > 0.7) & (e[:, 0] < 0.95)]
    if len(below) < 3 or len(above) < 3:
        return Outcome("inconclusive", None, "f > 0 below, < 0 above", _gate_note(why) or "too few points")
    meas = {"mean_f_below": round(float(below[:, 1].mean()), 4), "mean_f_above": round(float(above[:, 1].mean()), 4)}
    if why and len(why) == ctx.profiles(6, 25).sizes["phibar"]:
        meas["ungated"] = True
    ok = below[:, 1].mean() > 0 > above[:, 1].mean()
    return Outcome("inconclusive" if why else ("reproduced" if ok else "not_reproduced"), meas,
                   "f > 0 below, < 0 above", _gate_note(why))


@claim("fig16.R3.larger_magnitude", "fig16", "the magnitude of the flux is significantly larger for R = 3 than for "
       "R = 6 (figure 16), indicating weaker segregation at higher size ratios",
       "mean |f| of the extracted flux (6.1) over 0.1 < phi^s < 0.9 at R = 3 and R = 6 (steady runs)",
       "mean |f| at R = 3 > at R = 6", "equal magnitudes", (P3, P6))
def _fig16_magnitude(ctx):
    e3, why3 = _extracted(ctx, 3)
    e6, why6 = _extracted(ctx, 6)
    inner = [e[(e[:, 0] > 0.1) & (e[:, 0] < 0.9), 1] for e in (e3, e6)]
    if min(len(x) for x in inner) < 3:
        return Outcome("inconclusive", None, "R = 3 > R = 6", "too few points")
    m3, m6 = (float(np.mean(np.abs(x))) for x in inner)
    meas = {"mean_abs_f_R3": round(m3, 4), "mean_abs_f_R6": round(m6, 4)}
    why = {**{("R3", k): v for k, v in why3.items()}, **{("R6", k): v for k, v in why6.items()}}
    if why:
        return Outcome("inconclusive", meas | {"ungated": True}, "R = 3 > R = 6", "runs not gated in at R = 3 or 6")
    return Outcome("reproduced" if m3 > m6 else "not_reproduced", meas, "R = 3 > R = 6", "")


# --- the ledger --------------------------------------------------------------------------------------------------


def evaluate(tier: str, root: Path | None = None, only: list[str] | None = None) -> list[Verdict]:
    """Every registered claim's verdict (or those in ``only``) from ``tier``'s data only (``root``: the archive,
    default the shipped one).  A claim whose datasets are absent is inconclusive, naming them."""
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
    return {s: sum(v.status == s for v in verdicts) for s in STATUSES}


def _plain(x):
    """JSON-ready values (numpy scalars and tuples to Python)."""
    return json.loads(json.dumps(x, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


def expected_path(tier: str, source: str = "regenerated", root: Path | None = None) -> Path:
    """The committed file of expected verdicts for one source and tier (``data/<tier>/verdicts_<source>.json``)."""
    from . import data

    return Path(root or data.archive_root()) / tier / f"verdicts_{source}.json"


def diff_expected(verdicts: list[Verdict], expected: dict[str, str]) -> list[str]:
    """Claims whose status differs from the committed expectation, one line each."""
    now = {v.id: v.status for v in verdicts}
    lines = [f"{k}: expected {expected.get(k)}, got {now.get(k)}" for k in sorted(set(now) | set(expected))
             if now.get(k) != expected.get(k)]
    return lines
