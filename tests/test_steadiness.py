"""The steady-state gate and the agreement test discriminate: they pass stationary noise and reject a drift or
an offset larger than the noise (the nulls they must reject)."""

import numpy as np
import pytest

from bidiseg import steadiness
from bidiseg.dem import products

rng = np.random.default_rng(3)
Z = np.linspace(0, 1, 200)
PROFILE = 0.5 + 0.3 * np.cos(np.pi * Z)


def samples(n=10, noise=0.02, offset=0.0, drift=0.0):
    k = np.arange(n)[:, None]
    return PROFILE + offset + drift * k / (n - 1) + noise * rng.standard_normal((n, len(Z)))


def test_same_process_agrees_and_an_offset_of_several_sigma_does_not():
    assert steadiness.agreement(samples(), samples()).agree
    se = 0.02 / np.sqrt(10) * np.sqrt(2)
    off = steadiness.agreement(samples(), samples(offset=4 * se))
    assert not off.agree and off.max_abs_diff > 3 * se
    # and the chi of same-process pairs is about 1
    chis = [steadiness.agreement(samples(), samples()).chi for _ in range(20)]
    assert 0.8 < np.mean(chis) < 1.2


def test_the_gate_rarely_rejects_stationary_runs():
    t = np.arange(10) * 100.0
    passed = [steadiness.rate_test(samples(), t, 20 + 0.3 * rng.standard_normal(10)).steady for _ in range(200)]
    assert np.mean(passed) > 0.95


def test_rate_test_passes_a_stationary_run_and_rejects_a_drifting_one():
    t = np.arange(10) * 100.0
    flat = 20 + 0.3 * rng.standard_normal(10)
    assert steadiness.rate_test(samples(), t, flat).steady
    rising = flat + 0.01 * t  # 9 d^s over the window
    r = steadiness.rate_test(samples(), t, rising)
    assert not r.steady and r.com_drift == pytest.approx(9.0, abs=1.5)
    # a profile that keeps changing fails through the halves even with a flat centre of mass
    assert not steadiness.rate_test(samples(drift=0.1), t, flat).steady


def test_an_accelerating_flow_with_a_steady_phi_s_is_not_steady():
    """The flow-stage detector's null: a flow accelerating at a constant 0.015 (g d^s)^(1/2) per time unit passes
    its 3 %-per-200-units test once u > 100; the rate test rejects it through the samples' mean velocity."""
    t = np.arange(10) * 100.0
    com = 20 + 0.3 * rng.standard_normal(10)
    steady_u = 100 + 0.5 * rng.standard_normal(10)
    accelerating = steady_u + 0.015 * t  # 13.5 over the window
    assert steadiness.rate_test(samples(), t, com, u_mean=steady_u).steady
    r = steadiness.rate_test(samples(), t, com, u_mean=accelerating)
    assert not r.steady and r.u_drift == pytest.approx(0.135 / 1.07, abs=0.02)
    # velocities not stored: judged as before, and the drift is NaN
    legacy = steadiness.rate_test(samples(), t, com, u_mean=np.full(10, np.nan))
    assert legacy.steady and np.isnan(legacy.u_drift)
    cert = steadiness.certificate({"small_on_top": (samples(), t, com, accelerating),
                                   "large_on_top": (samples(), t, com, steady_u)})
    assert not cert["certified"] and not cert["rate_tests"]["small_on_top"]["steady"]
    assert cert["rate_tests"]["large_on_top"]["steady"]
    passed = [steadiness.rate_test(samples(), t, com, u_mean=100 + 0.27 * rng.standard_normal(10)).steady
              for _ in range(200)]
    assert np.mean(passed) > 0.95  # stationary velocities with the deep runs' sample noise (0.13-0.27 %) rarely fail


