"""DEM regeneration: contact law, decks built from effects only, smoke scenes of every kind, resume,
determinism, MPI launch.  These run LAMMPS (pip lammps + mpich); each scene is a smoke-tier run."""

import json
import subprocess

import numpy as np
import pytest

from bidiseg import data
from bidiseg.dem import catalogue, checks, deck, engine, products
from bidiseg.dem.run import regenerate, run_dir
from bidiseg.dem.scene import Contact
from bidiseg.dem.species import Species

pytestmark = pytest.mark.dem


@pytest.mark.parametrize("d1,d2", [(1, 1), (1, 6), (6, 6), (1, 7), (7, 7)])
def test_every_pair_has_the_binary_collision_time_and_restitution(d1, d2):
    c = checks.collide(d1, d2, Contact(t_c=0.005))
    assert abs(c.contact_time_over_tc - 1) <= 1 / 50 + 1e-9  # resolution: one time step = t_c/50
    assert c.restitution == pytest.approx(0.8, abs=0.01)


@pytest.mark.parametrize("d2", [6, 7])
def test_frictional_spinning_contact_at_large_size_ratio_gains_no_energy(d2):
    c = checks.collide(1, d2, Contact(t_c=0.005, synchronized_verlet=True), b=0.4 * (1 + d2) / 2, omega=3.0)
    assert c.contact_time_over_tc > 0.5  # they did collide
    assert c.energy_ratio <= 1.0 and c.max_energy_ratio <= 1.0 + 1e-12


def test_decks_hold_only_the_effects_a_scene_calls_for():
    chute = catalogue.chute(3, 0.5, 25, "smoke")
    shear = catalogue.shear(0.63, "smoke")
    t_chute, t_shear = deck.deck_text(chute), deck.deck_text(shear)
    assert "gravity" in t_chute and "wall/gran" in t_chute and "deform" not in t_chute
    assert "deform" in t_shear and "xz erate" in t_shear and "remap v flip yes" in t_shear
    assert "gravity" not in t_shear and "wall" not in t_shear and "boundary p p p" in t_shear
    assert "synchronized_verlet" in t_chute
    assert deck.deck_hash(chute) != deck.deck_hash(shear)


def test_catalogue_holds_table2_and_the_lees_edwards_runs():
    cat = catalogue.catalogue("paper")
    # Table 2 (Appendix A: 46 distinct runs) plus R = 4, 5, 7 at phibar = 0.7, which figure 3 shows, each from
    # both starts (§2.1: small on top, and large on top to check the steady state does not depend on it)
    chutes = [n for n in cat if n.startswith("chute")]
    assert len(chutes) == 2 * (46 + 3) and sum(n.endswith("_largetop") for n in chutes) == 46 + 3
    assert {f"chute_R{R}_phi0.7_th25" for R in (4, 5, 7)} <= set(cat)
    assert {n for n in cat if n.startswith("shear")} == {f"shear_R6_Phi{p:g}" for p in (0.54, 0.57, 0.6, 0.63)}
    sc = cat["chute_R6_phi0.4_th25"]
    assert sc.outputs.spacetime and sc.contact.t_c == 0.005 and sc.particles.mass_per_area == 60


