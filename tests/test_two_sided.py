"""Two-sided steady states (§2.1, issue 13): a series run from both starts keeps each start along
``initial_condition``, its profile is their mean, and ``steady_certificate`` certifies a phibar only when both
starts are steady and agree -- checked on synthetic finished runs (no LAMMPS): a mixed, stationary state passes;
starts that disagree, a drifting start and a missing start do not."""

import json

import numpy as np
import pytest

from bidiseg import claims, steadiness
from bidiseg.dem import catalogue, products
from bidiseg.dem.run import run_dir

R, PHIBAR = 3, 0.5
N_SAMPLES = 10


def _dump(path, step, z, d, typ, vx):
    n = len(z)
    rng = np.random.default_rng(step)
    x, y = rng.uniform(0, 12, n), rng.uniform(0, 6, n)
    rows = "\n".join(f"{i + 1} {int(t)} {di:.5f} {xi:.5f} {yi:.5f} {zi:.5f} {vi:.5f} 0 0"
                     for i, (t, di, xi, yi, zi, vi) in enumerate(zip(typ, d, x, y, z, vx)))
    path.write_text(f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp ff\n"
                    f"0 12\n0 6\n0 300\nITEM: ATOMS id type diameter x y z vx vy vz\n{rows}\n")


def _fake_run(root, ic, large_lift=0.0, drift=0.0, seed=0, phibar=PHIBAR, u_of=None):
    """A finished deep-tier run at R = 3, phibar = 0.5 with N_SAMPLES synthetic snapshots: small and large grains
    uniformly mixed over 0-60 d^s, the large ones lifted by ``large_lift`` d^s and drifting by ``drift`` d^s per
    sample; down-slope velocity ~0.5 z scaled to a mean of 15.5 in every sample, or ``u_of(height above the base
    top)``."""
    sc = catalogue.chute(R, phibar, 25, "deep", initial_condition=ic)
    d = run_dir(sc, root)
    (d / "dumps").mkdir(parents=True)
    (d / "scene.json").write_text(json.dumps(sc.spec()))
    hist = [[sc.flow.settle_time + 10.0 * k, 20.0 + k, 30.0 + 0.1 * k] for k in range(60 + 5 * seed)]
    (d / "state.json").write_text(json.dumps({"stage": "done", "wall": 100.0, "n_atoms": 900, "steady_at": 500.0,
                                              "history": hist}))
    (d / "provenance.json").write_text(json.dumps({"launches": [
        {"lammps_version": "test", "deck_hash": "0" * 16, "ranks": 1, "threads": 1}]}))
    base_z = np.full(50, 0.5)
    _dump(d / "dumps" / "base.txt", 0, base_z, np.ones(50), np.ones(50), np.zeros(50))
    rng = np.random.default_rng(seed)
    n_s, n_l = 700, 26
    for k in range(N_SAMPLES):
        zs = rng.uniform(1, 61, n_s)
        zl = np.clip(rng.uniform(1, 61, n_l) + large_lift + drift * k, 1, 61)
        z = np.concatenate([zs, zl])
        diam = np.concatenate([np.ones(n_s), np.full(n_l, 3.0)])
        typ = np.concatenate([np.ones(n_s), np.full(n_l, 2)])
        step = int((sc.flow.settle_time + 600 + 100 * k) / sc.contact.dt)
        vx = z * 0.5 if u_of is None else u_of(z - 1.0)  # the base top is at z = 1 (base grains at 0.5, d = 1)
        if u_of is None:  # a steady flow: the same mass-weighted mean velocity in every sample (15.5)
            vx *= 15.5 / (np.sum(diam**3 * vx) / np.sum(diam**3))
        _dump(d / "dumps" / f"sample_{k:03d}.txt", step, z, diam, typ, vx)
    return d


def _cert(ds):
    return json.loads(ds.attrs["steady_certificate"])[f"{PHIBAR:g}"]


def test_two_starts_of_one_mixed_state_are_certified_and_averaged(tmp_path):
    a = _fake_run(tmp_path, "small_on_top", seed=1)
    b = _fake_run(tmp_path, "large_on_top", seed=2)
    ds = products.series([a, b])
    assert list(ds.initial_condition.values) == ["small_on_top", "large_on_top"]
    assert ds.phi_s_samples.dims == ("phibar", "initial_condition", "sample", "z")
    assert ds.h_ic.dims == ("phibar", "initial_condition")
    both = ds.phi_s_ic.sel(phibar=PHIBAR).values
    with np.errstate(invalid="ignore"), pytest.warns(RuntimeWarning, match="empty slice"):
        mean = np.nanmean(both, axis=0)
    np.testing.assert_allclose(ds.phi_s.sel(phibar=PHIBAR).values, mean, equal_nan=True)
    cert = _cert(ds)
    assert cert["certified"], cert
    assert cert["initial_conditions"] == ["large_on_top", "small_on_top"]
    assert cert["max_abs_delta_phi_s"] > 0 and cert["noise"] > 0
    scenes = json.loads(ds.attrs["scene"])[f"{PHIBAR:g}"]
    assert set(scenes) == {"small_on_top", "large_on_top"} and scenes["large_on_top"].startswith("chute_R3_phi0.5_th25_largetop-")