def test_the_velocity_test_bounds_the_drift_not_its_significance():
    """Equivalence, not significance (steadiness.U_DRIFT_TOL): a precisely measured flow drifting 0.5 % over the
    window passes (a significance test rejects it: the drift is 20 of its errors); one too noisy to bound its drift
    fails although it is stationary; the deep R = 6, phibar = 0.5 run's measured samples (session 9: 84.03-87.74 at
    t = 1600-2080, +0.75 per 100 time units) fail."""
    t = np.arange(10) * 100.0
    precise = 100 + 0.0005 * t + 0.01 * rng.standard_normal(10)
    du, se, ok = steadiness.velocity_drift(t, precise)
    assert ok and abs(du) > 10 * se
    noisy = 100 + 3.0 * rng.standard_normal(10)  # 3 % noise: the drift's 99 % error is ~10 %
    assert not steadiness.velocity_drift(t, noisy)[2]
    t6 = np.array([1600.0, 1680.0, 1800.0, 1880.0, 2000.0, 2080.0])
    u6 = np.array([84.03, 84.69, 85.61, 86.24, 86.89, 87.74])
    du6, _, ok6 = steadiness.velocity_drift(t6, u6)
    assert not ok6 and du6 == pytest.approx(0.041, abs=0.003)
    flat = 20 + 0.3 * rng.standard_normal(10)
    assert steadiness.drift_test(t, flat, precise)["steady"] and not steadiness.drift_test(t, flat, noisy)["steady"]
    assert not steadiness.drift_test(t, flat + 0.01 * t, precise)["steady"]
    # no velocities stored (all NaN): the centre of mass decides; one sample's velocity unknown: not steady
    assert steadiness.drift_test(t, flat, np.full(10, np.nan))["steady"]
    gap = steadiness.drift_test(t, flat, np.where(np.arange(10) == 4, np.nan, precise))
    assert not gap["steady"] and steadiness.held_by(gap, 10) == {"velocity": "unknown at 1 of 10 samples"}


def test_certificate_needs_two_starts_that_agree():
    t = np.arange(10) * 100.0
    com = 20 + 0.3 * rng.standard_normal(10)
    one = steadiness.certificate({"small_on_top": (samples(), t, com)})
    assert not one["certified"] and "one initial condition" in one["reason"]
    two = steadiness.certificate({"small_on_top": (samples(), t, com), "large_on_top": (samples(), t, com)})
    assert two["certified"] and two["initial_conditions"] == ["large_on_top", "small_on_top"]
    apart = steadiness.certificate({"small_on_top": (samples(), t, com), "large_on_top": (samples(offset=0.1), t, com)})
    assert not apart["certified"] and apart["max_abs_delta_phi_s"] > 0.05


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="n_samples"):
        steadiness.time_average(np.zeros((1, 5)))
    with pytest.raises(ValueError, match="grids"):
        steadiness.agreement(np.zeros((3, 5)), np.zeros((3, 6)))
    with pytest.raises(ValueError, match="points"):
        steadiness.com_drift(np.arange(3.0), np.arange(3.0))


def test_flow_quality_on_a_bagnold_profile():
    z = np.linspace(0, 100, 1001)
    u = 1 - (1 - z / 100) ** 1.5
    q = products.flow_quality(z, np.full_like(z, 0.58), u, 100.0)
    assert q["bulk_Phi"] == pytest.approx(0.58) and q["slip"] == pytest.approx(0.0, abs=1e-12)
    q2 = products.flow_quality(z, np.full_like(z, 0.58), u + 0.1, 100.0)
    assert q2["slip"] == pytest.approx(0.1 / (1 - 0.05**1.5 + 0.1))


# the deep R = 3, phibar = 0.5 small-on-top run's 16 samples (session 9, run dir of key 7c580d87d06856eb): flow time,
# mass-weighted mean down-slope velocity, large-grain centre of mass; the worker stopped on samples 6-15
R3_T = np.array([4560, 4640, 4760, 4840, 4960, 5040, 5160, 5240, 5360, 5440, 5560, 5640, 5760, 5840, 5960, 6040.0])
R3_U = np.array([94.62, 94.85, 95.16, 94.98, 95.87, 96.29, 96.48, 96.89, 97.06, 97.38, 97.66, 97.70, 97.36, 97.41,
                 97.59, 97.68])
R3_Z = np.array([59.85, 59.91, 59.32, 59.63, 60.17, 59.72, 60.39, 60.79, 60.17, 60.26, 60.42, 60.21, 61.11, 60.93,
                 60.47, 61.28])


def test_the_offline_stopping_rule_stops_where_the_worker_did():
    assert steadiness.first_level_window(R3_T, R3_Z, R3_U) == 15
    assert steadiness.first_level_window(R3_T[:15], R3_Z[:15], R3_U[:15]) is None
    # the centre of mass alone (no velocities) was level from the first window on
    assert steadiness.first_level_window(R3_T, R3_Z) == 9
    with pytest.raises(ValueError, match="n must be"):
        steadiness.first_level_window(R3_T, R3_Z, n=3)
    with pytest.raises(ValueError, match="one length"):
        steadiness.first_level_window(R3_T, R3_Z, R3_U[:-1])
    # over all 16 samples the centre of mass still rises: 0.09 +- 0.02 d^s per 100 time units (the cost page)
    drift, se, _ = steadiness.com_drift(R3_T, R3_Z)
    span = (R3_T[-1] - R3_T[0]) / 100
    assert (round(drift / span, 2), round(se / span, 2)) == (0.09, 0.02) and drift > 5 * se


