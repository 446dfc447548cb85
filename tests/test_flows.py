"""The flow interface (issue 15): kinds are found by name in a registry, a new kind is one class, the contact renders
its own LAMMPS text, one species enum gives the atom types, the worker's stages are the flow's (driven here by a
fake LAMMPS, so no DEM run is needed: an interrupted and resumed run ends as an uninterrupted one) and the
figure-19 scan reads each run's dumps once."""

import contextlib
import io
import json
import sys
import types
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from bidiseg import paper
from bidiseg.dem import catalogue, deck, place, products
from bidiseg.dem.flow import Flow
from bidiseg.dem.scene import InclinedPlane, ParticleSet, Scene, SimpleShear
from bidiseg.dem.species import Species


def test_registry_knows_both_kinds_and_names_an_unknown_one():
    assert Flow.registered() == ["inclined_plane", "simple_shear"]
    assert Flow.from_name("inclined_plane") is InclinedPlane and Flow.from_name("simple_shear") is SimpleShear
    sc = catalogue.chute(3, 0.5, 25, "smoke")
    with pytest.raises(ValueError, match=r"unknown flow kind 'drum'.*inclined_plane.*simple_shear"):
        Scene.from_spec(dict(sc.spec(), flow=dict(sc.spec()["flow"], kind="drum")))


def test_every_catalogue_scene_round_trips_through_the_registry():
    for tier in catalogue.TIERS:
        for sc in catalogue.catalogue(tier).values():
            assert Scene.from_spec(json.loads(json.dumps(sc.spec()))) == sc


def test_a_new_kind_is_one_class():
    @dataclass(frozen=True)
    class Drum(Flow):
        radius: float = 10.0
        kind: str = "test_drum"

        def check(self, particles):
            if particles.solids_fraction is None:
                raise ValueError("a drum needs particles.solids_fraction")

        def box(self, R):
            return (2 * self.radius * R,) * 3

        def place(self, scene, rng):
            d = place.draw_diameters(rng, 1.0, 0.1, 100.0)
            x, _ = place.lattice(d, *self.box(scene.particles.R)[:2], 0.0, rng)
            return place.Placement(x, d, np.full(len(d), Species.SMALL), self.box(scene.particles.R), 0)

        def deck_stages(self, scene):
            return [("spin", ["fix nve all nve/sphere"])]

        def run(self, worker, fresh):
            worker.state["stage"] = "done"

        def expected_time(self, scene):
            return scene.steady.t_max

        def z_origin(self, run_dir, box):
            return 0.0

        def lateral_box(self, R, box):
            return self.box(R)[:2]

        def spacetime_top(self, first, z0, c, box):
            return 1.0

        def spacetime_every(self, outputs):
            return outputs.sample_every

    try:
        sc = Scene("drum", Drum(), ParticleSet(R=2, phibar=0.5, mass_per_area=None, solids_fraction=0.6))
        assert Flow.from_name("test_drum") is Drum and Scene.from_spec(sc.spec()) == sc
        text = deck.deck_text(sc)
        assert "boundary p p p" in text and text.endswith("# stage: spin\nfix nve all nve/sphere\n")
        assert place.place(sc).n > 0
        with pytest.raises(ValueError, match="solids_fraction"):
            Scene("drum", Drum(), ParticleSet(R=2, phibar=0.5))
        with pytest.raises(TypeError, match="registered twice"):
            type("Drum2", (Drum,), {"kind": "test_drum"})
    finally:
        Flow._registry.pop("test_drum", None)


