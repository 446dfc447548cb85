"""The paper's DEM runs (Appendix A, Table 2, and the Lees–Edwards runs of §3.2) at each fidelity tier.

Tiers trade accuracy for wall time; what each costs is measured, not assumed (the book's "What DEM accuracy
costs" page).  ``paper`` is Appendix A: 12 x 8 d^l boxes, 60 rho d^s per area, t_c = 0.005 (a cluster job).
``laptop`` (6 x 4 d^l, the paper's depth, t_c = 0.02) is estimated at 5-20 core-hours per chute scene
(`bidiseg plan`), beyond one session on this 2-core machine.  ``mini`` is what this project's shipped archive
was made at: thin boxes, a third of the paper's depth and a 8x softer contact (t_c = 0.04, still 1/25 of the
shear time).  ``midi`` is ``mini`` with the contact twice as stiff (t_c = 0.02): one step along the paper's
accuracy axis at twice the cost.  ``smoke`` runs in CI (< 3 min per scene) and only checks directions.
"""

from __future__ import annotations

from dataclasses import replace

from .. import paper
from . import scene as S  # noqa: N812 - short alias for the many dataclasses

__all__ = ["TIERS", "R3_T_MAX", "R6_T_MAX", "DEEP_STEADY", "DEEP_THROUGHPUT", "DEEP_FLOW_TIME",
           "DEEP_PRIORITY", "CONTINUED", "DEEP_BOXES", "DEEP_MIN_LARGE", "n_large", "deep_box",
           "SHEAR_TIERS", "chute", "TC_PAIR_TC", "TC_PAIR_WINDOW", "TC_PAIR_SAMPLES", "TC_BULK_PHI_TOL",
           "TC_PAIR_SEED_TWIN", "tc_pair",
           "shear", "LONG_SHEAR", "long_shear", "catalogue", "KNOWN_DEVIATIONS", "deviations", "CLAIM_DEVIATIONS",
           "claim_deviation"]

#: the longest flow stage (t_max, (d^s/g)^(1/2)) of a deep or paper run at R < 4 (R >= 4: R6_T_MAX).  Raised from 6000
#: on 2026-12-16 (session 8): the deep R = 3, phibar = 0.5 small-on-top run's large-grain centre of mass approached
#: its plateau with tau ~ 3400 (an exponential fit to t = 120-3080; R = 6, phibar = 0.5: tau ~ 600), which put the
#: steady test (<= 0.05 d^l per 200-unit window) near t ~ 10^4, and the transient model with Table 1 puts phibar =
#: 0.9 later than 0.5.  (That run then passed the test at t = 4520, its centre of mass level within the test's
#: resolution from t ~ 4000; over its 16 samples, t = 4560-6040, it still rose 0.09 +- 0.02 d^s per 100 time units,
#: measured in session 10.)  The running run continued under the new key (:func:`bidiseg.dem.run.adopt`).
R3_T_MAX = 20000.0

#: the longest flow stage of a deep or paper run at R >= 4.  Raised from 6000 on 2026-12-18 (session 19, from what
#: session 18 measured): the deep R = 6, phibar = 0.5 large-on-top start's mean velocity, fitted on its history to
#: simulated t 1640 (flow t 1560; fits from t >= 400-1200, with the steady value between the small-on-top start's
#: 96.7 and 105), approached it with tau ~ 1300-2000, so the resampling rule (steadiness.stopping_trials, 200
#: trials) stopped it before flow t 7000 in only 28-100 % of trials, and before 9000 in 99-100 %; the small-on-top
#: start stopped at 4880.  ~6 tau of the slowest fit, as R3_T_MAX was set from tau 3400.  (Refitted on its history
#: to simulated t 2120, with the steady value free: tau 2729 from t >= 400, which this bound lets stop; from t >= 800
#: the fit runs away; data/README, session 19.)  The running and finished runs continue under the new keys
#: (:func:`bidiseg.dem.run.adopt`).
R6_T_MAX = 12000.0

#: steady detection of the deep and paper chutes at R < 4 and R >= 4: the plateau test starts the sampling, which goes
#: on until the last 10 samples' centre of mass and mean velocity are level (``resample``; set 2026-12-17, session
#: 9: both deep phibar = 0.5 runs passed the plateau test while their velocity still rose 0.35-0.9 % per 100 time
#: units, so their 10 samples would have failed the certificate's rate test).  The running runs continued under the
#: new keys (:func:`bidiseg.dem.run.adopt`).
DEEP_STEADY = (S.Steady(window=200.0, com=0.05, t_min=600.0, t_max=R3_T_MAX, resample=True),
               S.Steady(window=200.0, com=0.05, t_min=600.0, t_max=R6_T_MAX, resample=True))

