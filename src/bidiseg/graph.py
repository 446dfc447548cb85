"""Build only what a figure needs: the figure -> dataset -> scene graph, with cost estimates and a
content-addressed product cache.

* ``FIGURES`` declares, per book page, the datasets it reads (:class:`Need`: name + selectors).
* :func:`scenes_for` maps a need to the catalogue scenes (``bidiseg.dem.catalogue``) and the analysis
  that turns their runs into the dataset.
* A product's key hashes its scene keys, the tier, the analysis name and parameters, and the source of the
  routines it uses (``coarse``, ``dem.products``): a product whose key is registered is never recomputed;
  changing a coarse-graining width re-runs only the analysis, from the cached dumps.
* :func:`plan` says what exists, what is missing and what running it would cost (atom-steps / measured
  throughput); :func:`build` runs exactly the missing pieces, in dependency order, and resumes after an
  interrupt (each scene resumes from its own restart files).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import data, paper
from .dem import catalogue, products
from .dem.scene import Scene

__all__ = ["THROUGHPUT", "DEEP_TIERS", "throughput", "Need", "needs_of", "FIGURES", "SERIES", "DERIVED", "inputs", "scenes_for",
           "PRODUCER_VERSIONS", "product_key", "simulated_time", "archived_throughput", "inventory", "estimate_seconds", "Item",
           "plan", "plan_needs", "total_seconds", "format_plan", "PRODUCERS", "default_analysis", "build", "regenerate_dataset",
           "archive_finished", "fit_exclusions", "fitting_subset", "store_fits", "fits_path", "read_fits", "load_product",
           "require_one", "available", "require"]

#: measured single-core throughput, atom-steps per second (docs: 7-10 M for dense chute flow), alone on a core; what
#: the archived runs got with two sharing the two cores is :func:`archived_throughput` (``bidiseg plan`` prints both)
#: (Lees–Edwards: 5.5 M over the whole 25k-grain mini run with other runs on the second core, 3.3 M while three
#: jobs shared the two cores; ~6.5 M alone)
THROUGHPUT = {"inclined_plane": 7.0e6, "simple_shear": 6.5e6}
#: tiers at the paper's depth (h ~ 100 d^s): fast, deep flows rebuild neighbour lists every few steps and run 5-7x
#: slower per atom (catalogue.DEEP_THROUGHPUT, measured on the deep tier's t_c pair)
DEEP_TIERS = ("deep", "paper", "laptop")


def throughput(scene: Scene) -> float:
    """Measured one-core atom-steps per second for a scene of this kind and tier.

    Parameters
    ----------
    scene : Scene
        The run.

    Returns
    -------
    float
        :data:`bidiseg.dem.catalogue.DEEP_THROUGHPUT` at a tier of :data:`DEEP_TIERS`, else :data:`THROUGHPUT` of
        its kind of flow.
    """
    return catalogue.DEEP_THROUGHPUT if scene.tier in DEEP_TIERS else THROUGHPUT[scene.flow.kind]


@dataclass(frozen=True)
class Need:
    """A dataset a page reads: its name and selectors (and analysis parameters), the unit of the build graph.

    Make one with :meth:`of`; ``Need.of("profiles", R=3, theta=25)`` is the 25-degree series at R = 3.

    Attributes
    ----------
    dataset : str
        The dataset's name (a schema of :mod:`bidiseg.data.schema`, or ``fits``).
    selectors : tuple of (str, float)
        Its selectors, sorted by name.
    params : tuple of (str, float)
        Analysis parameters, sorted by name (``c``: the coarse-graining width), part of the product key.
    tiers : tuple of str
        The tiers it exists at (empty: every tier).
    """

    dataset: str
    selectors: tuple[tuple[str, float], ...]
    params: tuple[tuple[str, float], ...] = ()
    #: the tiers this need exists at (empty: every tier); not part of the product key
    tiers: tuple[str, ...] = ()

    @classmethod
    def of(cls, dataset: str, params: dict | None = None, **selectors) -> Need:
        """The need for ``dataset`` at ``selectors``.

        Parameters
        ----------
        dataset : str
            The dataset's name.
        params : dict, optional
            Analysis parameters (e.g. ``{"c": 0.2}``).
        **selectors
            E.g. ``R=6, theta=25, phibar=0.4``.

        Returns
        -------
        Need
            Declared at every tier.
        """
        return cls(dataset, tuple(sorted(selectors.items())), tuple(sorted((params or {}).items())))

    def only(self, *tiers: str) -> Need:
        """This need, declared at ``tiers`` only (e.g. the deep tier's contact-time pair).

        Parameters
        ----------
        *tiers : str
            The tiers.

        Returns
        -------
        Need
            A copy with those tiers.
        """
        return replace(self, tiers=tiers)

    def applies(self, tier: str) -> bool:
        """Is this need declared at ``tier``?

        Parameters
        ----------
        tier : str
            Fidelity tier.

        Returns
        -------
        bool
            True when its ``tiers`` are empty or include ``tier``.
        """
        return not self.tiers or tier in self.tiers

    @property
    def sel(self) -> dict:
        """The selectors as a dict."""
        return dict(self.selectors)

    def label(self) -> str:
        """The need as written on the pages, e.g. ``"profiles(R=3, theta=25)"`` (selectors only).

        Returns
        -------
        str
            ``<dataset>(<name>=<value>, ...)``.
        """
        return self.dataset + "(" + ", ".join(f"{k}={v:g}" for k, v in self.selectors) + ")"


def needs_of(fig: str, tier: str) -> list[Need]:
    """The needs page ``fig`` declares at ``tier`` (:data:`FIGURES`, without those declared at other tiers only).

    Parameters
    ----------
    fig : str
        The page, a key of :data:`FIGURES`.
    tier : str
        Fidelity tier.

    Returns
    -------
    list of Need
        In the page's order.
    """
    return [n for n in FIGURES[fig] if n.applies(tier)]


def _profiles(R: float, theta: float) -> Need:
    return Need.of("profiles", R=R, theta=theta)


def _fits(R: float) -> Need:
    """The cubic and quintic fits to the 25-degree series at R (:func:`store_fits`; §6 fits at 25 degrees only)."""
    return Need.of("fits", R=R, theta=paper.FIT_THETA)


#: per book page (``fig02`` ... ``fig19``, ``table1``, ``dem_accuracy``), the datasets it reads
#:
#: :meta hide-value:
FIGURES: dict[str, list[Need]] = {
    "fig02": [_profiles(3, 25), _profiles(6, 25)],
    "fig14": [_profiles(3, 25)],
    "fig15": [_profiles(6, 25)],
    "fig16": [_profiles(3, 25), _profiles(6, 25)],
    "fig17": [_profiles(3, 23), _profiles(3, 27), _profiles(6, 23), _profiles(6, 27)],
    # figures 7-9: the short box (Lx = 8 d^l at mini) and the long one (catalogue.LONG_SHEAR) beside it
    "fig07": [Need.of("spacetime", R=6, Phi=0.63), Need.of("spacetime", R=6, Phi=0.63, long=1)],
    "fig08": [Need.of("field2d", R=6, Phi=0.63), Need.of("snapshots", R=6, Phi=0.63), Need.of("spacetime", R=6, Phi=0.63),
              Need.of("field2d", R=6, Phi=0.63, long=1), Need.of("snapshots", R=6, Phi=0.63, long=1)],
    "fig09": [Need.of("rdf", R=6, Phi=0.63), Need.of("rdf", R=6, Phi=0.63, long=1)],
    "fig10": [Need.of(d, R=6, Phi=p) for p in paper.LEES_EDWARDS_PHI for d in ("rdf", "spacetime")],
    "fig03": [Need.of("snapshots", R=R, theta=25, phibar=0.7) for R in paper.FIGURE3_R],
    # figure 5 compares its snapshot's fine-width column with the broad profile of the same run (the R = 6 series)
    "fig05": [Need.of("spacetime", R=6, theta=25, phibar=0.4), Need.of("snapshots", R=6, theta=25, phibar=0.4),
              _profiles(6, 25)],
    "fig06": [Need.of("spacetime", R=6, theta=25, phibar=0.4)],
    "fig12": [Need.of("snapshots", R=6, theta=25, phibar=0.5), Need.of("cgscan", R=6, theta=25), _profiles(6, 25)],
    "fig19": [Need.of("cgscan", R=3, theta=25), Need.of("cgscan", R=6, theta=25), _profiles(3, 25), _profiles(6, 25)],
    "fig13": [],
    "fig11": [],  # a schematic drawn from the dimensions of §3.3: no data
    # figure 4: every 25-degree run's surface -- the two series, the R scan at 0.7 and the intruders (phibar = 1^-)
    "fig04": [_profiles(3, 25), _profiles(6, 25)]
    + [Need.of("snapshots", R=R, theta=25, phibar=0.7) for R in paper.FIGURE3_R if R not in (3, 6)]
    + [Need.of("snapshots", R=r.R, theta=r.theta, phibar=r.phibar) for r in paper.TABLE2
       if r.theta == 25 and not r.intruder and r.R not in (3, 6) and r.phibar != 0.7]
    + [Need.of("snapshots", R=r.R, theta=25, intruder=1) for r in dict.fromkeys(paper.TABLE2) if r.intruder]
    + [_fits(3), _fits(6)],
    "fig18": [Need.of("snapshots", R=R, theta=25, phibar=pb) for R in (3, 6) for pb in paper.PHIBARS],
    # the pages that are not figures: Table 1 shows the fits stored with the archive, the DEM-accuracy page one run
    # of each series at every tier it was regenerated at; the ledger (intro) reads through bidiseg.claims
    "table1": [_fits(3), _fits(6)],
    # the "What DEM accuracy costs" page: the series of each tier, and the deep tier's contact-time pair
    "dem_accuracy": [_profiles(3, 25), _profiles(6, 25)]
    + [Need.of("tcrun", R=6, phibar=0.5, t_c=t_c).only("deep") for t_c in catalogue.TC_PAIR_TC]
    + [Need.of("tcrun", R=6, phibar=0.5, t_c=catalogue.TC_PAIR_SEED_TWIN[0], seed=catalogue.TC_PAIR_SEED_TWIN[1]).only("deep")],
}

#: datasets assembled from a whole (R, theta) series of chute runs; the others come from one run
SERIES = ("profiles", "cgscan")
#: products made from other products, not from runs: dataset -> the needs it is made from (:func:`inputs`)
#:
#: :meta hide-value:
DERIVED: dict[str, Callable[[Need], list[Need]]] = {
    "fits": lambda need: [_profiles(need.sel["R"], need.sel["theta"])],
}


def inputs(need: Need) -> list[Need]:
    """The products a derived product is made from (empty for a product made from runs).

    Parameters
    ----------
    need : Need
        Any need.

    Returns
    -------
    list of Need
        For ``fits(R, theta)``: the ``profiles(R, theta)`` series it is fitted to.
    """
    return DERIVED[need.dataset](need) if need.dataset in DERIVED else []


def scenes_for(need: Need, tier: str) -> list[Scene]:
    """The catalogue scenes whose runs make this dataset.

    A series (``profiles``: both starts where the tier runs them; ``cgscan``: small on top only) is every chute of
    its (R, theta) in :func:`bidiseg.dem.catalogue.catalogue`; a one-run product is its chute or Lees–Edwards run
    (``long=1``: the tier's long box); a derived product (:data:`DERIVED`) takes the scenes of its inputs.

    Parameters
    ----------
    need : Need
        The dataset.
    tier : str
        Fidelity tier.

    Returns
    -------
    list of Scene
        The scenes.

    Raises
    ------
    KeyError
        If the catalogue has no such run at this tier, or no producer makes the dataset.
    """
    if need.dataset in DERIVED:  # made from the runs of its inputs
        return list(dict.fromkeys(sc for n in inputs(need) for sc in scenes_for(n, tier)))
    cat = catalogue.catalogue(tier)
    s = need.sel
    if need.dataset in SERIES:  # the figure-19 scan is of the paper's start (small on top, §2.1) only
        return [sc for sc in cat.values() if sc.name.startswith("chute") and not sc.particles.intruder
                and sc.particles.R == s["R"] and sc.flow.theta == s["theta"]
                and (need.dataset == "profiles" or sc.flow.initial_condition == "small_on_top")]
    if need.dataset in ("spacetime", "snapshots") and "theta" in s:
        which = "intruder" if s.get("intruder") else f"phi{s['phibar']:g}"
        name = f"chute_R{s['R']:g}_{which}_th{s['theta']:g}"
        if name not in cat:
            raise KeyError(f"no catalogue run {name} for {need.label()}")
        return [cat[name]]
    if need.dataset == "tcrun":
        name = catalogue.tc_pair(s["t_c"], int(s.get("seed", 1))).name
        if not need.applies(tier) or name not in cat:
            raise KeyError(f"no catalogue run {name} for {need.label()} at tier {tier!r} (the t_c pair is deep-tier)")
        return [cat[name]]
    if need.dataset in ("spacetime", "rdf", "field2d", "snapshots"):
        name = f"shear_R6_Phi{s['Phi']:g}"
        if s.get("long"):  # the tier's long box (catalogue.LONG_SHEAR)
            if tier not in catalogue.LONG_SHEAR:
                raise KeyError(f"tier {tier!r} has no long Lees-Edwards box (catalogue.LONG_SHEAR)")
            name = catalogue.long_shear(tier, s["Phi"]).name
        if name not in cat:
            raise KeyError(f"no catalogue run {name} for {need.label()} at tier {tier!r}")
        return [cat[name]]
    raise KeyError(f"no producer for {need.label()}")


#: Producer versions: bump a dataset's number when a change alters what its producer computes (not when only the
#: text of the code changes), so exactly the products it makes are rebuilt.  Version 1 is the code of
#: 2026-12-13 (the archive was re-keyed once from source-text hashes to these numbers).
#: profiles 2: each sample's phi_s(z), the large grains' centre of mass and the flow quality (bulk Phi, slip, n_large).
#: profiles 3: the flow stage's history (t, mean velocity, large-grain COM per chunk) and, where a tier runs both starts
#: of §2.1, the initial_condition dimension and steady_certificate (products.two_sided_series).
#: profiles 4 and tcrun 2: the base slip from the grains at the base top (products.flow_quality), the coarse-grained
#: one kept as slip_cg.
#: profiles 5: each sample's mass-weighted mean down-slope velocity (u_mean), and the rate test's velocity drift
#: (bidiseg.steadiness.rate_test) in the steady gate and certificate.
#: (2026-12-17, no bump: the rate test's velocity part became an equivalence test, bidiseg.steadiness.U_DRIFT_TOL, and
#: a resampled run's profile is made from its last n samples.  Both change only the products of resampled scenes --
#: the deep and paper series, whose stored certificate is the one stored verdict -- and those scenes' keys, so their
#: product keys, changed with them; every other profiles product is computed as before.)
#: fits 1: store_fits of 2026-12-16 (stored in <tier>/fits.json, checked against its series' hash, not registered).
PRODUCER_VERSIONS: dict[str, int] = {"profiles": 5, "cgscan": 1, "snapshots": 1, "spacetime": 1, "rdf": 1,
                                     "field2d": 1, "fits": 1, "tcrun": 2}


def product_key(need: Need, tier: str) -> str:
    """Content key of a product: its need, tier, scene keys and its producer's version number.

    Parameters
    ----------
    need : Need
        The product.
    tier : str
        Fidelity tier.

    Returns
    -------
    str
        The first 16 hex digits of the sha256 of those, as JSON (:data:`PRODUCER_VERSIONS`).
    """
    blob = json.dumps({"need": [need.dataset, need.selectors, need.params], "tier": tier,
                       "scenes": sorted(sc.key() for sc in scenes_for(need, tier)),
                       "version": PRODUCER_VERSIONS[need.dataset]}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def simulated_time(scene: Scene, steady_at: float | None = None) -> float:
    """Time a run simulated: :func:`bidiseg.dem.run.expected_time` with its steady state detected at ``steady_at``
    (its t_max when None: the detector never fired).

    Parameters
    ----------
    scene : Scene
        The run's scene.
    steady_at : float, optional
        When its steady state was detected (the dataset's ``steady_detected_at``: the run's clock, which includes
        the settling before the flow stage).

    Returns
    -------
    float
        Simulated time in (d^s/g)^1/2 (settle, flow until detection, sampling).
    """
    from dataclasses import replace

    from .dem.run import expected_time

    flow = steady_at - getattr(scene.flow, "settle_time", 0.0) if steady_at else scene.steady.t_max
    return expected_time(replace(scene, steady=replace(scene.steady, t_max=flow)))


def _per_start(ds, attr: str) -> dict[tuple[float, str | None], object]:
    """A per-run attribute of a series (:func:`bidiseg.dem.products._per_run`) by (phibar, initial condition); the
    initial condition is None in a one-sided series.  An attribute the series lacks gives None."""
    out = {}
    for lab, run in products._per_run(ds).items():
        v = run.get(attr)
        for ic, x in (v.items() if isinstance(v, dict) else [(None, v)]):
            out[float(lab), ic] = x
    return out


def _last_sample(ds, phibar: float, ic: str | None) -> float:
    """The flow time of a run's last sample in a series (``t_sample``), NaN where it stores none."""
    if "t_sample" not in ds.data_vars:
        return float("nan")
    t = ds.t_sample.sel(phibar=phibar)
    if "initial_condition" in t.dims:
        t = t.sel(initial_condition=ic)
    t = np.asarray(t.values, float)
    return float(np.nanmax(t)) if np.isfinite(t).any() else float("nan")


def archived_throughput(tier: str, root: Path | None = None) -> list[dict]:
    """What each archived chute of a tier ran at where it was made: grains x steps simulated over its wall time.

    The steps are the run's settling and flow to its last sample: the series' ``t_sample`` where it stores one
    (a resampled run samples past its detection), else :func:`simulated_time` from ``steady_detected_at``.  The
    wall time is the worker's own record, so the rate is what the run got with whatever shared its cores (the
    queues here run two at once on two cores), unlike :data:`THROUGHPUT`, measured alone on one core.  Read from
    the archive's own files, whatever ``BIDISEG_SOURCE`` says.  Left out: a start the series does not hold (null),
    a run without its wall time or grain count, and a run whose scene the catalogue no longer holds under the
    archived key (its steps are not known), unless the catalogue's scene only samples it on (``_samples_on``).

    Parameters
    ----------
    tier : str
        The tier.
    root : Path, optional
        The archive (default :func:`bidiseg.data.archive_root`).

    Returns
    -------
    list of dict
        Per run: ``run`` (name-key), ``n_atoms``, ``wall`` (s), ``atom_steps`` and ``rate`` (atom-steps per wall
        second), in the archive's order.
    """
    from .data.store import Registry

    root = Path(root or data.archive_root())
    cat = catalogue.catalogue(tier) if tier in catalogue.TIERS else {}
    rows = []
    for e in Registry(root).entries():
        if e["dataset"] != "profiles" or e["selectors"].get("tier") != tier:
            continue
        ds = _archived(root, e["file"])
        walls, atoms, steady = (_per_start(ds, a) for a in ("wall_seconds", "n_atoms", "steady_detected_at"))
        for (pb, ic), run in _per_start(ds, "scene").items():
            wall, n = walls.get((pb, ic)), atoms.get((pb, ic))
            if not (run and wall and n):
                continue
            name, key = run.rsplit("-", 1)
            sc = cat.get(name)
            if sc is None or not _samples_on(sc, key):
                continue
            t = _last_sample(ds, pb, ic)
            t = sc.flow.time_origin() + t if np.isfinite(t) else simulated_time(sc, steady.get((pb, ic)))
            work = float(n) * t / sc.contact.dt
            rows.append({"run": run, "n_atoms": int(n), "wall": float(wall), "atom_steps": work,
                         "rate": work / float(wall)})
    return rows


def _samples_on(sc: Scene, key: str) -> bool:
    """Whether the run of ``key`` is ``sc``'s run, or ``sc``'s run so far before it was sampled on: ``sc`` with a
    smaller ``steady.min_samples`` (:data:`bidiseg.dem.catalogue.CONTINUED`; the same deck and clock, so the same
    steps to a sample)."""
    return any(replace(sc, steady=replace(sc.steady, min_samples=m)).key() == key
               for m in range(sc.steady.min_samples, -1, -1))


def inventory(tier: str, root: Path | None = None) -> list[dict]:
    """What the archive holds for each page with data (the first page's table).

    Parameters
    ----------
    tier : str
        Fidelity tier.
    root : Path, optional
        The archive.

    Returns
    -------
    list of dict
        Per page, in name order: ``page``, ``found`` and ``absent`` (lists of need labels), ``lacking`` (a series
        present without some runs: label -> the phibar it lacks).
    """
    rows = []
    for fig, needs in sorted(FIGURES.items()):
        if not needs:
            continue
        found, absent = available(fig, tier, root)
        lacking = {n.label(): json.loads(p.attrs["missing_phibar"]) for n, p in found
                   if hasattr(p, "attrs") and json.loads(p.attrs.get("missing_phibar", "[]"))}
        rows.append({"page": fig, "found": [n.label() for n, _ in found], "absent": [n.label() for n in absent],
                     "lacking": lacking})
    return rows


def estimate_seconds(scene: Scene) -> float:
    """Wall time estimate: atoms x steps / measured throughput (one core).

    Parameters
    ----------
    scene : Scene
        The run (its grains are placed to count them).

    Returns
    -------
    float
        Seconds on one core: placed atoms times the steps of :func:`bidiseg.dem.run.expected_time`, over
        :func:`throughput`.
    """
    from .dem.place import place
    from .dem.run import expected_time

    n = place(scene).n
    steps = expected_time(scene) / scene.contact.dt
    return n * steps / throughput(scene)


@dataclass
class Item:
    """One line of a plan (:func:`plan`): a product, whether it is present, and what it lacks.

    Attributes
    ----------
    need : Need
        The product.
    key : str
        Its product key (:func:`product_key`).
    present : bool
        Whether the archive holds it under that key (the fits: fitted to the current series file).
    scenes_missing : list of Scene
        Its scenes whose runs have not finished (empty when present).
    seconds : float
        Estimated one-core wall time of those runs (:func:`estimate_seconds`).
    scene_seconds : dict
        Scene name -> its estimate, so that a scene shared between products is counted once
        (:func:`total_seconds`).
    """

    need: Need
    key: str
    present: bool
    scenes_missing: list[Scene] = field(default_factory=list)
    seconds: float = 0.0
    scene_seconds: dict[str, float] = field(default_factory=dict)  # per missing scene (shared between needs)


def _registered(key: str, root: Path) -> bool:
    """A product is present when its key is registered and its file still matches its hash."""
    reg = data.Registry(root)
    hashes = reg.hashes()
    for e in reg.entries():
        if e.get("key") == key:
            f = root / e["file"]
            return f.exists() and data.sha256(f) == hashes.get(e["file"])
    return False


def plan(figs: list[str], tier: str, root: Path | None = None, runs: Path = Path("runs")) -> list[Item]:
    """Every dataset these figures need at ``tier``: present or not, and the scenes and core-hours it lacks.

    Parameters
    ----------
    figs : list of str
        Pages, keys of :data:`FIGURES`.
    tier : str
        Fidelity tier.
    root : Path, optional
        The archive (default :func:`bidiseg.data.archive_root`).
    runs : Path
        The directory of run directories (finished runs are not missing).

    Returns
    -------
    list of Item
        One per need, the inputs of a derived product before it, each once.

    Raises
    ------
    KeyError
        For an unknown page.
    """
    unknown = [f for f in figs if f not in FIGURES]
    if unknown:
        raise KeyError(f"unknown figure(s) {unknown}; known: {', '.join(sorted(FIGURES))}")
    return plan_needs(list(dict.fromkeys(m for f in figs for n in needs_of(f, tier) for m in (*inputs(n), n))), tier, root,
                      runs)


def plan_needs(needs: list[Need], tier: str, root: Path | None = None, runs: Path = Path("runs")) -> list[Item]:
    """:func:`plan` for a list of needs (datasets) instead of figures.

    Parameters
    ----------
    needs : list of Need
        The products, in build order.
    tier : str
        Fidelity tier.
    root : Path, optional
        The archive.
    runs : Path
        The directory of run directories.

    Returns
    -------
    list of Item
        One per need, in order.
    """
    from .dem.run import state

    root = Path(root or data.archive_root())
    items = []
    for need in needs:
        key = product_key(need, tier)
        present = _fits_current(need, tier, root) if need.dataset == "fits" else _registered(key, root)
        missing = [] if present else [sc for sc in scenes_for(need, tier)
                                      if (state(sc, runs) or {}).get("stage") != "done"]
        each = {sc.name: estimate_seconds(sc) for sc in missing}
        items.append(Item(need, key, present, missing, sum(each.values()), each))
    return items


def total_seconds(items: list[Item]) -> float:
    """Estimated wall time of a plan, each missing scene counted once (several datasets can share a run).

    Parameters
    ----------
    items : list of Item
        A plan.

    Returns
    -------
    float
        One-core seconds.
    """
    return sum({name: t for it in items for name, t in it.scene_seconds.items()}.values())


def format_plan(items: list[Item], tier: str, root: Path | None = None) -> str:
    """A plan as ``bidiseg plan`` prints it: one line per product (present, or missing with its scenes and
    core-hours), then the total, and the chutes' total again at the median rate this tier's archived chutes ran at
    (:func:`archived_throughput`: below the one-core figure on a machine whose runs share its cores).

    Parameters
    ----------
    items : list of Item
        A plan (:func:`plan`).
    tier : str
        Its tier (for the labels and the throughput quoted).
    root : Path, optional
        The archive whose runs give the measured rate (default :func:`bidiseg.data.archive_root`).

    Returns
    -------
    str
        The lines, joined.
    """
    lines = []
    for it in items:
        if it.present:
            lines.append(f"  present  {it.need.label()}  [{tier}, key {it.key}]")
        else:
            lines.append(f"  MISSING  {it.need.label()}  [{tier}, key {it.key}]: {len(it.scenes_missing)} scene(s) "
                         f"to run, ~{it.seconds / 3600:.1f} core-hours")
            lines += [f"             {sc.name}" for sc in it.scenes_missing]
    total = total_seconds(items)
    rate = catalogue.DEEP_THROUGHPUT if tier in DEEP_TIERS else THROUGHPUT["inclined_plane"]
    lines.append(f"  total to run: ~{total / 3600:.1f} core-hours at {rate / 1e6:g} M atom-steps/s (measured, one core)")
    chutes = {sc.name: (it.scene_seconds[sc.name], sc) for it in items for sc in it.scenes_missing
              if sc.flow.kind == "inclined_plane"}
    ran = [r["rate"] for r in archived_throughput(tier, root)] if chutes else []
    if ran:
        work = sum(s * throughput(sc) for s, sc in chutes.values())
        lines.append(f"  the chutes among them: ~{work / np.median(ran) / 3600:.1f} core-hours at the median rate of "
                     f"this tier's {len(ran)} archived chutes as they ran ({np.median(ran) / 1e6:.1f} M atom-steps per "
                     f"wall second, {min(ran) / 1e6:.1f}-{max(ran) / 1e6:.1f}; archived_throughput)")
    return "\n".join(lines)


#: The one extension point for a new dataset made from runs: dataset -> producer, (finished run directories,
#: the need's coarse-graining width c or None) -> dataset.  Add its schema (bidiseg.data.schema), its producer
#: version (:data:`PRODUCER_VERSIONS`) and its scenes (:func:`scenes_for`).  The fits, made from the archive, are
#: :data:`DERIVED`.
#:
#: :meta hide-value:
PRODUCERS: dict[str, Callable[[list[Path], float | None], object]] = {
    "profiles": lambda dirs, c: products.series(dirs, c=c),
    "cgscan": lambda dirs, c: products.cgscan(dirs),
    "snapshots": lambda dirs, c: products.snapshots(dirs[0]),
    "spacetime": lambda dirs, c: products.spacetime(dirs[0], c=paper.C_FINE if c is None else c),
    "rdf": lambda dirs, c: products.rdf_dataset(dirs[0]),
    "field2d": lambda dirs, c: products.field2d(dirs[0], c=paper.C_FINE if c is None else c),
    "tcrun": lambda dirs, c: products.tc_run(dirs[0]),
}


def default_analysis(need: Need, run_dirs: list[Path], key: str, tier: str, root: Path) -> Path:
    """Make one product from its finished runs (:data:`PRODUCERS`) and store it in the archive under its key.

    Parameters
    ----------
    need : Need
        The product.
    run_dirs : list of Path
        Its finished runs (:func:`scenes_for`).
    key : str
        Its product key (:func:`product_key`).
    tier : str
        Fidelity tier.
    root : Path
        The archive.

    Returns
    -------
    Path
        The stored file.
    """
    if need.dataset == "fits":  # from the archived series (built before it: plan lists inputs first)
        return store_fits(tier, root)
    if need.dataset not in PRODUCERS:
        raise KeyError(f"no analysis for {need.dataset}")
    tag = "_".join(f"{k}{v:g}" for k, v in need.selectors)
    ds = PRODUCERS[need.dataset](run_dirs, dict(need.params).get("c"))
    rel = f"{tier}/{need.dataset}_{tag}.nc"
    sel = dict(need.sel, tier=tier)
    return data.save(ds, need.dataset, rel, sel, root, key=key)


def build(figs: list[str], tier: str, root: Path | None = None, runs: Path = Path("runs"),
          runner: Callable[[Scene, Path], Path] | None = None,
          analysis: Callable[[Need, list[Path], str, str, Path], Path] = default_analysis) -> list[str]:
    """Run the missing scenes, then the missing analyses; returns a log of what was done.

    Parameters
    ----------
    figs : list of str
        Pages, keys of :data:`FIGURES`.
    tier : str
        Fidelity tier.
    root : Path, optional
        The archive.
    runs : Path
        The directory of run directories.
    runner : callable, optional
        ``runner(scene, runs) -> run directory``; default :func:`bidiseg.dem.run.regenerate`.
    analysis : callable
        ``analysis(need, run_dirs, key, tier, root) -> stored file``; default :func:`default_analysis`.

    Returns
    -------
    list of str
        ``"ran <scene>"`` and ``"analysed <need>"`` lines, in order.
    """
    return _build_items(plan(figs, tier, root, runs), tier, root, runs, runner, analysis)


def _build_items(items: list[Item], tier: str, root: Path | None, runs: Path, runner, analysis) -> list[str]:
    from .dem.run import regenerate, run_dir

    root = Path(root or data.archive_root())
    runner = runner or (lambda sc, r: regenerate(sc, r))
    done = []
    for it in items:
        if it.present:
            continue
        for sc in it.scenes_missing:
            runner(sc, runs)
            done.append(f"ran {sc.name}")
        analysis(it.need, [run_dir(sc, runs) for sc in scenes_for(it.need, tier)], it.key, tier, root)
        done.append(f"analysed {it.need.label()}")
    return done


def regenerate_dataset(name: str, tier: str = "mini", root: Path | None = None, runs: Path | None = None,
                       runner: Callable[[Scene, Path], Path] | None = None,
                       analysis: Callable[[Need, list[Path], str, str, Path], Path] = default_analysis, **selectors):
    """Dataset ``name`` (selectors as for :func:`bidiseg.data.load`) at ``tier``, running exactly its missing
    LAMMPS scenes and analysis first (hours at the deeper tiers; resumable).  The data layer never regenerates:
    this is the pipeline's way in.

    Parameters
    ----------
    name : str
        The dataset.
    tier : str
        Fidelity tier.
    root : Path, optional
        The archive.
    runs : Path, optional
        The directory of run directories (default ``$BIDISEG_RUNS``, else ``runs``).
    runner, analysis : callable, optional
        As for :func:`build`.
    **selectors
        The dataset's selectors.

    Returns
    -------
    xarray.Dataset
        As :func:`bidiseg.data.load` from the archive at ``root``.
    """
    import os

    runs = Path(runs or os.environ.get("BIDISEG_RUNS", "runs"))
    need = Need.of(name, **selectors)
    _build_items(plan_needs([need], tier, root, runs), tier, root, runs, runner, analysis)
    return data.load(name, source="shipped", root=root, tier=tier, **selectors)


def archive_finished(tier: str, runs: Path, root: Path | None = None) -> list[str]:
    """Store every product whose runs have finished.  A series (profiles, cgscan) is stored as soon as one of its
    runs is done: complete, it gets its product key (so plan/build see it as present); partial, it is stored
    without it (plan still lists the missing scenes) and says which phibar it lacks.  A one-run product
    (snapshots, chute space-time) is stored when its run is done.

    A series is merged into the one archived (:func:`bidiseg.dem.products.merge_series`): a new run replaces an
    archived one only when it passes the steady gate (:func:`bidiseg.steadiness.series_gate`; the cgscan of the
    same runs follows the profiles' decision), or when it carries the archived runs further (a second start, or a
    pair sampled on: :func:`bidiseg.dem.products.extends`).  A series where a new start's archived partner is not
    a finished run under ``runs`` is not stored (the new start would be assembled alone and dropped); the log says
    so first, and what to do.  When anything was stored, the tier's fits are refitted (:func:`store_fits`).

    Parameters
    ----------
    tier : str
        Fidelity tier.
    runs : Path
        The directory of run directories.
    root : Path, optional
        The archive.

    Returns
    -------
    list of str
        One line per product stored: its runs and phibar, and complete or the runs it lacks (phibar and start),
        with the merge's decisions; first, each series not stored for a start's absent partner.
    """
    from .dem.run import run_dir

    root = Path(root or data.archive_root())
    log = []
    needs = {n for f in FIGURES.values() for n in f}
    blocked = _partners_absent(needs, tier, runs, root)
    log += [f"NOT archived {tier} R = {R:g}, theta = {th:g} (profiles, cgscan): {why}"
            for (R, th), whys in blocked.items() for why in whys]
    replaced: dict[tuple[float, float], set[float]] = {}  # (R, theta) -> phibar taken from new runs (profiles decide)
    for need in sorted(needs, key=lambda n: (SERIES.index(n.dataset) if n.dataset in SERIES else -1, n.dataset,
                                              n.selectors)):
        if need.dataset in DERIVED:  # the fits: stored below, from the series
            continue
        scenes, done = _finished(need, tier, runs)
        if not done or (need.dataset in SERIES and (float(need.sel["R"]), float(need.sel["theta"])) in blocked):
            continue
        missing = sorted(sc.particles.phibar for sc in scenes if sc not in done)
        if need.dataset not in SERIES:
            if missing:
                continue
            path = default_analysis(need, [run_dir(sc, runs) for sc in done], product_key(need, tier), tier, root)
            log.append(f"{path.relative_to(root)}: complete")
            continue
        dirs = [run_dir(sc, runs) for sc in done]
        ds = products.series(dirs) if need.dataset == "profiles" else products.cgscan(dirs)
        rel = _series_file(need, tier)
        ds, merged = _merge_archived(need, ds, rel, root, tier, replaced)
        have = [float(pb) for pb in ds.phibar.values]
        held = products.runs_in(ds)
        lacking = [sc for sc in scenes if not any(abs(sc.particles.phibar - pb) < 1e-9 and sc.flow.initial_condition == ic
                                                  for pb, ic in held)]
        missing = sorted({sc.particles.phibar for sc in lacking})
        ds.attrs["missing_phibar"] = json.dumps(missing)
        ds.attrs["missing_runs"] = json.dumps(sorted(sc.name for sc in lacking))
        data.save(ds, need.dataset, rel, dict(need.sel, tier=tier), root,
                  key=None if missing else product_key(need, tier))
        lack = ", ".join(f"{sc.particles.phibar:g} {sc.flow.initial_condition}" for sc in lacking)
        log.append(f"{rel}: {len(held)} run(s) at phibar {have}"
                   + (f"; missing {len(lacking)} run(s): {lack}" if missing else ", complete")
                   + "".join(f"\n    {m}" for m in merged))
    if log:
        store_fits(tier, root)
    return log


def _finished(need: Need, tier: str, runs: Path) -> tuple[list, list]:
    """(the scenes of ``need`` at ``tier``, those whose run under ``runs`` is done); none for a need the tier's
    catalogue does not hold."""
    from .dem.run import state

    try:
        scenes = scenes_for(need, tier)
    except KeyError:
        return [], []
    return scenes, [sc for sc in scenes if (state(sc, runs) or {}).get("stage") == "done"]


def _series_file(need: Need, tier: str) -> str:
    """The archive path of a series product (profiles, cgscan) of a tier."""
    return f"{tier}/{need.dataset}_R{need.sel['R']:g}_theta{need.sel['theta']:g}.nc"


def _partners_absent(needs, tier: str, runs: Path, root: Path) -> dict[tuple[float, float], list[str]]:
    """The series a new start cannot join: (R, theta) -> why, for each phibar where a finished start under ``runs``
    is new (not the archived run itself) while an archived start of that phibar is not a finished run there.

    A series is assembled from the finished run directories alone and merged per phibar, so such a phibar would be
    assembled from the new start alone, fail the steady gate as one initial condition only, and the archived start
    would be kept while the new one was dropped (the R = 6, phibar = 0.5 pair's small-on-top start, archived while
    its partner ran, lives on only in data/inflight).  The reason says what to do: wait for a partner still running,
    restore one kept in data/inflight (``bidiseg checkpoint restore``), or run it again.
    """
    from .dem.checkpoint import _manifest, inflight_root
    from .dem.run import run_dir, state

    kept = _manifest(inflight_root())
    out: dict[tuple[float, float], list[str]] = {}
    for need in sorted((n for n in needs if n.dataset == "profiles"), key=lambda n: n.selectors):
        scenes, done = _finished(need, tier, runs)
        if not done or not (root / _series_file(need, tier)).exists():
            continue
        old = products._per_run(_archived(root, _series_file(need, tier)))
        for pb in sorted({sc.particles.phibar for sc in done}):
            archived = old.get(f"{pb:g}", {}).get("scene")
            here = {sc.flow.initial_condition: sc for sc in done if abs(sc.particles.phibar - pb) < 1e-9}
            if not isinstance(archived, dict) or all(archived.get(ic) == f"{sc.name}-{sc.key()}"
                                                     for ic, sc in here.items()):
                continue  # a one-sided series, or nothing new at this phibar
            for ic, name in archived.items():
                if not name or ic in here:
                    continue
                partner = next(sc for sc in scenes if abs(sc.particles.phibar - pb) < 1e-9
                               and sc.flow.initial_condition == ic)
                st = state(partner, runs)
                base, key = name.rsplit("-", 1)
                if st and st.get("stage") != "done":
                    todo = f"it is still running ({st.get('stage')}): archive again when it is done"
                elif run_dir(partner, runs).name in kept or f"{base}-{tier}-{key}" in kept:
                    todo = f"restore it from data/inflight (bidiseg checkpoint restore --runs {runs}) and archive again"
                else:
                    todo = "it has no run directory and no checkpoint: the pair is judged only once it is run again"
                out.setdefault((float(need.sel["R"]), float(need.sel["theta"])), []).append(
                    f"phibar {pb:g}: the archived {ic} start {name} is not a finished run under {runs}; {todo}")
    return out


def _archived(root: Path, rel: str, name: str = "profiles"):
    """An archived dataset read from this archive itself, verified against its registered hash (not through
    :func:`bidiseg.data.load`, which ``BIDISEG_SOURCE`` may point at the paper's record)."""
    from .data.store import HashMismatchError, Registry, read_dataset

    expected = Registry(root).hashes().get(rel)
    if expected is None:  # as bidiseg.data.load: a file that cannot be verified is not read
        raise HashMismatchError(f"{root / rel} is not in {root / 'registry.txt'}: it cannot be verified")
    return read_dataset(root / rel, name, expected)


def _merge_archived(need: Need, ds, rel: str, root: Path, tier: str, replaced: dict) -> tuple[object, list[str]]:
    """Merge a freshly assembled series into the archived file of the same name (never dropping a phibar).  The
    profiles series decides which phibar a new run replaces (the steady gate, products.merge_series); the cgscan
    of the same runs follows that decision."""
    rs = (float(need.sel["R"]), float(need.sel["theta"]))
    if not (root / rel).exists():
        replaced[rs] = {float(pb) for pb in ds.phibar.values}
        return ds, []
    old = _archived(root, rel, need.dataset)
    if need.dataset == "profiles":  # one criterion for every run: the steady gate on its own samples
        from . import steadiness

        old_runs = products._per_run(old)
        merged, log = products.merge_series(old, ds, replace_if=lambda pb, run: steadiness.series_gate(ds, pb)[0] or (
            products.extends(old_runs.get(f"{pb:g}", {}), run)))
        taken = {float(pb) for pb in ds.phibar.values if not any(
            ln.startswith(f"phibar {pb:g}: kept") for ln in log)}
        replaced[rs] = taken
    else:
        taken = replaced.get(rs, set())
        merged, log = products.merge_series(old, ds, replace_if=lambda pb, run: pb in taken)
    return merged, log


def fit_exclusions(ds, tier: str) -> tuple[dict[float, str], str | None]:
    """Which runs of a profiles series a fit leaves out, by one criterion for every run of the series.

    A series with per-sample data (profiles producer >= 2) is gated: every phibar that fails the steady gate
    (:func:`bidiseg.steadiness.series_gate`; a certified pair of starts where the tier runs both) is left out,
    whatever its profile.  A series archived before (no per-sample data) cannot be gated: the registered
    deviations (catalogue.KNOWN_DEVIATIONS) are left out, as before, and the fit is ungated.

    Parameters
    ----------
    ds : xarray.Dataset
        A profiles series.
    tier : str
        Its tier (for the registered deviations).

    Returns
    -------
    excluded : dict
        phibar -> why it is left out.
    gate : str or None
        The criterion applied (None: ungated, registered deviations only).
    """
    from . import steadiness

    if "phi_s_samples" not in ds.data_vars:
        return {pb: "registered deviation" for pb in catalogue.deviations(tier, ds.attrs["R"], ds.attrs["theta"])}, None
    out = {}
    for pb in ds.phibar.values:
        ok, why = steadiness.series_gate(ds, float(pb))
        if not ok:
            out[float(pb)] = why
    return out, "steady gate (bidiseg.steadiness.series_gate), applied to every run"


def fitting_subset(ds, excluded: list[float]):
    """The series without the runs listed as known deviations (catalogue.KNOWN_DEVIATIONS).

    Parameters
    ----------
    ds : xarray.Dataset
        A profiles series.
    excluded : list of float
        The phibar left out.

    Returns
    -------
    xarray.Dataset
        ``ds`` without those runs.
    """
    from .runid import listed

    known = dict.fromkeys(excluded, "excluded")
    return ds.sel(phibar=[pb for pb in ds.phibar.values if listed(pb, known) is None])


def store_fits(tier: str, root: Path) -> Path:
    """Fit the cubic and quintic fluxes to every 25-degree profile series of a tier (§6: the other angles test
    the fitted parameters, figure 17) and store the parameters, with the sha256 of the file they were fitted
    to, in ``<tier>/fits.json`` (written atomically): the ``fits`` products of the tier (:func:`read_fits`).

    Parameters
    ----------
    tier : str
        Fidelity tier.
    root : Path
        The archive.

    Returns
    -------
    Path
        The fits file (:func:`fits_path`).
    """
    from . import fitting

    reg = data.Registry(root)
    out = {}
    for e in reg.entries():
        if e["dataset"] != "profiles" or e["selectors"].get("tier") != tier or e["selectors"].get("theta") != paper.FIT_THETA:
            continue
        ds = data.load("profiles", root=root, **e["selectors"])
        excluded, gate = fit_exclusions(ds, tier)
        ds = fitting_subset(ds, list(excluded))
        n_prof = int(np.sum(np.any(np.isfinite(ds["phi_s"].values), axis=1)))
        fits = {}
        for kind in ("cubic", "quintic"):
            if n_prof < len(fitting.PARAM_NAMES[kind]):
                continue  # fewer profiles than parameters: no fit
            x0 = paper.TABLE1.get((int(ds.attrs["R"]), kind))
            try:
                f = fitting.fit_profiles(ds, flux=kind, x0=x0)
            except RuntimeError as err:  # e.g. phi_n not identifiable without profiles on both sides of it
                fits[kind] = {"failed": str(err), "n_profiles": n_prof}
                continue
            fits[kind] = {"params": f.params, "stderr": f.stderr, "rms": f.rms, "n_points": f.n,
                          "n_profiles": n_prof, "success": f.success}
        out[e["file"]] = {"sha256": reg.hashes()[e["file"]], "selectors": e["selectors"], "fits": fits,
                          "n_profiles": n_prof, "excluded_phibar": sorted(excluded)}
        if gate:
            out[e["file"]] |= {"inclusion": gate, "excluded_why": excluded}
    path = fits_path(tier, root)
    tmp = path.with_name(".fits.json.tmp")
    tmp.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    tmp.replace(path)
    return path


def fits_path(tier: str, root: Path | None = None) -> Path:
    """Where :func:`store_fits` keeps a tier's fits: ``<archive>/<tier>/fits.json`` (its storage format).

    Parameters
    ----------
    tier : str
        Fidelity tier.
    root : Path, optional
        The archive (default :func:`bidiseg.data.archive_root`).

    Returns
    -------
    Path
        The file; it need not exist.
    """
    return Path(root or data.archive_root()) / tier / "fits.json"


def _fits_entry(need: Need, tier: str, root: Path | None) -> dict | None:
    """The stored fits of ``need``'s series with the name of its file, or None when absent."""
    path = fits_path(tier, root)
    if not path.exists():
        return None
    for file, entry in json.loads(path.read_text()).items():
        sel = entry["selectors"]
        if sel.get("R") == need.sel["R"] and sel.get("theta") == need.sel["theta"]:
            return dict(entry, file=file)
    return None


def _fits_current(need: Need, tier: str, root: Path | None) -> bool:
    """Present: the fits are stored, and fitted to the series file the registry holds now."""
    entry = _fits_entry(need, tier, root)
    reg = data.Registry(Path(root or data.archive_root()))
    return entry is not None and reg.hashes().get(entry["file"]) == entry["sha256"]


def read_fits(need: Need, tier: str, root: Path | None = None) -> dict:
    """The ``fits`` product: the cubic (5.13) and quintic (5.14) fits stored with one 25-degree series.

    Parameters
    ----------
    need : Need
        ``Need.of("fits", R=R, theta=25)``.
    tier : str
        Fidelity tier.
    root : Path, optional
        The archive (default :func:`bidiseg.data.archive_root`).

    Returns
    -------
    dict
        ``file`` (the series fitted), ``sha256`` (its hash when fitted), ``selectors``, ``excluded_phibar``
        (the runs left out), ``n_profiles`` (the profiles left to fit; absent from fits stored before it was) and
        ``fits``: per flux kind either ``params``, ``stderr``, ``rms``,
        ``n_points``, ``n_profiles``, ``success``, or ``failed`` (why) and ``n_profiles``.

    Raises
    ------
    LookupError
        When no fit of that series is stored, or it was fitted to another version of the series file.
    """
    entry = _fits_entry(need, tier, root)
    if entry is None:
        raise LookupError(f"no {need.label()} in {fits_path(tier, root)}")
    if not _fits_current(need, tier, root):
        raise LookupError(f"{need.label()} at tier {tier!r} was fitted to another version of {entry['file']}")
    return entry


def load_product(need: Need, tier: str, root: Path | None = None):
    """One product from the archive, by its need: a dataset (:func:`bidiseg.data.load`) or the fits
    (:func:`read_fits`).

    Parameters
    ----------
    need : Need
        The product.
    tier : str
        Fidelity tier.
    root : Path, optional
        The archive (default :func:`bidiseg.data.archive_root`).

    Returns
    -------
    xarray.Dataset or dict
        The dataset; a dict for ``fits``.

    Raises
    ------
    LookupError
        When the product is not in the archive.
    """
    if need.dataset == "fits":
        return read_fits(need, tier, root)
    return data.load(need.dataset, source="shipped", root=root, tier=tier, **need.sel)


def require_one(need: Need, tier: str, root: Path | None = None):
    """One product of a page, read through the graph (LookupError, naming the build line, when absent).

    Parameters
    ----------
    need : Need
        The product.
    tier : str
        Fidelity tier.
    root : Path, optional
        The archive.

    Returns
    -------
    xarray.Dataset or dict
        As :func:`load_product`.

    Raises
    ------
    LookupError
        When absent, naming ``bidiseg build <page> --tier <tier>`` for the page that declares it.
    """
    fig = next((f for f, needs in FIGURES.items() if need in needs), None)
    try:
        return load_product(need, tier, root)
    except LookupError as err:
        raise LookupError(f"{need.label()} at tier {tier!r} is not in the archive: run "
                          f"`bidiseg build {fig} --tier {tier}`") from err


def available(fig: str, tier: str, root: Path | None = None) -> tuple[list[tuple[Need, object]], list[Need]]:
    """The products of a page that are in the archive, with their needs, and the needs that are not: for a page
    that shows what has been regenerated and names what has not (``bidiseg plan FIG`` costs the rest).

    Parameters
    ----------
    fig : str
        The page (a key of :data:`FIGURES`).
    tier : str
        Fidelity tier.
    root : Path, optional
        The archive.

    Returns
    -------
    found : list of (Need, object)
        Each present need with its product (:func:`load_product`), in the page's order.
    absent : list of Need
        The needs not in the archive.
    """
    found, absent = [], []
    for need in needs_of(fig, tier):
        try:
            found.append((need, require_one(need, tier, root)))
        except LookupError:
            absent.append(need)
    return found, absent


def require(fig: str, tier: str, root: Path | None = None) -> dict[str, object]:
    """The products a book page needs, read through the graph.  A need with nothing in the archive fails fast,
    naming the product and the ``bidiseg build`` line that makes it (a partial series is returned, and says
    what it lacks in its ``missing_phibar`` attribute).

    Parameters
    ----------
    fig : str
        The page (a key of :data:`FIGURES`).
    tier : str
        Fidelity tier.
    root : Path, optional
        The archive.

    Returns
    -------
    dict
        Need label (e.g. ``"profiles(R=3, theta=25)"``, ``"fits(R=3, theta=25)"``) -> product, in the page's order.

    Raises
    ------
    LookupError
        When a need is absent (unless ``BIDISEG_REGENERATE`` is set: then it is built first).
    """
    import os

    out = {}
    for need in needs_of(fig, tier):
        try:
            out[need.label()] = load_product(need, tier, root)
        except LookupError as err:
            if os.environ.get("BIDISEG_REGENERATE"):  # `nox -s build-book -- --regenerate`
                build([fig], tier, root=root, runs=Path(os.environ.get("BIDISEG_RUNS", "runs")))
                out[need.label()] = load_product(need, tier, root)
                continue
            raise LookupError(f"{fig} needs {need.label()} at tier {tier!r}, which is not in the archive: "
                              f"run `bidiseg plan {fig} --tier {tier}` to see the cost, then "
                              f"`bidiseg build {fig} --tier {tier}`") from err
    return out
