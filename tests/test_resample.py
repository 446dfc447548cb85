"""Resampling (Steady.resample, the deep and paper chutes): sampling goes on until the last n samples' centre of
mass and mean velocity are level (bidiseg.steadiness.drift_test), or the flow time reaches its bound; products use
that window.  Checked on synthetic dumps with a stand-in worker (no LAMMPS), against the null of a run that keeps
accelerating, and through adoption of a run that finished by the old rule."""

import json
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from test_two_sided import _dump

from bidiseg.dem import catalogue, products
from bidiseg.dem.run import adopt, run_dir


@pytest.fixture(autouse=True)
def _no_declared_continuations(monkeypatch):
    """These tests build scenes from the catalogue's deep R = 3 chute and set ``min_samples`` themselves: the
    continuations declared for the real runs (``catalogue.CONTINUED``) must not leak into them."""
    from bidiseg.dem import catalogue

    monkeypatch.setattr(catalogue, "CONTINUED", {})


N = 10


def _scene(resample=True, t_max=6000.0):
    sc = catalogue.chute(3, 0.5, 25, "deep")
    return replace(sc, steady=replace(sc.steady, resample=resample, t_max=t_max))


def _worker(tmp_path, sc, u_of_k, n_samples, t=None):
    """A stand-in worker whose run directory holds ``n_samples`` dumps, sample k at flow time 1000 + 100 k with
    mean velocity ``u_of_k(k)`` and a level large-grain centre of mass."""
    d = run_dir(sc, tmp_path)
    (d / "dumps").mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(1)
    for k in range(n_samples):
        z = np.concatenate([rng.uniform(1, 61, 300), rng.uniform(20, 50, 20)])
        diam = np.concatenate([np.ones(300), np.full(20, 3.0)])
        typ = np.concatenate([np.ones(300), np.full(20, 2)])
        step = int((sc.flow.settle_time + 1000 + 100 * k) / sc.contact.dt)
        _dump(d / "dumps" / f"sample_{k:03d}.txt", step, z, diam, typ, np.full(320, u_of_k(k)))
    t_now = sc.flow.settle_time + 1000 + 100 * (n_samples - 1) if t is None else t
    state = {"stage": "sample", "samples": n_samples, "steady_at": 900.0}
    return SimpleNamespace(scene=sc, state=state, dir=d, nprocs=1, time=lambda: t_now)


def level(k):
    return 90.0 + 0.1 * np.sin(k)


def accelerating(k):  # +1 per 100 time units: 10 % over a 10-sample window
    return 80.0 + 1.0 * k


def test_a_window_still_accelerating_is_sampled_on_and_the_level_one_is_kept(tmp_path):
    sc = _scene()
    ramp = lambda k: 80.0 + 2.5 * k if k < 4 else level(k)  # noqa: E731
    w = _worker(tmp_path, sc, ramp, N)
    assert not sc.flow.sampled_enough(w)  # samples 0-9 include the ramp
    assert not w.state["sample_window"]["steady"] and not w.state["sample_window"]["bound"]
    w = _worker(tmp_path, sc, ramp, N + 4)
    assert sc.flow.sampled_enough(w)
    win = w.state["sample_window"]
    assert (win["first"], win["last"]) == (4, 13) and win["steady"] and abs(win["u_drift"]) < 0.01
    assert abs(win["u_last"] - level(13)) < 0.05  # the last judged sample's mean velocity, for status
    w.state["stage"] = "done"
    files = products._sample_files(w.dir, w.state)
    assert [f.name for f in files] == [f"sample_{k:03d}.txt" for k in range(4, 14)]


def test_a_run_that_keeps_accelerating_stops_only_at_its_bound(tmp_path):
    sc = _scene(t_max=1500.0)
    w = _worker(tmp_path, sc, accelerating, N + 5)  # flow time 2400 < 1500 + 1000
    assert not sc.flow.sampled_enough(w)
    w = _worker(tmp_path, sc, accelerating, N + 5, t=sc.flow.settle_time + 2500.0)
    assert sc.flow.sampled_enough(w)
    assert w.state["sample_window"]["bound"] and not w.state["sample_window"]["steady"]