#: chute parameters per tier: box (in d^l) and, where a pair, steady detection for R < 4 and R >= 4, mass per area,
#: t_c, sampling (its value is long: read it in the source, or print it)
#:
#: :meta hide-value:
TIERS: dict[str, dict] = {
    "smoke": {"box": ((4, 2), (3, 2)), "mass": 20.0, "t_c": 0.04, "settle": 20.0, "u0": 10.0,
              "steady": S.Steady(window=20.0, t_min=40.0, t_max=60.0), "samples": (3, 10.0)},
    "mini": {"box": ((4, 2), (3, 2)), "mass": 20.0, "t_c": 0.04, "settle": 20.0, "u0": 10.0,
             "steady": S.Steady(window=100.0, t_min=200.0, t_max=800.0), "samples": (10, 20.0)},
    "midi": {"box": ((4, 2), (3, 2)), "mass": 20.0, "t_c": 0.02, "settle": 20.0, "u0": 10.0,
             "steady": S.Steady(window=100.0, t_min=200.0, t_max=800.0), "samples": (10, 20.0)},
    "laptop": {"box": ((6, 4), (5, 3)), "mass": 60.0, "t_c": 0.02, "settle": 30.0,
               "steady": S.Steady(window=100.0, t_min=400.0, t_max=2500.0), "samples": (10, 100.0)},
    # Appendix A as §2.1 states it: the mixed rough base, grains at rest, both initial conditions.  (Changed
    # 2026-12-16 from the layered base and one start: no paper-tier run had ever been made, so no archived or
    # running run is orphaned; the settle drag is the deep tier's fix for the 250 d^s fall that lost atoms.)
    "paper": {"box": ((12, 8), (12, 8)), "mass": paper.MASS_PER_AREA, "t_c": 0.005, "settle": 80.0,
              "base": "mixed", "both_ics": True, "settle_damping": 0.2,
              "steady": DEEP_STEADY, "samples": (10, 100.0)},
    # the paper's depth and base (§2.1) in the smallest box holding >= 50 large grains (DEEP_BOXES), both initial
    # conditions; t_c = 0.04 (8x softer than the paper) as a stated cost trade-off: the convergence pair (2026-12-16)
    # found it NOT converged against 0.02 (bulk Phi 0.693 vs 0.678, phi^s rms 0.09, chi 6.4 at equal times in the
    # transient; against the seed twin TC_PAIR_SEED_TWIN, the null, the phi^s change is 4.6x the run-to-run spread,
    # bulk Phi's 0.7x), and 0.02 doubles the priority set (~235 core-hours against ~117, at DEEP_THROUGHPUT and the
    # measured flow times; book: What DEM accuracy costs)
    "deep": {"box": "min_large", "mass": paper.MASS_PER_AREA, "t_c": 0.04, "settle": 80.0, "u0": 50.0,
             "base": "mixed", "both_ics": True, "settle_damping": 0.2,
             "steady": DEEP_STEADY, "samples": (10, 100.0)},
}

#: measured throughput of a deep run, atom-steps per second on one core with a second deep run on the other.  The
#: t_c pair (R = 6, phibar = 0.5, 13,155 grains, 2026-12-14, neighbour skin 0.3): 0.9-1.4 M (the lists were rebuilt
#: every 2-4 steps in this fast, 100 d^s deep flow); chute_R6_phi0.5_th25 at t = 800-880 with the deep skin of 0.6
#: (dem.deck.NEIGHBOR_SKIN, 2026-12-16): 1.47 and 1.53 M per 40-time-unit chunk, 1.15 M before it.
DEEP_THROUGHPUT = 1.4e6

#: flow time before the last 10 samples of a deep priority run, per size ratio, as measured on the small-on-top
#: phibar = 0.5 runs: they passed the steady detector at t = 4520 (R = 3) and 1560 (R = 6) and sampled on until their
#: last ten samples were level, to t = 6040 and 4880 (2026-12-17); for cost estimates only
DEEP_FLOW_TIME = {3: 5000.0, 6: 3900.0}