# models of the two deep phibar = 0.5 runs' samples (exponential fits to their sample series; noise per sample)
R3_MODEL = dict(u=steadiness.Approach(98.83, 94.62, 1040.0, 0.27), z=steadiness.Approach(61.5, 59.85, 1390.0, 0.34),
                t_0=4560.0, t_end=9000.0)
R6_MODEL = dict(u=steadiness.Approach(94.6, 84.0, 650.0, 0.18), z=steadiness.Approach(48.9, 49.0, 463.0, 0.2),
                t_0=1600.0, t_end=6000.0)


@pytest.mark.parametrize("model", [R3_MODEL, R6_MODEL], ids=["R3", "R6"])
def test_looking_after_every_sample_rarely_stops_on_a_velocity_drift_above_the_tolerance(model):
    """Sequential looks are many chances to stop early: at the measured noise, the window the rule stops on drifts
    by more than U_DRIFT_TOL in truth in < 2 % of trials, and every trial stops before the bound."""
    r = steadiness.stopping_trials(**model, reps=150, seed=2)
    assert r["stopped"].all()
    assert np.mean(abs(r["u_drift"]) > steadiness.U_DRIFT_TOL) < 0.02
    assert np.median(r["u_drift"]) > 0.003  # it does stop while the flow still accelerates a little (by design)


def test_a_flow_too_noisy_or_still_accelerating_is_not_stopped():
    noisy = dict(R6_MODEL, u=steadiness.Approach(94.6, 84.0, 650.0, 3.0))  # 3 % noise: the drift cannot be bounded
    assert np.mean(steadiness.stopping_trials(**noisy, reps=100, seed=3)["stopped"]) < 0.05
    linear = dict(R6_MODEL, u=steadiness.Approach(1e6, 84.0, 3.8e8, 0.18))  # +2.35 per 900 time units (2.8 % at 84)
    assert not steadiness.stopping_trials(**linear, reps=50, seed=4)["stopped"].any()


def test_the_window_cannot_see_a_slow_centre_of_mass_so_a_certificate_needs_the_second_start():
    """The rule's centre-of-mass part is a significance test: with 10 samples at the R = 3 noise it resolves only
    ~1.1 d^s over the window, so a centre of mass relaxing with tau = 4000 is stopped on while still ~2.7 d^s from
    its steady value (stopping is set by the velocity).  That is why one start is never certified: the other start,
    approaching from the other side, must agree with it (steadiness.certificate)."""
    slow = dict(R3_MODEL, z=steadiness.Approach(64.0, 59.85, 4000.0, 0.34))
    r = steadiness.stopping_trials(**slow, reps=100, seed=5)
    assert r["stopped"].all() and np.median(r["z_left"]) > 2.0
    fast = steadiness.stopping_trials(**R3_MODEL, reps=100, seed=5)
    assert np.median(fast["z_left"]) < 1.0


def test_stopping_trials_refuse_unbounded_work():
    with pytest.raises(ValueError, match="reps"):
        steadiness.stopping_trials(**R6_MODEL, reps=10**6)
    with pytest.raises(ValueError, match="samples"):
        steadiness.stopping_trials(**dict(R6_MODEL, t_end=1e7))
    with pytest.raises(ValueError, match="every"):
        steadiness.stopping_trials(**R6_MODEL, every=0.0)
    with pytest.raises(ValueError, match="u needs tau"):
        steadiness.stopping_trials(**dict(R6_MODEL, u=steadiness.Approach(94.6, 84.0, 0.0, 0.18)))
    with pytest.raises(ValueError, match="t_end"):
        steadiness.stopping_trials(**dict(R6_MODEL, t_end=0.0))


