"""Checkpoints of runs in flight (bidiseg.dem.checkpoint): a consistent, verified round trip; a corrupt
restart is named with the command that recovers; a finished run's checkpoint is pruned."""

import hashlib
import json
import os

import pytest

from bidiseg import cli
from bidiseg.dem import checkpoint


@pytest.fixture(autouse=True)
def _no_declared_continuations(monkeypatch):
    """These tests build scenes from the catalogue's deep R = 3 chute and set ``min_samples`` themselves: the
    continuations declared for the real runs (``catalogue.CONTINUED``) must not leak into them."""
    from bidiseg.dem import catalogue

    monkeypatch.setattr(catalogue, "CONTINUED", {})


def _fake_run(root, name="chute_R6_phi0.5_th25-deep-0123456789abcdef", stage="flow", with_sha=True):
    d = root / name
    (d / "dumps").mkdir(parents=True)
    restart = os.urandom(4096)
    (d / "restart.bin").write_bytes(restart)
    state = {"stage": stage, "wall": 12.5, "samples": 2, "history": [[1.0, 2.0, 3.0]]}
    if with_sha:
        state["restart_sha256"] = hashlib.sha256(restart).hexdigest()
    (d / "state.json").write_text(json.dumps(state))
    (d / "scene.json").write_text('{"name": "x"}')
    (d / "provenance.json").write_text('{"launches": []}')
    (d / "dumps" / "sample_000.txt").write_text("ITEM: TIMESTEP\n0\n")
    return d


def test_round_trip_restores_identical_files(tmp_path):
    run = _fake_run(tmp_path / "runs")
    written = checkpoint.save(tmp_path / "runs", tmp_path / "inflight")
    assert [p.name for p in written] == [run.name + ".tar.xz"]
    man = json.loads((tmp_path / "inflight" / "MANIFEST.json").read_text())
    assert man[run.name]["stage"] == "flow" and man[run.name]["samples"] == 2
    fresh = tmp_path / "elsewhere"
    restored = checkpoint.restore_all(fresh, tmp_path / "inflight")
    assert restored == [fresh / run.name]
    for rel in ("restart.bin", "state.json", "scene.json", "provenance.json", "dumps/sample_000.txt"):
        assert (fresh / run.name / rel).read_bytes() == (run / rel).read_bytes(), rel
    checkpoint.verify_restart(fresh / run.name)
    # a second restore does nothing (the run exists); restoring over a live run is refused
    assert checkpoint.restore_all(fresh, tmp_path / "inflight") == []
    with pytest.raises(checkpoint.CheckpointError, match="already holds a run"):
        checkpoint.restore(fresh / run.name, tmp_path / "inflight")