#: the deep tier's priority runs (issue 13): either side of phi_n at both size ratios, each from both starts
DEEP_PRIORITY = ((3, 0.9), (3, 0.5), (6, 0.5), (6, 0.7))

#: runs sampled on because their pair's certificate failed (:func:`bidiseg.steadiness.continuation`): (tier, scene
#: name) -> ``steady.min_samples``.  Each entry re-keys its run; the run so far continues under the new key
#: (:func:`bidiseg.dem.run.adopt`), its finished predecessor restored from data/inflight if not on disk.  Declaring
#: one: the entries `bidiseg certify` prints, and each re-key registered in tests/data/scene_rekeys.json (``from``
#: the frozen key, ``to`` the new one, ``steady_from`` the frozen key's detector fields that differ, now with
#: ``"min_samples": 0``).  Declared: the R = 3, phibar = 0.5 pair (certify 2026-12-17, pair chi 2.39,
#: the large-on-top start's halves chi 2.17); the R = 6, phibar = 0.5 pair (certify 2026-12-25, round 1).
CONTINUED: dict[tuple[str, str], int] = {
    ("deep", "chute_R3_phi0.5_th25"): 26,
    ("deep", "chute_R3_phi0.5_th25_largetop"): 44,
    ("deep", "chute_R6_phi0.5_th25"): 44,
    ("deep", "chute_R6_phi0.5_th25_largetop"): 37,
}

#: deep tier: candidate lateral boxes (in d^l), smallest first; a run takes the first holding >= DEEP_MIN_LARGE large grains
DEEP_BOXES = ((3, 2), (4, 2), (3, 3), (4, 3), (4, 4), (5, 4), (6, 4), (6, 5), (8, 5), (8, 6), (10, 6))
#: deep tier: the fewest large grains a run's box must hold (:func:`deep_box`)
DEEP_MIN_LARGE = 50


def n_large(R: float, phibar: float, mass: float, Lx: float, Ly: float, poly_l: float = 0.1) -> float:
    """Expected number of large grains in an Lx x Ly d^l box (rho_* = 1, uniform +-poly_l diameters).

    Parameters
    ----------
    R : float
        Size ratio d^l/d^s.
    phibar : float
        Depth-averaged small-particle fraction.
    mass : float
        Mass per area, rho_* d^s (the paper: 60).
    Lx, Ly : float
        Lateral box, in d^l.
    poly_l : float
        Polydispersity of the large grains (diameters uniform in (1 +- poly_l) d^l).

    Returns
    -------
    float
        The large grains' mass, (1 - phibar) mass Lx Ly R^2, over the mean large-grain mass pi/6 R^3 (1 + poly_l^2).
    """
    from math import pi

    return (1 - phibar) * mass * Lx * Ly * R**2 / (pi / 6 * R**3 * (1 + poly_l**2))


def deep_box(R: float, phibar: float | None) -> tuple[int, int]:
    """The smallest :data:`DEEP_BOXES` entry with >= :data:`DEEP_MIN_LARGE` large grains (an intruder run takes the
    smallest box; R < 4 starts at 4 x 2 d^l, as mini).

    Parameters
    ----------
    R : float
        Size ratio.
    phibar : float or None
        Small-particle fraction; None for a single large intruder.

    Returns
    -------
    tuple of int
        (Lx, Ly) in d^l; the large grains are counted at the paper's mass per area
        (:data:`bidiseg.paper.MASS_PER_AREA`, :func:`n_large`).

    Raises
    ------
    ValueError
        If no candidate box holds enough large grains.
    """
    boxes = [b for b in DEEP_BOXES if R >= 4 or b != (3, 2)]
    if phibar is None:
        return boxes[0]
    for b in boxes:
        if n_large(R, phibar, paper.MASS_PER_AREA, *b) >= DEEP_MIN_LARGE:
            return b
    raise ValueError(f"no deep box holds {DEEP_MIN_LARGE} large grains at R = {R}, phibar = {phibar}")