def test_contact_renders_the_pair_and_wall_law_with_the_species_types():
    sc = catalogue.chute(6, 0.5, 25, "deep")
    c, R = sc.contact, sc.particles.R
    pairs = c.pair_commands(R)
    assert pairs[0] == "pair_style granular" and deck.pair_commands(sc) == pairs
    assert [p.split()[1:3] for p in pairs[1:]] == [["1", "1"], ["1", "2"], ["2", "2"]]
    m_s, m_l = np.pi / 6, np.pi / 6 * R**3
    assert pairs[2] == f"pair_coeff 1 2 {c.granular_model(m_s * m_l / (m_s + m_l))} synchronized_verlet"
    assert c.wall_command("flow") == f"fix wall flow wall/gran granular {c.granular_model(m_s)} zplane 0.0 NULL"
    text = deck.deck_text(sc)
    assert f"group small type {Species.SMALL:d}\ngroup large type {Species.LARGE:d}" in text
    assert set(np.unique(place.place(sc).type)) == {int(s) for s in Species}


# --- the worker's stages, with a fake LAMMPS ---------------------------------------------------------------------


class _InterruptError(Exception):
    pass


class _FakeLammps:
    """Records commands, advances the step on ``run``, writes restart and dump files; raises after ``budget`` runs."""

    budget = None

    def __init__(self, cmdargs=None):
        self.step, self.log = 0, []

    def extract_setting(self, key):
        return 0 if key == "world_rank" else 1

    def command(self, line):
        self.log.append(line)
        w = line.split()
        if w[0] == "run":
            if _FakeLammps.budget is not None:
                if _FakeLammps.budget <= 0:
                    raise _InterruptError
                _FakeLammps.budget -= 1
            self.step += int(w[1])
        elif w[0] == "read_restart":
            self.step = int(Path(w[1]).read_text().split()[1])
        elif w[0] == "write_restart":
            Path(w[1]).write_text(f"restart {self.step}\n")
        elif w[0] == "write_dump":
            Path(w[3]).write_text(f"dump {self.step}\n")

    def get_thermo(self, key):
        return float(self.step)

    near_wall = 0.0

    def extract_variable(self, name):
        if name == "nearwall":
            near = _FakeLammps.near_wall
            return near() if callable(near) else near
        return {"vx": 5.0, "comL": 10.0}[name]

    def get_natoms(self):
        return 100

    def close(self):
        pass


@pytest.fixture
def fake_worker(monkeypatch):
    monkeypatch.setitem(sys.modules, "lammps", types.SimpleNamespace(lammps=_FakeLammps))
    from bidiseg.dem import worker

    monkeypatch.setattr(worker, "preload_mpi", lambda: None)

    def drive(sc, d: Path, interrupts=()):
        d.mkdir()
        (d / "scene.json").write_text(json.dumps(sc.spec()))
        first_stages = []
        for budget in [*interrupts, None]:
            _FakeLammps.budget = budget
            w = worker.Worker(d)
            try:
                with contextlib.redirect_stdout(io.StringIO()):
                    w.run()
            except _InterruptError:
                pass
            first_stages.append(w.lmp.log)
        st = json.loads((d / "state.json").read_text())
        st.pop("wall")
        dumps = {p.name: p.read_text() for p in sorted((d / "dumps").glob("*.txt"))}
        return st, dumps, first_stages

    return drive


@pytest.mark.parametrize("make", [lambda: catalogue.chute(3, 0.5, 25, "smoke", spacetime=True),
                                  lambda: catalogue.shear(0.63, "smoke")], ids=["chute", "shear"])
def test_an_interrupted_run_resumes_to_the_same_end(fake_worker, tmp_path, make):
    sc = make()
    st, dumps, logs = fake_worker(sc, tmp_path / "once")
    assert st["stage"] == "done" and st["samples"] == sc.outputs.n_samples
    setup = deck.setup_commands(sc, str(tmp_path / "once" / "placement.data"))
    assert logs[0][: 1 + len(setup)] == ["variable dummy equal 0", *setup]  # a fresh start: placement, then set-up
    for cut in ([1], [4], [2, 5]):
        st2, dumps2, logs2 = fake_worker(sc, tmp_path / ("cut" + "_".join(map(str, cut))), cut)
        assert st2 == st and dumps2 == dumps
        assert any(line.startswith("read_restart") for line in logs2[-1])  # it did resume from the restart