def test_tampered_archive_is_refused(tmp_path):
    run = _fake_run(tmp_path / "runs")
    checkpoint.save(tmp_path / "runs", tmp_path / "inflight")
    arc = tmp_path / "inflight" / f"{run.name}.tar.xz"
    data = bytearray(arc.read_bytes())
    data[len(data) // 2] ^= 0xFF
    arc.write_bytes(bytes(data))
    with pytest.raises(checkpoint.CheckpointError, match="SHA-256"):
        checkpoint.restore(tmp_path / "new" / run.name, tmp_path / "inflight")
    assert not (tmp_path / "new" / run.name).exists()


def test_corrupt_restart_names_the_recovery(tmp_path):
    run = _fake_run(tmp_path / "runs")
    data = bytearray((run / "restart.bin").read_bytes())
    data[100] ^= 0x01
    (run / "restart.bin").write_bytes(bytes(data))
    with pytest.raises(checkpoint.CheckpointError, match="bidiseg checkpoint restore"):
        checkpoint.verify_restart(run)


def _stopped_between_state_and_rename(tmp_path):
    """A run whose worker wrote the state naming a new restart.tmp, then stopped before renaming it."""
    run = _fake_run(tmp_path / "runs")
    new = os.urandom(4096)
    (run / "restart.tmp").write_bytes(new)
    st = json.loads((run / "state.json").read_text())
    st["restart_sha256"] = hashlib.sha256(new).hexdigest()
    (run / "state.json").write_text(json.dumps(st))
    return run, new


def test_interrupted_save_is_completed(tmp_path):
    """The worker writes the state (naming the new checksum) before renaming restart.tmp: a run stopped
    between the two resumes from restart.tmp."""
    run, new = _stopped_between_state_and_rename(tmp_path)
    checkpoint.verify_restart(run)
    assert (run / "restart.bin").read_bytes() == new and not (run / "restart.tmp").exists()


def test_snapshot_refuses_a_restart_that_disagrees_with_its_state(tmp_path):
    run = _fake_run(tmp_path / "runs")
    (run / "restart.bin").write_bytes(os.urandom(4096))  # newer restart, state still names the old one
    with pytest.raises(checkpoint.CheckpointError, match="disagree"):
        checkpoint._snapshot(run, tries=2)


def test_old_state_without_checksum_needs_restart_no_newer_than_state(tmp_path):
    run = _fake_run(tmp_path / "runs", with_sha=False)
    os.utime(run / "restart.bin", ns=(2_000_000_000_000_000_000, 2_000_000_000_000_000_000))
    with pytest.raises(checkpoint.CheckpointError):
        checkpoint._snapshot(run, tries=2)
    os.utime(run / "state.json", ns=(2_000_000_000_000_000_001, 2_000_000_000_000_000_001))
    assert set(checkpoint._snapshot(run, tries=1)) >= {"restart.bin", "state.json"}


def test_finished_run_is_pruned(tmp_path):
    run = _fake_run(tmp_path / "runs")
    checkpoint.save(tmp_path / "runs", tmp_path / "inflight")
    st = json.loads((run / "state.json").read_text())
    st["stage"] = "done"
    (run / "state.json").write_text(json.dumps(st))
    assert checkpoint.save(tmp_path / "runs", tmp_path / "inflight") == []
    assert json.loads((tmp_path / "inflight" / "MANIFEST.json").read_text()) == {}
    assert not list((tmp_path / "inflight").glob("*.tar.xz"))


def test_cli_checkpoint(tmp_path, capsys):
    _fake_run(tmp_path / "runs")
    assert cli.main(["checkpoint", "save", "--runs", str(tmp_path / "runs"), "--to", str(tmp_path / "c")]) == 0
    assert "1 run(s) checkpointed" in capsys.readouterr().out
    assert cli.main(["checkpoint", "save", "--runs", str(tmp_path / "nope")]) == 2
    assert "no such directory" in capsys.readouterr().err


def test_snapshot_of_a_run_stopped_between_state_and_rename_takes_restart_tmp(tmp_path):
    run, new = _stopped_between_state_and_rename(tmp_path)
    assert checkpoint._snapshot(run, tries=1)["restart.bin"] == new
    checkpoint.save(tmp_path / "runs", tmp_path / "inflight")
    checkpoint.restore_all(tmp_path / "b", tmp_path / "inflight")
    checkpoint.verify_restart(tmp_path / "b" / run.name)
    assert (tmp_path / "b" / run.name / "restart.bin").read_bytes() == new


def test_a_resampling_run_is_checkpointed_without_the_samples_before_its_window(tmp_path):
    run = _fake_run(tmp_path / "runs", stage="sample")
    st = json.loads((run / "state.json").read_text())
    for k in range(1, 13):
        (run / "dumps" / f"sample_{k:03d}.txt").write_text(f"ITEM: TIMESTEP\n{k}\n")
    st.update(samples=13, sample_window={"first": 3, "steady": False, "bound": False})
    (run / "state.json").write_text(json.dumps(st))
    checkpoint.save(tmp_path / "runs", tmp_path / "inflight")
    out = tmp_path / "back"
    checkpoint.restore_all(out, tmp_path / "inflight")
    got = sorted(p.name for p in (out / run.name / "dumps").iterdir())
    assert got == [f"sample_{k:03d}.txt" for k in range(3, 13)]
    assert (run / "dumps" / "sample_000.txt").exists()  # the run directory keeps them


@pytest.mark.parametrize("bound", [False, True])
def test_a_finished_start_that_may_be_sampled_on_is_kept_until_it_can_not(tmp_path, bound):
    """A deep start stopped by its rate test stays checkpointed (its pair may be sampled on,
    bidiseg.steadiness.continuation), and continues from the checkpoint alone on a fresh machine; the null, one
    stopped at its bound, is pruned as before."""
    from dataclasses import replace

    from bidiseg.dem import catalogue
    from bidiseg.dem.run import adopt, run_dir

    sc = catalogue.chute(3, 0.5, 25, "deep")
    run = _fake_run(tmp_path / "runs", name=run_dir(sc, tmp_path / "runs").name, stage="sample")
    (run / "scene.json").write_text(json.dumps(sc.spec(), indent=1, sort_keys=True))
    checkpoint.save(tmp_path / "runs", tmp_path / "inflight")
    st = json.loads((run / "state.json").read_text())
    st.update(stage="done", steady_at=4520.0, samples=2,
              sample_window={"first": 0, "last": 1, "steady": not bound, "bound": bound})
    (run / "state.json").write_text(json.dumps(st))
    assert checkpoint.continuable(run) == (not bound)
    written = checkpoint.save(tmp_path / "runs", tmp_path / "inflight")
    man = json.loads((tmp_path / "inflight" / "MANIFEST.json").read_text())
    if bound:
        assert written == [] and man == {}
        return
    assert [p.name for p in written] == [f"{run.name}.tar.xz"] and man[run.name]["stage"] == "done"
    assert checkpoint.save(tmp_path / "runs", tmp_path / "inflight") == []  # finished: not packed again
    restart = os.urandom(4096)  # unless its restart is replaced (a repaired one): then packed once more
    (run / "restart.bin").write_bytes(restart)
    (run / "state.json").write_text(json.dumps(dict(st, restart_sha256=hashlib.sha256(restart).hexdigest())))
    assert [p.name for p in checkpoint.save(tmp_path / "runs", tmp_path / "inflight")] == [f"{run.name}.tar.xz"]
    assert checkpoint.save(tmp_path / "runs", tmp_path / "inflight") == []
    more = replace(sc, steady=replace(sc.steady, min_samples=12))
    d = adopt(more, tmp_path / "fresh", inflight=tmp_path / "inflight")  # a fresh machine: nothing on disk
    assert d == run_dir(more, tmp_path / "fresh")
    assert json.loads((d / "state.json").read_text())["stage"] == "sample"


def test_a_finished_start_is_let_go_once_its_pair_is_certified_or_its_rounds_are_used_up(tmp_path, monkeypatch):
    import xarray as xr

    from bidiseg.dem import catalogue
    from bidiseg.dem.run import run_dir

    sc = catalogue.chute(3, 0.5, 25, "deep")
    run = _fake_run(tmp_path / "runs", name=run_dir(sc, tmp_path / "runs").name, stage="done")
    (run / "scene.json").write_text(json.dumps(sc.spec(), indent=1, sort_keys=True))
    st = json.loads((run / "state.json").read_text())
    st.update(steady_at=4520.0, sample_window={"first": 0, "last": 1, "steady": True, "bound": False})
    (run / "state.json").write_text(json.dumps(st))
    monkeypatch.setenv("BIDISEG_ARCHIVE", str(tmp_path / "archive"))
    assert checkpoint.continuable(run)  # nothing archived yet
    (tmp_path / "archive" / "deep").mkdir(parents=True)

    def archive(certified, key):
        xr.Dataset(attrs={"steady_certificate": json.dumps({"0.5": {"certified": certified}}),
                          "scene": json.dumps({"0.5": {"small_on_top": f"{sc.name}-{key}"}})}).to_netcdf(
            tmp_path / "archive" / "deep" / "profiles_R3_theta25.nc")

    archive(False, sc.key())
    assert checkpoint.continuable(run)  # its pair failed: it may be sampled on
    archive(True, "0" * 16)
    assert checkpoint.continuable(run)  # the null: another run of the phibar certified, not this one
    archive(True, sc.key())
    assert not checkpoint.continuable(run)
    archive(False, sc.key())
    prov = {"launches": [], "adopted": [{"from": f"{sc.name}-deep-{k:016d}", "min_samples_from": 10 * k,
                                         "min_samples_to": 10 * k + 10} for k in range(3)]}
    (run / "provenance.json").write_text(json.dumps(prov))
    assert not checkpoint.continuable(run)  # sampled on MAX_CONTINUATIONS times
    (run / "scene.json").write_text("{")
    assert not checkpoint.continuable(run)  # unreadable: not kept, and save does not fail on it
    assert checkpoint.save(tmp_path / "runs", tmp_path / "inflight") == []


def test_dump_names_are_frozen(tmp_path):
    """Checkpoints in data/inflight and the run directories in flight hold dumps by these names
    (bidiseg.dem.layout): renaming them would orphan every run's samples, so the names are frozen here."""
    from bidiseg.dem import layout

    assert layout.dump_file(tmp_path, layout.SAMPLE, 7) == tmp_path / "dumps" / "sample_007.txt"
    assert layout.dump_name(layout.SPACETIME, 12) == "spacetime_00012"
    for name in ("sample_010.txt", "sample_002.txt", "spacetime_00001.txt", "base.txt"):
        (tmp_path / "dumps").mkdir(exist_ok=True)
        (tmp_path / "dumps" / name).touch()
    assert [p.name for p in layout.dump_files(tmp_path, layout.SAMPLE)] == ["sample_002.txt", "sample_010.txt"]
    assert [p.name for p in layout.dump_files(tmp_path, layout.SPACETIME)] == ["spacetime_00001.txt"]


def test_dump_files_order_by_number_past_the_padding(tmp_path):
    """sample_1000 comes after sample_999 (string order would put it before sample_101); a float number raises."""
    from bidiseg.dem import layout

    (tmp_path / "dumps").mkdir()
    for i in (999, 1000, 101):
        layout.dump_file(tmp_path, layout.SAMPLE, i).touch()
    assert [p.name for p in layout.dump_files(tmp_path, layout.SAMPLE)] == [
        "sample_101.txt", "sample_999.txt", "sample_1000.txt"]
    assert layout.base_file(tmp_path) == tmp_path / "dumps" / "base.txt"
    with pytest.raises(TypeError):
        layout.dump_name(layout.SAMPLE, 3.0)
