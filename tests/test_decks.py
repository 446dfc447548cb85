"""The `paper` and `deep` decks are the paper's set-up (§2.1, §3.2), checked parameter by parameter from the
generated LAMMPS deck text (not from the Scene fields that made it): per species pair, the collision time and
restitution implied by k_n and the damping, friction, k_t / k_n, gamma_t / gamma_n, the time step, gravity along
the slope, the boundaries; from the placement, polydispersity, mass per area and the base's two species."""

import math
import re

import numpy as np
import pytest

from bidiseg import paper
from bidiseg.dem import catalogue, deck, place

S21 = paper.SECTION_2_1
PAIR = re.compile(r"pair_coeff (\d) (\d) hooke (\S+) (\S+) tangential linear_history (\S+) (\S+) (\S+) damping mass_velocity")


def _pairs(text: str) -> dict[tuple[int, int], tuple[float, ...]]:
    return {(int(m[1]), int(m[2])): tuple(map(float, m.groups()[2:])) for m in PAIR.finditer(text)}


def _collision(k_n: float, eta_n0: float, m_eff: float) -> tuple[float, float]:
    """Collision time and restitution of m_eff x'' + eta_n0 m_eff x' + k_n x = 0 (LAMMPS mass_velocity damping)."""
    omega = math.sqrt(k_n / m_eff - eta_n0**2 / 4.0)
    t_c = math.pi / omega
    return t_c, math.exp(-eta_n0 * t_c / 2.0)


@pytest.mark.parametrize("tier", ["paper", "deep"])
@pytest.mark.parametrize("R", [3, 6])
def test_contact_law_of_every_pair_is_section_2_1(tier, R):
    sc = catalogue.chute(R, 0.5, 25, tier)
    text = deck.deck_text(sc)
    pairs = _pairs(text)
    assert set(pairs) == {(1, 1), (1, 2), (2, 2)}
    mass = {1: math.pi / 6, 2: math.pi / 6 * R**3}
    t_c = S21["t_c"] if tier == "paper" else catalogue.TIERS["deep"]["t_c"]  # deep: the stated trade-off
    for (i, j), (k_n, eta, k_t, x_gt, mu) in pairs.items():
        m_eff = mass[i] * mass[j] / (mass[i] + mass[j])
        tc_ij, eps = _collision(k_n, eta, m_eff)
        assert tc_ij == pytest.approx(t_c, rel=1e-8), (i, j)
        assert eps == pytest.approx(S21["epsilon"], rel=1e-8), (i, j)
        assert k_t / k_n == pytest.approx(S21["kt_over_kn"], rel=1e-8)
        assert x_gt == S21["gt_over_gn"] and mu == S21["mu_c"]
    dt = float(re.search(r"^timestep (\S+)$", text, re.M)[1])
    assert dt == pytest.approx(t_c / S21["steps_per_tc"], rel=1e-12)
    g = [float(v) for v in re.search(r"fix grav flow gravity 1.0 vector (\S+) (\S+) (\S+)", text).groups()]
    assert g == pytest.approx([math.sin(math.radians(25)), 0.0, -math.cos(math.radians(25))], abs=1e-12)
    assert "boundary p p f" in text  # periodic in x and y


def test_paper_tier_box_base_starts_and_depth_are_section_2_1():
    cat = catalogue.catalogue("paper")
    for R, pb, th in ((run.R, run.phibar, run.theta) for run in paper.TABLE2):
        name = f"chute_R{R:g}_" + ("intruder" if pb is None else f"phi{pb:g}") + f"_th{th:g}"
        sc = cat[name]
        assert name + "_largetop" in cat  # §2.1: independence of the initial arrangement was checked both ways
        assert cat[name + "_largetop"].flow.initial_condition == "large_on_top"
        assert S21["Lx_dl"][0] <= sc.flow.Lx <= S21["Lx_dl"][1] and S21["Ly_dl"][0] <= sc.flow.Ly <= S21["Ly_dl"][1]
        assert sc.flow.base == "mixed" and sc.flow.initial_surface_velocity == 0.0  # grains initially at rest
        assert sc.particles.mass_per_area == paper.MASS_PER_AREA
        assert sc.contact.t_c == S21["t_c"] and sc.particles.poly_s == sc.particles.poly_l == S21["polydispersity"]


def test_placement_of_a_deep_scene_has_the_paper_grains_and_base():
    """From the placed particles (what read_data receives): diameters uniform in (0.9, 1.1) d^v for both species,
    60 rho d^s of flowing grains per unit area, and a base holding both species (the mixed rough base)."""
    sc = catalogue.chute(6, 0.5, 25, "deep")
    pl = place.place(sc)
    d, types = np.asarray(pl.d), np.asarray(pl.type)
    base = np.arange(pl.n) < pl.n_base
    for t, dv in ((1, 1.0), (2, 6.0)):
        dd = d[~base & (types == t)]
        assert dd.min() >= 0.9 * dv - 1e-12 and dd.max() <= 1.1 * dv + 1e-12
        assert dd.min() < 0.91 * dv and dd.max() > 1.09 * dv  # the whole range is used
    area = pl.box[0] * pl.box[1]  # in d^s^2
    mass = np.sum(np.pi / 6 * d[~base] ** 3)  # rho_* = 1
    assert mass / area == pytest.approx(paper.MASS_PER_AREA, rel=0.02)
    assert set(np.unique(types[base])) == {1, 2}


def test_paper_lees_edwards_box_is_section_3_2():
    sc = catalogue.shear(0.63, "paper")
    S32 = paper.SECTION_3_2
    assert (sc.flow.Lx, sc.flow.Ly, sc.flow.Lz) == S32["L_dl"]
    assert sc.contact.t_c * sc.flow.gammadot == pytest.approx(S32["tc_gammadot"], rel=1e-12)
    assert sc.particles.poly_l == 0.0 and sc.particles.poly_s == S21["polydispersity"]  # large monodisperse


def test_the_neighbour_skin_is_the_tiers_on_a_fresh_start_and_on_a_resume():
    """Deep decks use their tier's skin (performance only), every other tier the default, after a restart too
    (LAMMPS keeps the skin in the restart file, so the deck sets it again)."""
    for tier, want in (("deep", deck.NEIGHBOR_SKIN["deep"]), ("mini", deck.DEFAULT_SKIN), ("paper", deck.DEFAULT_SKIN)):
        sc = catalogue.catalogue(tier)["chute_R6_phi0.5_th25"]
        for cmds in (deck.setup_commands(sc, "placement.data"), deck.setup_commands(sc, None, "restart.bin")):
            skins = [float(c.split()[1]) for c in cmds if c.startswith("neighbor ")]
            assert skins and set(skins) == {want}, (tier, skins)
        assert f"neighbor {want:g} multi" in deck.deck_text(sc)
    assert deck.NEIGHBOR_SKIN["deep"] != deck.DEFAULT_SKIN