def test_without_resampling_n_samples_end_the_run_whatever_they_do(tmp_path):
    sc = _scene(resample=False)
    w = _worker(tmp_path, sc, accelerating, N)
    assert sc.flow.sampled_enough(w) and "sample_window" not in w.state
    assert not sc.flow.sampled_enough(_worker(tmp_path / "b", sc, accelerating, N - 1))
    assert len(products._sample_files(w.dir, w.state)) == N


def test_a_window_whose_dumps_are_missing_is_refused(tmp_path):
    sc = _scene()
    w = _worker(tmp_path, sc, level, N)
    w.state["sample_window"] = {"first": 2}
    w.state["samples"] = N + 2
    with pytest.raises(RuntimeError, match="sample_010.txt, sample_011.txt"):
        products._sample_files(w.dir, w.state)


def test_resampling_is_not_in_the_key_of_a_scene_without_it_and_round_trips():
    from bidiseg.dem.scene import Scene

    off, on = _scene(resample=False), _scene(resample=True)
    assert "resample" not in off.spec()["steady"] and on.spec()["steady"]["resample"] is True
    assert off.key() != on.key() and Scene.from_spec(on.spec()) == on and Scene.from_spec(off.spec()) == off
    assert catalogue.catalogue("deep")["chute_R6_phi0.5_th25"].steady.resample
    assert not catalogue.catalogue("mini")["chute_R6_phi0.5_th25"].steady.resample
    smoke = catalogue.catalogue("smoke")["chute_R3_phi0.5_th25"]  # 3 samples: no drift and error from them
    with pytest.raises(ValueError, match="n_samples = 3"):
        replace(smoke, steady=replace(smoke.steady, resample=True))


def _run(root, scene, stage, steady_at, samples=N):
    d = run_dir(scene, root)
    (d / "dumps").mkdir(parents=True)
    (d / "restart.bin").write_bytes(b"x" * 64)
    st = {"stage": stage, "wall": 5.0, "samples": samples, "history": [[4520.0, 94.2, 58.9]], "stage_start": 4520.0,
          "steady_at": steady_at}
    (d / "state.json").write_text(json.dumps(st))
    (d / "scene.json").write_text(json.dumps(scene.spec(), indent=1, sort_keys=True))
    (d / "provenance.json").write_text(json.dumps({"launches": []}))
    return d


def test_a_run_finished_by_the_old_rule_is_adopted_back_into_sampling(tmp_path):
    old, new = _scene(resample=False, t_max=catalogue.R3_T_MAX), catalogue.chute(3, 0.5, 25, "deep")
    assert new.steady.resample and new.steady.t_max == old.steady.t_max
    _run(tmp_path, old, "done", 4520.0)
    d = adopt(new, tmp_path, inflight=tmp_path / "none")
    assert d == run_dir(new, tmp_path)
    st = json.loads((d / "state.json").read_text())
    assert st["stage"] == "sample" and st["samples"] == N
    rec = json.loads((d / "provenance.json").read_text())["adopted"][0]
    assert (rec["resample_from"], rec["resample_to"], rec["stage"]) == (False, True, "done")


@pytest.mark.parametrize("stage, steady_at", [("done", None), ("sample", None)])
def test_a_run_at_its_bound_is_not_adopted_into_resampling(tmp_path, stage, steady_at):
    old, new = _scene(resample=False, t_max=catalogue.R3_T_MAX), catalogue.chute(3, 0.5, 25, "deep")
    _run(tmp_path, old, stage, steady_at)
    assert adopt(new, tmp_path, inflight=tmp_path / "none") is None