def test_the_shift_resolution_predicts_what_two_independent_starts_give():
    """steadiness.shift_resolution judges a rigid shift from one start's samples (shared noise, chi^2 ~ 1 + chi_shift^2
    for two starts); checked against the independent reference: two independently noisy sample sets, one shifted,
    with noise correlated over the coarse-graining width (c = 2.4 d^s, as the deep profiles'): within 25 %."""
    z = np.linspace(0, 100, 1001)
    base = 0.5 + 0.45 * np.tanh((60 - z) / 8)  # a segregated profile: small grains below z ~ 60
    kernel = np.exp(-0.5 * (np.arange(-60, 61) * 0.1 / 2.4) ** 2)
    kernel /= np.sqrt(np.sum(kernel**2))

    def noisy(shift):
        noise = [np.convolve(rng.standard_normal(len(z) + 120), kernel, "valid") for _ in range(10)]
        return np.interp(z - shift, z, base)[None, :] + 0.03 * np.array(noise)

    rows = {r["shift"]: r for r in steadiness.shift_resolution(noisy(0.0), z, (0.0, 0.5, 1.0, 2.0, 3.0))}
    assert rows[0.0]["chi_shift"] == 0 and rows[0.0]["certified"]  # the null: no shift, always certified
    assert not rows[3.0]["certified"]
    for dz in (0.5, 1.0, 2.0, 3.0):
        chis = [steadiness.agreement(noisy(0.0), noisy(dz)).chi for _ in range(30)]
        assert rows[dz]["chi_two_starts"] == pytest.approx(np.mean(chis), rel=0.25), dz
    with pytest.raises(ValueError, match="samples must be"):
        steadiness.shift_resolution(noisy(0.0)[:, :-1], z, (1.0,))


def _segregated_samples(n=10, seed=3):
    """Ten coarse-grained-like sampled profiles of one steady state: small grains below z ~ 60, noise 0.03
    correlated over c = 2.4 d^s."""
    z = np.linspace(0, 100, 401)
    base = 0.5 + 0.45 * np.tanh((60 - z) / 8)
    kernel = np.exp(-0.5 * (np.arange(-30, 31) * 0.25 / 2.4) ** 2)
    kernel /= np.sqrt(np.sum(kernel**2))
    r = np.random.default_rng(seed)
    return z, base[None, :] + 0.03 * np.array([np.convolve(r.standard_normal(len(z) + 60), kernel, "valid")
                                                for _ in range(n)])


def test_the_pair_rule_certifies_one_state_and_refuses_two():
    """steadiness.pair_trials: two starts already at one steady state are certified at the first look (the
    agreement's 2-sigma acceptance); the null, two starts at steady states 3 d^s apart, is never certified, however
    often it is sampled on."""
    from bidiseg.steadiness import Approach, pair_trials

    z, smp = _segregated_samples()
    one = Approach(60.0, 60.0, 1000.0, 0.3)
    r = pair_trials(one, one, smp, z, 0.0, 4000.0, 2.4, rounds=0, reps=100, seed=1)
    assert r["certified"].mean() > 0.85 and not r["bound"].any()
    apart = pair_trials(one, Approach(63.0, 63.0, 1000.0, 0.3), smp, z, 0.0, 4000.0, 2.4, rounds=3, reps=100, seed=1)
    assert not apart["certified"].any() and np.all(apart["rounds"] == 3) and np.allclose(apart["gap"], 3.0)


@pytest.mark.parametrize("seed", [3, 4, 7])
def test_the_pair_model_certifies_as_often_as_independent_noisy_pairs(seed):
    """The independent reference for pair_trials' noise model: two sets of ten profiles with fresh noise correlated
    over c = 2.4 d^s, one moved rigidly by 0, 1 and 1.5 d^s, judged by the certificate, against pair_trials built
    from one such set of ten samples: the rates of certifying agree within 0.15."""
    from bidiseg.steadiness import Approach, pair_trials

    z, smp = _segregated_samples(seed=seed)
    base = 0.5 + 0.45 * np.tanh((60 - z) / 8)
    kernel = np.exp(-0.5 * (np.arange(-30, 31) * 0.25 / 2.4) ** 2)
    kernel /= np.sqrt(np.sum(kernel**2))
    rng = np.random.default_rng(5)

    def noisy(shift):
        noise = [np.convolve(rng.standard_normal(len(z) + 60), kernel, "valid") for _ in range(10)]
        return np.interp(z - shift, z, base)[None, :] + 0.03 * np.array(noise)

    t = np.arange(10) * 100.0
    for dz in (0.0, 1.0, 1.5):
        ref = np.mean([steadiness.certificate({"a": (noisy(0.0), t, 60 + 0.3 * rng.standard_normal(10)),
                                               "b": (noisy(dz), t, 60 + dz + 0.3 * rng.standard_normal(10))})["certified"]
                       for _ in range(200)])
        got = pair_trials(Approach(60.0, 60.0, 1e3, 0.3), Approach(60 + dz, 60 + dz, 1e3, 0.3), smp, z, 0.0, 900.0, 2.4,
                          rounds=0, reps=200, seed=1)["certified"].mean()
        assert abs(got - ref) <= 0.15, (dz, got, ref)


