"""Is a DEM run steady, and do two runs agree?  One criterion, applied to every run alike (§2.1, Appendix B).

A run's steady window holds ``n`` sampled profiles phi^s_k(z) and the large grains' centre-of-mass history
z_l(t).  It passes the **segregation-rate test** (:func:`rate_test`) when, over that window,

* the drift of z_l (least-squares slope x window length) is inside its two-sided 99 % Student-t interval around
  zero (so a gate over 9 stationary runs rejects one of them by chance about 9 % of the time),
* where the samples' mean down-slope velocity u_k is stored, its drift is small: abs(drift) + t_99 se <= U_DRIFT_TOL
  of the mean velocity (:func:`velocity_drift`, an equivalence test: a flow still accelerating is not steady,
  whatever its phi^s does, while a flow whose velocity is known precisely is not failed for a drift too small to
  matter; the flow-stage detector's relative tolerance, 3 % per window, passes a uniformly accelerating flow once
  it is fast enough), and
* the first and second halves of the sampled profiles agree within their sampling noise (:func:`agreement`).

Two runs (the two initial conditions of §2.1, or two contact times) **agree** when
chi = sqrt(mean_z[(mean_a - mean_b)^2 / (se_a^2 + se_b^2)]) <= k, with se the standard error of each time average
(sample standard deviation / sqrt(n)).  :func:`certificate` combines both into the record stored per phibar.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import cache

import numpy as np

__all__ = ["Agreement", "RateTest", "time_average", "agreement", "com_drift", "rate_test", "certificate",
           "series_gate", "certificate_rows", "K_SIGMA", "U_DRIFT_TOL", "velocity_drift", "drift_test", "held_by",
           "first_level_window", "Approach", "stopping_trials", "shift_resolution", "continuation", "MAX_CONTINUATIONS",
           "pair_trials", "continuation_rows", "PairRelaxation", "pair_relaxation",
           "relaxation_rows", "approach_fit",
           "projected_stop", "pair_summary"]

#: how many standard errors count as "within the noise"
K_SIGMA = 2.0

#: the most a steady window's mean down-slope velocity may change over the window (least-squares drift plus its
#: 99 % error), as a fraction of the velocity.  Chosen, not measured: in steady state phi^s(z) does not depend on the
#: shear rate (§5.3: flux and diffusion are both linear in it), so a 2 % change of the velocity over the samples
#: changes the segregation time scale by ~2 % and the profile not at all.  (Set 2026-12-17, session 9, when the
#: deep phibar = 0.5 runs' samples were found still accelerating by 0.35 % (R = 3) and 0.9 % (R = 6) per 100 time
#: units, with sample noise 0.27 % and 0.13 %: the earlier significance test would fail any drift its noise
#: resolves, so the better a flow is measured the longer it would have to run.)
U_DRIFT_TOL = 0.02


@dataclass(frozen=True)
class Agreement:
    """Two time-averaged profiles against their sampling noise (over the z where both are defined).

    Attributes
    ----------
    max_abs_diff : float
        Largest difference of the two means.
    rms_diff : float
        Root-mean-square difference of the two means.
    noise : float
        Root-mean-square standard error of the difference.
    chi : float
        Root-mean-square of the difference over its standard error.
    n_z : int
        Heights compared.
    agree : bool
        ``chi <= k``.
    """

    max_abs_diff: float  # max_z |mean_a - mean_b|
    rms_diff: float
    noise: float  # rms_z of the standard error of the difference
    chi: float  # rms_z of diff / its standard error
    n_z: int
    agree: bool


def time_average(samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard error over the samples, per height.

    Parameters
    ----------
    samples : ndarray
        Sampled profiles, shape (n_samples >= 2, n_z); NaN where a sample has no value.

    Returns
    -------
    tuple of ndarray
        (mean, standard error), each of length n_z; NaN where fewer than 2 samples are finite.
    """
    s = np.asarray(samples, float)
    if s.ndim != 2 or s.shape[0] < 2:
        raise ValueError(f"samples must be (n_samples >= 2, n_z), got shape {s.shape}")
    n = np.sum(np.isfinite(s), axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, np.nansum(s, axis=0) / np.maximum(n, 1), np.nan)
        var = np.where(n > 1, np.nansum((s - mean) ** 2, axis=0) / np.maximum(n - 1, 1), np.nan)
        se = np.sqrt(var / np.maximum(n, 1))
    return mean, np.where(n > 1, se, np.nan)


def agreement(samples_a: np.ndarray, samples_b: np.ndarray, k: float = K_SIGMA, floor: float = 1e-3) -> Agreement:
    """Do the time averages of two sets of samples on one z grid agree within their sampling noise?

    Parameters
    ----------
    samples_a, samples_b : ndarray
        Sampled profiles (n_samples, n_z) of the two runs, on one z grid.
    k : float
        Standard errors that count as within the noise.
    floor : float
        Lower bound on each standard error (a pure-phase region has zero spread), in units of phi^s.

    Returns
    -------
    Agreement
        The comparison.
    """
    ma, sa = time_average(samples_a)
    mb, sb = time_average(samples_b)
    if ma.shape != mb.shape:
        raise ValueError(f"profiles on different grids: {ma.shape} and {mb.shape}")
    ok = np.isfinite(ma) & np.isfinite(mb) & np.isfinite(sa) & np.isfinite(sb)
    if not ok.any():
        raise ValueError("the two sets of profiles share no defined point")
    d = (ma - mb)[ok]
    se = np.sqrt(np.maximum(sa[ok], floor) ** 2 + np.maximum(sb[ok], floor) ** 2)
    chi = float(np.sqrt(np.mean((d / se) ** 2)))
    return Agreement(float(np.max(np.abs(d))), float(np.sqrt(np.mean(d**2))), float(np.sqrt(np.mean(se**2))), chi,
                     int(ok.sum()), chi <= k)


@dataclass(frozen=True)
class RateTest:
    """The segregation-rate test of one run's steady window.

    Attributes
    ----------
    com_drift : float
        Least-squares change of the large grains' centre of mass over the window, d^s.
    com_noise : float
        Its standard error.
    halves : Agreement
        The first against the second half of the sampled profiles.
    steady : bool
        Whether the run passes.
    u_drift : float
        Least-squares change of the samples' mean down-slope velocity over the window, as a fraction of its mean
        (NaN when the samples' velocities are not stored).
    u_noise : float
        Its standard error.
    """

    com_drift: float  # least-squares change of the large grains' centre of mass over the window, d^s
    com_noise: float  # its standard error (least-squares residuals)
    halves: Agreement  # first against second half of the sampled profiles
    steady: bool
    u_drift: float = float("nan")  # least-squares change of the mean velocity over the window / its mean
    u_noise: float = float("nan")


def com_drift(t: np.ndarray, z: np.ndarray) -> tuple[float, float, float]:
    """Change of z over the window from a least-squares line, its standard error (from the residuals), and the
    two-sided 99 % Student-t critical value for n - 2 degrees of freedom (samples 100 time units apart, Appendix B,
    are taken as independent).

    Parameters
    ----------
    t, z : ndarray
        Sample times and centre-of-mass heights, at least 4.

    Returns
    -------
    tuple of float
        (drift, its standard error, critical value).
    """
    t, z = np.asarray(t, float), np.asarray(z, float)
    if t.shape != z.shape or t.ndim != 1:
        raise ValueError("t and z must be 1-d arrays of one length")
    if len(t) < 4:
        raise ValueError(f"need >= 4 points for a drift and its error, got {len(t)}")
    T = t[-1] - t[0]
    tc = t - t.mean()
    slope = float(np.sum(tc * (z - z.mean())) / np.sum(tc**2))
    resid = z - z.mean() - slope * tc
    se = float(np.sqrt(np.sum(resid**2) / (len(t) - 2) / np.sum(tc**2)))
    return slope * T, se * T, _t99(len(t) - 2)