def test_resampling_is_never_turned_off_by_adoption(tmp_path):
    on, off = _scene(resample=True, t_max=6000.0), _scene(resample=False, t_max=catalogue.R3_T_MAX)
    _run(tmp_path, on, "sample", 4520.0)
    assert adopt(off, tmp_path, inflight=tmp_path / "none") is None


def test_status_of_a_resampling_run_gives_its_window_and_an_open_end():
    from bidiseg.dem.run import run_status, run_time_left

    sc = catalogue.chute(3, 0.5, 25, "deep")
    win = {"first": 2, "com_drift": 0.1, "com_noise": 0.3, "u_drift": 0.03, "u_noise": 0.002, "steady": False,
           "bound": False}
    st = {"stage": "sample", "samples": 12, "stage_start": 4520.0, "wall": 3600.0, "history": [[4520.0, 94.0, 58.9]],
          "steady_at": 4520.0, "sample_window": win}
    row = run_status("r", sc, st)
    assert row["sample_window"] == win and row["t"] == 5720.0 and row["t_earliest"] == 5820.0
    assert (row["u"], row["z_com"]) == (94.0, 58.9)  # a window recorded before its last sample's values were
    now = run_status("r", sc, {**st, "sample_window": {**win, "u_last": 97.1, "z_com_last": 60.2}})
    assert (now["u"], now["z_com"]) == (97.1, 60.2)  # the latest judged sample, not the flow stage's last chunk
    # what the cost page reads instead of parsing run names: the scene's R, phibar, start and the flow time
    assert (row["R"], row["phibar"], row["initial_condition"]) == (3, 0.5, "small_on_top")
    assert row["t_flow"] == 5720.0 - sc.flow.time_origin() == 5720.0 - sc.flow.settle_time
    from bidiseg.cli import _window_text

    assert _window_text(row) == ("samples 2-11: mean u drifts +3.0 +- 0.2 %, large COM +0.10 +- 0.30 d^s: sampling "
                                 "on; velocity: |drift| + 99 % error = 3.00 + 3.36 x 0.20 = 3.67 % > 2 %")
    com = {**row, "sample_window": {**win, "com_drift": 1.5, "u_drift": 0.01}}  # what holds it, named
    assert _window_text(com).endswith("sampling on; centre of mass: drift +1.50 d^s outside its 99 % interval +-1.01")
    row["sample_window"] = {**win, "last": 10}  # sample 11 taken, not yet judged
    assert _window_text(row).startswith("samples 2-10:")
    cont = run_status("r", _more(sc, 26), {**st, "sample_window": {**win, "steady": True}})
    assert _window_text(cont).endswith("level (judged last; sampling on to 26 samples)")  # not yet judged again
    # an old record (no "last") seen after more samples: still the 10 samples it judged, not up to the latest
    assert _window_text({**cont, "samples": 17}).startswith("samples 2-11:")
    assert cont["t_earliest"] == 4520.0 + 26 * 100.0
    fewest, most = run_time_left(row)
    assert most > 10 * fewest  # the end is open: up to the bound
    plain = run_status("r", replace(sc, steady=replace(sc.steady, resample=False)), {**st, "samples": 8})
    assert run_time_left(plain)[0] == run_time_left(plain)[1]  # without resampling the end is known


def test_a_resampled_run_is_archived_from_its_window_only(tmp_path):
    import shutil

    from test_two_sided import _fake_run

    d = _fake_run(tmp_path, "small_on_top", seed=1)
    for k in (10, 11):  # two samples beyond the first ten, as a resampled run takes them
        shutil.copy(d / "dumps" / f"sample_{k - 10:03d}.txt", d / "dumps" / f"sample_{k:03d}.txt")
    st = json.loads((d / "state.json").read_text())
    all_t = products.chute_profile(d).t_sample.values
    st.update(samples=12, sample_window={"first": 2, "steady": True, "bound": False})
    (d / "state.json").write_text(json.dumps(st))
    ds = products.chute_profile(d)
    assert ds.sizes["sample"] == N
    np.testing.assert_allclose(ds.t_sample.values, all_t[2:])  # samples 2-11 (10, 11 repeat 0, 1)