#: Lees–Edwards boxes per tier (in d^l) and the simulated strain.  The paper (§3.2) uses 48 x 10 x 12 d^l and finds
#: every run layered by strain 60, shorter boxes layering sooner; mini is a 8 x 4 x 6 d^l box (25k grains) to
#: strain 40 (measured: 67 min, 5.5 M atom-steps/s with other runs on the second core), sampled every 0.5 throughout
SHEAR_TIERS: dict[str, dict] = {
    "smoke": {"box": (4, 3, 3), "t_c": 0.005, "strain": 3.0, "samples": (3, 1.0)},
    "mini": {"box": (8, 4, 6), "t_c": 0.0025, "strain": 40.0, "samples": (80, 0.5)},
    "midi": {"box": (8, 4, 6), "t_c": 0.00125, "strain": 40.0, "samples": (80, 0.5)},
    "laptop": {"box": (24, 6, 8), "t_c": 0.00125, "strain": 140.0, "samples": (29, 0.5)},
    "paper": {"box": (48, 10, 12), "t_c": 0.00125, "strain": 140.0, "samples": (29, 0.5)},
}


def _fmt(x: float) -> str:
    return f"{x:g}"


def chute(R: float, phibar: float | None, theta: float, tier: str, seed: int = 1,
          initial_condition: str = "small_on_top", **outputs) -> S.Scene:
    """One inclined-plane run of Table 2 (phibar None = a single large intruder, 1^-).

    A ``large_on_top`` run's name ends in ``_largetop`` (§2.1's check of independence from the start).

    Parameters
    ----------
    R : float
        Size ratio.
    phibar : float or None
        Small-particle fraction; None for a single large intruder.
    theta : float
        Slope, degrees.
    tier : str
        Fidelity tier, a key of :data:`TIERS` (box, mass per area, t_c, settling, steady detection, sampling).
    seed : int
        Random seed of the placement.
    initial_condition : str
        ``"small_on_top"`` or ``"large_on_top"``.
    **outputs
        Further :class:`bidiseg.dem.scene.Outputs` fields (e.g. ``spacetime=True``, ``snapshots=True``).

    Returns
    -------
    Scene
        The run, named ``chute_R<R>_phi<phibar>_th<theta>`` (``..._intruder_...`` for an intruder).
    """
    t = TIERS[tier]
    if t["box"] == "min_large":
        Lx, Ly = deep_box(R, phibar)
    else:
        Lx, Ly = t["box"][0] if R < 4 else t["box"][1]
    n, every = t["samples"]
    name = f"chute_R{_fmt(R)}_" + ("intruder" if phibar is None else f"phi{_fmt(phibar)}") + f"_th{_fmt(theta)}"
    if initial_condition == "large_on_top":
        name += "_largetop"
    steady = t["steady"] if isinstance(t["steady"], S.Steady) else t["steady"][0 if R < 4 else 1]
    if (tier, name) in CONTINUED:
        steady = replace(steady, min_samples=CONTINUED[tier, name])
    return S.Scene(
        name=name,
        flow=S.InclinedPlane(theta=theta, Lx=Lx, Ly=Ly, settle_time=t["settle"], initial_surface_velocity=t.get("u0", 0.0),
                             base=t.get("base", "layered"), initial_condition=initial_condition,
                             settle_damping=t.get("settle_damping", 0.0)),
        particles=S.ParticleSet(R=R, phibar=phibar if phibar is not None else 0.999, mass_per_area=t["mass"],
                                intruder=phibar is None),
        contact=S.Contact(t_c=t["t_c"]),
        outputs=S.Outputs(n_samples=n, sample_every=every, **outputs),
        steady=steady,
        tier=tier,
        seed=seed,
    )


#: The t_c convergence test of the deep tier (R = 6, phibar = 0.5, the deep box): the same start run for a fixed
#: window (no steady detection) at each t_c, then sampled TC_PAIR_SAMPLES; compared by bulk Phi and phi^s(z)
TC_PAIR_TC = (0.04, 0.02, 0.01)
#: the fixed flow window of each t_c run, (d^s/g)^(1/2)
TC_PAIR_WINDOW = 300.0
#: the t_c runs' sampling: (number of samples, time between them)
TC_PAIR_SAMPLES = (10, 20.0)
#: t_c is converged when halving it changes the bulk Phi by less than this (and phi^s by less than its noise)
TC_BULK_PHI_TOL = 0.01


#: the null of the t_c test: the same t_c from another random start (seed), so the run-to-run spread of the
#: transient is measured, not assumed to be the within-run sampling noise (added 2026-12-16; existing keys unchanged)
TC_PAIR_SEED_TWIN = (0.04, 2)