@pytest.mark.parametrize("near_wall", [0.0, 1.0])
def test_a_co_moving_chute_leaves_its_frame_before_anything_is_kept(fake_worker, tmp_path, monkeypatch, near_wall):
    """A tier with a co-moving frame (deck.CO_MOVING) steps every flow and sample chunk in it and returns to the lab
    frame before each restart, dump and measurement; none while a flowing grain is within reach of the wall; the
    interrupted run still ends as the uninterrupted one."""
    monkeypatch.setitem(deck.CO_MOVING, "smoke", 0.8)
    monkeypatch.setattr(_FakeLammps, "near_wall", near_wall)
    sc = catalogue.chute(3, 0.5, 25, "smoke")
    st, dumps, logs = fake_worker(sc, tmp_path / "once")
    log = logs[0]
    enter, leave = sc.flow.frame_commands(sc, 4.0, True), sc.flow.frame_commands(sc, 4.0, False)  # 0.8 x vx 5
    runs = [i for i, c in enumerate(log) if c.startswith("run ")]
    framed = [i for i in runs if log[i - len(enter):i] == enter]
    assert all(log[i + 1:i + 1 + len(leave)] == leave for i in framed)  # out of the frame straight after its run
    assert sum(c.startswith("fix frame") for c in log) == len(framed) and "unfix frame" in leave
    if near_wall:
        assert not framed
        return
    flow_start = log.index("fix nve flow nve/sphere")
    assert framed == [i for i in runs if i > flow_start]  # every flow and sample chunk, none of the settling
    assert "frame_wall_exits" not in st
    st2, dumps2, _ = fake_worker(sc, tmp_path / "cut", [3])
    assert st2 == st and dumps2 == dumps


def test_a_co_moving_chunk_that_ends_with_a_grain_at_the_wall_is_counted(fake_worker, tmp_path, monkeypatch):
    """Clear of the wall when each chunk enters the frame, at it when each leaves: every framed chunk is counted
    (the wall re-created on leaving drops that grain's wall history)."""
    import itertools

    monkeypatch.setitem(deck.CO_MOVING, "smoke", 0.8)
    checks = itertools.cycle([0.0, 1.0])
    monkeypatch.setattr(_FakeLammps, "near_wall", lambda: next(checks))
    sc = catalogue.chute(3, 0.5, 25, "smoke")
    st, _, logs = fake_worker(sc, tmp_path / "once")
    assert st["frame_wall_exits"] == sum(c.startswith("fix frame") for c in logs[0]) > 0


def test_a_resumed_run_that_finishes_without_a_step_keeps_its_restart(fake_worker, tmp_path):
    """A run resumed into a stage it leaves at once (an adopted run whose window is already level) must not rewrite
    restart.bin: ``write_restart`` before any ``run`` loses the contact history (measured in LAMMPS, session 19)."""
    from bidiseg.dem import worker
    from bidiseg.dem.checkpoint import file_sha256

    sc = catalogue.chute(3, 0.5, 25, "smoke")
    d = tmp_path / "run"
    st, _, _ = fake_worker(sc, d)
    st = json.loads((d / "state.json").read_text())
    st["stage"] = "sample"  # as adopt leaves it: n_samples taken, so sampled_enough ends it on resuming
    (d / "restart.bin").write_text((d / "restart.bin").read_text() + "with contact history\n")  # tell copies apart
    st["restart_sha256"] = file_sha256(d / "restart.bin")
    (d / "state.json").write_text(json.dumps(st))
    before = (d / "restart.bin").read_bytes()
    _FakeLammps.budget = None
    w = worker.Worker(d)
    with contextlib.redirect_stdout(io.StringIO()):
        w.run()
    assert not any(line.startswith(("run ", "write_restart")) for line in w.lmp.log)
    after = json.loads((d / "state.json").read_text())
    assert after["stage"] == "done" and (d / "restart.bin").read_bytes() == before
    assert after["restart_sha256"] == file_sha256(d / "restart.bin")
    # the null: a resumed run that steps writes its restart as before
    after["stage"], after["samples"] = "sample", after["samples"] - 1
    (d / "state.json").write_text(json.dumps(after))
    w = worker.Worker(d)
    with contextlib.redirect_stdout(io.StringIO()):
        w.run()
    assert any(line.startswith("write_restart") for line in w.lmp.log) and (d / "restart.bin").read_bytes() != before


