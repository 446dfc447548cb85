"""The hand scripts that look after DEM runs (scripts/): the per-core queue runner and the set-aside packer.

Both guard compute or data that exists nowhere else: ``runq.sh`` decides which run a core takes next, and
``gather_setaside.py`` packs the only surviving copy of a resampled deep run's early samples.  These tests run them
on synthetic inputs (a stand-in for ``bidiseg``; a throw-away git repository of checkpoints)."""

from __future__ import annotations

import importlib.util
import io
import json
import os
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np
import pytest

SCRIPTS = Path(__file__).parents[1] / "scripts"


# --- runq.sh ---------------------------------------------------------------------------------------------------

FAKE_BIDISEG = """#!/usr/bin/env bash
# stand-in for `bidiseg regenerate SCENE --tier TIER ...`: fails for scenes named bad*, and appends to the queue
# once (as a person editing it while it runs would)
echo "$2 $4" >> "$RUNQ_CALLS"
if [ "$2" = first ] && [ ! -e "$RUNQ_CALLS.edited" ]; then touch "$RUNQ_CALLS.edited"; echo "mini added" >> "$RUNQ_FILE"; fi
case "$2" in bad*) exit 3;; esac
"""


@pytest.mark.skipif(sys.platform == "win32", reason="bash script")
def test_runq_runs_each_line_once_records_failures_and_rereads_the_queue(tmp_path):
    fake = tmp_path / "bidiseg"
    fake.write_text(FAKE_BIDISEG)
    q = tmp_path / "queue_core9.txt"
    q.write_text("# a comment\nmini first\n\nmini bad_scene\ndeep second\n")
    (tmp_path / "queue_core9.done").write_text("deep second\n")  # finished in an earlier session: skipped
    calls = tmp_path / "calls"
    # run through bash, so a tmp mounted noexec does not fail every line (runq.sh expands $BIDISEG unquoted)
    env = {**os.environ, "BIDISEG": f"bash {fake}", "RUNQ_CALLS": str(calls), "RUNQ_FILE": str(q)}
    subprocess.run(["bash", str(SCRIPTS / "runq.sh"), str(q), str(tmp_path / "runs")], env=env, check=True,
                   timeout=60)
    assert calls.read_text().split("\n")[:-1] == ["first mini", "bad_scene mini", "added mini"]
    assert (tmp_path / "queue_core9.done").read_text().split("\n")[:-1] == ["deep second", "mini first", "mini added"]
    assert (tmp_path / "queue_core9.failed").read_text() == "mini bad_scene\n"
    log = (tmp_path / "queue_core9.log").read_text()
    assert "FAILED mini bad_scene" in log and log.rstrip().endswith("queue empty")


# --- gather_setaside.py ----------------------------------------------------------------------------------------

RUN = "chute_R6_phi0.5_th25-deep-aaaa"