@cache
def _t99(dof: int) -> float:
    """The two-sided 99 % Student-t critical value for ``dof`` degrees of freedom."""
    from scipy import stats

    return float(stats.t.ppf(0.995, dof))


def velocity_drift(t: np.ndarray, u: np.ndarray, tol: float = U_DRIFT_TOL) -> tuple[float, float, bool]:
    """Equivalence test of the mean velocity over a window: its least-squares drift plus the two-sided 99 % error of
    the drift must be within ``tol`` of the mean.

    Parameters
    ----------
    t, u : ndarray
        Sample times and mean down-slope velocities, at least 4.
    tol : float
        Largest allowed change over the window, as a fraction of the mean velocity.

    Returns
    -------
    tuple
        (drift / mean, standard error / mean, passes).
    """
    du, se, crit = com_drift(t, u)
    scale = abs(float(np.mean(u))) or 1.0
    return du / scale, se / scale, _velocity_level(du / scale, se / scale, crit, tol)


def _com_level(drift: float, noise: float, crit: float) -> bool:
    """The centre-of-mass part of :func:`drift_test`: the drift inside its 99 % interval of zero."""
    return bool(abs(drift) <= crit * noise)


def _velocity_level(du: float, se: float, crit: float, tol: float = U_DRIFT_TOL) -> bool:
    """The velocity part of :func:`drift_test` (:func:`velocity_drift`): drift plus its 99 % error within ``tol``,
    both as fractions of the mean velocity."""
    return bool(abs(du) + crit * se <= tol)


def held_by(window: dict, n: int) -> dict[str, str]:
    """Which parts of :func:`drift_test` a recorded window failed, each with its numbers in words (empty when it
    passed): what keeps a resampling run sampling.

    Parameters
    ----------
    window : dict
        ``com_drift``, ``com_noise``, ``u_drift``, ``u_noise`` as :func:`drift_test` returns them (a run's
        ``state.json["sample_window"]``).
    n : int
        Samples in the window (>= 4).

    Returns
    -------
    dict
        ``"centre of mass"`` and/or ``"velocity"`` -> why (the velocity only where its drift and error are recorded).

    Raises
    ------
    ValueError
        If ``n`` < 4.
    """
    if n < 4:
        raise ValueError(f"n must be >= 4 samples, got {n}")
    crit = _t99(n - 2)
    out = {}
    com, noise = float(window["com_drift"]), float(window["com_noise"])
    if not _com_level(com, noise, crit):
        out["centre of mass"] = f"drift {com:+.2f} d^s outside its 99 % interval +-{crit * noise:.2f}"
    du, se = float(window.get("u_drift", np.nan)), float(window.get("u_noise", np.nan))
    if window.get("u_unknown"):
        out["velocity"] = f"unknown at {window['u_unknown']} of {n} samples"
    elif np.isfinite(du) and np.isfinite(se) and not _velocity_level(du, se, crit):
        out["velocity"] = (f"|drift| + 99 % error = {100 * abs(du):.2f} + {crit:.2f} x {100 * se:.2f} = "
                           f"{100 * (abs(du) + crit * se):.2f} % > {100 * U_DRIFT_TOL:g} %")
    return out


def drift_test(t: np.ndarray, z_com: np.ndarray, u_mean: np.ndarray | None = None) -> dict:
    """The part of :func:`rate_test` made without profiles: the large grains' centre of mass inside its 99 %
    interval of zero drift and (given ``u_mean``) :func:`velocity_drift`.  The worker applies it to its last samples
    to decide whether to stop (:class:`bidiseg.dem.scene.Steady` ``resample``).

    Parameters
    ----------
    t, z_com : ndarray
        Sample times and large-grain centre-of-mass heights.
    u_mean : ndarray, optional
        The samples' mean down-slope velocities.  All NaN counts as not stored (dumps without velocities); some NaN
        fails the test, since the velocity of those samples is not known (it was once skipped, so a window with
        one bad sample passed on its centre of mass alone).

    Returns
    -------
    dict
        ``com_drift``, ``com_noise`` (d^s over the window), ``u_drift``, ``u_noise`` (fractions of the mean velocity,
        NaN without velocities), ``u_unknown`` (samples whose velocity is NaN while others' is known) and ``steady``.
    """
    drift, noise, crit = com_drift(t, z_com)
    ok = _com_level(drift, noise, crit)
    u_drift = u_noise = float("nan")
    unknown = 0
    if u_mean is not None and np.any(finite := np.isfinite(u := np.asarray(u_mean, float))):
        if finite.all():
            u_drift, u_noise, u_ok = velocity_drift(t, u)
            ok = ok and u_ok
        else:
            unknown, ok = int((~finite).sum()), False
    return {"com_drift": drift, "com_noise": noise, "u_drift": u_drift, "u_noise": u_noise, "u_unknown": unknown,
            "steady": bool(ok)}


def rate_test(samples: np.ndarray, t_com: np.ndarray, z_com: np.ndarray, k: float = K_SIGMA,
              u_mean: np.ndarray | None = None) -> RateTest:
    """Segregation-rate test of one run: the centre-of-mass drift within its 99 % interval of zero (and, given
    ``u_mean``, the mean velocity's drift within U_DRIFT_TOL, :func:`velocity_drift`), and the first and second
    halves of the sampled profiles agreeing within ``k`` standard errors.

    Parameters
    ----------
    samples : ndarray
        Sampled profiles (n_samples >= 4, n_z).
    t_com, z_com : ndarray
        Times and large-grain centre-of-mass heights.
    k : float
        Standard errors that count as within the noise.
    u_mean : ndarray, optional
        Each sample's mass-weighted mean down-slope velocity (at ``t_com``); all NaN counts as not stored,
        some NaN fails (:func:`drift_test`).

    Returns
    -------
    RateTest
        The test's numbers and verdict.
    """
    s = np.asarray(samples, float)
    if s.shape[0] < 4:
        raise ValueError(f"the rate test needs >= 4 sampled profiles, got {s.shape[0]}")
    half = s.shape[0] // 2
    halves = agreement(s[:half], s[half:], k)
    d = drift_test(t_com, z_com, u_mean)
    return RateTest(d["com_drift"], d["com_noise"], halves, bool(d["steady"] and halves.agree), d["u_drift"], d["u_noise"])


def certificate(runs: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]], k: float = K_SIGMA) -> dict:
    """The steady certificate of one phibar from its runs by initial condition:
    ``{ic: (samples, t_com, z_com[, u_mean])}``.  Certified when every run passes :func:`rate_test` and (with two
    initial conditions) their time averages agree (:func:`agreement`).

    Parameters
    ----------
    runs : dict
        Initial condition -> (samples, t_com, z_com) or (samples, t_com, z_com, u_mean).
    k : float
        Standard errors that count as within the noise.

    Returns
    -------
    dict
        JSON-ready: the rate tests, the agreement of the first two runs and ``certified``.
    """
    if not runs:
        raise ValueError("no runs to certify")
    tests = {ic: rate_test(*r[:3], k=k, u_mean=r[3] if len(r) > 3 else None) for ic, r in runs.items()}
    out: dict = {"initial_conditions": sorted(runs), "k_sigma": k,
                 "rate_tests": {ic: _json(asdict(rt)) for ic, rt in tests.items()}}
    ok = all(rt.steady for rt in tests.values())
    if len(runs) >= 2:
        a, b = sorted(runs)[:2]
        ag = agreement(runs[a][0], runs[b][0], k)
        out.update(max_abs_delta_phi_s=ag.max_abs_diff, noise=ag.noise, chi=ag.chi)
        ok = ok and ag.agree
    else:
        out["reason"] = "one initial condition only: independence from the start not shown"
        ok = False
    out["certified"] = bool(ok)
    return out