# -- a pair sampled on (Steady.min_samples, steadiness.continuation, catalogue.CONTINUED) --

def _more(sc, m):
    return replace(sc, steady=replace(sc.steady, min_samples=m))


def test_min_samples_is_keyless_at_zero_checked_and_round_trips():
    from bidiseg.dem.scene import Scene, Steady

    sc = catalogue.chute(3, 0.5, 25, "deep")
    assert "min_samples" not in sc.spec()["steady"]  # every existing key unchanged (tests/data/scene_keys.json)
    more = _more(sc, 26)
    assert more.spec()["steady"]["min_samples"] == 26 and more.key() != sc.key() and Scene.from_spec(more.spec()) == more
    for bad in (-1, 1000, 2.5, True):
        with pytest.raises(ValueError, match="min_samples"):
            Steady(resample=True, min_samples=bad)
    with pytest.raises(ValueError, match="needs steady.resample"):
        Steady(min_samples=12)


def test_min_samples_keeps_a_level_window_sampling_and_moves_the_bound(tmp_path):
    sc = _more(_scene(t_max=1500.0), N + 3)
    plain = _worker(tmp_path / "plain", _scene(t_max=1500.0), level, N)
    assert plain.scene.flow.sampled_enough(plain)  # the null: without min_samples this window ends the run
    assert not sc.flow.sampled_enough(_worker(tmp_path, sc, level, N))
    assert not sc.flow.sampled_enough(_worker(tmp_path, sc, level, N + 2))
    w = _worker(tmp_path, sc, level, N + 3)
    assert sc.flow.sampled_enough(w) and (w.state["sample_window"]["first"], w.state["sample_window"]["last"]) == (3, 12)
    # an accelerating run: the bound is t_max + min_samples x 100 = 2800, not 2500
    acc = _worker(tmp_path / "acc", sc, accelerating, N + 3, t=sc.flow.settle_time + 2500.0)
    assert not sc.flow.sampled_enough(acc)
    assert sc.flow.expected_time(sc) == sc.flow.settle_time + 1500.0 + (N + 3) * 100.0
    # Scene.flow_bound, the one place the bound is written: the worker's stop, the projection and the page read it
    assert (sc.flow_bound, _scene(t_max=1500.0).flow_bound) == (1500.0 + (N + 3) * 100.0, 1500.0 + N * 100.0)
    assert sc.flow.sampled_enough(_worker(tmp_path / "at", sc, accelerating, N + 3, t=sc.flow.settle_time + 2800.0))
    assert "flow_bound" not in json.dumps(sc.spec())


def _stopped(root, sc, at_bound):
    """A deep run that took 16 samples and stopped on samples 6-15, by its rate test or at its bound."""
    d = _run(root, sc, "done", 4520.0, samples=16)
    st = json.loads((d / "state.json").read_text())
    st["sample_window"] = {"first": 6, "last": 15, "steady": not at_bound, "bound": at_bound}
    (d / "state.json").write_text(json.dumps(st))
    return d, st


def test_a_run_stopped_by_its_rate_test_is_sampled_on_under_more_samples(tmp_path):
    sc = catalogue.chute(3, 0.5, 25, "deep")
    d, st = _stopped(tmp_path, sc, at_bound=False)
    new = _more(sc, 26)
    assert adopt(_more(sc, 0), tmp_path, inflight=tmp_path / "none") is None  # the same scene: nothing to continue
    d2 = adopt(new, tmp_path, inflight=tmp_path / "none")
    assert d2 == run_dir(new, tmp_path) and not d.exists()
    st2 = json.loads((d2 / "state.json").read_text())
    assert st2["stage"] == "sample" and st2["samples"] == 16 and st2["sample_window"] == st["sample_window"]
    rec = json.loads((d2 / "provenance.json").read_text())["adopted"][0]
    assert (rec["min_samples_from"], rec["min_samples_to"], rec["stage"]) == (0, 26, "done")
    assert adopt(_more(sc, 20), tmp_path, inflight=tmp_path / "none") is None  # fewer samples never continue more