@pytest.fixture(scope="module")
def smoke_r3(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    sc = catalogue.chute(3, 0.5, 25, "smoke")
    return sc, regenerate(sc, root, progress=False), root


def test_smoke_chute_r3_large_particles_rise(smoke_r3):
    sc, d, _ = smoke_r3
    st = json.loads((d / "state.json").read_text())
    h = np.array(st["history"])
    com = h[:, 2]
    assert com[-1] - com[1] > 0.3  # the large particles' centre of mass rises during the flow
    prof = products.chute_profile(d)
    assert np.isfinite(float(prof["h"])) and float(prof["h"]) > 15
    # what the steady gate needs is kept: every sample's profile and the large grains' centre of mass
    assert prof["phi_s_samples"].shape == (sc.outputs.n_samples, prof.sizes["z"])
    assert np.all(np.isfinite(prof["z_com"])) and float(prof["n_large"]) > 0 and 0.3 < float(prof["bulk_Phi"]) < 0.7


def test_archiving_a_run_merges_into_the_archived_series(smoke_r3, tmp_path):
    from test_keys_and_archive import _series

    from bidiseg import data, graph

    _, _, runs = smoke_r3
    data.save(_series([0.3], [10.0], 0.4), "profiles", "smoke/profiles_R3_theta25.nc",
              {"R": 3, "theta": 25, "tier": "smoke"}, tmp_path)
    log = graph.archive_finished("smoke", runs, root=tmp_path)
    ds = data.load("profiles", root=tmp_path, R=3, theta=25, tier="smoke")
    assert list(ds.phibar.values) == [0.3, 0.5], log  # the archived phibar = 0.3 is kept
    assert np.all(np.isnan(ds.phi_s_samples.sel(phibar=0.3))) and np.isfinite(ds.phi_s_samples.sel(phibar=0.5)).any()
    assert json.loads(ds.attrs["scene"])["0.3"] == "s0.3"


def test_same_spec_same_seed_gives_identical_output(smoke_r3, tmp_path):
    sc, d, _ = smoke_r3
    d2 = regenerate(sc, tmp_path, progress=False)
    for f in sorted((d / "dumps").glob("sample_*.txt")):
        assert f.read_bytes() == (d2 / "dumps" / f.name).read_bytes()


def _flow_from_restart(sc, d, steps, frame):
    """The run's flow stage resumed from its restart, the box replicated 2 x 2 laterally, for ``steps`` steps in the
    lab frame or through ``frame`` (the commands into a frame and back); per-atom x, v, omega by id, the box and the
    mean velocity.  Replicated, because in the smoke box itself (2 d^l wide) the trajectory depends on when the
    lists are rebuilt (consistent with tests/test_contacts.py: two large grains there can touch through two images,
    whose shared contact history LAMMPS re-imposes at each rebuild; not checked grain by grain): skin 0.45 against
    0.3, both in the lab frame, differ by |dv| 9e-3 after 30 steps (9e-15 after 15).  Not so at 2 x 2 (this test),
    nor on the deep R = 6 restarts (3 x 2 and 3 x 3 d^l): the frame against the lab, 400 steps, |dv| 3e-11 (session 21)."""
    from lammps import lammps

    st = json.loads((d / "state.json").read_text())
    n, nb = st["n_atoms"], st["n_base"]
    data_file = d.parent / "flowing.data"  # the restart's grains and velocities, without the contact history
    if not data_file.exists():
        lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        lmp.commands_list(deck.setup_commands(sc, None, str(d / "restart.bin")) + [f"write_data {data_file}"])
        lmp.close()
    lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    try:
        setup = deck.setup_commands(sc, str(data_file))
        k = setup.index(f"read_data {data_file}") + 1
        for c in setup[:k] + ["replicate 2 2 1"] + setup[k:] + [
                f"variable isbase atom (id-1)-floor((id-1)/{n})*{n}<{nb}", "group base variable isbase",
                "group flow subtract all base", "group flowL intersect flow large",
                *sc.flow.flow_commands(sc, fresh=False)]:
            lmp.command(c)
        into, back = frame or ([], [])
        for c in [*into, f"run {steps} post no", *back]:
            lmp.command(c)
        n = lmp.get_natoms()
        order = np.argsort(np.array(lmp.numpy.extract_atom("id")[:n]))
        got = {k: np.array(lmp.numpy.extract_atom(k)[:n])[order] for k in ("x", "v", "omega")}
        lo, hi = lmp.extract_box()[:2]
        return got, np.subtract(hi, lo), float(lmp.extract_variable("vx"))
    finally:
        lmp.close()


def test_the_co_moving_frame_steps_the_lab_frames_flow(smoke_r3):
    """Galilean invariance, to rounding: 300 steps of a flowing chute in the frame moving at 0.8 of its mean velocity
    (deck.CO_MOVING), then back, give the lab frame's velocities and spins, and its positions shifted by -V t along
    the periodic x.  The null: the same frame with the base left at rest in it (so moving at +V in the lab) differs."""
    sc, d, _ = smoke_r3
    steps = 300
    lab, box, u = _flow_from_restart(sc, d, steps, None)
    V = 0.8 * u
    both = (sc.flow.frame_commands(sc, V, True), sc.flow.frame_commands(sc, V, False))
    got, _, u2 = _flow_from_restart(sc, d, steps, both)
    assert u > 1 and u2 == pytest.approx(u, rel=1e-10)
    for k in ("v", "omega"):
        assert np.abs(got[k] - lab[k]).max() <= 1e-8 * np.abs(lab[k]).max(), k
    shift = got["x"] - lab["x"]
    shift[:, 0] += V * steps * sc.contact.dt
    shift -= box * np.round(shift / box)  # modulo the periodic box
    assert np.abs(shift).max() < 1e-8
    resting_base = [c for c in both[0] if not c.startswith(("velocity base", "fix frame"))]
    lab_base = [c for c in both[1] if not c.startswith(("unfix frame", "velocity base"))]
    null, _, _ = _flow_from_restart(sc, d, steps, (resting_base, lab_base))
    assert np.abs(null["v"] - lab["v"]).max() > 1e-3 * np.abs(lab["v"]).max()


def test_the_co_moving_frame_counts_the_grains_at_the_wall_not_those_on_the_base(smoke_r3, monkeypatch):
    """``nearwall`` (frame_speed refuses the frame while it is > 0) counts every flowing grain whose bottom is within
    the skin of the wall at z = 0, and none whose bottom is a small radius higher (e.g. resting on the base): a small
    grain moved to 1 d^s above the wall is not counted, moved to 0.2 d^s it is."""
    from lammps import lammps

    sc, d, _ = smoke_r3
    monkeypatch.setitem(deck.CO_MOVING, "smoke", 0.8)
    st = json.loads((d / "state.json").read_text())
    skin, nb = deck.neighbor_skin(sc), st["n_base"]
    lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    try:
        lmp.commands_list(deck.setup_commands(sc, None, str(d / "restart.bin")) + sc.flow.groups(nb) +
                          sc.flow.flow_commands(sc, fresh=False))
        n = lmp.get_natoms()
        ids, typ = (np.array(lmp.numpy.extract_atom(k)[:n]) for k in ("id", "type"))
        small = int(ids[(ids > nb) & (typ == Species.SMALL)].min())
        counts = []
        for lift in (None, 1.0, 0.2):  # as it is; a small grain's bottom moved to 1.0, then 0.2 d^s above the wall
            if lift is not None:
                lmp.command(f"set atom {small} z $(radius[{small}]+{lift})")
            z, r = np.array(lmp.numpy.extract_atom("x")[:n])[:, 2], np.array(lmp.numpy.extract_atom("radius")[:n])
            bottom = (z - r)[ids > nb]
            counts.append(lmp.extract_variable("nearwall"))
            assert np.sum(bottom < skin) <= counts[-1] <= np.sum(bottom < skin + 0.1 * sc.particles.R), (lift, counts)
        assert counts[1] == counts[0] and counts[2] == counts[0] + 1
    finally:
        lmp.close()


def test_kill_mid_run_then_resume_and_finish(tmp_path):
    sc = catalogue.chute(3, 0.3, 25, "smoke")
    d = regenerate(sc, tmp_path, progress=False, max_seconds=8)
    st = json.loads((d / "state.json").read_text())
    assert st["stage"] != "done" and (d / "restart.bin").exists()
    t_stop = st["history"][-1][0] if st["history"] else 0.0
    d = regenerate(sc, tmp_path, progress=False)
    st = json.loads((d / "state.json").read_text())
    assert st["stage"] == "done" and st["history"][-1][0] > t_stop
    assert len(json.loads((d / "provenance.json").read_text())["launches"]) == 2
    assert len(list((d / "dumps").glob("sample_*.txt"))) == sc.outputs.n_samples


def test_interrupted_run_resumes_elsewhere_from_its_checkpoint(tmp_path, monkeypatch):
    """Interrupt, checkpoint, lose the machine: a fresh runs directory restores the checkpoint by itself and
    finishes from it; a corrupted restart is refused with the recovering command, not read by LAMMPS."""
    from bidiseg.dem import checkpoint

    sc = catalogue.chute(3, 0.3, 25, "smoke")
    d = regenerate(sc, tmp_path / "a", progress=False, max_seconds=8)
    st = json.loads((d / "state.json").read_text())
    assert st["stage"] != "done" and len(st["restart_sha256"]) == 64
    monkeypatch.setenv("BIDISEG_INFLIGHT", str(tmp_path / "inflight"))
    assert len(checkpoint.save(tmp_path / "a")) == 1
    bad = tmp_path / "bad" / d.name
    checkpoint.restore(bad)
    data = bytearray((bad / "restart.bin").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (bad / "restart.bin").write_bytes(bytes(data))
    with pytest.raises(RuntimeError, match="checkpoint restore"):
        regenerate(sc, tmp_path / "bad", progress=False)
    d2 = regenerate(sc, tmp_path / "b", progress=False)
    st2 = json.loads((d2 / "state.json").read_text())
    assert st2["stage"] == "done" and st2["wall"] > st["wall"]
    first = json.loads((d / "provenance.json").read_text())["launches"][0]
    launches = json.loads((d2 / "provenance.json").read_text())["launches"]
    assert len(launches) == 2 and launches[0] == first  # it resumed the checkpointed run, not a fresh one


def test_smoke_intruder_scene(tmp_path):
    """An intruder scene places one large grain among the flowing ones and it is still there, flowing, at its
    sample: shortened to 2 units of flow and one sample 2 units later (the full smoke run, 60 units of flow and 3
    samples 10 apart, took ~10 min of CI under load)."""
    from dataclasses import replace

    sc = catalogue.chute(4.2, None, 25, "smoke")
    sc = replace(sc, steady=replace(sc.steady, t_min=2.0, t_max=2.0),
                 outputs=replace(sc.outputs, n_samples=1, sample_every=2.0))
    d = regenerate(sc, tmp_path, progress=False, max_seconds=1800)
    dump = products.read_dump(sorted((d / "dumps").glob("sample_*.txt"))[-1])
    assert int(np.sum(dump["type"] == 2)) == 1  # one large intruder among the flowing grains


def test_a_resampling_chute_judges_its_windows_under_two_mpi_ranks(tmp_path):
    """With resampling the worker reads its sample dumps after every sample; under 2 ranks a collective ``run 0``
    orders those reads after rank 0's rename.  A smoke chute whose detector fires at t_min samples on, under
    ``mpiexec -n 2``, to its bound, judging a window after each sample beyond the 4th, without hanging."""
    from dataclasses import replace

    sc = catalogue.catalogue("smoke")["chute_R3_phi0.5_th25"]
    sc = replace(sc, steady=replace(sc.steady, resample=True, rel_velocity=10.0, com=1e3, t_min=40.0, t_max=60.0),
                 outputs=replace(sc.outputs, n_samples=4))
    d = regenerate(sc, tmp_path, ranks=2, progress=False, max_seconds=600)
    st = json.loads((d / "state.json").read_text())
    assert st["stage"] == "done" and st["ranks"] == 2
    assert st["steady_at"] == pytest.approx(sc.flow.settle_time + 40.0)  # absolute time: the detector fired at t_min
    w = st["sample_window"]
    assert st["samples"] > 4 and w["last"] == st["samples"] - 1 and w["first"] == st["samples"] - 4
    assert w["bound"] == (not w["steady"])  # ended by a level window, or else by the bound, never by neither
    assert w["steady"] or st["samples"] >= 6  # the bound (flow t = t_max + 4 x 10 = 100) is 60 units after t_min
    assert products.chute_profile(d).sizes["sample"] == 4  # the product is the judged window only


def test_a_finished_chute_is_sampled_on_under_more_samples(tmp_path):
    """A pair sampled on (Steady.min_samples): a smoke chute that finished its 4 samples continues, under the key of
    6 samples with resampling, from its restart (bidiseg.dem.run.adopt); the new samples continue the old ones'
    time grid and the product is the last 4."""
    from dataclasses import replace

    sc = catalogue.catalogue("smoke")["chute_R3_phi0.5_th25"]
    sc = replace(sc, steady=replace(sc.steady, rel_velocity=10.0, com=1e3, t_min=40.0, t_max=60.0),
                 outputs=replace(sc.outputs, n_samples=4))
    d0 = regenerate(sc, tmp_path, progress=False, max_seconds=600)
    st0 = json.loads((d0 / "state.json").read_text())
    assert st0["stage"] == "done" and st0["samples"] == 4 and st0["steady_at"] is not None
    more = replace(sc, steady=replace(sc.steady, resample=True, min_samples=6))
    d = regenerate(more, tmp_path, progress=False, max_seconds=600)
    st = json.loads((d / "state.json").read_text())
    assert not d0.exists() and st["stage"] == "done" and st["samples"] >= 6
    assert (st["sample_window"]["first"], st["sample_window"]["last"]) == (st["samples"] - 4, st["samples"] - 1)
    steps = [int((d / "dumps" / f"sample_{k:03d}.txt").read_text().split()[2]) for k in range(st["samples"])]
    every = round(sc.outputs.sample_every / sc.contact.dt)
    assert all(b - a == every for a, b in zip(steps, steps[1:])), steps  # one grid, sample_every apart, no gap
    prov = json.loads((d / "provenance.json").read_text())
    assert len(prov["launches"]) == 2 and prov["adopted"][0]["min_samples_to"] == 6
    assert products.chute_profile(d).sizes["sample"] == 4


def test_smoke_shear_box_loses_no_atoms_through_flips_under_two_mpi_ranks(tmp_path):
    """Lees–Edwards box, strain 3 (the tilt passes Lx/2 and flips), run through the MPI launch line with 2 ranks."""
    sc = catalogue.shear(0.63, "smoke")
    d = regenerate(sc, tmp_path, ranks=2, progress=False)
    st = json.loads((d / "state.json").read_text())
    assert st["natoms_now"] == st["n_atoms"] and st["ranks"] == 2
    launch = json.loads((d / "provenance.json").read_text())["launches"][-1]["launch_line"]
    assert "mpiexec -n 2" in launch
    assert len(list((d / "dumps").glob("sample_*.txt"))) == sc.outputs.n_samples
    # the products: g(r) of large pairs and phi_s(t, z), in their schemas, with provenance
    g = data.validate(data.annotate(products.rdf_dataset(d), "rdf"), "rdf")
    r, gr = g.r.values, g.g.values[0]
    assert np.all(gr[r < 0.9 * sc.particles.R] == 0) and np.any(gr[r > sc.particles.R] > 0)  # excluded volume
    # Lees-Edwards shear is imposed: the box tilt grows with strain and u(z) is the ramp gammadot z (+ a constant)
    last = products.read_dump(sorted((d / "dumps").glob("sample_*.txt"))[-1])
    slope = np.polyfit(last["z"], last["vx"], 1)[0]
    assert abs(slope - sc.flow.gammadot) < 0.15 * sc.flow.gammadot, slope
    st = data.validate(data.annotate(products.spacetime(d), "spacetime"), "spacetime")
    assert st.phi_s.shape[0] == sc.outputs.n_samples and st.attrs["tier"] == "smoke"
    # phi_s(y, z) (B3, B4) and the particle snapshot of the same box, in their schemas
    f2 = data.validate(data.annotate(products.field2d(d, strain_window=1.0), "field2d"), "field2d")
    assert f2.phi_s.shape == (len(f2.y), len(f2.z)) and np.nanmin(f2.phi_s) >= 0 and np.nanmax(f2.phi_s) <= 1
    snap = data.validate(data.annotate(products.snapshots(d), "snapshots"), "snapshots")
    assert snap.sizes["particle"] == st_json_atoms(d) and snap.z.min() >= -1.0 and snap.attrs["Lx"] > 0


def st_json_atoms(d):
    return json.loads((d / "state.json").read_text())["n_atoms"]


def test_launch_line_runs_on_a_cluster_style_mpiexec():
    line = engine.launch_line(4, ["RUN", "--threads", "1"])
    assert line[:3] == [engine.mpiexec(), "-n", "4"] and line[-4:] == ["bidiseg.dem.worker", "RUN", "--threads", "1"]
    out = subprocess.run([engine.mpiexec(), "-n", "2", "python", "-c", "print('ok')"], capture_output=True, text=True,
                         env=engine.environment(1), timeout=60)
    # two ranks write to one pipe: their lines can interleave ("okok\n\n"), so count, don't split
    assert out.returncode == 0 and out.stdout.count("ok") == 2, out.stdout


def test_run_dir_is_content_addressed():
    a, b = catalogue.chute(3, 0.5, 25, "smoke"), catalogue.chute(3, 0.5, 25, "smoke", seed=2)
    assert run_dir(a, "r") != run_dir(b, "r") and run_dir(a, "r") == run_dir(catalogue.chute(3, 0.5, 25, "smoke"), "r")


def test_claim_deviation_matches_run_or_whole_series(monkeypatch):
    from bidiseg.dem import catalogue
    from bidiseg.runid import RunId

    reg = {"mini": {("run claim", RunId(6, 25, 0.4)): "one run", ("series claim", RunId(6, 25)): "the series",
                    ("box claim", RunId(6, Phi=0.63)): "one box"}}
    monkeypatch.setattr(catalogue, "CLAIM_DEVIATIONS", reg)
    assert catalogue.claim_deviation("mini", "run claim", RunId(6, 25, 0.4 + 1e-12)) == "one run"
    assert catalogue.claim_deviation("mini", "run claim", RunId(6, 25, 0.5)) is None
    assert catalogue.claim_deviation("mini", "run claim", RunId(6, 25)) is None  # a run's deviation is not the series'
    assert catalogue.claim_deviation("mini", "series claim", RunId(6, 25)) == "the series"
    assert catalogue.claim_deviation("mini", "series claim", RunId(6, 25, 0.4)) is None
    assert catalogue.claim_deviation("laptop", "series claim", RunId(6, 25)) is None
    assert catalogue.claim_deviation("mini", "box claim", RunId(6, Phi=0.63)) == "one box"
    assert catalogue.claim_deviation("mini", "box claim", RunId(6, 25, 0.63)) is None  # Phi is not a phibar