def _n_samples(one) -> int:
    """Sampled profiles stored for one start (rows of ``phi_s_samples`` with any finite value)."""
    return int(np.any(np.isfinite(one.phi_s_samples.values), axis=-1).sum())


def _json(d: dict) -> dict:
    return {k: (_json(v) if isinstance(v, dict) else (bool(v) if isinstance(v, np.bool_) else v)) for k, v in d.items()}


def series_gate(ds, phibar: float) -> tuple[bool, str]:
    """Does the run at ``phibar`` of a profiles series pass :func:`rate_test` on its own samples?  Returns
    (passes, reason); a run without per-sample data never passes.

    Parameters
    ----------
    ds : xarray.Dataset
        A profiles series with ``phi_s_samples``, ``t_sample`` and ``z_com``.
    phibar : float
        The run.

    Returns
    -------
    tuple
        (passes, reason).
    """
    if "phi_s_samples" not in ds.data_vars:
        return False, "no per-sample data (series archived before they were kept)"
    if "initial_condition" in ds.phi_s_samples.dims:  # two-sided (§2.1): the stored certificate decides
        import json

        cert = json.loads(ds.attrs.get("steady_certificate", "{}")).get(f"{phibar:g}")
        if cert is None:
            return False, "no steady certificate for this phibar"
        if cert["certified"]:
            return True, "steady: certified from both starts"
        if "reason" in cert:  # one start only, or a certificate that could not be made (products.two_sided_series)
            return False, "not certified steady: " + cert["reason"]
        return False, "not certified steady: " + (
            f"starts {cert['initial_conditions']}, rate tests "
            + ", ".join(f"{ic} {'passed' if rt['steady'] else 'failed'}"
                        for ic, rt in cert.get("rate_tests", {}).items())
            + (f", chi = {cert['chi']:.1f} between them" if "chi" in cert else ""))
    s = ds.phi_s_samples.sel(phibar=phibar).values
    keep = np.any(np.isfinite(s), axis=1)
    if keep.sum() < 4:
        return False, "no per-sample data for this run (archived before they were kept)"
    t, zc = ds.t_sample.sel(phibar=phibar).values[keep], ds.z_com.sel(phibar=phibar).values[keep]
    try:
        u = ds.u_mean.sel(phibar=phibar).values[keep] if "u_mean" in ds.data_vars else None
        rt = rate_test(s[keep], t, zc, u_mean=u)
    except ValueError as err:
        return False, f"rate test not possible: {err}"
    if rt.steady:
        return True, "steady"
    return False, (f"not steady: large-grain centre of mass drifts {rt.com_drift:+.2f} +- {rt.com_noise:.2f} d^s over "
                   f"the samples, halves differ by chi = {rt.halves.chi:.1f}"
                   + ("" if np.isnan(rt.u_drift) else f", mean velocity drifts {100 * rt.u_drift:+.1f} +- "
                                                      f"{100 * rt.u_noise:.1f} %"))


def certificate_rows(ds) -> list[dict]:
    """One row per phibar and start of a two-sided profiles series (:func:`bidiseg.dem.products.two_sided_series`):
    the start's flow quality and rate test, and its phibar's certificate.

    Parameters
    ----------
    ds : xarray.Dataset
        A profiles series with an ``initial_condition`` dimension and ``steady_certificate``.

    Returns
    -------
    list of dict
        ``phibar``, ``start``, ``h``, ``bulk_Phi``, ``slip``, ``slip_cg``, ``n_large``, ``rate_test`` (passed / failed / not run),
        ``com_drift`` (d^s over the samples), ``com_99`` (the 99 % half-width of that drift: the smallest drift
        the window can resolve; a slower relaxation passes, and only the other start's agreement catches it),
        ``u_drift_%`` (the mean velocity's change over the samples, % of
        it), ``certified``, ``max_abs_delta_phi_s``, ``noise``, ``chi``.
    """
    import json

    if "initial_condition" not in ds.dims:
        raise ValueError("not a two-sided series (no initial_condition dimension)")
    certs = json.loads(ds.attrs.get("steady_certificate", "{}"))
    rows = []
    for pb in ds.phibar.values:
        cert = certs.get(f"{pb:g}", {})
        for ic in ds.initial_condition.values:
            one = ds.sel(phibar=pb, initial_condition=ic)
            rt = cert.get("rate_tests", {}).get(str(ic))
            rows.append({"phibar": float(pb), "start": str(ic), "h": float(one.h_ic), "bulk_Phi": float(one.bulk_Phi_ic),
                         "slip": float(one.slip_ic),
                         "slip_cg": float(one.slip_cg_ic) if "slip_cg_ic" in one else float("nan"),
                         "n_large": float(one.n_large_ic),
                         "rate_test": "not run" if rt is None else ("passed" if rt["steady"] else "failed"),
                         "com_drift": np.nan if rt is None else rt["com_drift"],
                         "com_99": np.nan if rt is None else _t99(_n_samples(one) - 2) * rt["com_noise"],
                         "u_drift_%": np.nan if rt is None else 100 * rt.get("u_drift", np.nan),
                         "certified": bool(cert.get("certified", False)),
                         "max_abs_delta_phi_s": cert.get("max_abs_delta_phi_s", np.nan),
                         "noise": cert.get("noise", np.nan), "chi": cert.get("chi", np.nan)})
    return rows


#: the most times a pair is sampled on (:func:`continuation`) before it is reported not certified: 3 rounds of 10
#: samples (at R = 3, ~1.3 core-hours per start and round, session 10's rates) bound what one pair can ask for
MAX_CONTINUATIONS = 3


def continuation(cert: dict, samples: dict[str, int], at_bound: dict[str, bool], rounds: int = 0,
                 n: int = 10) -> dict[str, int] | None:
    """How a pair whose certificate failed is sampled on: each start's ``steady.min_samples``.

    One rule for every pair: when the two starts of a phibar are not certified (:func:`certificate`), both take
    ``n`` more samples than they had and are judged again (the rate test on their last ``n`` samples, then the
    agreement), at most :data:`MAX_CONTINUATIONS` times.  Why both and not only the one that looks unsteady: a
    single start's rate test cannot see a slow relaxation (measured in session 10: a centre of mass relaxing with
    tau = 4000 is stopped ~2.7 d^s from steady), so the evidence is the disagreement of two starts that approach the
    steady state from either side, and which of them is further off is not known.  How often the repeated looks
    let two unsteady starts agree: :func:`pair_trials` (the cost page).

    Parameters
    ----------
    cert : dict
        The pair's certificate (``steady_certificate`` of its phibar).
    samples : dict
        Initial condition -> samples the start has taken (``state.json`` ``samples``).
    at_bound : dict
        Initial condition -> whether the start stopped at its bound (``sample_window`` ``bound``, or a flow stage
        ended by t_max).
    rounds : int
        Times the pair has been sampled on already.
    n : int
        Samples per round (the window, ``Outputs.n_samples``).

    Returns
    -------
    dict or None
        Initial condition -> ``min_samples``; None when the pair is certified.

    Raises
    ------
    ValueError
        If the starts do not match the certificate's, a start stopped at its bound (it is not steady by its own
        test: raise its t_max instead), or the rounds are used up (report the pair not certified).
    """
    if cert.get("certified"):
        return None
    ics = sorted(cert.get("initial_conditions", []))
    if len(ics) < 2:
        raise ValueError(f"one start only ({ics}): the other has not been run, so there is no pair to sample on")
    if sorted(samples) != ics or sorted(at_bound) != ics:
        raise ValueError(f"samples and at_bound must name the certificate's two starts {ics}, got "
                         f"{sorted(samples)} and {sorted(at_bound)}")
    if bound := [ic for ic in ics if at_bound[ic]]:
        raise ValueError(f"start(s) {bound} stopped at their bound, not by the rate test: not sampled on (a run at "
                         "its bound cannot be continued; only a new run with a larger t_max, from t = 0, goes further)")
    if not 0 <= rounds < MAX_CONTINUATIONS:
        raise ValueError(f"rounds = {rounds}: the pair has been sampled on {MAX_CONTINUATIONS} times (the most); "
                         "report it not certified")
    if n < 4 or any(samples[ic] < n for ic in ics):
        raise ValueError(f"each start needs >= n >= 4 samples, got n = {n}, samples {samples}")
    return {ic: samples[ic] + n for ic in ics}