def tc_pair(t_c: float, seed: int = 1) -> S.Scene:
    """One member of the deep tier's t_c convergence series: R = 6, phibar = 0.5, 25 degrees, at contact time t_c.

    The deep tier's chute, run for a fixed window of :data:`TC_PAIR_WINDOW` (steady detection off) and sampled
    :data:`TC_PAIR_SAMPLES`.

    Parameters
    ----------
    t_c : float
        Binary collision time, (d^s/g)^(1/2).
    seed : int
        Random start (placement and diameters); 1 for the t_c series, another for its twin
        (:data:`TC_PAIR_SEED_TWIN`).

    Returns
    -------
    Scene
        The run ``tcpair_R6_phi0.5_tc<t_c>`` (``..._seed<seed>`` for a seed other than 1).
    """
    base = chute(6, 0.5, 25, "deep", seed=seed)
    n, every = TC_PAIR_SAMPLES
    return replace(base, name=f"tcpair_R6_phi0.5_tc{_fmt(t_c)}" + (f"_seed{seed}" if seed != 1 else ""),
                   contact=S.Contact(t_c=t_c),
                   steady=S.Steady(window=100.0, t_min=TC_PAIR_WINDOW, t_max=TC_PAIR_WINDOW),
                   outputs=S.Outputs(n_samples=n, sample_every=every))


def shear(Phi: float, tier: str, seed: int = 1) -> S.Scene:
    """A Lees–Edwards run of §3.2: R = 6, phi_s = 0.5, monodisperse large, +-10 % small, Phi given.

    Parameters
    ----------
    Phi : float
        Solids fraction of the box.
    tier : str
        Fidelity tier, a key of :data:`SHEAR_TIERS` (box, t_c, strain, sampling).
    seed : int
        Random seed of the placement.

    Returns
    -------
    Scene
        The run ``shear_R6_Phi<Phi>``, sheared at gammadot = 1 to the tier's strain.
    """
    t = SHEAR_TIERS[tier]
    Lx, Ly, Lz = t["box"]
    n, every = t["samples"]
    return S.Scene(
        name=f"shear_R6_Phi{_fmt(Phi)}",
        flow=S.SimpleShear(gammadot=1.0, Lx=Lx, Ly=Ly, Lz=Lz),
        particles=S.ParticleSet(R=6, phibar=0.5, mass_per_area=None, solids_fraction=Phi, poly_l=0.0),
        contact=S.Contact(t_c=t["t_c"]),
        outputs=S.Outputs(spacetime=True, spacetime_every=every, rdf=True, snapshots=True, n_samples=n,
                          sample_every=every),
        steady=S.Steady(window=1.0, t_min=0.0, t_max=t["strain"]),
        tier=tier,
        seed=seed,
    )


#: §3.2's argument that layering is no periodic artefact needs a box long enough that two grains do not meet again
#: every few strain units (Lx = 8 d^l: every 8): a second Lees–Edwards box per tier, at Phi = 0.63, to strain 132
LONG_SHEAR: dict[str, dict] = {
    "smoke": {"box": (6, 3, 3), "strain": 4.0},
    "mini": {"box": (24, 4, 6), "strain": 132.0},
}


def long_shear(tier: str, Phi: float = 0.63) -> S.Scene:
    """The long Lees–Edwards box of a tier (name ``shear_R6_Phi0.63_Lx24`` at mini): Lx from LONG_SHEAR.

    Parameters
    ----------
    tier : str
        Fidelity tier, a key of :data:`LONG_SHEAR`.
    Phi : float
        Solids fraction of the box.

    Returns
    -------
    Scene
        :func:`shear` with the tier's long box and strain.
    """
    base = shear(Phi, tier)
    Lx, Ly, Lz = LONG_SHEAR[tier]["box"]
    strain = LONG_SHEAR[tier]["strain"]
    return replace(base, name=f"{base.name}_Lx{Lx:g}", flow=replace(base.flow, Lx=Lx, Ly=Ly, Lz=Lz),
                   steady=replace(base.steady, t_max=strain))


