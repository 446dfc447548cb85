"""Contacts through two periodic images of one grain (bidiseg.contacts): the geometry against a brute-force
enumeration of images, the boundary at twice the largest diameter, the report of ``bidiseg cg``, and the LAMMPS
behaviour that makes them matter (history carried over by partner tag at each neighbour-list rebuild)."""

from __future__ import annotations

import json
from itertools import product

import numpy as np
import pytest
from test_user_data import dump_text, layered, run, write

from bidiseg import contacts, data, dumps
from bidiseg.dem import catalogue


def ring(n, spacing=1.0, d=1.05, L_other=10.0):
    """n grains in a row along y, ``spacing`` apart, in a box n x spacing long in y: each touches its neighbours;
    with n = 2 the two neighbours are the two images of one grain."""
    x = np.c_[np.full(n, 5.0), spacing * (np.arange(n) + 0.5), np.full(n, 5.0)]
    return x, np.full(n, d), (L_other, n * spacing)


def brute(x, d, L):
    """Every pair against every image within two boxes (no tree, no nearest image): (pairs in contact, pairs
    touching >= 2 images)."""
    P = len(L)
    x = np.c_[x[:, :P] % L, x[:, P:]]  # into the box; the images of each pair are then within two boxes
    i, j = np.triu_indices(len(x), 1)
    hits = np.zeros(len(i), int)
    for s in product(range(-2, 3), repeat=P):
        e = x[j] + np.r_[np.asarray(s) * L, np.zeros(3 - P)] - x[i]
        hits += np.linalg.norm(e, axis=1) < (d[i] + d[j]) / 2
    return int((hits > 0).sum()), {(int(a), int(b)) for a, b in zip(i[hits > 1], j[hits > 1])}


def test_two_grain_ring_touches_two_images_and_the_three_grain_null_does_not():
    got = contacts.image_contacts(*ring(2))
    assert got.contacts == 1 and got.double.tolist() == [[0, 1]] and got.fraction == 1.0
    null = contacts.image_contacts(*ring(3))  # three distinct grains: three single contacts
    assert null.contacts == 3 and null.n_double == 0


def test_the_boundary_is_twice_the_largest_contact_distance():
    """Two grains of d = 1.1 on a side of 2.2 = history_safe_side(1.1): 1.05 apart one way they overlap, 1.15 the
    other they do not (one contact, no double); on 2.19 with the grains evenly spaced both images overlap."""
    assert contacts.history_safe_side(1.1) == pytest.approx(2.2)
    x = np.array([[5.0, 0.5, 5.0], [5.0, 1.55, 5.0]])
    once = contacts.image_contacts(x, np.full(2, 1.1), (10.0, 2.2))
    assert once.contacts == 1 and once.n_double == 0
    assert contacts.image_contacts(*ring(2, spacing=1.095, d=1.1)).n_double == 1
    assert contacts.exposed_sides([10.0, 2.19], 1.1) == [1] and contacts.exposed_sides([10.0, 2.2], 1.1) == []


def test_largest_contact_is_two_large_grains_or_with_an_intruder_small_and_large():
    assert contacts.largest_contact(3, 0.1, 0.1) == pytest.approx(3.3)
    assert contacts.largest_contact(3.6, 0.1, 0.1, intruder=True) == pytest.approx((1.1 + 3.96) / 2)


def test_pairs_of_two_frozen_grains_are_left_out_and_a_frozen_partner_counts():
    x, d, L = ring(2)
    both = contacts.image_contacts(x, d, L, frozen=[True, True])
    assert both.contacts == 0 and both.n_double == 0
    assert contacts.image_contacts(x, d, L, frozen=[True, False]).n_double == 1
    with pytest.raises(ValueError, match="frozen must have shape"):
        contacts.image_contacts(x, d, L, frozen=[True])


def test_a_position_that_wraps_onto_the_box_edge_is_kept_in_the_box():
    """-1e-17 % 6 rounds to 6.0 itself, outside [0, 6): the grain is put at 0, the ring still found."""
    x, d, L = ring(2, spacing=3.0, d=3.15)
    x[0, 1] = -1e-17
    assert (-1e-17) % 6.0 == 6.0
    got = contacts.image_contacts(x + [0, 0, 0], d, L)
    assert got.contacts == 1