def test_the_noise_of_a_two_sided_series_is_that_of_the_mean_of_its_starts(tmp_path):
    """The model claims' noise (figures 14, 15, 17): a two-sided series' profile is the mean of its starts, so its
    standard error is that of a mean of 2 x 10 samples: sigma / sqrt(20) for Gaussian samples of known sigma (within
    10 %: the RMS over 400 heights of standard errors from 9 degrees of freedom each scatters by ~3 %).  A start
    alone: its own, sigma / sqrt(10); no standard error anywhere: NaN (the claims then say inconclusive)."""
    import xarray as xr

    rng = np.random.default_rng(3)
    sigma, nz = 0.01, 400
    samples = 0.5 + sigma * rng.standard_normal((1, 2, N_SAMPLES, nz))
    ds = xr.Dataset({"phi_s_samples": (("phibar", "initial_condition", "sample", "z"), samples),
                     "phi_s_ic": (("phibar", "initial_condition", "z"), samples.mean(axis=2))},
                    coords={"phibar": [PHIBAR], "initial_condition": list(products.INITIAL_CONDITIONS)})
    assert claims._noise(ds) == pytest.approx(sigma / np.sqrt(2 * N_SAMPLES), rel=0.1)
    one = ds.copy(deep=True)
    one["phi_s_samples"][:, 1] = np.nan
    one["phi_s_ic"][:, 1] = np.nan
    assert claims._noise(one) == pytest.approx(sigma / np.sqrt(N_SAMPLES), rel=0.1)
    single = ds.copy(deep=True)
    single["phi_s_samples"][:, :, 1:] = np.nan  # one sample per start: no standard error
    assert np.isnan(claims._noise(single))
    # and on a series made from runs: a start alone is its own time average's standard error
    alone = products.series([_fake_run(tmp_path, "small_on_top", seed=1)])
    s = alone.phi_s_samples.sel(phibar=PHIBAR, initial_condition="small_on_top").values
    se = steadiness.time_average(s[np.any(np.isfinite(s), axis=1)])[1]
    assert claims._noise(alone) == pytest.approx(np.sqrt(np.nanmean(se**2)), rel=1e-12)


