"""Raising a run's t_max changes its key, not its trajectory: bidiseg.dem.run.adopt continues the old key's run as
the new scene when it has not reached its bound, and never otherwise; checkpoints follow; a re-keyed scene is
allowed only as such a continuation (tests/data/scene_rekeys.json)."""

import json
import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from bidiseg.dem import catalogue, checkpoint
from bidiseg.dem.run import adopt, run_dir

REKEYS = Path(__file__).parent / "data" / "scene_rekeys.json"


def _scenes(t_max_old=6000.0):
    new = catalogue.catalogue("deep")["chute_R3_phi0.5_th25"]
    return replace(new, steady=replace(new.steady, t_max=t_max_old)), new


def _run(root, scene, stage="flow", steady_at=None):
    d = run_dir(scene, root)
    (d / "dumps").mkdir(parents=True)
    (d / "restart.bin").write_bytes(os.urandom(2048))
    st = {"stage": stage, "wall": 5.0, "samples": 0, "history": [[3080.0, 80.6, 56.7]], "stage_start": 80.0}
    if stage in ("sample", "done"):
        st["steady_at"] = steady_at
    (d / "state.json").write_text(json.dumps(st))
    (d / "scene.json").write_text(json.dumps(scene.spec(), indent=1, sort_keys=True))
    (d / "provenance.json").write_text(json.dumps({"launches": [{"deck_hash": "1b8d7e88fb711718"}]}))
    return d


def test_a_flowing_run_is_continued_under_the_raised_bound(tmp_path):
    old, new = _scenes()
    d_old = _run(tmp_path, old)
    restart = (d_old / "restart.bin").read_bytes()
    d = adopt(new, tmp_path, inflight=tmp_path / "none")
    assert d == run_dir(new, tmp_path) and not d_old.exists()
    assert json.loads((d / "scene.json").read_text()) == new.spec()
    assert (d / "restart.bin").read_bytes() == restart
    rec = json.loads((d / "provenance.json").read_text())["adopted"]
    assert rec[0]["from"] == d_old.name and rec[0]["t"] == 3080.0
    assert (rec[0]["t_max_from"], rec[0]["t_max_to"]) == (6000.0, catalogue.R3_T_MAX)
    assert adopt(new, tmp_path, inflight=tmp_path / "none") is None  # nothing left to adopt


@pytest.mark.parametrize("stage, steady_at, adopted", [("sample", None, False), ("done", None, False),
                                                       ("sample", 3000.0, True), ("settle", None, True)])
def test_only_a_run_that_has_not_reached_its_bound_is_adopted(tmp_path, stage, steady_at, adopted):
    old, new = _scenes()
    d_old = _run(tmp_path, old, stage, steady_at)
    got = adopt(new, tmp_path, inflight=tmp_path / "none")
    assert (got is not None) == adopted and d_old.exists() != adopted


def test_a_run_differing_in_anything_but_a_smaller_t_max_is_not_adopted(tmp_path):
    old, new = _scenes()
    other = replace(old, steady=replace(old.steady, window=100.0))  # same name, another detector
    _run(tmp_path, other)
    assert adopt(new, tmp_path, inflight=tmp_path / "none") is None
    longer, _ = _scenes(t_max_old=30000.0)  # a larger bound is not a prefix of the new run
    _run(tmp_path, longer)
    assert adopt(new, tmp_path, inflight=tmp_path / "none") is None


def test_a_checkpointed_predecessor_is_restored_adopted_and_its_checkpoint_superseded(tmp_path):
    old, new = _scenes()
    _run(tmp_path / "was", old)
    checkpoint.save(tmp_path / "was", tmp_path / "inflight")
    d = adopt(new, tmp_path / "runs", inflight=tmp_path / "inflight")
    assert d is not None and (d / "restart.bin").exists()
    checkpoint.save(tmp_path / "runs", tmp_path / "inflight")
    man = json.loads((tmp_path / "inflight" / "MANIFEST.json").read_text())
    assert list(man) == [d.name] and [p.name for p in (tmp_path / "inflight").glob("*.tar.xz")] == [d.name + ".tar.xz"]


@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="needs /proc")
def test_a_run_with_a_live_worker_is_not_moved(tmp_path):
    old, new = _scenes()
    d_old = _run(tmp_path, old)
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)", "bidiseg.dem.worker", str(d_old)])
    try:
        for _ in range(200):  # until the child has exec'd (its command line is visible)
            if b"bidiseg.dem.worker" in Path(f"/proc/{proc.pid}/cmdline").read_bytes():
                break
            time.sleep(0.01)
        with pytest.raises(RuntimeError, match="a worker is running"):
            adopt(new, tmp_path, inflight=tmp_path / "none")
    finally:
        proc.kill()
    assert d_old.exists()