def test_a_finished_resampled_run_rekeyed_by_its_bound_only_is_set_back_to_sampling(tmp_path):
    """Adoption sets any finished resampling run back to sampling (the worker judges it on resuming and finishes at
    once when the rule is met: checked by sampled_enough on the same samples)."""
    sc = catalogue.chute(3, 0.5, 25, "deep")
    d, st = _stopped(tmp_path, sc, at_bound=False)
    higher = replace(sc, steady=replace(sc.steady, t_max=sc.steady.t_max + 1000.0))
    d2 = adopt(higher, tmp_path, inflight=tmp_path / "none")
    assert json.loads((d2 / "state.json").read_text())["stage"] == "sample"
    w = _worker(tmp_path / "w", higher, level, 16)
    assert higher.flow.sampled_enough(w)  # the same rule on level samples: done again at once


def test_a_declared_continuation_with_nothing_to_continue_is_not_started_from_scratch(tmp_path, monkeypatch):
    from bidiseg.dem.run import regenerate

    monkeypatch.setenv("BIDISEG_INFLIGHT", str(tmp_path / "inflight"))
    with pytest.raises(RuntimeError, match="declared to be sampled on .* not started from t = 0"):
        regenerate(_more(catalogue.chute(3, 0.5, 25, "deep"), 26), tmp_path / "runs", progress=False)
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_a_run_stopped_at_its_bound_is_not_sampled_on(tmp_path):
    sc = catalogue.chute(3, 0.5, 25, "deep")
    _stopped(tmp_path, sc, at_bound=True)
    assert adopt(_more(sc, 26), tmp_path, inflight=tmp_path / "none") is None


def _cert(certified):
    return {"initial_conditions": ["large_on_top", "small_on_top"], "certified": certified}


def test_continuation_samples_both_starts_of_an_uncertified_pair_on():
    from bidiseg.steadiness import MAX_CONTINUATIONS, continuation

    samples, free = {"small_on_top": 16, "large_on_top": 11}, {"small_on_top": False, "large_on_top": False}
    assert continuation(_cert(True), samples, free) is None  # the null: a certified pair is left alone
    assert continuation(_cert(False), samples, free) == {"small_on_top": 26, "large_on_top": 21}
    with pytest.raises(ValueError, match="stopped at their bound"):
        continuation(_cert(False), samples, {**free, "large_on_top": True})
    with pytest.raises(ValueError, match="sampled on 3 times"):
        continuation(_cert(False), samples, free, rounds=MAX_CONTINUATIONS)
    with pytest.raises(ValueError, match="two starts"):
        continuation(_cert(False), {"small_on_top": 16}, free)
    with pytest.raises(ValueError, match="one start only"):
        continuation({"initial_conditions": ["small_on_top"], "certified": False}, {"small_on_top": 16},
                     {"small_on_top": False})


def test_a_declared_continuation_rekeys_only_its_run(monkeypatch):
    before = {k: s.key() for k, s in catalogue.catalogue("deep").items()}
    monkeypatch.setitem(catalogue.CONTINUED, ("deep", "chute_R3_phi0.5_th25"), 26)
    after = catalogue.catalogue("deep")
    assert after["chute_R3_phi0.5_th25"].steady.min_samples == 26
    assert {k for k, s in after.items() if s.key() != before[k]} == {"chute_R3_phi0.5_th25"}
    assert catalogue.chute(3, 0.5, 25, "mini").steady.min_samples == 0  # per tier