def catalogue(tier: str) -> dict[str, S.Scene]:
    """Every run of Table 2 and the Lees–Edwards runs, at one tier.

    Table 2's chutes (from both starts where the tier has ``both_ics``), the phibar = 0.7 chutes of figure 3 that
    Table 2 lacks, the Lees–Edwards boxes of §3.2 (and the long box) at a tier of :data:`SHEAR_TIERS`, and at the
    deep tier the t_c series (:func:`tc_pair`).

    Parameters
    ----------
    tier : str
        Fidelity tier, a key of :data:`TIERS`.

    Returns
    -------
    dict
        Scene name -> :class:`bidiseg.dem.scene.Scene`.

    Raises
    ------
    ValueError
        For an unknown tier.
    """
    if tier not in TIERS:
        raise ValueError(f"tier must be one of {sorted(TIERS)}, got {tier!r}")
    out: dict[str, S.Scene] = {}
    ics = ("small_on_top", "large_on_top") if TIERS[tier].get("both_ics") else ("small_on_top",)
    for R, pb, th in ((run.R, run.phibar, run.theta) for run in paper.TABLE2):
        extra = {"spacetime": True} if (R, pb, th) == (6, 0.4, 25) else {}
        if pb == 0.7 and th == 25:
            extra["snapshots"] = True
        for ic in ics:
            sc = chute(R, pb, th, tier, initial_condition=ic, **extra)
            out[sc.name] = sc
    # figure 3 shows R = 4, 5, 7 at phibar = 0.7 too, which Table 2 does not list: run them as well
    for R in paper.FIGURE3_R:
        if paper.RunId(R, 25, 0.7) not in paper.TABLE2:
            for ic in ics:
                sc = chute(R, 0.7, 25, tier, initial_condition=ic, snapshots=True)
                out[sc.name] = sc
    if tier in SHEAR_TIERS:
        for Phi in paper.LEES_EDWARDS_PHI:
            sc = shear(Phi, tier)
            out[sc.name] = sc
        if tier in LONG_SHEAR:
            sc = long_shear(tier)
            out[sc.name] = sc
    if tier == "deep":
        for sc in [tc_pair(t_c) for t_c in TC_PAIR_TC] + [tc_pair(*TC_PAIR_SEED_TWIN)]:
            out[sc.name] = sc
    return out


#: Runs whose regenerated result contradicts the paper at a given tier, with the measured reason.  Book pages
#: assert that the runs violating a claim are exactly these (a new violation, or one that a longer run cures,
#: fails the build), show them, and leave them out of quantitative comparisons.
#: (its value is long: read it in the source, or print it)
#:
#: :meta hide-value:
KNOWN_DEVIATIONS: dict[str, dict[paper.RunId, str]] = {
    "mini": {
        paper.RunId(3, 25, 0.7): (
            "not a steady state: no plateau by t_max = 800 (the detector never fired), and phi_s still rises from "
            "0.75 just above the base to 0.83 at mid-depth before falling to the large-particle surface -- large "
            "grains that started low have not all risen yet.  Its surface is large-particle, as the paper's."
        ),
        paper.RunId(3, 25, 0.8): (
            "not a steady state: no plateau by t_max = 800, the large grains' centre of mass still rising (12.9 d^s "
            "at t = 210, 19.6 at t = 810); phi_s goes 0.79 at the base, 0.88 at mid-depth, 0.70 at the surface, "
            "so the surface is only weakly large-enriched (0.09 below the base: 'neither' by bidiseg.phase)."
        ),
        paper.RunId(3, 23, 0.7): (
            "not a steady state, as at 25 degrees: no plateau by t_max = 800, the large grains' centre of mass still "
            "rising (11.1 d^s at t = 30, 17.2 at t = 430, 20.6 at t = 750); phi_s is 0.74-0.79 over the lower two "
            "thirds and falls only to 0.32 at the surface (the model: a pure large-particle surface)."
        ),
        paper.RunId(3, 27, 0.8): (
            "not a steady state, as at 25 degrees: no plateau by t_max = 800, the large grains' centre of mass still "
            "rising (9.4 d^s at t = 30, 15.6 at t = 350, 19.8 at t = 750); phi_s stays 0.78-0.86 from the base to the "
            "surface (0.79 there): the large grains have not reached the surface yet."
        ),
        paper.RunId(3, 25, 0.9): (
            "small-on-top instead of large-on-top: the large grains start at the base and the flux near phi = 1 is "
            "tiny (f3(0.9) = 0.0045 with Table 1), so after 800 time units they have not risen; the steady-state "
            "detector's COM tolerance (0.1 d^l per 100 time units) is coarser than the remaining drift. "
            "A transient, not a steady state: needs a longer run (or the laptop tier)."
        ),
    },
}