@pytest.mark.parametrize("P, L", [(2, (4.0, 1.6)), (3, (1.5, 1.8, 3.0))])
def test_matches_brute_force_images_on_a_dense_random_bidisperse_pack(P, L):
    """A random pack (40 grains of d 0.5 or 1 +- 10 %, overlapping freely) in a narrow box: the same contacts and
    the same double-image pairs as enumerating every image; the null of a wide box has none."""
    rng = np.random.default_rng(3)
    n = 40
    L = np.asarray(L)
    x = rng.uniform(0, 1, (n, 3)) * np.r_[L, np.full(3 - P, 3.0)]
    x[:, :P] += rng.integers(-2, 3, (n, P)) * L  # unwrapped positions are accepted
    d = np.where(rng.random(n) < 0.5, 0.5, 1.0) * rng.uniform(0.9, 1.1, n)
    got = contacts.image_contacts(x, d, L)
    n_touch, double = brute(x, d, L)
    assert got.contacts == n_touch and {tuple(p) for p in got.double.tolist()} == double
    assert len(double) > 0  # the test can fail: the narrow box does have some
    wide = contacts.image_contacts(x, d, np.full(P, 2.0 * d.max()))  # the same grains, each side safe
    assert wide.n_double == 0 and wide.contacts > 0


@pytest.mark.parametrize("args, msg", [
    ((np.zeros((2, 2)), np.ones(2), (5.0, 5.0)), "positions must have shape"),
    ((np.zeros((2, 3)), np.ones(3), (5.0, 5.0)), "diameters must have shape"),
    ((np.zeros((2, 3)), np.ones(2), ()), "lengths must give"),
    ((np.zeros((2, 3)), np.array([1.0, np.nan]), (5.0, 5.0)), "must be finite"),
    ((np.zeros((2, 3)), np.array([1.0, -1.0]), (5.0, 5.0)), "diameters must be > 0"),
    ((np.zeros((2, 3)), np.ones(2), (5.0, 0.9)), "lengths must each exceed"),
])
def test_bad_input_is_refused_naming_the_argument(args, msg):
    with pytest.raises(ValueError, match=msg):
        contacts.image_contacts(*args)


def test_a_contact_distance_must_be_positive():
    with pytest.raises(ValueError, match="reach"):
        contacts.history_safe_side(0.0)


def test_which_catalogue_boxes_are_exposed():
    """A box two large diameters wide is exposed (mini at R = 3 and 6, the deep R = 3 phibar 0.5 and R = 6 0.5
    boxes); the deep R = 3 0.9 (4 x 4 d^l) and R = 6 0.7 (3 x 3) boxes, the paper's (12 x 8) and a mini intruder's
    (one large grain: the largest contact is small-large) are not."""
    def sides(R, phibar, tier):
        return catalogue.chute(R, phibar, 25, tier).history_exposed_sides()
    assert sides(3, 0.5, "mini") == [1] and sides(6, 0.5, "mini") == [1]
    assert sides(3, 0.5, "deep") == [1] and sides(6, 0.5, "deep") == [1]
    assert sides(3, 0.9, "deep") == [] and sides(6, 0.7, "deep") == [] and sides(6, 0.5, "paper") == []
    assert sides(3.6, None, "mini") == [] and sides(4.8, None, "mini") == []


ROW = ["id", "type", "diameter", "x", "y", "z"]


def ring_dump(path, n, tilt=None):
    x, d, (Lx, Ly) = ring(n)
    rows = [(k + 1, 2, float(d[k]), *map(float, x[k])) for k in range(n)]
    box = [(0.0, Lx), (0.0, Ly), (0.0, 10.0)]
    return write(path, [dump_text(100 * (f + 1), box, ROW, rows, tilt=tilt) for f in range(2)])


def test_dump_frames_are_checked_on_their_periodic_axes(tmp_path):
    (fr,) = dumps.read(ring_dump(tmp_path / "r2.dump", 2))[:1]
    got = dumps.image_contacts(fr)
    assert got.n_double == 1 and got.contacts == 1
    assert dumps.image_contacts(dumps.read(ring_dump(tmp_path / "r3.dump", 3))[0]).n_double == 0
    tilted = dumps.read(ring_dump(tmp_path / "t.dump", 2, tilt=(0.5, 0.0, 0.0)))[0]
    assert dumps.image_contacts(tilted) is None  # a Lees-Edwards box is not checked


def test_cg_warns_on_double_image_contacts_and_records_the_count(tmp_path):
    """The synthetic layered flow of the user-data tests (d^l = 1, monodisperse: safe in its 3 x 3 box) has no
    double-image contact: no warning, a count of 0.  Squeezed to a y side of 1.9 < 2 d^l it has some: the
    warning, and the count the brute-force enumeration gives (its base grains, d^s = 0.5, cannot pair so).  At
    0.95, shorter than a large grain, the check cannot run: recorded as not checked, the coarse-graining done."""
    frames, _ = layered(frames=2)
    for Ly in (3.0, 1.9, 0.95):
        rows = [[(i, t, d, x, y % Ly, z) for (i, t, d, x, y, z) in fr] for fr in frames]
        box = [(0.0, 3.0), (0.0, Ly), (0.0, 20.0)]
        path = write(tmp_path / f"layers{Ly}.dump", [dump_text(100 * (k + 1), box, ROW, r) for k, r in enumerate(rows)])
        out = tmp_path / f"layers{Ly}.nc"
        code, stdout, err = run("cg", path, "--out", out, "--base-types", "3")
        assert code == 0, err
        rec = json.loads(data.read_dataset(out, "profiles").attrs["double_image_contacts"])
        if Ly < 1.0:  # a side shorter than a large grain: not checked, and the coarse-graining goes on
            assert rec["checked_frames"] == 0 and "must each exceed" in rec["note"]
            continue
        expect = 0
        for r in rows:
            a = np.asarray(r, float)
            expect += len(brute(a[:, 3:6], a[:, 2], np.array([3.0, Ly]))[1])
        assert rec["checked_frames"] == 2 and rec["not_checked_frames"] == 0 and rec["double_image"] == expect
        assert (expect > 0) == (Ly < 2.0)  # the squeezed flow has them, the null none
        assert ("touch two periodic images" in stdout) == (expect > 0)