def test_status_projects_where_a_sampling_run_will_stop(tmp_path, capsys):
    """bidiseg.dem.run.projected_end on a stand-in run whose mean velocity relaxes (tau = 1000 time units, 10 per
    sample) and is still rising over its first 14 samples: it stops later than now and the status line says
    so; one rising on a straight line has none and the status line says why; a run that does not resample, or has
    fewer samples than a window, has no projection."""
    from bidiseg.cli import main
    from bidiseg.dem.run import projected_end

    sc = _scene()
    w = _worker(tmp_path, sc, lambda k: 100.0 - 12.0 * np.exp(-k / 10.0) + 0.02 * np.sin(3 * k), 14)
    (w.dir / "scene.json").write_text(json.dumps(sc.spec()))
    st = {**w.state, "stage_start": sc.flow.settle_time + 900.0, "wall": 3600.0, "history": [],
          "sample_window": {"first": 3, "last": 12, "com_drift": 0.0, "com_noise": 1.0, "u_drift": 0.04,
                            "u_noise": 0.001, "steady": False, "bound": False}}
    (w.dir / "state.json").write_text(json.dumps(st))
    p = projected_end(w.dir)
    assert p is not None and 0.9 < p["stopped"] and 1000 + 100 * 13 < p["t_stop"][1] < 1000 + 100 * 40
    assert abs(p["u_inf"] - 100.0) < 1.0 and abs(p["tau"] - 1000.0) < 150 and p["hours"] > 0
    assert main(["status", "--runs", str(tmp_path)]) == 0
    assert "projected from its samples (u -> 100.0, tau 1" in capsys.readouterr().out
    # restored from a checkpoint: the dumps before its window (3) are not in the run directory; projected from the
    # samples it holds, the same stop
    for i in range(3):
        (w.dir / "dumps" / f"sample_{i:03d}.txt").unlink()
    q = projected_end(w.dir)
    assert "why" not in q and abs(q["t_stop"][1] - p["t_stop"][1]) <= 200 and abs(q["u_inf"] - 100.0) < 1.0
    (w.dir / "state.json").write_text(json.dumps({**st, "samples": 9}))
    assert projected_end(w.dir) is None
    # a pair sampled on to 24 samples, its velocity level from ~sample 8 (tau = 3 samples): no window ends before
    # the 24th, whatever its last judgement (window 3-12, before the continuation) said
    more = _more(sc, 24)
    fast = _worker(tmp_path / "more", more, lambda k: 100.0 - 12.0 * np.exp(-k / 3.0) + 0.02 * np.sin(3 * k), 18)
    (fast.dir / "scene.json").write_text(json.dumps(more.spec()))
    (fast.dir / "state.json").write_text(json.dumps({**st, "samples": 18}))
    assert projected_end(fast.dir)["t_stop"][0] == 1000 + 100 * 23
    for i in range(5):  # restored from a checkpoint without its first 5 dumps: still no window before the 24th
        (fast.dir / "dumps" / f"sample_{i:03d}.txt").unlink()
    assert projected_end(fast.dir)["t_stop"][0] == 1000 + 100 * 23
    # still rising on a straight line (the deep R = 3 large-on-top start at its 26th sample): no relaxation to
    # project from, and the status line says why instead of saying nothing
    lin = _worker(tmp_path / "lin", sc, lambda k: 80.0 + 0.4 * k + 0.02 * np.sin(3 * k), 14)
    (lin.dir / "scene.json").write_text(json.dumps(sc.spec()))
    (lin.dir / "state.json").write_text(json.dumps(st))
    p = projected_end(lin.dir)
    assert "tau unresolved" in p["why"] and np.isnan(p["t_stop"]).all() and np.isnan(p["hours"])
    capsys.readouterr()
    assert main(["status", "--runs", str(tmp_path / "lin")]) == 0
    assert "no projection from its samples: " in capsys.readouterr().out
    plain = _scene(resample=False)
    (w.dir / "scene.json").write_text(json.dumps(plain.spec()))
    (w.dir / "state.json").write_text(json.dumps(st))
    assert projected_end(w.dir) is None