def test_every_rekeyed_scene_is_a_continuation_of_its_frozen_key():
    """A frozen key may change only by raising t_max, turning resampling on and/or raising min_samples (a pair
    sampled on, catalogue.CONTINUED) (tests/data/scene_rekeys.json): the old key is recomputed from the scene now
    with the old detector, and the old spec is one adopt continues, so the archived or running run of that key is
    adopted, never orphaned."""
    from bidiseg.dem.run import _CONTINUABLE, _continues

    frozen = json.loads((Path(__file__).parent / "data" / "scene_keys.json").read_text())
    for tier, rekeyed in json.loads(REKEYS.read_text())["rekeys"].items():
        cat = catalogue.catalogue(tier)
        for name, r in rekeyed.items():
            sc = cat[name]
            assert sc.key() == r["to"] and frozen[tier][name] == r["from"], (tier, name)
            assert set(r["steady_from"]) <= set(_CONTINUABLE), (tier, name)
            was = replace(sc, steady=replace(sc.steady, **r["steady_from"]))
            assert was.key() == r["from"] and _continues(was.spec(), sc.spec()), (tier, name)


def test_a_run_whose_worker_holds_its_lock_is_not_moved(tmp_path):
    old, new = _scenes()
    d_old = _run(tmp_path, old)
    code = "import sys, time; from bidiseg.dem.lock import hold; h = hold(sys.argv[1]); print('held', flush=True); time.sleep(60)"
    proc = subprocess.Popen([sys.executable, "-c", code, str(d_old)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(RuntimeError, match="a worker is running"):
            adopt(new, tmp_path, inflight=tmp_path / "none")
    finally:
        proc.kill()
        proc.wait()
    assert d_old.exists()
    assert adopt(new, tmp_path, inflight=tmp_path / "none") is not None  # released with its process


def test_an_adoption_cut_short_after_its_rename_is_finished(tmp_path):
    old, new = _scenes()
    d_old = _run(tmp_path, old)
    d_new = run_dir(new, tmp_path)
    d_old.replace(d_new)  # renamed, scene.json and provenance not yet rewritten
    assert adopt(new, tmp_path, inflight=tmp_path / "none") == d_new
    assert json.loads((d_new / "scene.json").read_text()) == new.spec()
    assert adopt(new, tmp_path, inflight=tmp_path / "none") is None  # done: nothing more, one record
    assert len(json.loads((d_new / "provenance.json").read_text())["adopted"]) == 1


def test_only_a_directory_named_by_its_own_key_is_adopted_and_never_into_a_used_one(tmp_path):
    old, new = _scenes()
    d_old = _run(tmp_path, old)
    d_old.rename(d_old.with_name(d_old.name + ".restoring"))  # an interrupted restore's leftover
    assert adopt(new, tmp_path, inflight=tmp_path / "none") is None
    d_old.with_name(d_old.name + ".restoring").rename(d_old)
    (run_dir(new, tmp_path)).mkdir()
    (run_dir(new, tmp_path) / "placement.data").write_text("x")  # a failed fresh start left files
    with pytest.raises(RuntimeError, match="already holds files"):
        adopt(new, tmp_path, inflight=tmp_path / "none")
    assert d_old.exists()


def test_a_superseded_checkpoint_is_neither_restored_nor_saved_again(tmp_path):
    old, new = _scenes()
    _run(tmp_path / "runs", old)
    checkpoint.save(tmp_path / "runs", tmp_path / "inflight")
    d = adopt(new, tmp_path / "runs", inflight=tmp_path / "inflight")
    # before any save: the predecessor's checkpoint is still committed, but is not restored beside its successor
    assert checkpoint.restore_all(tmp_path / "runs", tmp_path / "inflight") == []
    stale = _run(tmp_path / "runs", old)  # a stale copy restored by hand
    checkpoint.save(tmp_path / "runs", tmp_path / "inflight")
    man = json.loads((tmp_path / "inflight" / "MANIFEST.json").read_text())
    assert list(man) == [d.name] and stale.name not in man


def test_the_run_lock_is_exclusive_and_released_on_close(tmp_path):
    from bidiseg.dem.lock import RunLockedError, hold

    h = hold(tmp_path)
    with pytest.raises(RunLockedError, match="a worker is running"):
        hold(tmp_path)
    h.close()
    hold(tmp_path).close()


def test_a_second_worker_on_a_locked_run_refuses_before_writing(tmp_path):
    pytest.importorskip("lammps")
    from bidiseg.dem.engine import environment
    from bidiseg.dem.lock import hold

    sc = catalogue.catalogue("smoke")["chute_R3_phi0.5_th25"]
    d = run_dir(sc, tmp_path)
    d.mkdir()
    (d / "scene.json").write_text(json.dumps(sc.spec()))
    h = hold(d)
    try:
        r = subprocess.run([sys.executable, "-m", "bidiseg.dem.worker", str(d)], env=environment(),
                           capture_output=True, text=True, timeout=300)
    finally:
        h.close()
    assert r.returncode != 0 and "a worker is running" in r.stderr
    assert not (d / "state.json").exists() and not (d / "placement.data").exists()