def _at_bound(window: dict) -> bool:
    """Whether a start's recorded window (a series' ``sample_window``) says it stopped at its bound: its sampling
    ended there, or its flow stage ended at t_max (``steady_at`` None); either way it cannot be continued
    (:func:`bidiseg.dem.run.adopt`)."""
    return bool(window.get("bound")) or ("steady_at" in window and window["steady_at"] is None)


def continuation_rows(ds) -> list[dict]:
    """What :func:`continuation` asks of each phibar of a two-sided profiles series, from what the series records.

    Parameters
    ----------
    ds : xarray.Dataset
        A profiles series with an ``initial_condition`` dimension (:func:`bidiseg.dem.products.two_sided_series`).

    Returns
    -------
    list of dict
        Per phibar: ``phibar``, ``certified``, ``rounds`` (times its starts were sampled on, from ``adopted``),
        ``min_samples`` (scene name -> the ``steady.min_samples`` to declare in
        :data:`bidiseg.dem.catalogue.CONTINUED`; empty when certified or not continued) and ``note`` (why not, when
        not).
    """
    import json

    certs = json.loads(ds.attrs.get("steady_certificate", "{}"))
    wins, scenes = json.loads(ds.attrs.get("sample_window", "{}")), json.loads(ds.attrs.get("scene", "{}"))
    adopted = json.loads(ds.attrs.get("adopted", "{}"))
    rows = []
    for pb, cert in certs.items():
        ics = cert.get("initial_conditions", [])
        win = {ic: w for ic, w in (wins.get(pb) or {}).items() if w}
        rounds = max([sum(a.get("min_samples_to", 0) > a.get("min_samples_from", 0) for a in (ad or []))
                      for ad in (adopted.get(pb) or {}).values()] or [0])
        row = {"phibar": float(pb), "certified": bool(cert.get("certified")), "rounds": int(rounds), "min_samples": {},
               "note": ""}
        if len(ics) > 1 and sorted(win) != sorted(ics):
            row["note"] = "no record of the samples taken (archived before they were kept)"
        else:
            try:
                more = continuation(cert, {ic: w["samples_taken"] for ic, w in win.items()},
                                    {ic: _at_bound(w) for ic, w in win.items()}, rounds=rounds)
                row["min_samples"] = {} if more is None else {
                    scenes[pb][ic].rsplit("-", 1)[0]: m for ic, m in more.items()}
                row["note"] = "certified" if more is None else "sample both starts on"
            except ValueError as err:
                row["note"] = f"not by this rule: {err}"
        rows.append(row)
    return rows


def first_level_window(t: np.ndarray, z_com: np.ndarray, u_mean: np.ndarray | None = None, n: int = 10,
                       min_samples: int = 0) -> int | None:
    """The resampling stopping rule applied offline to a whole sample series: judged after each new sample, as the
    worker does (:class:`bidiseg.dem.scene.Steady` ``resample``), the first window of the last ``n`` samples that
    passes :func:`drift_test`.

    Parameters
    ----------
    t, z_com : ndarray
        Sample times and large-grain centre-of-mass heights, in order.
    u_mean : ndarray, optional
        The samples' mean down-slope velocities (a window with any NaN among them is judged on the centre of mass
        alone, as :func:`drift_test` does).
    n : int
        Samples per window (>= 4).
    min_samples : int
        No window ends before this many samples (``Steady.min_samples``: a start sampled on).

    Returns
    -------
    int or None
        Index of the window's last sample, or None if no window passes.
    """
    if n < 4:
        raise ValueError(f"n must be >= 4 (a drift and its error), got {n}")
    t, z_com = np.asarray(t, float), np.asarray(z_com, float)
    if z_com.shape != t.shape or (u_mean is not None and np.shape(u_mean) != t.shape):
        raise ValueError("t, z_com and u_mean must be 1-d arrays of one length")
    for last in range(max(n, min_samples) - 1, len(t)):
        w = slice(last - n + 1, last + 1)
        if drift_test(t[w], z_com[w], None if u_mean is None else np.asarray(u_mean, float)[w])["steady"]:
            return last
    return None


@dataclass(frozen=True)
class Approach:
    """A quantity relaxing to its steady value, x(t) = x_inf + (x_0 - x_inf) exp(-(t - t_0) / tau), measured with
    independent Gaussian noise ``sigma`` per sample: the model of a run's samples behind :func:`stopping_trials`."""

    x_inf: float
    x_0: float
    tau: float
    sigma: float

    def mean(self, t: np.ndarray, t_0: float) -> np.ndarray:
        """x(t) without noise."""
        return self.x_inf + (self.x_0 - self.x_inf) * np.exp(-(np.asarray(t, float) - t_0) / self.tau)


@dataclass(frozen=True)
class PairRelaxation:
    """Two starts relaxing to one steady value from either side, x_i(t) = x_inf + a_i exp(-(t - t_ref) / tau): the
    fit of :func:`pair_relaxation`.

    Attributes
    ----------
    x_inf, x_inf_se : float
        The common steady value and its standard error.
    tau, tau_se : float
        The common relaxation time and its standard error.
    amplitude : dict
        Initial condition -> a_i, the start's distance from ``x_inf`` at ``t_ref`` (signed).
    t_ref : float
        The time the amplitudes refer to (the fit's first time).
    rms : float
        Root-mean-square residual.
    n : int
        Points fitted.
    split, split_se : float
        The test of the common value: the same fit with a steady value per start gives their difference (the
        second start's minus the first's, in name order) and its standard error; a pair converging to one state
        has ``split`` within ~2 ``split_se`` of zero.
    """

    x_inf: float
    x_inf_se: float
    tau: float
    tau_se: float
    amplitude: dict
    t_ref: float
    rms: float
    n: int
    split: float
    split_se: float

    def mean(self, ic: str, t) -> np.ndarray:
        """The fitted x_i(t) of start ``ic``."""
        return self.x_inf + self.amplitude[ic] * np.exp(-(np.asarray(t, float) - self.t_ref) / self.tau)

    def approach(self, ic: str, t_0: float, sigma: float) -> Approach:
        """Start ``ic`` as an :class:`Approach` from ``t_0`` with sample noise ``sigma`` (for :func:`pair_trials`)."""
        return Approach(self.x_inf, float(self.mean(ic, t_0)), self.tau, sigma)