def test_sampling_a_relaxing_pair_on_certifies_it_closer_to_steady():
    """Two starts relaxing from either side (tau = 1500, 2 d^s each side) stop on their own windows still apart;
    sampled on, they are certified, and nearer the steady state than at their first stop.  The mutation check: with
    no rounds allowed, fewer are certified.  With a velocity still rising on both, each start stops later (as the
    worker's rule does) and nearer steady."""
    from bidiseg.steadiness import Approach, pair_trials

    z, smp = _segregated_samples()
    lo, hi = Approach(60.0, 58.0, 1500.0, 0.3), Approach(60.0, 62.0, 1500.0, 0.3)
    first = pair_trials(lo, hi, smp, z, 0.0, 6000.0, 2.4, rounds=0, reps=100, seed=2)
    more = pair_trials(lo, hi, smp, z, 0.0, 6000.0, 2.4, rounds=3, reps=100, seed=2)
    assert more["certified"].mean() > first["certified"].mean() + 0.3
    assert np.nanmedian(more["worst_left"][more["certified"]]) < np.nanmedian(first["worst_left"])
    u = Approach(100.0, 90.0, 1500.0, 0.2)
    slow = pair_trials(lo, hi, smp, z, 0.0, 6000.0, 2.4, u_a=u, u_b=u, rounds=0, reps=100, seed=2)
    assert np.nanmedian(slow["t_stop"]) > np.nanmedian(first["t_stop"]) + 500
    assert np.nanmedian(slow["worst_left"]) < np.nanmedian(first["worst_left"])
    for kw, match in (({"rounds": 4}, "rounds"), ({"reps": 0}, "reps"), ({"u_a": u}, "both starts"),
                      ({"t_end": 2e5}, "1000")):
        with pytest.raises(ValueError, match=match):
            pair_trials(lo, hi, smp, z, 0.0, kw.pop("t_end", 6000.0), 2.4, **kw)
    with pytest.raises(ValueError, match="samples"):
        pair_trials(lo, hi, smp[:3], z, 0.0, 6000.0, 2.4)
    with pytest.raises(ValueError, match="c > 0"):
        pair_trials(lo, hi, smp, z, 0.0, 6000.0, 0.0)


def test_a_pair_whose_start_reaches_its_bound_is_not_certified_and_its_bound_moves_with_min_samples():
    from bidiseg.steadiness import Approach, pair_trials

    z, smp = _segregated_samples()
    lo, hi = Approach(60.0, 58.0, 1500.0, 0.3), Approach(60.0, 62.0, 1500.0, 0.3)
    never = Approach(1e6, 90.0, 3e8, 0.2)  # accelerating ~3 % per 10-sample window for ever: never level
    r = pair_trials(lo, hi, smp, z, 0.0, 3000.0, 2.4, u_a=never, u_b=never, rounds=3, reps=20, seed=2)
    assert r["bound"].all() and not r["certified"].any() and np.isnan(r["t_stop"]).all()
    more = pair_trials(lo, hi, smp, z, 0.0, 1500.0, 2.4, rounds=3, reps=50, seed=2)  # sampled on past t_end
    assert np.nanmax(more["t_stop"]) > 1500.0


def _relaxing_pair(split=0.0, noise=0.3, seed=0, t_end=6000.0):
    """Two starts' centres of mass from either side of 61.7 (the second ``split`` higher), tau = 1500."""
    rng = np.random.default_rng(seed)
    t = np.arange(1000.0, t_end, 40.0)
    sot = 61.7 - 30 * np.exp(-t / 1500) + noise * rng.standard_normal(t.size)
    lot = 61.7 + split + 15 * np.exp(-t / 1500) + noise * rng.standard_normal(t.size)
    return t, sot, lot


def test_the_pair_relaxation_fit_recovers_one_steady_state_and_resolves_two():
    """Against the analytic pair: the common value and tau come back within a few standard errors; the split fit
    finds no difference in one state and the 2 d^s of two (the fit with one value absorbs those into a longer tau,
    so its rms alone would not tell them apart)."""
    for seed in range(3):
        t, sot, lot = _relaxing_pair(seed=seed)
        f = steadiness.pair_relaxation({"small_on_top": (t, sot), "large_on_top": (t, lot)})
        assert abs(f.x_inf - 61.7) < 4 * f.x_inf_se and abs(f.tau - 1500) < 4 * f.tau_se
        assert f.amplitude["small_on_top"] < 0 < f.amplitude["large_on_top"] and abs(f.rms - 0.3) < 0.05
        assert abs(f.split) < 3 * f.split_se
        np.testing.assert_allclose(f.mean("small_on_top", 5000.0), 61.7 - 30 * np.exp(-5000 / 1500), atol=0.1)
        t, sot, lot = _relaxing_pair(split=2.0, seed=seed)
        f2 = steadiness.pair_relaxation({"small_on_top": (t, sot), "large_on_top": (t, lot)})
        assert abs(f2.split + 2.0) < 0.3 and abs(f2.split) > 5 * f2.split_se  # small_on_top minus large_on_top