@pytest.fixture()
def gs(tmp_path, monkeypatch):
    """The script as a module, its repository a fresh git repository under tmp_path (the script reads committed
    checkpoints with git, so without git there is nothing to test)."""
    if shutil.which("git") is None:
        pytest.skip("gather_setaside.py reads checkpoints with git, which this machine lacks")
    spec = importlib.util.spec_from_file_location("gather_setaside", SCRIPTS / "gather_setaside.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for var in [v for v in os.environ if v.startswith("GIT_")]:  # never the outer repository (e.g. from a hook)
        monkeypatch.delenv(var)
    repo = tmp_path / "repo"
    (repo / "data" / "inflight").mkdir(parents=True)
    for args in (["init", "-q"], ["config", "user.email", "t@t"], ["config", "user.name", "t"],
                 ["config", "commit.gpgsign", "false"]):
        subprocess.run(["git", "-C", str(repo), *args], check=True)
    monkeypatch.setattr(mod, "REPO", repo)
    return mod


def _dump(step: int, n: int = 2, x: float = 0.0) -> bytes:
    atoms = "".join(f"{i} {x + i}\n" for i in range(n))
    return f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX\n0 1\n0 1\n0 1\nITEM: ATOMS id x\n{atoms}".encode()


def _meta(n_atoms: int = 2, name: str = "chute_R6_phi0.5_th25") -> dict[str, bytes]:
    return {"scene.json": json.dumps({"name": name}).encode(), "state.json": json.dumps({"n_atoms": n_atoms}).encode(),
            "provenance.json": b"{}"}


def _commit_checkpoint(gs, run: str, files: dict[str, bytes]) -> None:
    """One committed version of data/inflight/<run>.tar.xz holding ``files``."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:xz") as tar:
        for name, data in files.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    (gs.REPO / "data" / "inflight" / f"{run}.tar.xz").write_bytes(buf.getvalue())
    subprocess.run(["git", "-C", str(gs.REPO), "add", "-A"], check=True)
    subprocess.run(["git", "-C", str(gs.REPO), "commit", "-qm", "checkpoint"], check=True)


def _run_dir(root: Path, run: str, dumps: dict[str, bytes], meta: dict[str, bytes] | None = None) -> None:
    d = root / run
    (d / "dumps").mkdir(parents=True)
    for name, data in (meta or _meta()).items():
        (d / name).write_bytes(data)
    for name, data in dumps.items():
        (d / "dumps" / name).write_bytes(data)


def _main(gs, monkeypatch, *args: str) -> None:
    monkeypatch.setattr(sys, "argv", ["gather_setaside.py", *args])
    gs.main()


def _packed(gs, run: str = RUN) -> dict[str, bytes]:
    with tarfile.open(gs.REPO / "data" / "setaside" / f"{run}.tar.xz", mode="r:xz") as tar:
        return {m.name: tar.extractfile(m).read() for m in tar.getmembers()}


def test_gather_merges_the_run_directory_and_every_checkpoint_skipping_a_cut_dump(gs, tmp_path, monkeypatch):
    """Samples 0-1 survive only in the oldest checkpoint, 2 in the newer one (cut short in the older), 3 in the run
    directory; an earlier key's checkpoint holds sample 0 again, identical.  All four are packed, once each."""
    runs = tmp_path / "runs"
    s = {i: _dump(1000 * (i + 1)) for i in range(4)}
    _commit_checkpoint(gs, RUN, {**_meta(), "dumps/sample_000.txt": s[0], "dumps/sample_001.txt": s[1],
                                 "dumps/sample_002.txt": s[2][:-10]})
    _commit_checkpoint(gs, RUN, {**_meta(), "dumps/sample_002.txt": s[2], "dumps/base.txt": _dump(5)})
    _commit_checkpoint(gs, "chute_R6_phi0.5_th25-deep-bbbb", {**_meta(), "dumps/sample_000.txt": s[0]})
    _run_dir(runs, RUN, {"sample_003.txt": s[3], "base.txt": _dump(7)})  # the base re-dumped later: same grains
    _main(gs, monkeypatch, RUN, "bbbb", "--runs", str(runs))
    got = _packed(gs)
    assert all(got[f"dumps/sample_{i:03d}.txt"] == s[i] for i in s)
    assert got["dumps/base.txt"] == _dump(7)  # the newest copy
    assert set(got) == {*_meta(), "dumps/base.txt", *(f"dumps/sample_{i:03d}.txt" for i in s)}
    assert not list((gs.REPO / "data" / "setaside").glob("*.tmp"))


@pytest.mark.parametrize("cut", [1, 2, 6, 8])
def test_gather_skips_a_dump_cut_inside_its_last_line(gs, tmp_path, monkeypatch, capsys, cut):
    """A sample whose only copy was caught half-written (cut by ``cut`` bytes: the newline, part of the last line,
    the whole line) is not packed; the whole samples around it are."""
    runs = tmp_path / "runs"
    _commit_checkpoint(gs, RUN, {**_meta(), "dumps/sample_000.txt": _dump(1000), "dumps/sample_001.txt": _dump(2000)[:-cut]})
    _run_dir(runs, RUN, {"sample_002.txt": _dump(3000)})
    _main(gs, monkeypatch, RUN, "--runs", str(runs))
    assert "sample_001.txt in" in capsys.readouterr().out
    assert sorted(n for n in _packed(gs) if "sample" in n) == ["dumps/sample_000.txt", "dumps/sample_002.txt"]


@pytest.mark.parametrize("fault, message", [
    ("sample differs", "differs from"),
    ("base differs", "differs from"),
    ("earlier key absent", "no committed checkpoint"),
    ("earlier key is another run", "another run"),
    ("timesteps fall", "do not rise"),
])
def test_gather_refuses_and_writes_nothing(gs, tmp_path, monkeypatch, capsys, fault, message):
    runs = tmp_path / "runs"
    s0, s1 = _dump(1000), _dump(2000)
    checkpoint = {**_meta(), "dumps/sample_000.txt": s0, "dumps/base.txt": _dump(5)}
    run_dumps = {"sample_001.txt": s1}
    earlier = []
    if fault == "sample differs":
        run_dumps["sample_000.txt"] = _dump(1000, x=0.5)
    elif fault == "base differs":
        run_dumps["base.txt"] = _dump(5, x=0.5)
    elif fault == "earlier key absent":
        earlier = ["cccc"]
    elif fault == "earlier key is another run":
        _commit_checkpoint(gs, "chute_R6_phi0.5_th25-deep-bbbb", {**_meta(n_atoms=3), "dumps/sample_000.txt": s0})
        earlier = ["bbbb"]
    elif fault == "timesteps fall":
        run_dumps["sample_001.txt"] = _dump(500)
    _commit_checkpoint(gs, RUN, checkpoint)
    _run_dir(runs, RUN, run_dumps)
    (gs.REPO / "data" / "setaside").mkdir()
    with pytest.raises(SystemExit) as err:
        _main(gs, monkeypatch, RUN, *earlier, "--runs", str(runs))
    assert message in str(err.value), err.value
    assert not list((gs.REPO / "data" / "setaside").iterdir())  # no pack, no temporary file


def test_gather_null_the_same_inputs_without_a_fault_pack(gs, tmp_path, monkeypatch):
    """The refusal test's inputs with no fault: packed (so each refusal above is the fault's, not the set-up's)."""
    runs = tmp_path / "runs"
    _commit_checkpoint(gs, RUN, {**_meta(), "dumps/sample_000.txt": _dump(1000), "dumps/base.txt": _dump(5)})
    _commit_checkpoint(gs, "chute_R6_phi0.5_th25-deep-bbbb", {**_meta(), "dumps/sample_000.txt": _dump(1000)})
    _run_dir(runs, RUN, {"sample_001.txt": _dump(2000)})
    _main(gs, monkeypatch, RUN, "bbbb", "--runs", str(runs))
    assert sorted(_packed(gs)) == sorted([*_meta(), "dumps/base.txt", "dumps/sample_000.txt", "dumps/sample_001.txt"])


# --- pair_look.py -----------------------------------------------------------------------------------------------

def _pair_look():
    spec = importlib.util.spec_from_file_location("pair_look", SCRIPTS / "pair_look.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _sampling(tmp_path, lift_first: float):
    """A large-on-top start still sampling, 12 samples: its first two from a state with the large grains lifted by
    ``lift_first`` d^s, its latest ten from the mixed state of the synthetic finished runs."""
    from test_two_sided import _fake_run

    d = _fake_run(tmp_path / "run", "large_on_top", seed=2)
    early = _fake_run(tmp_path / "early", "large_on_top", seed=3, large_lift=lift_first)
    dumps = d / "dumps"
    for k in range(9, -1, -1):
        (dumps / f"sample_{k:03d}.txt").rename(dumps / f"sample_{k + 2:03d}.txt")
    for k in range(2):
        shutil.copy2(early / "dumps" / f"sample_{k:03d}.txt", dumps / f"sample_{k:03d}.txt")
    st = json.loads((d / "state.json").read_text())
    (d / "state.json").write_text(json.dumps(dict(st, stage="sample", samples=12)))
    return d


@pytest.mark.parametrize("lift_first", [0.0, 30.0])
def test_pair_look_judges_a_sampling_start_on_its_latest_window_and_leaves_it_running(tmp_path, lift_first):
    """The start still sampling is judged on samples 2-11, so its two lifted early samples never count: the pair
    is certified whatever they held (the lifted case fails if the copy took the first ten, or all twelve), and the
    certificate equals the archive's on the same ten dumps.  The run directory is only read."""
    from test_two_sided import _fake_run

    from bidiseg.dem import products

    pl = _pair_look()
    sot = _fake_run(tmp_path / "sot", "small_on_top", seed=1)
    lot = _sampling(tmp_path, lift_first)
    before = {p: p.read_bytes() for d in (lot, sot) for p in sorted(d.rglob("*")) if p.is_file()}
    r = pl.look(lot, sot)
    assert r["certificate"]["certified"], r["certificate"]
    assert r["starts"]["large_on_top"]["window"] == (2, 11) and r["starts"]["small_on_top"]["window"] == (0, 9)
    assert before == {p: p.read_bytes() for d in (lot, sot) for p in sorted(d.rglob("*")) if p.is_file()}
    ref = tmp_path / "ref"
    shutil.copytree(lot, ref / lot.name)
    st = json.loads((lot / "state.json").read_text())
    (ref / lot.name / "state.json").write_text(json.dumps(dict(st, stage="done", sample_window={"first": 2})))
    want = json.loads(products.two_sided_series([ref / lot.name, sot]).attrs["steady_certificate"])["0.5"]
    assert r["certificate"] == want
    assert "certified True" in pl.report(r)


def test_pair_look_refuses_a_pair_that_disagrees_and_a_start_without_a_window(tmp_path):
    """The null: a large-on-top start whose latest samples keep its large grains 30 d^s up is not certified (chi
    far above its bound); a start with fewer samples than its window is refused by name."""
    from test_two_sided import _fake_run

    pl = _pair_look()
    sot = _fake_run(tmp_path / "sot", "small_on_top", seed=1)
    lifted = _fake_run(tmp_path / "lifted", "large_on_top", seed=2, large_lift=30.0)
    st = json.loads((lifted / "state.json").read_text())
    (lifted / "state.json").write_text(json.dumps(dict(st, stage="sample", samples=10)))
    r = pl.look(lifted, sot)
    assert not r["certificate"]["certified"] and r["certificate"]["chi"] > 2 * r["certificate"]["k_sigma"]
    for stage, n in (("sample", 9), ("flow", 10)):
        (lifted / "state.json").write_text(json.dumps(dict(st, stage=stage, samples=n)))
        with pytest.raises(SystemExit, match=f"{lifted.name}: stage '{stage}', {n} samples"):
            pl.look(lifted, sot)
    with pytest.raises(SystemExit, match="not a pair: both runs start"):
        pl.look(sot, sot)



def _layered(d: Path, planes: list[float]) -> None:
    """Put a synthetic run's large grains on the planes ``planes`` (d^s), in turn, each sample."""
    for f in sorted((d / "dumps").glob("sample_*.txt")):
        head, rows = f.read_text().split("vx vy vz\n")
        out = []
        for i, row in enumerate(rows.splitlines()):
            v = row.split()
            if v[1] == "2":
                v[5] = f"{planes[i % len(planes)]:.5f}"
            out.append(" ".join(v))
        f.write_text(head + "vx vy vz\n" + "\n".join(out) + "\n")


def test_pair_look_finds_the_layers_of_a_start_whose_large_grains_lie_in_planes(tmp_path):
    """§3.1 layers per start: large grains on planes 4 d^s apart (within d^l to 1.5 d^l at R = 3) are found there,
    in the start that has them; the other start's are its own (the package's §3.1 reading of its window; the
    synthetic mix is dilute, so its fine profile has minima that pass the criteria, and they are not the planes)."""
    from test_two_sided import _fake_run

    from bidiseg import layers
    from bidiseg.dem import products

    pl = _pair_look()
    sot = _fake_run(tmp_path / "sot", "small_on_top", seed=1)
    lot = _fake_run(tmp_path / "lot", "large_on_top", seed=2)
    planes = [20.0, 24.0, 28.0, 32.0]
    _layered(lot, planes)
    r = pl.look(lot, sot)
    found = r["starts"]["large_on_top"]["layers"]
    assert len(found) == len(planes) and np.allclose(found, np.array(planes) - 1.0, atol=0.3), found  # base top z 1
    one = products.series([sot])
    own = layers.of_steady_run(products.cgscan([sot]), one, 0.5).z
    assert len(own) > 0 and r["starts"]["small_on_top"]["layers"] == own.tolist()
    assert not any(np.allclose(own[k:k + len(planes)], np.array(planes) - 1.0, atol=0.3)
                   for k in range(len(own) - len(planes) + 1))
    assert "4 layers at z 19.0" in pl.report(r)


# --- benchmarks/layer_lock.py -----------------------------------------------------------------------------------

def test_layer_lock_reads_a_sample_found_in_two_packs_once_and_refuses_one_that_differs():
    """A start's second pack repeats samples 2-3 of its first (the same dumps) and adds 4: only 4 is new; the null, the
    same pack with sample 3's dump changed, is refused by number, and nothing is added to what was seen."""
    spec = importlib.util.spec_from_file_location("layer_lock", SCRIPTS.parent / "benchmarks" / "layer_lock.py")
    ll = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ll)
    seen: dict[int, str] = {}
    assert ll.not_seen(seen, {0: "a", 1: "b", 2: "c", 3: "d"}, "setaside/x") == {0, 1, 2, 3}
    assert ll.not_seen(seen, {2: "c", 3: "d", 4: "e"}, "inflight/x") == {4} and sorted(seen) == [0, 1, 2, 3, 4]
    with pytest.raises(RuntimeError, match=r"inflight/y: sample dumps \[3\] differ"):
        ll.not_seen(seen, {3: "changed", 5: "f"}, "inflight/y")
    assert sorted(seen) == [0, 1, 2, 3, 4] and seen[3] == "d"


def test_layer_lock_stacks_and_arrangements():
    """The benchmark's readings (its lanes are :func:`bidiseg.layers.lanes`, tested in test_layers): a start's stack
    (heights within TOL grouped, each group's width and share of the frames) and the commonest arrangement of its
    layers."""
    spec = importlib.util.spec_from_file_location("layer_lock", SCRIPTS.parent / "benchmarks" / "layer_lock.py")
    ll = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ll)
    frames = [[5.0, 12.0], [5.3, 12.2, 30.0], [4.9, 11.8]]
    got = ll.stack(frames)
    assert [round(g["z"], 1) for g in got] == [5.0, 12.0, 30.0]
    assert [round(g["share"], 3) for g in got] == [1.0, 1.0, 0.333]
    assert [round(g["width"], 1) for g in got] == [0.4, 0.4, 0.0]
    a = ll.arrangement([{"large": 4, "lanes": 2}] * 3 + [{"large": 5, "lanes": 0}])
    assert a["commonest"] == {"large": 4, "lanes": 2} and a["commonest_share"] == 0.75 and a["layers_read"] == 4