def pair_relaxation(series: dict, t_from: float = 0.0) -> PairRelaxation:
    """Fit two starts' approach to one steady state (:class:`PairRelaxation`): a common steady value and relaxation
    time, an amplitude per start, by least squares over the points at ``t >= t_from``.

    What a single start's rate test cannot see (:func:`continuation`), two starts from either side measure: how far
    each still is from the value they share, and how fast they close.  The standard errors take the points as
    independent (right for white noise: tests/test_steadiness.py); the R = 3, phibar = 0.5 pair's history
    residuals, every 40 time units, have lag-1 correlations of -0.24 and -0.69 (measured 2026-12-17), so they are
    not too small on that account.  A pair that is not converging to one value shows in ``split`` (the fit with one value
    per start), not in ``rms``: the one-value fit absorbs a difference into a longer tau.  A pair already level
    (no approach left to fit) has no tau: the fit raises rather than report one.

    Parameters
    ----------
    series : dict
        Exactly two initial conditions -> (t, x): times and values (e.g. the large grains' centre of mass history
        and samples, or the mean velocity).
    t_from : float
        The first time fitted (the early flow is not an exponential approach).

    Returns
    -------
    PairRelaxation

    Raises
    ------
    ValueError
        If there are not two starts, or a start has fewer than 4 finite points after ``t_from``.
    RuntimeError
        If the least-squares fit does not converge, its covariance is singular, or tau is not resolved by the
        points (it ends at its bound, or its standard error exceeds half of it).
    """
    if len(series) != 2:
        raise ValueError(f"series must hold exactly two starts, got {sorted(series)}")
    pts = {ic: _points(t, x, t_from, f"series[{ic!r}]") for ic, (t, x) in series.items()}
    ics = sorted(pts)
    t_ref = min(float(pts[ic][0].min()) for ic in ics)
    span = max(float(pts[ic][0].max()) for ic in ics) - t_ref

    def residuals(p):  # p = x_inf, a_0, a_1, tau[, split]: start 1's steady value is x_inf + split
        return np.concatenate([pts[ic][1] - (p[0] + (p[4] if i and len(p) > 4 else 0.0)
                                             + p[1 + i] * np.exp(-(pts[ic][0] - t_ref) / p[3]))
                               for i, ic in enumerate(ics)])

    late = np.mean([pts[ic][1][-max(2, len(pts[ic][1]) // 10):].mean() for ic in ics])
    start = [late] + [float(pts[ic][1][0] - late) for ic in ics] + [max(span, 1.0) / 3]
    common, p_common = _least_squares(residuals, start, 1e-3 * max(span, 1.0))
    if not p_common[3] <= common.x[3] / 2:
        raise RuntimeError(f"tau unresolved ({common.x[3]:.0f} +- {p_common[3]:.0f}): no approach left to fit")
    split, p_split = _least_squares(residuals, list(common.x) + [0.0], 1e-3 * max(span, 1.0))
    return PairRelaxation(x_inf=float(common.x[0]), x_inf_se=p_common[0], tau=float(common.x[3]), tau_se=p_common[3],
                          amplitude={ic: float(common.x[1 + i]) for i, ic in enumerate(ics)}, t_ref=t_ref,
                          rms=float(np.sqrt(np.mean(common.fun ** 2))), n=int(common.fun.size),
                          split=float(split.x[4]), split_se=p_split[4])


def approach_fit(t: np.ndarray, x: np.ndarray, t_0: float, t_from: float = 0.0,
                 sigma: float | None = None) -> Approach:
    """One start's relaxation, x(t) = x_inf + (x_0 - x_inf) exp(-(t - t_0) / tau), fitted by least squares over
    the points at ``t >= t_from``: a start's own :class:`Approach` (e.g. its mean velocity, which both starts
    approach from the same side, so :func:`pair_relaxation` does not apply).

    Parameters
    ----------
    t, x : ndarray
        Times and values (NaN ignored).
    t_0 : float
        The time ``x_0`` refers to (the start's first sample, for :func:`pair_trials`).
    t_from : float
        The first time fitted.
    sigma : float, optional
        The Approach's noise per sample (default: the fit's rms residual).

    Returns
    -------
    Approach

    Raises
    ------
    ValueError
        If fewer than 4 finite points are at ``t >= t_from``.
    RuntimeError
        If the fit fails or tau is not resolved (as :func:`pair_relaxation`).
    """
    t, x = _points(t, x, t_from, "t, x")
    span = max(float(t.max() - t.min()), 1.0)

    def residuals(p):  # p = x_inf, x_0 - x_inf, tau
        return x - (p[0] + p[1] * np.exp(-(t - t_0) / p[2]))

    late = float(x[-max(2, x.size // 10):].mean())
    fit, se = _least_squares(residuals, [late, float(x[0]) - late, span / 3], 1e-3 * span, tau=2)
    if not se[2] <= fit.x[2] / 2:
        raise RuntimeError(f"tau unresolved ({fit.x[2]:.0f} +- {se[2]:.0f}): no approach left to fit")
    rms = float(np.sqrt(np.mean(fit.fun ** 2)))
    return Approach(float(fit.x[0]), float(fit.x[0] + fit.x[1]), float(fit.x[2]), rms if sigma is None else sigma)


def projected_stop(t: np.ndarray, u: np.ndarray, z_com: np.ndarray, every: float, t_bound: float, n: int = 10,
                   reps: int = 200, seed: int = 0, judged: int | None = None) -> dict:
    """When the resampling rule (:func:`first_level_window`) will stop a run still sampling, given its samples so
    far: its velocity's relaxation fitted to them (:func:`approach_fit`; the centre of mass's too, else taken as
    level at its last ``n`` samples' mean), future samples drawn from the fits with their residual noise, the rule
    applied after each new sample, as the worker does (the windows already judged failed, so none ends before the
    first sample not yet judged).  A projection by a model: a velocity that relaxes more slowly later stops later than this says.

    Parameters
    ----------
    t, u, z_com : ndarray
        The samples' times, mean down-slope velocities and large-grain centres of mass, in order (>= ``n``).
    every : float
        Time between samples.
    t_bound : float
        The run's bound: as in the worker, its last sample is the first at or past it.
    n : int
        Samples per window.
    reps : int
        Trials, 1-10000.
    seed : int
        Seed of the noise.
    judged : int, optional
        How many samples the rule has judged (default all: the worker judges a window when its last sample is
        taken, before the next run chunk); no window ends before sample ``judged + 1``.  It may exceed the samples
        given: a start sampled on (``Steady.min_samples``) judges none before its ``min_samples``-th.

    Returns
    -------
    dict
        ``t_stop`` (10th, 50th and 90th percentile of the stop time among trials that stop), ``stopped`` (the
        fraction that stop before the bound), ``u`` and ``z_com`` (the fitted :class:`Approach`).

    Raises
    ------
    ValueError
        On fewer than ``n`` samples, ``reps`` out of range or more than 1000 samples to the bound.
    RuntimeError
        If the velocity's relaxation is not resolved by the samples.
    """
    t, u, z_com = (np.asarray(a, float).ravel() for a in (t, u, z_com))
    if not (t.shape == u.shape == z_com.shape and t.size >= n >= 4):
        raise ValueError(f"t, u, z_com must be one length >= n >= 4, got {t.size}, {u.size}, {z_com.size}, n = {n}")
    if not 1 <= reps <= 10_000:
        raise ValueError(f"reps must be within 1-10000, got {reps}")
    judged = t.size if judged is None else int(judged)
    if judged < 0:
        raise ValueError(f"judged must be >= 0, got {judged}")
    future = t[-1] + every * np.arange(1, max(int(np.ceil((t_bound - t[-1]) / every - 1e-9)), 0) + 1)
    if t.size + future.size > 1000:
        raise ValueError(f"every and t_bound give {t.size + future.size} samples; at most 1000")
    ua = approach_fit(t, u, t_0=t[0])
    try:
        za = approach_fit(t, z_com, t_0=t[0])
    except RuntimeError:  # level: no approach to fit
        za = Approach(float(z_com[-n:].mean()), float(z_com[-n:].mean()), 1.0, float(z_com[-n:].std(ddof=1)))
    ts = np.r_[t, future]
    rng = np.random.default_rng(seed)
    stops = np.full(reps, np.nan)
    for r in range(reps):
        uu = np.r_[u, ua.mean(future, t[0]) + ua.sigma * rng.standard_normal(future.size)]
        zz = np.r_[z_com, za.mean(future, t[0]) + za.sigma * rng.standard_normal(future.size)]
        last = first_level_window(ts, zz, uu, n, min_samples=judged + 1)
        if last is not None:
            stops[r] = ts[last]
    ok = np.isfinite(stops)
    q = np.percentile(stops[ok], [10, 50, 90]) if ok.any() else np.full(3, np.nan)
    return {"t_stop": tuple(float(v) for v in q), "stopped": float(ok.mean()), "u": ua, "z_com": za}


def relaxation_rows(ds, t_from: float = 2000.0, gap: float = 1.0, every: float = 100.0, n: int = 10) -> list[dict]:
    """:func:`pair_relaxation` of the large grains' centre of mass for each two-sided phibar of a profiles series,
    from what it records of each start (its flow-stage history, then its kept samples), and where that puts the
    pair's continuation.

    Heights are the series' own (above each start's base top, as its profiles and the certificate have them), so
    ``split`` includes any difference between the two bases' tops.

    Parameters
    ----------
    ds : xarray.Dataset
        A profiles series with an ``initial_condition`` dimension (``t_history``, ``z_com_history``, ``t_sample``,
        ``z_com``; NaN-padded).
    t_from : float
        The first flow time fitted.
    gap : float
        The distance between the two starts' windows (d^s) the projection asks for: by :func:`pair_trials` two
        level starts ~1 d^s apart are certified at most looks and 2 d^s apart at none (the cost page).
    every, n : float, int
        Time between samples and samples per window, which is also what one round of :func:`continuation` adds
        (the scene's ``Outputs.sample_every`` and ``n_samples``; the deep tier's by default).

    Returns
    -------
    list of dict
        Per phibar with two sampled starts: ``phibar``, ``note`` (empty, or why there is no fit: a pair already
        level has no relaxation to fit, and its other fields are then NaN or None), the fit's ``z_inf``,
        ``z_inf_se``, ``tau``, ``tau_se``, ``split``, ``split_se``, ``rms``, ``points``; ``t_stop`` and ``left``
        per start (its last sample's time and the fit's signed distance from ``z_inf`` there); ``gap_now``
        (between the fitted means of the two starts' last windows of ``n`` samples); ``rounds_to_gap`` (the first
        round, 0 = as they stand, whose windows' fitted means are within ``gap``; None beyond
        :data:`MAX_CONTINUATIONS`); ``fit`` (the :class:`PairRelaxation`, or None).
    """
    rows = []
    ics = [str(ic) for ic in ds.initial_condition.values]
    window = every * np.arange(-(n - 1), 1)  # a window's sample times before its last
    for pb in ds.phibar.values:
        series = {}
        for ic in ics:
            one = ds.sel(phibar=pb, initial_condition=ic)
            if np.isfinite(one.t_sample.values).any():
                series[ic] = (np.concatenate([one.t_history.values, one.t_sample.values]),
                              np.concatenate([one.z_com_history.values, one.z_com.values]))
        if len(series) != 2:
            continue
        t_stop = {ic: float(np.nanmax(one_t)) for ic, (one_t, _) in series.items()}
        row = {"phibar": float(pb), "note": "", "t_stop": t_stop}
        try:
            fit = pair_relaxation(series, t_from)
        except (ValueError, RuntimeError) as err:
            rows.append(row | {k: np.nan for k in ("z_inf", "z_inf_se", "tau", "tau_se", "split", "split_se",
                                                    "rms", "points", "gap_now")}
                        | {"note": f"no fit: {err}", "left": {}, "rounds_to_gap": None, "fit": None})
            continue
        a, b = sorted(series)
        apart = [abs(float(np.mean(fit.mean(a, t_stop[a] + k * n * every + window))
                           - np.mean(fit.mean(b, t_stop[b] + k * n * every + window))))
                 for k in range(MAX_CONTINUATIONS + 1)]  # the two windows' fitted means after k rounds
        rows.append(row | {"z_inf": fit.x_inf, "z_inf_se": fit.x_inf_se, "tau": fit.tau, "tau_se": fit.tau_se,
                           "split": fit.split, "split_se": fit.split_se, "rms": fit.rms, "points": fit.n,
                           "left": {ic: float(fit.mean(ic, t_stop[ic]) - fit.x_inf) for ic in series},
                           "gap_now": apart[0], "rounds_to_gap": next((k for k, d in enumerate(apart) if d <= gap),
                                                                        None), "fit": fit})
    return rows


def _points(t, x, t_from: float, name: str) -> tuple[np.ndarray, np.ndarray]:
    """The finite (t, x) points at ``t >= t_from`` of a relaxation fit; at least 4, else ValueError naming ``name``."""
    t, x = np.asarray(t, float).ravel(), np.asarray(x, float).ravel()
    if t.shape != x.shape:
        raise ValueError(f"{name}: t and x differ in length ({t.size}, {x.size})")
    keep = np.isfinite(t) & np.isfinite(x) & (t >= t_from)
    if keep.sum() < 4:
        raise ValueError(f"{name} has {int(keep.sum())} finite points at t >= t_from = {t_from}; need 4")
    return t[keep], x[keep]


def _least_squares(residuals, start: list, tau_min: float, tau: int = 3):
    """scipy's least squares with tau (parameter number ``tau``) >= ``tau_min``, checked: (the result, standard
    errors of the parameters from its Jacobian)."""
    from scipy.optimize import least_squares

    lower = [-np.inf] * len(start)
    lower[tau] = tau_min
    start[tau] = max(start[tau], tau_min)
    fit = least_squares(residuals, start, x_scale="jac", bounds=(lower, np.inf))
    if not fit.success:
        raise RuntimeError(f"the relaxation fit did not converge: {fit.message}")
    if fit.active_mask[tau] != 0:
        raise RuntimeError(f"the relaxation fit's tau ends at its bound ({tau_min:g}): no approach resolved")
    dof = fit.fun.size - len(start)
    jtj = fit.jac.T @ fit.jac
    if dof < 1 or not np.isfinite(jtj).all() or np.linalg.cond(jtj) > 1e14:
        raise RuntimeError("the relaxation fit's covariance is singular (tau unresolved by the points' span)")
    cov = np.linalg.inv(jtj) * float(fit.fun @ fit.fun) / dof
    return fit, [float(v) for v in np.sqrt(np.diag(cov))]


def stopping_trials(u: Approach, z: Approach, t_0: float = 0.0, n: int = 10, every: float = 100.0,
                    t_end: float = 5000.0, reps: int = 500, seed: int = 0) -> dict:
    """The operating characteristic of the resampling rule (:func:`first_level_window`) on relaxing runs: what it
    lets through when it stops.

    Each trial samples u and z every ``every`` time units from ``t_0`` to ``t_end`` with fresh noise, applies the
    rule, and at the window it stops on records the **true** (noise-free) change of the mean velocity over the
    window (a fraction of its mean), of the centre of mass over the window, and how far the centre of mass still is
    from its steady value at the window's end.

    Parameters
    ----------
    u, z : Approach
        Mean down-slope velocity and large-grain centre of mass of the modelled run.
    t_0 : float
        Time of the first sample.
    n : int
        Samples per window.
    every : float
        Time between samples.
    t_end : float
        The last sample's time (the run's bound); at most 1000 samples.
    reps : int
        Trials, 1-100000.
    seed : int
        Seed of the noise.

    Returns
    -------
    dict
        Arrays over the trials: ``stopped`` (bool), ``t_stop`` (window end), ``u_drift`` (signed, relative to the
        window's mean velocity), ``u_left`` (how far the velocity still is from its steady value at the window's end,
        relative to it), ``z_drift`` (d^s), ``z_left`` (d^s); NaN where the rule never stopped.
    """
    if not every > 0:
        raise ValueError(f"every must be > 0, got {every}")
    for name, a in (("u", u), ("z", z)):
        if not (a.tau > 0 and a.sigma >= 0):
            raise ValueError(f"{name} needs tau > 0 and sigma >= 0, got tau = {a.tau}, sigma = {a.sigma}")
    if not t_end >= t_0:
        raise ValueError(f"t_end must be >= t_0, got {t_end} < {t_0}")
    if (t_end - t_0) / every > 1000:
        raise ValueError(f"t_0, t_end and every give more than 1000 samples ({(t_end - t_0) / every:.0f})")
    ts = t_0 + every * np.arange(int(np.floor((t_end - t_0) / every + 1e-9)) + 1)
    if not 1 <= reps <= 100_000:
        raise ValueError(f"reps must be within 1-100000, got {reps}")
    if not n <= len(ts) <= 1000:
        raise ValueError(f"t_0, t_end and every give {len(ts)} samples; need {n}-1000")
    rng = np.random.default_rng(seed)
    um, zm = u.mean(ts, t_0), z.mean(ts, t_0)
    out = {k: np.full(reps, np.nan) for k in ("t_stop", "u_drift", "u_left", "z_drift", "z_left")}
    for r in range(reps):
        last = first_level_window(ts, zm + z.sigma * rng.standard_normal(len(ts)),
                                  um + u.sigma * rng.standard_normal(len(ts)), n)
        if last is None:
            continue
        w = slice(last - n + 1, last + 1)
        out["t_stop"][r] = ts[last]
        out["u_drift"][r] = (um[w][-1] - um[w][0]) / np.mean(um[w])
        out["u_left"][r] = abs(um[last] - u.x_inf) / abs(u.x_inf)
        out["z_drift"][r] = zm[w][-1] - zm[w][0]
        out["z_left"][r] = abs(zm[last] - z.x_inf)
    return {"stopped": np.isfinite(out["t_stop"])} | out


def shift_resolution(samples: np.ndarray, z: np.ndarray, shifts, k: float = K_SIGMA) -> list[dict]:
    """How large a disagreement between two starts :func:`agreement` catches, from one start's own samples: its
    sampled profiles against the same profiles moved up rigidly by each shift.

    The two sets share their noise, so their chi is the shift's alone; two independent starts measured alike add
    their noise, chi^2 ~ 1 + chi_shift^2, and are expected certified when that is <= k^2.  That holds when the
    noise is correlated over more than the shift, as in coarse-grained profiles (width c): checked against
    independent noisy pairs with c = 2.4 d^s, within 25 % (tests/test_steadiness.py); for white noise it overstates
    chi.  A rigid shift stands in for a relaxing start's residue, which is a change of shape.

    Parameters
    ----------
    samples : ndarray
        Sampled profiles (n_samples, n_z) on the heights ``z``.
    z : ndarray
        Heights (d^s), increasing.
    shifts : iterable of float
        Rigid shifts (d^s).
    k : float
        Standard errors that count as within the noise.

    Returns
    -------
    list of dict
        Per shift: ``shift``, ``max_abs_diff``, ``noise``, ``chi_shift``, ``chi_two_starts``, ``certified``.
    """
    s, z = np.asarray(samples, float), np.asarray(z, float)
    if s.ndim != 2 or s.shape[1] != len(z):
        raise ValueError(f"samples must be (n_samples, len(z)), got {s.shape} for {len(z)} heights")
    rows = []
    for dz in shifts:
        moved = np.array([np.interp(z - dz, z, row, left=np.nan, right=np.nan) for row in s])
        ag = agreement(s, moved, k)
        chi_two = float(np.sqrt(1 + ag.chi**2))
        rows.append({"shift": float(dz), "max_abs_diff": ag.max_abs_diff, "noise": ag.noise, "chi_shift": ag.chi,
                     "chi_two_starts": chi_two, "certified": chi_two <= k})
    return rows


def _shifted(profile: np.ndarray, z: np.ndarray, dz: np.ndarray) -> np.ndarray:
    """``profile`` moved up rigidly by each of ``dz`` (rows), NaN where it leaves the grid."""
    return np.array([np.interp(z - d, z, profile, left=np.nan, right=np.nan) for d in dz])


def _cg_noise(rng: np.random.Generator, rows: int, sd: np.ndarray, dz: float, c: float) -> np.ndarray:
    """``rows`` noise profiles with standard deviation ``sd`` per height, correlated as coarse-grained fields of
    width ``c`` are: white noise smoothed by the Gaussian of (B1) (standard deviation c), scaled to unit variance."""
    from scipy.ndimage import gaussian_filter1d

    unit = gaussian_filter1d(np.eye(1, 8 * int(np.ceil(c / dz)) + 1, 4 * int(np.ceil(c / dz)))[0], c / dz,
                             mode="constant")
    smooth = gaussian_filter1d(rng.standard_normal((rows, len(sd))), c / dz, axis=1, mode="reflect")
    return smooth / np.sqrt(np.sum(unit**2)) * sd


def pair_summary(first: dict, sampled_on: dict) -> dict:
    """The cost page's row for :func:`pair_trials`: ``first`` run with ``rounds=0``, ``sampled_on`` with the most
    rounds (same models and seed).

    Parameters
    ----------
    first, sampled_on : dict
        :func:`pair_trials` results without and with sampling on.

    Returns
    -------
    dict
        ``certified at the first look``, ``certified within 1 round``, ``certified within 3 rounds`` (fractions of
        trials), ``rounds when certified, median``, ``gap when certified, median d^s``, ``further start from steady
        when certified, median d^s`` and ``later window end, median`` (NaN where none is certified or judged).
    """
    c = sampled_on["certified"]

    def median(a):
        return float(np.nanmedian(a[c])) if c.any() else float("nan")

    return {"certified at the first look": float(first["certified"].mean()),
            "certified within 1 round": float(np.mean(c & (sampled_on["rounds"] <= 1))),
            "certified within 3 rounds": float(c.mean()), "rounds when certified, median": median(sampled_on["rounds"]),
            "gap when certified, median d^s": median(sampled_on["gap"]),
            "further start from steady when certified, median d^s": median(sampled_on["worst_left"]),
            "later window end, median": float(np.nanmedian(sampled_on["t_stop"]))
            if np.isfinite(sampled_on["t_stop"]).any() else float("nan")}


def pair_trials(z_a: Approach, z_b: Approach, samples: np.ndarray, z: np.ndarray, t_0: float, t_end: float,
                c: float, u_a: Approach | None = None, u_b: Approach | None = None, n: int = 10, every: float = 100.0,
                rounds: int = MAX_CONTINUATIONS, reps: int = 200, seed: int = 0, k: float = K_SIGMA,
                t_0_b: float | None = None) -> dict:
    """The operating characteristic of the pair rule: two starts stopped each by the resampling rule
    (:func:`first_level_window`: the centre of mass and, given ``u_a`` and ``u_b``, the mean velocity, as the worker
    does), judged by :func:`certificate`, and sampled on (:func:`continuation`) while they are not certified, at most
    ``rounds`` times.

    Each start's large-grain centre of mass (and velocity) follows its :class:`Approach` with fresh noise per trial;
    its profiles are a measured steady profile (the mean of ``samples``) moved up rigidly by the centre of mass's
    true distance from ``z_a.x_inf``, plus fresh noise with the spread of ``samples`` at each height (smoothed over
    4 c), correlated over the coarse-graining width ``c`` (white noise smoothed by the Gaussian of (B1)).  Against
    independent noisy pairs (tests/test_steadiness.py) its rate of certifying pairs 1 and 1.5 d^s apart is within
    ~0.15, either way depending on the ten samples (the spread is estimated from them, as it is for the real starts).  The rigid
    shift stands in for a relaxing start's residue, which is a change of shape; the spread of a window that still
    drifts includes its drift.  As in the worker, a start's bound moves with its ``min_samples``: the last sample
    it may take is at ``t_end`` plus the samples it was asked for beyond ``n``.

    Parameters
    ----------
    z_a, z_b : Approach
        The two starts' centre of mass (d^s); a pair with different ``x_inf`` reached different states (a null).
    samples : ndarray
        Measured sampled profiles (n_samples >= 4, len(z)) of one start: the steady profile and its noise.
    z : ndarray
        Heights (d^s), increasing.
    t_0, t_end : float
        Times of the first sample (of start a; of both without ``t_0_b``) and of the bound (the last sample a start
        not sampled on may take).  Each start's :class:`Approach` models start from its own first sample.
    c : float
        Coarse-graining width of the profiles (d^s), > 0.
    u_a, u_b : Approach, optional
        The two starts' mean down-slope velocity; both or neither.
    n : int
        Samples per window.
    every : float
        Time between samples.
    rounds : int
        The most times the pair is sampled on (0-:data:`MAX_CONTINUATIONS`).
    reps : int
        Trials, 1-10000.
    seed : int
        Seed of the noise.
    k : float
        Standard errors that count as within the noise.
    t_0_b : float, optional
        Start b's first sample, when its detector fired at another time than start a's.

    Returns
    -------
    dict
        Arrays over the trials: ``certified`` (bool), ``bound`` (a start reached its bound: not certified),
        ``rounds`` (times sampled on), and at the last judgement ``gap`` (the true distance between the two starts'
        centres of mass at their windows' ends, d^s), ``mean_left`` (how far the mean of the two still is from
        ``z_a.x_inf``), ``worst_left`` (the further start's distance) and ``t_stop`` (the later window end); NaN where
        the pair was never judged.
    """
    s, z = np.asarray(samples, float), np.asarray(z, float)
    if s.ndim != 2 or s.shape[1] != len(z) or s.shape[0] < 4:
        raise ValueError(f"samples must be (>= 4, len(z)), got {s.shape} for {len(z)} heights")
    if not 0 <= rounds <= MAX_CONTINUATIONS:
        raise ValueError(f"rounds must be within 0-{MAX_CONTINUATIONS}, got {rounds}")
    if not 1 <= reps <= 10_000:
        raise ValueError(f"reps must be within 1-10000, got {reps}")
    t0 = {"a": float(t_0), "b": float(t_0 if t_0_b is None else t_0_b)}
    if not (every > 0 and t_end >= max(t0.values()) and n >= 4):
        raise ValueError(f"need every > 0, t_end >= t_0 (and t_0_b) and n >= 4, got {every}, {t0}-{t_end}, {n}")
    # samples up to the bound of a start not sampled on, and room for the bound to move with min_samples
    n_base = {i: int(np.floor((t_end - t0[i]) / every + 1e-9)) + 1 for i in t0}
    n_all = {i: n_base[i] + (rounds + 1) * n for i in t0}
    if not n <= min(n_base.values()) or max(n_all.values()) > 1000:
        raise ValueError(f"t_0, t_end and every give {min(n_base.values())} samples (+ {(rounds + 1) * n} for "
                         f"sampling on); need {n} to 1000 in all")
    dz = np.diff(z)
    if not (c > 0 and len(z) > 1 and np.allclose(dz, dz[0]) and dz[0] > 0):
        raise ValueError(f"need c > 0 and a uniform, increasing z, got c = {c}")
    if (u_a is None) != (u_b is None):
        raise ValueError("give both starts' velocity models (u_a, u_b) or neither")
    models = {"a": (z_a, u_a), "b": (z_b, u_b)}
    for name, (zm, um) in models.items():
        for a in (zm, um):
            if a is not None and not (a.tau > 0 and a.sigma >= 0):
                raise ValueError(f"start {name} needs tau > 0 and sigma >= 0, got tau = {a.tau}, sigma = {a.sigma}")
    ts = {i: t0[i] + every * np.arange(n_all[i]) for i in t0}
    from scipy.ndimage import gaussian_filter1d

    # the noise's spread per height, smoothed over 4 c: ten samples fix it only to ~+-25 % per coarse-grained cell
    steady, sd = s.mean(axis=0), np.sqrt(gaussian_filter1d(s.var(axis=0, ddof=1), 4 * c / dz[0], mode="nearest"))
    true = {i: zm.mean(ts[i], t0[i]) for i, (zm, _) in models.items()}
    vel = {i: None if um is None else um.mean(ts[i], t0[i]) for i, (_, um) in models.items()}
    rng = np.random.default_rng(seed)
    out = {key: np.full(reps, np.nan) for key in ("gap", "mean_left", "worst_left", "t_stop")}
    certified, at_bound, n_rounds = np.zeros(reps, bool), np.zeros(reps, bool), np.zeros(reps, int)
    for r in range(reps):
        zc = {i: true[i] + models[i][0].sigma * rng.standard_normal(n_all[i]) for i in models}
        uc = {i: None if vel[i] is None else vel[i] + models[i][1].sigma * rng.standard_normal(n_all[i])
              for i in models}
        prof = {i: _shifted(steady, z, true[i] - z_a.x_inf) + _cg_noise(rng, n_all[i], sd, dz[0], c) for i in models}
        need = {i: 0 for i in models}
        for rnd in range(rounds + 1):
            limit = {i: n_base[i] + max(0, need[i] - n) for i in models}  # samples up to the start's bound
            last = {i: first_level_window(ts[i][:limit[i]], zc[i][:limit[i]],
                                          None if uc[i] is None else uc[i][:limit[i]], n, need[i]) for i in models}
            if any(v is None for v in last.values()):
                at_bound[r] = True  # a start reached its bound: not sampled on, not certified
                break
            w = {i: slice(last[i] - n + 1, last[i] + 1) for i in models}
            cert = certificate({i: (prof[i][w[i]], ts[i][w[i]], zc[i][w[i]])
                                + (() if uc[i] is None else (uc[i][w[i]],)) for i in models}, k=k)
            d = {i: true[i][last[i]] - z_a.x_inf for i in models}
            out["gap"][r], out["mean_left"][r] = abs(d["a"] - d["b"]), abs(d["a"] + d["b"]) / 2
            out["worst_left"][r] = max(abs(d["a"]), abs(d["b"]))
            out["t_stop"][r] = max(ts[i][last[i]] for i in models)
            n_rounds[r] = rnd
            if cert["certified"] or rnd == rounds:
                certified[r] = cert["certified"]
                break
            need = {i: last[i] + 1 + n for i in models}  # continuation: n more samples than each start had
    return {"certified": certified, "bound": at_bound, "rounds": n_rounds} | out