def test_the_pair_relaxation_fit_refuses_what_it_cannot_fit():
    t, sot, lot = _relaxing_pair()
    with pytest.raises(ValueError, match="series"):
        steadiness.pair_relaxation({"small_on_top": (t, sot)})
    with pytest.raises(ValueError, match="4"):
        steadiness.pair_relaxation({"small_on_top": (t, sot), "large_on_top": (t[:3], lot[:3])})
    with pytest.raises(ValueError, match="length"):
        steadiness.pair_relaxation({"small_on_top": (t, sot), "large_on_top": (t, lot[:-1])})
    nan = np.where(t > 2000, np.nan, lot)
    with pytest.raises(ValueError, match="t_from"):
        steadiness.pair_relaxation({"small_on_top": (t, sot), "large_on_top": (t, nan)}, t_from=2500.0)


def test_the_pair_relaxation_errors_match_the_spread_over_noise_seeds():
    """The standard errors from the Jacobian against the spread of the estimates over 60 noise seeds (white noise,
    where they should agree): within 30 %."""
    fits = []
    for seed in range(60):
        t, sot, lot = _relaxing_pair(seed=seed)
        fits.append(steadiness.pair_relaxation({"small_on_top": (t, sot), "large_on_top": (t, lot)}))
    for name in ("x_inf", "tau", "split"):
        spread = np.std([getattr(f, name) for f in fits], ddof=1)
        se = np.median([getattr(f, f"{name}_se") for f in fits])
        assert 0.7 < se / spread < 1.3, (name, se, spread)


def _series(true, t_h, t_s, noise=1e-3):
    """A two-sided series laid out as the archive's: each start's history (NaN-padded to one length) and kept
    samples."""
    import xarray as xr

    ics = list(true)
    steps = max(len(t_h[ic]) for ic in ics)
    pad = {ic: np.r_[t_h[ic], np.full(steps - len(t_h[ic]), np.nan)] for ic in ics}
    rng = np.random.default_rng(0)
    return xr.Dataset(
        {"t_history": (("phibar", "initial_condition", "step"), [[pad[ic] for ic in ics]]),
         "z_com_history": (("phibar", "initial_condition", "step"),
                           [[true[ic](pad[ic]) + noise * rng.standard_normal(steps) for ic in ics]]),
         "t_sample": (("phibar", "initial_condition", "sample"), [[t_s[ic] for ic in ics]]),
         "z_com": (("phibar", "initial_condition", "sample"), [[true[ic](t_s[ic]) for ic in ics]])},
        coords={"phibar": [0.5], "initial_condition": ics})


def test_relaxation_rows_project_the_rounds_a_pair_needs_to_close():
    """From a series laid out as the archive's (histories of different lengths, NaN-padded, then the kept windows
    of samples): the fit, each start's distance from the common value at its last sample, and the first
    continuation round whose windows' fitted means are within 1 d^s, against the analytic pair; a start without
    samples leaves no row; a pair already level has no relaxation to fit and says so instead of failing."""
    t_h = {"small_on_top": np.arange(40.0, 4521.0, 40.0), "large_on_top": np.arange(40.0, 3641.0, 40.0)}
    t_s = {"small_on_top": 5000.0 + 100.0 * np.arange(10), "large_on_top": 4000.0 + 100.0 * np.arange(10)}
    true = {"small_on_top": lambda t: 61.7 - 30 * np.exp(-t / 1500),
            "large_on_top": lambda t: 61.7 + 15 * np.exp(-t / 1500)}
    ds = _series(true, t_h, t_s)
    (row,) = steadiness.relaxation_rows(ds)
    assert row["note"] == "" and abs(row["z_inf"] - 61.7) < 0.01 and abs(row["tau"] - 1500) < 5
    assert row["t_stop"] == {"small_on_top": 5900.0, "large_on_top": 4900.0}
    np.testing.assert_allclose(row["left"]["large_on_top"], 15 * np.exp(-4900 / 1500), atol=0.01)
    w = 100.0 * np.arange(-9, 1)
    apart = [np.mean(15 * np.exp(-(4900 + 1000 * k + w) / 1500) + 30 * np.exp(-(5900 + 1000 * k + w) / 1500))
             for k in range(4)]  # the windows' means: ~1.6, 0.8, 0.4, 0.2 d^s
    np.testing.assert_allclose(row["gap_now"], apart[0], atol=0.02)
    assert row["rounds_to_gap"] == next(k for k, g in enumerate(apart) if g <= 1.0) == 1
    assert steadiness.relaxation_rows(ds, gap=0.01)[0]["rounds_to_gap"] is None  # beyond the rounds allowed
    one = ds.copy(deep=True)
    one["t_sample"][0, 1] = np.nan
    assert steadiness.relaxation_rows(one) == []
    level = _series({ic: (lambda t: 61.7 + 0 * t) for ic in true}, t_h, t_s, noise=0.3)
    (flat,) = steadiness.relaxation_rows(level)
    assert flat["note"].startswith("no fit") and flat["fit"] is None and np.isnan(flat["z_inf"])