def _ring_in_lammps(n: int, every: int, steps: int = 400) -> np.ndarray:
    """Step an n-grain ring (spacing 3.0, d = 3.15: the R = 3 large grains, overlapping by 0.15) with the mini
    tier's large-large contact law, one grain sliding and spinning, lists rebuilt every ``every`` steps: the
    final velocities and spins."""
    from bidiseg.dem.engine import preload_mpi

    preload_mpi()
    from lammps import lammps

    sc = catalogue.chute(3, 0.5, 25, "mini")
    law = [c for c in sc.contact.pair_commands(3) if c.startswith("pair_coeff 2 2")][0].replace("2 2", "* *", 1)
    L = lammps(cmdargs=["-log", "none", "-screen", "none"])
    try:
        for c in ["units lj", "atom_style sphere", "atom_modify map array", "boundary p p p",
                  f"region b block 0 20 0 {3.0 * n} 0 20", "create_box 1 b", "comm_modify vel yes",
                  "pair_style granular", law, "neighbor 0.5 bin",
                  f"neigh_modify delay 0 every {every} check no", "timestep 0.0008", "fix 1 all nve/sphere"]:
            L.command(c)
        for k in range(n):
            L.command(f"create_atoms 1 single 10 {1.5 + 3.0 * k} 10")
        for c in ["set group all diameter 3.15", "set group all density 1.9099", "velocity all set 0 0 0",
                  "group g1 id 1", "velocity g1 set 0.3 0 0.1", "set atom 1 omega 0 0.7 1.3", f"run {steps}"]:
            L.command(c)
        v, w = (np.array(L.numpy.extract_atom(k)[:n]) for k in ("v", "omega"))
    finally:
        L.close()
    return np.c_[v, w]


def test_lammps_carries_history_by_partner_tag():
    """The premise of this module, in the pinned LAMMPS: with contacts through two images of one grain (a 2-grain
    ring), rebuilding the lists every step instead of never changes the velocities and spins by O(0.1) after 400
    steps (measured 0.16); the null, a 3-grain ring (each contact a distinct pair), agrees to 1e-12 (measured 0)."""
    pytest.importorskip("lammps")
    assert np.abs(_ring_in_lammps(2, 1) - _ring_in_lammps(2, 100000)).max() > 1e-2
    assert np.abs(_ring_in_lammps(3, 1) - _ring_in_lammps(3, 100000)).max() < 1e-12


def test_the_banner_names_runs_in_exposed_boxes_and_only_those():
    """A regenerated mini R = 3 series (4 x 2 d^l boxes) gets the contact-history line; the same series at the
    deep R = 3 phibar 0.9 box (4 x 4 d^l), a Lees-Edwards box and the paper's archive do not."""
    import xarray as xr

    from bidiseg import report

    def ds(tier, scenes, source="regenerated"):
        return xr.Dataset(attrs={"tier": tier, "source": source, "scene": json.dumps(scenes)})

    mini = ds("mini", {"0.5": "chute_R3_phi0.5_th25-0123456789abcdef"})
    safe = ds("deep", {"0.9": {"small_on_top": "chute_R3_phi0.9_th25-0123",
                               "large_on_top": "chute_R3_phi0.9_th25_largetop-4567"}})
    shear = xr.Dataset(attrs={"tier": "mini", "source": "regenerated", "scene": "shear_R6_Phi0.63-1a4aa60b46c24658"})
    zen = ds("mini", {"0.5": "chute_R3_phi0.5_th25-0123456789abcdef"}, source="zenodo")
    assert report.history_exposed(mini) == ["chute_R3_phi0.5_th25"]
    assert report.history_exposed(safe) == [] and report.history_exposed(shear) == [] and report.history_exposed(zen) == []
    assert "**Contact history.** 1 of the runs" in report.banner(mini, safe)
    assert "Contact history" not in report.banner(safe, shear)