def deviations(tier: str, R: float, theta: float) -> dict[float, str]:
    """Known deviations of one series at one tier.

    Parameters
    ----------
    tier : str
        Fidelity tier.
    R, theta : float
        The series (size ratio, slope in degrees).

    Returns
    -------
    dict
        phibar -> reason (match a run's phibar with :func:`bidiseg.runid.listed`).
    """
    return {run.phibar: why for run, why in KNOWN_DEVIATIONS.get(tier, {}).items() if run.R == R and run.theta == theta}


#: Claims of one page that a run contradicts at a tier, without making the run unusable elsewhere (unlike
#: KNOWN_DEVIATIONS): (claim, run) -> the measured reason (a run without phibar, or a Lees–Edwards one without Phi:
#: the claim is about the whole series).  A page asserts that its claim fails
#: exactly when it is registered here, so a cure (a better tier) fails the build until the entry is removed.
CLAIM_DEVIATIONS: dict[str, dict[tuple[str, paper.RunId], str]] = {
    "mini": {
        ("no layers before t = 120", paper.RunId(6, 25, 0.4)): (
            "layers form early at this tier: the c = 0.2 d^s profile averaged over 50 time units already has 3 layers "
            "by t = 50 and 4 at t = 130, and 0-4 thereafter (the paper: none at t = 120, the layered structure "
            "recovered by t = 600).  The mini box is 3 x 2 d^l, so a layer holds about six large grains, and the "
            "flow is a third of the paper's depth."
        ),
        ("the flow near the base slows as layering develops", paper.RunId(6, 25, 0.4)): (
            "the whole mini flow is still accelerating between t = 120 and its end (t = 800, no plateau detected): "
            "the speed 1.5-3 d^l above the base rises from 3.8 to 10.2 while the surface goes from 10.0 to 23.1, "
            "so the base's slowing cannot be separated from the flow's spin-up at this tier."
        ),
        ("layered g(r) < 0.1 for r < 6.7 d^s", paper.RunId(6, Phi=0.63)): (
            "the mini Lees-Edwards box (8 x 4 x 6 d^l) stops at strain 40 (the paper's layered state is at 132): "
            "its first peak has moved to 6.9 d^s = d^l + d^s and the contact value of g (d^l - 0.1 < r < d^l + 0.3) "
            "has fallen from 0.96 (strain 8-22) to 0.40 (26-40), but a few large pairs still touch (max g = 4.3 "
            "below 6.7 d^s): the large grains are still being separated."
        ),
        ("no layering at Φ = 0.54", paper.RunId(6, Phi=0.54)): (
            "the mini Lees-Edwards box at Phi = 0.54 (8 x 4 x 6 d^l, strain 40) does layer, if less than at 0.63: the "
            "§3.1 count on its c = 0.2 d^s profile (averaged over 5 strain units) has a median of 2 (0-5) over the "
            "last 10 strain units, against 5 (2-5) at Phi = 0.63; its contact value of g falls less (0.64 against "
            "0.40).  The box is 6 d^l tall, so a few large-grain bands fill it; the paper's is 12 d^l."
        ),
        ("large grains of a layer form chains along the flow", paper.RunId(6, Phi=0.63)): (
            "at strain 40 in the mini box the in-layer neighbour directions of the large grains are not yet aligned "
            "with x: 0.29-0.43 of the neighbour pairs lie within 30 degrees of the flow across the five layers "
            "(0.37 in the lowest; isotropic: 0.33).  The box holds 17-20 large grains per layer in 48 x 24 d^s; the "
            "paper's chains span 48-200 d^l boxes after strain 60-132."
        ),
    },
}


def claim_deviation(tier: str, claim: str, run: paper.RunId) -> str | None:
    """The registered reason why a run contradicts one page's claim at a tier, or None.

    Parameters
    ----------
    tier : str
        Fidelity tier.
    claim : str
        The page's claim, as registered in :data:`CLAIM_DEVIATIONS`.
    run : RunId
        The run; without phibar (a chute) or Phi (a Lees–Edwards box), the whole series.

    Returns
    -------
    str or None
        The measured reason, or None when the claim is not registered as failing on this run.
    """
    for (c, registered), why in CLAIM_DEVIATIONS.get(tier, {}).items():
        if c == claim and registered.matches(run):
            return why
    return None