def test_a_start_that_samples_from_earlier_is_stopped_further_from_steady():
    """pair_trials' t_0_b: each start's samples begin at its own detector time.  Given as start a's, the trials are
    those without it; a start b whose samples begin 1560 time units earlier, on the same approach (level velocity,
    so its centre of mass alone stops it), stops further from steady and is certified at almost no first look."""
    z, smp = _segregated_samples()
    u = steadiness.Approach(98.0, 98.0, 1000.0, 0.27)
    za = steadiness.Approach(61.7, 61.7 - 30 * np.exp(-4560 / 1500), 1500.0, 0.34)

    def b_from(t0):
        return steadiness.Approach(61.7, 61.7 + 15 * np.exp(-t0 / 1500), 1500.0, 0.34)

    runs = {t0: steadiness.pair_trials(za, b_from(t0), smp, z, 4560.0, 9000.0, 2.4, u_a=u, u_b=u, rounds=0,
                                       reps=150, seed=2, t_0_b=t0) for t0 in (4560.0, 3000.0)}
    same = steadiness.pair_trials(za, b_from(4560.0), smp, z, 4560.0, 9000.0, 2.4, u_a=u, u_b=u, rounds=0,
                                  reps=150, seed=2)
    assert all(np.array_equal(same[k], runs[4560.0][k], equal_nan=True) for k in same)
    assert runs[4560.0]["certified"].mean() > 0.1 > 0.03 > runs[3000.0]["certified"].mean()
    assert np.nanmedian(runs[3000.0]["gap"]) > np.nanmedian(runs[4560.0]["gap"]) + 0.4
    with pytest.raises(ValueError, match="t_0_b"):
        steadiness.pair_trials(za, b_from(4560.0), smp, z, 4560.0, 9000.0, 2.4, t_0_b=9500.0)


def test_one_start_relaxation_fit_recovers_its_approach():
    """approach_fit against the analytic approach (the mean velocity of a start, from below), and its refusals."""
    rng = np.random.default_rng(0)
    t = np.arange(2000.0, 6000.0, 40.0)
    u = 99.0 - 12.0 * np.exp(-(t - 3680.0) / 1500.0) + 0.3 * rng.standard_normal(t.size)
    a = steadiness.approach_fit(t, u, t_0=3680.0)
    assert abs(a.x_inf - 99.0) < 0.5 and abs(a.x_0 - 87.0) < 0.5 and abs(a.tau - 1500) < 150
    assert abs(a.sigma - 0.3) < 0.05 and steadiness.approach_fit(t, u, 3680.0, sigma=0.1).sigma == 0.1
    with pytest.raises(ValueError, match="t_from"):
        steadiness.approach_fit(t, u, 3680.0, t_from=5950.0)
    with pytest.raises(RuntimeError, match="tau"):
        steadiness.approach_fit(t, 99.0 + 0.3 * rng.standard_normal(t.size), 3680.0)