# --- products ----------------------------------------------------------------------------------------------------


def _write_dump(path: Path, step: int, L: tuple[float, float, float], cols: dict) -> None:
    head = ["ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ATOMS", str(len(cols["id"])), "ITEM: BOX BOUNDS pp pp fm",
            *(f"0 {x:.8g}" for x in L), "ITEM: ATOMS " + " ".join(cols)]
    rows = (" ".join(f"{cols[c][i]:.6g}" for c in cols) for i in range(len(cols["id"])))
    path.write_text("\n".join([*head, *rows]) + "\n")


def _synthetic_chute_run(root: Path, phibar: float, rng: np.random.Generator) -> Path:
    """A finished smoke chute run: its placed base, and flowing grains spread over a layer at Phi ~ 0.55."""
    sc = catalogue.chute(3, phibar, 25, "smoke")
    d = root / f"{sc.name}-{sc.key()}"
    (d / "dumps").mkdir(parents=True)
    pl = place.place(sc)
    nb, L = pl.n_base, pl.box
    ids = np.arange(1, pl.n + 1)
    _write_dump(d / "dumps" / "base.txt", 0, L, {"id": ids[:nb], "type": pl.type[:nb], "diameter": pl.d[:nb],
                                                 "x": pl.x[:nb, 0], "y": pl.x[:nb, 1], "z": pl.x[:nb, 2]})
    zb = np.percentile(pl.x[:nb, 2] + pl.d[:nb] / 2, 95)
    df, tf = pl.d[nb:], pl.type[nb:]
    H = np.sum(np.pi / 6 * df**3) / (0.55 * L[0] * L[1])
    for k in range(4):
        z = zb + H * rng.random(len(df)) ** np.where(tf == Species.LARGE, 0.7, 1.3)
        _write_dump(d / "dumps" / f"sample_{k:03d}.txt", 10_000 * (k + 1), L,
                    {"id": ids[nb:], "type": tf, "diameter": df, "x": rng.random(len(df)) * L[0],
                     "y": rng.random(len(df)) * L[1], "z": z, "vx": z - zb})
    (d / "scene.json").write_text(json.dumps(sc.spec()))
    (d / "state.json").write_text(json.dumps({"stage": "done", "wall": 1.0, "n_atoms": pl.n, "steady_at": 50.0}))
    (d / "provenance.json").write_text(json.dumps({"launches": [{"deck_hash": deck.deck_hash(sc),
                                                                 "lammps_version": "test", "ranks": 1, "threads": 1}]}))
    return d


def test_cgscan_reads_each_dump_once_and_matches_the_series(tmp_path, monkeypatch):
    rng = np.random.default_rng(3)
    runs = [_synthetic_chute_run(tmp_path, pb, rng) for pb in (0.7, 0.3)]
    series = products.series(runs)
    reads: list[str] = []
    read = products.read_dump

    def counting(path):
        reads.append(str(path))
        return read(path)

    monkeypatch.setattr(products, "read_dump", counting)
    scan = products.cgscan(runs)
    assert sorted(reads) == sorted(set(reads)) and len(reads) == 2 * 5  # per run: base.txt + 4 samples, once each
    assert np.array_equal(scan.phibar, series.phibar) and scan.attrs["c_fine"] == paper.C_FINE
    np.testing.assert_array_equal(scan.z_probe.values, series.h.values / 2)
    with pytest.raises(ValueError, match="field2d is not made from inclined_plane runs"):
        products.field2d(runs[0])