def test_the_noise_of_two_starts_holds_their_systematic_difference():
    """Starts offset by a constant 0.03 (more than their sampling noise, sigma / sqrt(10) = 0.003): the mean's
    noise is the between-start estimate, abs(delta) / 2 = 0.015, not the within-start sigma / sqrt(20) = 0.0022
    (the old rule's, which let a model claim be refuted by differences the starts themselves do not resolve)."""
    import xarray as xr

    rng = np.random.default_rng(4)
    sigma, nz = 0.01, 400
    samples = 0.5 + sigma * rng.standard_normal((1, 2, N_SAMPLES, nz))
    samples[:, 1] += 0.03
    ds = xr.Dataset({"phi_s_samples": (("phibar", "initial_condition", "sample", "z"), samples),
                     "phi_s_ic": (("phibar", "initial_condition", "z"), samples.mean(axis=2))},
                    coords={"phibar": [PHIBAR], "initial_condition": list(products.INITIAL_CONDITIONS)})
    assert claims._noise(ds) == pytest.approx(0.015, rel=0.1)
    ds["phi_s_ic"][0, 1, :nz // 2] = np.nan  # where one start has no value, the mean is that start's: within only
    assert claims._noise(ds) == pytest.approx(np.sqrt((0.015**2 + (sigma**2 / N_SAMPLES)) / 2), rel=0.1)
    assert np.isnan(claims._noise(ds.isel(phibar=slice(0, 0))))  # no run: no noise estimate


def test_starts_that_disagree_are_not_certified(tmp_path):
    """The null: the two starts reached different states (large grains 15 d^s higher in one)."""
    a = _fake_run(tmp_path, "small_on_top", seed=1)
    b = _fake_run(tmp_path, "large_on_top", large_lift=15.0, seed=2)
    cert = _cert(products.series([a, b]))
    assert not cert["certified"] and cert["chi"] > 2, cert


def test_a_drifting_start_is_not_certified(tmp_path):
    """The null: one start still segregating (its large grains rise 1 d^s per sample)."""
    a = _fake_run(tmp_path, "small_on_top", seed=1)
    b = _fake_run(tmp_path, "large_on_top", drift=1.0, seed=2)
    cert = _cert(products.series([a, b]))
    assert not cert["certified"]
    assert not cert["rate_tests"]["large_on_top"]["steady"] and cert["rate_tests"]["small_on_top"]["steady"]


def test_one_start_alone_is_kept_but_never_certified(tmp_path):
    b = _fake_run(tmp_path, "large_on_top", seed=2)
    ds = products.series([b])
    assert list(ds.initial_condition.values) == ["small_on_top", "large_on_top"]
    assert np.isnan(ds.phi_s_ic.sel(phibar=PHIBAR, initial_condition="small_on_top")).all()
    cert = _cert(ds)
    assert not cert["certified"] and "one initial condition" in cert["reason"]
    assert products.runs_in(ds) == {(PHIBAR, "large_on_top")}  # the archive lists the other start as missing


def test_two_runs_of_one_start_at_one_phibar_are_refused(tmp_path):
    a = _fake_run(tmp_path / "x", "small_on_top", seed=1)
    b = _fake_run(tmp_path / "y", "small_on_top", seed=2)
    with pytest.raises(ValueError, match="share a phibar"):
        products.series([a, b])


def test_the_series_gate_reads_the_certificate(tmp_path):
    from bidiseg import steadiness

    a = _fake_run(tmp_path, "small_on_top", seed=1)
    good = products.series([a, _fake_run(tmp_path / "g", "large_on_top", seed=2)])
    bad = products.series([a, _fake_run(tmp_path / "b", "large_on_top", drift=1.0, seed=2)])
    assert steadiness.series_gate(good, PHIBAR) == (True, "steady: certified from both starts")
    ok, reason = steadiness.series_gate(bad, PHIBAR)
    assert not ok and "large_on_top failed" in reason
    # a certificate that could not be made (products.two_sided_series records why) is refused with its reason
    made = json.loads(good.attrs["steady_certificate"])
    made[f"{PHIBAR:g}"] = {"initial_conditions": ["small_on_top"], "certified": False, "reason": "too few samples"}
    assert steadiness.series_gate(good.assign_attrs(steady_certificate=json.dumps(made)), PHIBAR) == (
        False, "not certified steady: too few samples")


def test_a_disagreeing_pair_records_what_sampling_it_on_needs(tmp_path, monkeypatch, capsys):
    """Each start's samples taken, the window its rule kept and the keys it continued are in the series; from them
    and the failed certificate, bidiseg.steadiness.continuation gives both starts 10 more samples (the null, an
    agreeing pair, none)."""
    from bidiseg import cli, steadiness
    from bidiseg.steadiness import continuation

    a = _fake_run(tmp_path, "small_on_top", seed=1)
    st = json.loads((a / "state.json").read_text())
    (a / "state.json").write_text(json.dumps({**st, "samples": N_SAMPLES, "sample_window": {
        "first": 0, "last": N_SAMPLES - 1, "steady": True, "bound": False}}))
    pairs = {"apart": _fake_run(tmp_path / "x", "large_on_top", large_lift=15.0, seed=2),
             "agree": _fake_run(tmp_path / "y", "large_on_top", seed=2)}
    for label, b in pairs.items():
        st_b = json.loads((b / "state.json").read_text())
        (b / "state.json").write_text(json.dumps({**st_b, "samples": N_SAMPLES}))  # no window: it did not resample
        ds = products.series([a, b])
        win = json.loads(ds.attrs["sample_window"])[f"{PHIBAR:g}"]
        assert win["small_on_top"] == {"samples_taken": N_SAMPLES, "steady_at": 500.0, "first": 0, "last": N_SAMPLES - 1,
                                       "steady": True, "bound": False}
        assert win["large_on_top"] == {"samples_taken": N_SAMPLES, "steady_at": 500.0}
        assert json.loads(ds.attrs["adopted"])[f"{PHIBAR:g}"] == {"small_on_top": [], "large_on_top": []}
        samples = {ic: w["samples_taken"] for ic, w in win.items()}
        more = continuation(_cert(ds), samples, {ic: bool(w.get("bound")) for ic, w in win.items()})
        assert more == ({"small_on_top": N_SAMPLES + 10, "large_on_top": N_SAMPLES + 10} if label == "apart" else None)
        (row,) = steadiness.continuation_rows(ds)  # the same, as the cost page and `bidiseg certify` read it
        assert row["certified"] == (label == "agree") and row["rounds"] == 0
        assert row["min_samples"] == ({"chute_R3_phi0.5_th25": 20, "chute_R3_phi0.5_th25_largetop": 20}
                                      if label == "apart" else {})
        if label == "apart":
            (tmp_path / "arch" / "deep").mkdir(parents=True)
            ds.to_netcdf(tmp_path / "arch" / "deep" / "profiles_R3_theta25.nc")
            monkeypatch.setenv("BIDISEG_ARCHIVE", str(tmp_path / "arch"))
            assert cli.main(["certify", "--tier", "deep"]) == 0
            out = capsys.readouterr().out
            assert "phibar 0.5: NOT certified" in out
            assert "catalogue.CONTINUED['deep', 'chute_R3_phi0.5_th25_largetop'] = 20" in out
            flow_bound = json.loads(ds.attrs["sample_window"])
            flow_bound[f"{PHIBAR:g}"]["large_on_top"]["steady_at"] = None  # its flow stage ended at t_max
            ds.attrs["sample_window"] = json.dumps(flow_bound)
            (row,) = steadiness.continuation_rows(ds)  # such a start cannot be adopted: not sampled on
            assert row["min_samples"] == {} and "stopped at their bound" in row["note"]
            ds.attrs["sample_window"] = json.dumps({f"{PHIBAR:g}": win})
            done = [{"min_samples_from": 10 * k, "min_samples_to": 10 * k + 10} for k in range(3)]
            ds.attrs["adopted"] = json.dumps({f"{PHIBAR:g}": {"small_on_top": done, "large_on_top": []}})
            (row,) = steadiness.continuation_rows(ds)  # the rounds are used up: reported, not sampled on again
            assert row["rounds"] == 3 and "sampled on 3 times" in row["note"] and row["min_samples"] == {}


def test_two_sided_series_merge_phibar_by_phibar(tmp_path):
    """Archiving merges (never drops): a second phibar's pair joins the archived one, starts line up."""
    old = products.series([_fake_run(tmp_path, "small_on_top", seed=1), _fake_run(tmp_path, "large_on_top", seed=2)])
    new = products.series([_fake_run(tmp_path / "n", "large_on_top", seed=3, phibar=0.6)])
    merged, log = products.merge_series(old, new, replace_if=lambda pb, run: True)
    assert list(merged.phibar.values) == [0.5, 0.6] and any("added" in line for line in log)
    np.testing.assert_array_equal(merged.phi_s_ic.sel(phibar=0.5).values, old.phi_s_ic.sel(phibar=0.5).values)
    cert = json.loads(merged.attrs["steady_certificate"])
    assert cert["0.5"]["certified"] and not cert["0.6"]["certified"]


def test_the_flow_history_is_kept_per_start(tmp_path):
    """The worker's per-chunk record (time, mean velocity, large-grain COM) reaches the dataset, in flow time and
    d^s above the base top, per start; starts of different lengths are NaN-padded."""
    ds = products.series([_fake_run(tmp_path, "small_on_top", seed=1), _fake_run(tmp_path, "large_on_top", seed=2)])
    assert ds.t_history.dims == ("phibar", "initial_condition", "step") and ds.sizes["step"] == 70
    small = ds.sel(phibar=PHIBAR, initial_condition="small_on_top")
    assert float(small.t_history[0]) == 0.0 and np.isnan(small.t_history[-1])
    np.testing.assert_allclose(small.u_history[:65], 20.0 + np.arange(65))
    z_base = 0.5 + 0.5 * 1.0  # the synthetic base: unit grains at z = 0.5
    np.testing.assert_allclose(small.z_com_history[:3], 30.0 + 0.1 * np.arange(3) - z_base)


def test_a_contact_time_run_is_a_deep_tier_product(tmp_path):
    """The t_c pair (catalogue.tc_pair) is declared at tier deep only: planned and stored there, absent elsewhere."""
    from dataclasses import replace

    from bidiseg import data, graph

    assert not any(n.dataset == "tcrun" for n in graph.needs_of("dem_accuracy", "mini"))
    need = next(n for n in graph.needs_of("dem_accuracy", "deep") if n.dataset == "tcrun")
    assert [sc.name for sc in graph.scenes_for(need, "deep")] == [f"tcpair_R6_phi0.5_tc{need.sel['t_c']:g}"]
    with pytest.raises(KeyError, match="deep-tier"):
        graph.scenes_for(need, "mini")
    run = _fake_run(tmp_path / "runs", "small_on_top", seed=1)
    sc = catalogue.tc_pair(need.sel["t_c"])
    (run / "scene.json").write_text(json.dumps(replace(sc, particles=replace(sc.particles, R=R)).spec()))
    root = tmp_path / "archive"
    root.mkdir()
    graph.default_analysis(need, [run], graph.product_key(need, "deep"), "deep", root)
    ds = data.load("tcrun", source="shipped", root=root, tier="deep", **need.sel)
    assert ds.attrs["t_c"] == need.sel["t_c"] and json.loads(ds.attrs["steady_detected_at"]) == 500.0
    assert ds.phi_s_samples.dims == ("sample", "z") and ds.t_history.attrs["units"] == "(d^s/g)^(1/2)"


def test_archiving_a_deep_series_counts_each_start(tmp_path):
    """One start of one phibar finished: the series is stored without a product key, and its other start is listed
    as missing (a phibar is not complete until both starts are in)."""
    from bidiseg import data, graph

    runs, root = tmp_path / "runs", tmp_path / "archive"
    root.mkdir()
    _fake_run(runs, "small_on_top", seed=1)
    log = graph.archive_finished("deep", runs, root)
    line = next(line for line in log if "profiles_R3_theta25" in line)
    assert "1 run(s) at phibar [0.5]; missing " in line and "0.5 large_on_top" in line, log  # the start it lacks
    ds = data.load("profiles", source="shipped", root=root, tier="deep", R=3, theta=25)
    assert "chute_R3_phi0.5_th25_largetop" in json.loads(ds.attrs["missing_runs"])
    assert 0.5 in json.loads(ds.attrs["missing_phibar"])
    need = graph.Need.of("profiles", R=3, theta=25)
    assert not graph.plan_needs([need], "deep", root, runs)[0].present


def test_the_second_start_replaces_its_archived_first_start_even_when_they_disagree(tmp_path):
    """Archiving a pair whose first start is already archived: the pair (more of the same runs) replaces it, so an
    uncertified pair is on record as such (it was once kept out, which left the archive showing one start and
    `bidiseg certify` no pair to sample on)."""
    from bidiseg import data, graph

    runs, root = tmp_path / "runs", tmp_path / "archive"
    root.mkdir()
    _fake_run(runs, "small_on_top", seed=1)
    graph.archive_finished("deep", runs, root)
    _fake_run(runs, "large_on_top", large_lift=15.0, seed=2)
    log = graph.archive_finished("deep", runs, root)
    assert any("phibar 0.5: replaced" in line for line in log), log
    ds = data.load("profiles", source="shipped", root=root, tier="deep", R=3, theta=25)
    cert = _cert(ds)
    assert cert["initial_conditions"] == ["large_on_top", "small_on_top"] and not cert["certified"]


def test_a_second_start_whose_archived_partner_is_absent_is_not_archived_alone(tmp_path, monkeypatch):
    """The R = 6 case: a first start archived while its partner ran, its run directory since gone (it lives on in
    data/inflight).  Archiving the partner alone would assemble one start, fail the gate as one initial condition
    and keep the archived start, dropping the new one: the series is not stored, and the log says why and what to
    do by where the first start is (a checkpoint, running, nowhere); with its directory back, the pair is judged."""
    import shutil

    from bidiseg import data, graph

    runs, root, inflight = tmp_path / "runs", tmp_path / "archive", tmp_path / "inflight"
    root.mkdir()
    inflight.mkdir()
    monkeypatch.setenv("BIDISEG_INFLIGHT", str(inflight))
    first = _fake_run(runs, "small_on_top", seed=1)
    graph.archive_finished("deep", runs, root)
    series = root / "deep" / "profiles_R3_theta25.nc"
    archived = series.read_bytes()
    shutil.move(first, tmp_path / "away")
    _fake_run(runs, "large_on_top", seed=2)
    log = graph.archive_finished("deep", runs, root)
    assert log[0].startswith("NOT archived deep R = 3, theta = 25 (profiles, cgscan): phibar 0.5: the archived "
                             "small_on_top start") and "no run directory and no checkpoint" in log[0], log
    assert series.read_bytes() == archived  # the archived start kept, nothing assembled from the new one alone
    (inflight / "MANIFEST.json").write_text(json.dumps({first.name: {"stage": "done"}}))
    assert "bidiseg checkpoint restore" in graph.archive_finished("deep", runs, root)[0]
    first.mkdir()
    (first / "state.json").write_text(json.dumps({"stage": "sample"}))
    assert "still running (sample)" in graph.archive_finished("deep", runs, root)[0]
    shutil.rmtree(first)
    shutil.move(tmp_path / "away", first)
    log = graph.archive_finished("deep", runs, root)
    assert not any(line.startswith("NOT") for line in log) and any("phibar 0.5: replaced" in ln for ln in log), log
    ds = data.load("profiles", source="shipped", root=root, tier="deep", R=3, theta=25)
    assert _cert(ds)["initial_conditions"] == ["large_on_top", "small_on_top"]
    # an archived pair one of whose directories is gone: the other is the archived run itself, nothing new to judge
    shutil.move(first, tmp_path / "away")
    assert not any(line.startswith("NOT") for line in graph.archive_finished("deep", runs, root))


def test_a_new_run_extends_an_archived_one_only_as_the_same_run_or_its_continuation():
    old = {"scene": {"small_on_top": "chute_x-aaaa"}}
    both = {"small_on_top": "chute_x-aaaa", "large_on_top": "chute_x_largetop-cccc"}
    assert products.extends(old, {"scene": both})
    assert not products.extends(old, {"scene": {"small_on_top": "chute_x-bbbb"}})  # the null: a re-run
    assert not products.extends(old, {"scene": {"large_on_top": "chute_x_largetop-cccc"}})  # the start is gone
    cont = {"scene": {"small_on_top": "chute_x-bbbb"}, "adopted": {"small_on_top": [{"from": "chute_x-deep-aaaa"}]}}
    assert products.extends(old, cont)
    assert not products.extends({"scene": "chute_x-aaaa"}, {"scene": both})  # a one-sided series: the gate decides


def test_fits_leave_out_exactly_the_runs_the_steady_gate_refuses(tmp_path):
    """One criterion for every run: a series with per-sample data is fitted to its certified phibar only; a series
    without them falls back to the registered deviations and says it is ungated."""
    from bidiseg import data, graph

    good = products.series([_fake_run(tmp_path, "small_on_top", seed=1), _fake_run(tmp_path, "large_on_top", seed=2)])
    drifting = products.series([_fake_run(tmp_path / "d", "small_on_top", seed=1, phibar=0.6),
                                _fake_run(tmp_path / "d", "large_on_top", drift=1.0, seed=2, phibar=0.6)])
    both, _ = products.merge_series(good, drifting, replace_if=lambda pb, run: True)
    excluded, gate = graph.fit_exclusions(both, "deep")
    assert gate and list(excluded) == [0.6] and "not certified" in excluded[0.6]
    legacy = data.load("profiles", source="shipped", tier="mini", R=3, theta=25)
    assert "phi_s_samples" not in legacy.data_vars
    excluded, gate = graph.fit_exclusions(legacy, "mini")
    assert gate is None and set(excluded) == set(catalogue.deviations("mini", 3, 25))


def test_the_tc_comparison_rejects_a_different_state(tmp_path):
    """compare_runs (the deep tier's t_c test): two samplings of one state are converged; large grains 15 d^s higher
    (the null: a different segregated state) are not, nor is a change of bulk Phi >= 0.01 alone."""
    a = products.run_summary(_fake_run(tmp_path / "a", "small_on_top", seed=1))
    b = products.run_summary(_fake_run(tmp_path / "b", "small_on_top", seed=2))
    lifted = products.run_summary(_fake_run(tmp_path / "c", "small_on_top", large_lift=15.0, seed=2))
    assert products.compare_runs(a, b)["converged"]
    cmp = products.compare_runs(a, lifted)
    assert not cmp["agree"] and not cmp["converged"] and cmp["chi"] > 2
    denser = dict(b, bulk_Phi=b["bulk_Phi"] + catalogue.TC_BULK_PHI_TOL)
    assert products.compare_runs(a, denser)["agree"] and not products.compare_runs(a, denser)["converged"]


def test_a_comparison_is_judged_against_the_seed_null_per_quantity(tmp_path):
    """against_null: the null judged against itself is within it; a displaced state exceeds it in phi^s; a change
    of bulk Phi alone exceeds it in bulk Phi only."""
    a = products.run_summary(_fake_run(tmp_path / "a", "small_on_top", seed=1))
    b = products.run_summary(_fake_run(tmp_path / "b", "small_on_top", seed=2))
    lifted = products.run_summary(_fake_run(tmp_path / "c", "small_on_top", large_lift=15.0, seed=2))
    null = products.compare_runs(a, b)
    assert products.against_null(null, null) == {"phi_s": "within", "phi_s_ratio": 1.0,
                                                 "bulk_Phi": "within", "bulk_Phi_ratio": 1.0}
    v = products.against_null(products.compare_runs(a, lifted), null)
    assert v["phi_s"] == "exceeds" and v["phi_s_ratio"] > 2
    denser = dict(b, bulk_Phi=b["bulk_Phi"] + 0.05)
    v = products.against_null(products.compare_runs(a, denser), null)
    assert v["bulk_Phi"] == "exceeds" and v["phi_s"] == "within"
    key = {"rms_delta_phi_s": 1.0, "delta_bulk_Phi": 1.0}
    assert products.against_null({**key, "rms_delta_phi_s": 1.5}, key)["phi_s"] == "comparable"  # one seed pair
    zero = {"rms_delta_phi_s": 0.0, "delta_bulk_Phi": 0.0}
    assert products.against_null(zero, zero)["phi_s"] == "within"
    assert products.against_null(key, zero)["bulk_Phi"] == "exceeds"


def test_the_certificate_table_and_the_deep_section_of_a_page(tmp_path, monkeypatch):
    """steadiness.certificate_rows gives one row per phibar and start; report.deep_tier draws a stored deep series
    and says what is missing otherwise."""
    import matplotlib

    matplotlib.use("Agg")
    from bidiseg import data, graph, report, steadiness

    runs, root = tmp_path / "runs", tmp_path / "archive"
    root.mkdir()
    _fake_run(runs, "small_on_top", seed=1)
    _fake_run(runs, "large_on_top", drift=1.0, seed=2)
    ds = products.series(sorted(runs.iterdir()))
    rows = steadiness.certificate_rows(ds)
    assert [(r["start"], r["rate_test"], r["certified"]) for r in rows] == [
        ("small_on_top", "passed", False), ("large_on_top", "failed", False)]
    # each start's resolution: the 99 % half-width of its centre-of-mass drift (t_99 for n - 2 dof x its noise)
    cert = json.loads(ds.attrs["steady_certificate"])["0.5"]["rate_tests"]
    n = int(np.isfinite(ds.phi_s_samples.sel(initial_condition="small_on_top").values[0]).any(axis=-1).sum())
    assert n == 10 and rows[0]["com_99"] == pytest.approx(3.3554 * cert["small_on_top"]["com_noise"], rel=1e-4)
    monkeypatch.setattr(data, "archive_root", lambda: root)  # not the shipped archive, which holds deep runs
    empty = report.deep_tier("fig14")
    assert "not in the archive yet" in empty
    graph.archive_finished("deep", runs, root)
    table = report.deep_tier("fig14")
    assert list(table.start) == ["small_on_top", "large_on_top"] and not table.certified.any()
    import matplotlib.pyplot as plt

    report.deep_tier("fig14", models=("cubic", "quintic"))  # Table 1's models drawn on the series' own h
    lines = plt.gcf().axes[0].get_lines()
    drawn = [ln for ln in lines if ln.get_label().startswith("Table 1") or ln.get_color() == "k"]
    assert len(drawn) == 2 and {ln.get_label() for ln in drawn} == {"Table 1 cubic", "Table 1 quintic"}
    from bidiseg import fitting, model, paper

    want = fitting.model_on(ds, model.flux_from_params("quintic", paper.TABLE1[(3, "quintic")]))[0]
    np.testing.assert_allclose(drawn[1].get_xdata(), want, equal_nan=True)


def test_status_reports_each_run_from_its_files(tmp_path, capsys):
    """`bidiseg status`: stage, time, samples, flow of each run; an unreadable directory is named, not fatal, and one
    still settling (no state saved yet) is called starting."""
    from bidiseg import cli
    from bidiseg.dem.run import status

    d = _fake_run(tmp_path, "small_on_top", seed=1)
    (tmp_path / "broken").mkdir()
    settling = tmp_path / "settling"  # placed and settling: a scene, no state saved yet
    settling.mkdir()
    (settling / "scene.json").write_text((d / "scene.json").read_text())
    rows = status(tmp_path)
    assert [r["run"] for r in rows] == ["broken", d.name, "settling"]
    assert rows[0]["stage"].startswith("unreadable") and rows[1]["stage"] == "done"
    assert rows[2]["stage"] == "starting (placed, no worker running; no state saved yet)"
    assert rows[1]["u"] == 20.0 + 64 and rows[1]["samples"] == 0
    assert cli.main(["status", "--runs", str(tmp_path)]) == 0
    assert "3 run(s)" in capsys.readouterr().out
    assert cli.main(["status", "--runs", str(tmp_path / "nope")]) == 2


def test_status_of_a_sampling_run_reads_its_latest_sample_not_its_flow_stage(tmp_path):
    """Before its first window is judged, a sampling run's status shows its latest sample dump (here mean u 15.5),
    not the flow stage's last chunk (20 + 64 in the history); once a window judges that sample, the window's."""
    from bidiseg.dem.run import status

    d = _fake_run(tmp_path, "small_on_top", seed=1)
    st = json.loads((d / "state.json").read_text())
    st.update(stage="sample", samples=3, stage_start=600.0)
    (d / "state.json").write_text(json.dumps(st))
    row = status(tmp_path)[0]
    assert row["u"] == pytest.approx(15.5) and row["u_from"] == "sample 2"
    st["sample_window"] = {"first": 0, "last": 2, "u_last": 99.0, "z_com_last": 40.0, "steady": False, "bound": False}
    (d / "state.json").write_text(json.dumps(st))
    row = status(tmp_path)[0]
    assert row["u"] == 99.0 and "u_from" not in row
    from bidiseg.cli import _status_markdown

    row["sample_window"].update(last=9, u_drift=0.075, u_noise=0.001, com_drift=-0.1, com_noise=0.3)  # held by its u
    line = _status_markdown([row]).splitlines()[-1]
    assert "drift\\|" in line and line.replace("\\|", "").count("|") == 10  # nine cells, none split


def test_the_steady_test_passes_a_plateau_and_rejects_a_drift():
    """Steady.plateau (the worker's detector and `bidiseg status`): untested before t_min; a flat history with
    noise passes; the same history with the velocity rising 10 % per window, or the large grains rising
    0.2 d^l per window, does not."""
    from bidiseg.dem.scene import Steady

    s = Steady(window=100.0, rel_velocity=0.03, com=0.1, t_min=200.0, t_max=1000.0)
    rng = np.random.default_rng(0)
    t = np.arange(10.0, 410.0, 10.0)
    flat = np.column_stack([t, 50 + rng.normal(0, 0.5, t.size), 30 + rng.normal(0, 0.1, t.size)])
    assert s.plateau(flat[:15], 150.0, 0.0, 6) is None
    ok = s.plateau(flat, 400.0, 0.0, 6)
    assert ok["steady"] and ok["dv_rel"] < 0.03 and ok["dcom_dl"] < 0.1
    faster = flat.copy()
    faster[:, 1] *= 1 + 0.001 * t  # +10 % per window of 100
    assert not s.plateau(faster, 400.0, 0.0, 6)["steady"]
    rising = flat.copy()
    rising[:, 2] += 0.2 * 6 * t / 100  # 0.2 d^l per window
    res = s.plateau(rising, 400.0, 0.0, 6)
    assert not res["steady"] and res["dcom_dl"] > 0.1


def test_status_gives_the_steady_test_and_the_time_left(tmp_path, capsys):
    """A run in its flow stage: `bidiseg status` reports the steady test now and how long the run can still take."""
    from bidiseg import cli
    from bidiseg.dem.run import status

    d = _fake_run(tmp_path, "small_on_top", seed=1)
    st = json.loads((d / "state.json").read_text())
    sc = json.loads((d / "scene.json").read_text())
    t0 = st["stage_start"] = 0.0
    t_end = t0 + max(sc["steady"]["t_min"], 2 * sc["steady"]["window"]) + 40
    st["history"] = [[t, 50.0, 30.0 + 0.01 * t] for t in np.arange(40.0, t_end + 1, 40.0)]
    st.update(stage="flow", wall=3600.0, samples=0)
    (d / "state.json").write_text(json.dumps(st))
    row = status(tmp_path)[0]
    assert row["steady_test"] is not None and row["rate"] == pytest.approx(st["history"][-1][0] / 3600)
    assert row["t"] < row["t_earliest"] <= row["t_bound"]
    assert cli.main(["status", "--runs", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "steady test: velocity 0.0 %" in out and "time units per wall hour: done in" in out


def test_status_of_the_committed_checkpoints_and_its_markdown_table(tmp_path, capsys, monkeypatch):
    """`bidiseg status --inflight` reads scene and state out of each checkpoint (verified against the manifest)
    and `--markdown` gives the table of unfinished runs that data/README keeps; a tampered checkpoint is refused."""
    from bidiseg import cli
    from bidiseg.dem import checkpoint
    from bidiseg.dem.run import inflight_status, status

    runs, dest = tmp_path / "runs", tmp_path / "inflight"
    d = _fake_run(runs, "small_on_top", seed=1)
    st = json.loads((d / "state.json").read_text())
    st.update(stage="flow", wall=1800.0, samples=0, stage_start=0.0,
              history=[[t, 50.0, 30.0] for t in np.arange(40.0, 1001.0, 40.0)])
    (d / "state.json").write_text(json.dumps(st))
    (d / "restart.bin").write_bytes(b"restart")
    st["restart_sha256"] = __import__("hashlib").sha256(b"restart").hexdigest()
    (d / "state.json").write_text(json.dumps(st))
    checkpoint.save(runs, dest)
    rows = inflight_status(dest)
    live = {k: v for k, v in status(runs)[0].items()}
    assert [r["run"] for r in rows] == [d.name] and rows[0]["saved"]
    assert {k: rows[0][k] for k in live} == live
    monkeypatch.setenv("BIDISEG_INFLIGHT", str(dest))
    assert cli.main(["status", "--inflight", "--markdown"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n| `") == 1 and "| flow | 1000 (<=" in out and "0.0 % (<= 3)" in out
    arc = dest / f"{d.name}.tar.xz"
    arc.write_bytes(arc.read_bytes() + b"x")
    with pytest.raises(checkpoint.CheckpointError, match="SHA-256"):
        inflight_status(dest)


def test_a_resumed_run_names_every_deck_it_ran():
    """products.last_launch: one deck -> its hash; a run resumed with a changed deck (the deep tier's new
    neighbour skin) -> both, in launch order, each once."""
    one = {"launches": [{"deck_hash": "a", "ranks": 1}]}
    two = {"launches": [{"deck_hash": "a", "ranks": 1}, {"deck_hash": "a", "ranks": 1}, {"deck_hash": "b", "ranks": 2}]}
    assert products.last_launch(one)["deck_hash"] == "a"
    assert products.last_launch(two) == {"deck_hash": "a+b", "ranks": 2}
    assert two["launches"][-1]["deck_hash"] == "b"  # the provenance itself is untouched


def test_the_time_left_is_bounded_by_the_known_end_while_sampling():
    """run_time_left: in the flow stage from the earliest end to t_max; once sampling, the end is known."""
    from bidiseg.dem.run import run_time_left

    row = {"rate": 100 / 3600, "t": 1000.0, "t_earliest": 1500.0, "t_bound": 7000.0, "stage": "flow"}
    assert run_time_left(row) == (5.0, 60.0)
    assert run_time_left(row | {"stage": "sample"}) == (5.0, 5.0)
    assert run_time_left(row | {"rate": None}) is None and run_time_left(row | {"t_earliest": None}) is None


def test_the_base_slip_is_the_grains_at_the_base_and_tells_a_sliding_flow_from_a_sheared_one(tmp_path):
    """flow_quality's slip takes u(0) from the grains at the base top: a flow sheared from rest at the base has
    slip ~0 (the broad coarse-grained u(0) reports more, slip_cg); the same flow sliding at 10 over the base has
    slip ~0.15 by both."""
    sheared = products.run_summary(_fake_run(tmp_path / "a", "small_on_top", u_of=lambda zr: np.maximum(zr, 0)))
    sliding = products.run_summary(_fake_run(tmp_path / "b", "small_on_top", u_of=lambda zr: 10 + np.maximum(zr, 0)))
    assert sheared["slip"] < 0.01 and sheared["slip_cg"] > 3 * sheared["slip"]
    assert sliding["slip"] > 0.1 and sliding["slip_cg"] > 0.1


def test_a_deep_series_with_one_start_finished_is_two_sided_and_not_certified(tmp_path):
    """products.series at a tier that runs both starts: the first finished run (small on top) already gives the
    initial_condition dimension and a certificate that names the missing start (it once gave a one-sided series
    with no certificate, which the fits would have taken ungated)."""
    ds = products.series([_fake_run(tmp_path, "small_on_top", seed=1)])
    assert list(ds.initial_condition.values) == list(products.INITIAL_CONDITIONS)
    cert = _cert(ds)
    assert not cert["certified"] and "one initial condition" in cert["reason"]


def test_as_if_stopped_copies_the_latest_window_of_a_start_still_sampling(tmp_path):
    """run.as_if_stopped: a finished run is returned as is; a start still sampling is copied with its latest
    n_samples dumps only, marked finished with them as its window, and its directory is left as it was; a start in
    its flow stage, or with fewer samples than a window, is refused by name."""
    from bidiseg.dem.run import as_if_stopped

    done = _fake_run(tmp_path / "a", "small_on_top", seed=1)
    assert as_if_stopped(done, tmp_path / "copies") == done
    d = _fake_run(tmp_path / "b", "large_on_top", seed=2)
    dumps = d / "dumps"
    for k in range(N_SAMPLES - 1, -1, -1):  # two more samples in front: 12, of which the latest 10 are 2-11
        (dumps / f"sample_{k:03d}.txt").rename(dumps / f"sample_{k + 2:03d}.txt")
    for k in range(2):
        (dumps / f"sample_{k:03d}.txt").write_text((dumps / "sample_002.txt").read_text())
    st = json.loads((d / "state.json").read_text())
    (d / "state.json").write_text(json.dumps(dict(st, stage="sample", samples=12)))
    before = {p: p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}
    c = as_if_stopped(d, tmp_path / "copies")
    assert c == tmp_path / "copies" / d.name
    assert sorted(p.name for p in (c / "dumps").iterdir()) == ["base.txt"] + [f"sample_{k:03d}.txt" for k in range(2, 12)]
    cs = json.loads((c / "state.json").read_text())
    assert cs["stage"] == "done" and cs["sample_window"] == {"first": 2, "last": 11} and cs["samples"] == 12
    assert before == {p: p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}
    assert products.run_info(c)[0].flow.initial_condition == "large_on_top"
    for stage, n in (("flow", 12), ("sample", N_SAMPLES - 1)):
        (d / "state.json").write_text(json.dumps(dict(st, stage=stage, samples=n)))
        with pytest.raises(ValueError, match=f"{d.name}: stage '{stage}', {n} samples"):
            as_if_stopped(d, tmp_path / f"copies_{stage}")