def test_the_projected_stop_matches_the_rule_on_the_run_it_models():
    """projected_stop against the rule applied to the whole true series: a velocity relaxing with tau = 1000 (noise
    0.05) and a level centre of mass, seen for its first 12 samples, is projected to stop within two samples of
    where first_level_window stops the full series; a flow that keeps accelerating linearly is not projected to
    stop (no relaxation resolved, or no trial stops)."""
    rng = np.random.default_rng(4)
    t = 1000.0 + 100.0 * np.arange(60)
    u = 100.0 - 12.0 * np.exp(-(t - t[0]) / 1000.0) + 0.05 * rng.standard_normal(t.size)
    z = 60.0 + 0.3 * rng.standard_normal(t.size)
    truth = t[steadiness.first_level_window(t, z, u, 10, min_samples=13)]
    p = steadiness.projected_stop(t[:12], u[:12], z[:12], 100.0, t[-1], reps=100)
    assert p["stopped"] > 0.9 and abs(p["t_stop"][1] - truth) <= 200.0, (p["t_stop"], truth)
    assert abs(p["u"].x_inf - 100.0) < 1.0 and abs(p["u"].tau - 1000.0) < 200.0
    line = 80.0 + 0.5 * np.arange(12) + 0.05 * rng.standard_normal(12)
    try:
        q = steadiness.projected_stop(t[:12], line, z[:12], 100.0, t[-1], reps=50)
        assert q["stopped"] < 0.1
    except RuntimeError as err:
        assert "tau" in str(err)
    with pytest.raises(ValueError, match="1000"):
        steadiness.projected_stop(t[:12], u[:12], z[:12], 100.0, 1e6)


def test_pair_summary_counts_what_the_trials_say():
    """The cost page's row from hand-made trial arrays: certified fractions, and medians over the certified only."""
    first = {"certified": np.array([True, False, False, False])}
    on = {"certified": np.array([True, True, False, True]), "rounds": np.array([0, 1, 3, 2]),
          "gap": np.array([0.2, 0.4, 2.0, 0.6]), "worst_left": np.array([0.1, 0.3, 1.5, 0.5]),
          "t_stop": np.array([5000.0, 6000.0, np.nan, 7000.0])}
    row = steadiness.pair_summary(first, on)
    assert row["certified at the first look"] == 0.25 and row["certified within 1 round"] == 0.5
    assert row["certified within 3 rounds"] == 0.75 and row["rounds when certified, median"] == 1.0
    assert row["gap when certified, median d^s"] == 0.4 and row["further start from steady when certified, median d^s"] == 0.3
    assert row["later window end, median"] == 6000.0
    none = steadiness.pair_summary(first, {**on, "certified": np.zeros(4, bool)})
    assert none["certified within 3 rounds"] == 0 and np.isnan(none["gap when certified, median d^s"])


def test_held_by_names_exactly_the_parts_drift_test_failed():
    """steadiness.held_by on windows drawn across both tests' thresholds: empty exactly when drift_test passed,
    the centre of mass named exactly when its drift lies outside its 99 % interval, the velocity exactly when its
    drift plus 99 % error exceeds U_DRIFT_TOL (the status line's reason for sampling on)."""
    rng = np.random.default_rng(3)
    t = 100.0 * np.arange(10)
    seen = set()
    for _ in range(400):
        z = 61.0 + rng.uniform(-1.5, 1.5) * t / t[-1] + rng.uniform(0.05, 0.6) * rng.standard_normal(10)
        u = 100.0 * (1 + rng.uniform(-0.03, 0.03) * t / t[-1]) + rng.uniform(0.02, 0.5) * rng.standard_normal(10)
        d = steadiness.drift_test(t, z, u)
        held = steadiness.held_by(d, 10)
        assert (not held) == d["steady"]
        crit = steadiness.com_drift(t, z)[2]
        assert ("centre of mass" in held) == (abs(d["com_drift"]) > crit * d["com_noise"])
        assert ("velocity" in held) == (not steadiness.velocity_drift(t, u)[2])
        seen.add(tuple(sorted(held)))
    assert seen == {(), ("centre of mass",), ("velocity",), ("centre of mass", "velocity")}  # every case drawn
    # the R = 3 large-on-top continuation's window 37-46 (session 14), its numbers rounded: held by its velocity
    # alone (from the unrounded record, bidiseg status printed 2.17 %)
    win = {"com_drift": -0.10, "com_noise": 0.56, "u_drift": 0.0148, "u_noise": 0.0021}
    assert list(steadiness.held_by(win, 10)) == ["velocity"]
    assert steadiness.held_by(win, 10)["velocity"].endswith("= 1.48 + 3.36 x 0.21 = 2.18 % > 2 %")
    # a sum just over the tolerance is not printed as equal to it
    assert steadiness.held_by({**win, "u_drift": 0.01315, "u_noise": 0.0021}, 10)["velocity"].endswith("2.02 % > 2 %")
    assert steadiness.held_by({"com_drift": 2.0, "com_noise": 0.3}, 10).keys() == {"centre of mass"}  # no velocity
    assert steadiness.held_by({**win, "u_noise": float("nan")}, 10) == {}  # a velocity recorded without its error
    with pytest.raises(ValueError, match="n must be"):
        steadiness.held_by(win, 3)
