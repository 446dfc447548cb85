"""From finished runs to archive datasets: coarse-graining the dumps (Appendix B) with full provenance.

Per chute run: z is measured from the top of the frozen base (95th percentile of z_i + d_i/2 over base
grains); the steady profile is the average of Phi^s, Phi^l over the sampled snapshots at c = 0.8 d^l (and
the fine c = 0.2 d^s); h is where the averaged Phi falls below 0.1; values below 1.5 d^l (the paper's
base offset) and above h are NaN.  A series (one R, theta, tier) is assembled into the ``profiles`` schema.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import xarray as xr

from .. import __version__, coarse, dumps, layers, paper
from .layout import SAMPLE, SPACETIME, base_file, dump_file, dump_files, dump_number
from .scene import Scene
from .species import Species

__all__ = ["DZ", "C_SCAN", "SNAPSHOT_EVERY", "RDF_WINDOW", "RDF_EARLY_END", "PER_RUN_LISTS", "PER_RUN_DICTS", "extends",
           "read_dump", "run_info", "base_top", "BASE_LAYER", "sampled_profiles", "sample_layers", "sample_stats",
           "flow_quality",
           "chute_profile", "series",
           "make_products", "cgscan", "snapshots", "spacetime", "default_rdf_windows", "field2d", "rdf_dataset",
           "merge_series", "run_summary", "compare_runs", "NULL_MARGIN", "against_null", "last_launch",
           "HISTORY_VARS", "flow_history", "tc_run",
           "INITIAL_CONDITIONS", "PER_START_VARS", "PER_SAMPLE_VARS", "runs_in", "two_sided_series"]

#: profile grid spacing, d^s
DZ = 0.1


def read_dump(path: Path) -> dict[str, np.ndarray]:
    """A LAMMPS ``write_dump custom`` text file (one frame, read by :func:`bidiseg.dumps.read`) -> columns by name
    (plus the box bounds).

    Parameters
    ----------
    path : Path

    Returns
    -------
    dict
        One array per column (``id`` and ``type`` as integers), ``_box`` (3 x 2: the box's own lo, hi; for a
        triclinic box not the bounding box LAMMPS writes), ``_tilt`` (xy, xz, yz; zeros for an orthogonal box) and
        ``_step`` (the timestep).

    Raises
    ------
    bidiseg.dumps.DumpError
        If the file is not one readable frame.
    """
    frames = dumps.read(path)
    if len(frames) != 1:
        raise dumps.DumpError(f"{Path(path).name}: expected one frame, found {len(frames)}")
    fr = frames[0]
    return dict(fr.columns) | {"_box": np.column_stack([fr.box.lo, fr.box.hi]), "_step": fr.timestep,
                               "_tilt": fr.box.tilt.copy()}


def run_info(run_dir: Path) -> tuple[Scene, dict, dict]:
    """The scene, state and provenance of a finished run.

    Parameters
    ----------
    run_dir : Path

    Returns
    -------
    tuple
        (Scene, state.json, provenance.json).

    Raises
    ------
    RuntimeError
        If the run has not finished.
    """
    scene = Scene.from_spec(json.loads((run_dir / "scene.json").read_text()))
    state = json.loads((run_dir / "state.json").read_text())
    prov = json.loads((run_dir / "provenance.json").read_text())
    if state.get("stage") != "done":
        raise RuntimeError(f"{run_dir} has not finished (stage {state.get('stage')})")
    return scene, state, prov


def _require(scene: Scene, product: str, run_dir: Path) -> None:
    """Raise ValueError unless runs of the scene's kind of flow make ``product`` (:attr:`Flow.products`)."""
    if product not in scene.flow.products:
        raise ValueError(f"{run_dir}: {product} is not made from {scene.flow.kind} runs (they make "
                         f"{', '.join(scene.flow.products)})")


def _large(d: dict) -> np.ndarray:
    """Which grains of a dump are large."""
    return d["type"] == Species.LARGE


def base_top(run_dir: Path) -> float:
    """Height of the top of the frozen base: the 95th percentile of z_i + d_i/2 over the base grains.

    Parameters
    ----------
    run_dir : Path
        A chute run, with the base dump ``dumps/base.txt``.

    Returns
    -------
    float
        The base top in the simulation's z coordinate (d^s): the origin of z in a chute run's products.
    """
    base = read_dump(base_file(run_dir))
    return float(np.percentile(base["z"] + base["diameter"] / 2, 95))


def _read_samples(run_dir: Path, product: str = "profiles", first: int | None = None) -> dict:
    """A finished run's steady samples (from sample ``first`` on, if given), read once: its scene and state, the z
    origin, the sample dumps and each dump's flowing grains as (z above the origin, diameter, large-grain
    indicator)."""
    scene, state, _ = run_info(run_dir)
    _require(scene, product, run_dir)
    files = _sample_files(run_dir, state, first)
    if not files:
        raise RuntimeError(f"{run_dir}: no sample dumps")
    dumps = [read_dump(f) for f in files]
    box = _box_from_dump(dumps[0])
    z_base = scene.flow.z_origin(run_dir, box)
    grains = [(d["z"] - z_base, d["diameter"], _large(d).astype(float)) for d in dumps]
    return {"scene": scene, "state": state, "base_top": z_base, "dumps": dumps, "grains": grains,
            "Lxy": scene.flow.lateral_box(scene.particles.R, box), "sample": [dump_number(f) for f in files]}


def _sample_files(run_dir: Path, state: dict, first: int | None = None) -> list[Path]:
    """The sample dumps a run's products use: all of them, or for a resampled run (state ``sample_window``) its last
    ``n_samples``, the earlier ones set aside as the approach to steady state; or, given ``first``, every sample from
    ``first`` to the last the state counts (a hand look at the approach, ``scripts/window_drift.py``)."""
    files = dump_files(run_dir, SAMPLE)
    win = state.get("sample_window")
    if win is None and first is None:
        return files
    end = int(state["samples"])
    if first is None:
        start = int(win["first"])
    elif isinstance(first, (int, np.integer)) and not isinstance(first, bool) and 0 <= first < end:
        start = int(first)
    else:
        raise ValueError(f"first must be a sample number between 0 and {end - 1}, got {first!r}")
    want = [dump_file(run_dir, SAMPLE, i) for i in range(start, end)]
    missing = [f.name for f in want if not f.exists()]
    if missing:
        raise RuntimeError(f"{run_dir}: sample dumps of its window missing: {', '.join(missing)}")
    return want


def _dump_stats(d: dict, zi: np.ndarray, diam: np.ndarray, scene: Scene) -> tuple[float, float, float]:
    """(t from the start of the flow, mass-weighted mean down-slope velocity or NaN, large grains' centre of mass
    in the heights ``zi``) of one sample dump ``d``."""
    large = _large(d)
    m = diam[large] ** 3
    z_com = float(np.sum(m * zi[large]) / np.sum(m)) if large.any() else np.nan
    u_mean = float(np.sum(diam**3 * d["vx"]) / np.sum(diam**3)) if "vx" in d else np.nan
    return d.get("_step", 0) * scene.contact.dt - scene.flow.time_origin(), u_mean, z_com


def sample_stats(run_dir: Path, scene: Scene, indices) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, mean down-slope velocities and large-grain centres of mass (d^s, in the box's own z) of the sample
    dumps ``indices`` of a run, finished or not: what the worker judges a resampled run's window on.

    Parameters
    ----------
    run_dir : Path
    scene : Scene
        The run's scene.
    indices : iterable of int
        Sample numbers (``dumps/sample_NNN.txt``).

    Returns
    -------
    tuple of ndarray
        (t, u_mean, z_com).
    """
    rows = []
    for i in indices:
        d = read_dump(dump_file(run_dir, SAMPLE, i))
        rows.append(_dump_stats(d, d["z"], d["diameter"], scene))
    t, u, z = (np.array(c, float) for c in zip(*rows)) if rows else (np.empty(0),) * 3
    return t, u, z


def _averaged(run: dict, z: np.ndarray, c: float) -> coarse.Profile1D:
    """Phi^s, Phi^l of a run read by :func:`_read_samples` on grid ``z``, averaged over its samples."""
    Lx, Ly = run["Lxy"]
    return coarse.time_average([coarse.profile_1d(zi, di, sp, Lx, Ly, z, c) for zi, di, sp in run["grains"]])


def sampled_profiles(run_dir: Path, c: float | None = None, first: int | None = None) -> dict:
    """Per-sample coarse-grained profiles of one finished chute run, above the base top.

    Parameters
    ----------
    run_dir : Path
    c : float, optional
        Coarse-graining width in d^s; default 0.8 d^l (:func:`bidiseg.paper.c_broad`).
    first : int, optional
        Read every sample from this one on, set-aside samples of a resampled run included; default the samples its
        products use (its window).

    Returns
    -------
    dict
        ``z``, ``c``, ``profiles`` (coarse.Profile1D per sample), ``u`` (per sample, or empty), the sample times
        ``t`` (from the start of the flow), the large grains' centre of mass ``z_com`` in each sample (d^s above
        the base top), ``n_large``, and the run's ``scene``, ``state`` and ``base_top``.
    """
    return _profiles_of(_read_samples(Path(run_dir), first=first), c)


def _profiles_of(run: dict, c: float | None) -> dict:
    """:func:`sampled_profiles` of a run already read."""
    scene, dumps = run["scene"], run["dumps"]
    R = scene.particles.R
    c = paper.c_broad(R) if c is None else c
    z_base = run["base_top"]
    Lx, Ly = run["Lxy"]
    zmax = float(dumps[0]["z"].max()) - z_base + 3 * c + 2 * R
    z = np.arange(0.0, zmax, DZ)
    profs, us, t, z_com, u_mean = [], [], [], [], []
    base_mom, base_mass = 0.0, 0.0  # mass-weighted down-slope velocity of the grains at the base top
    for d, (zi, diam, sp) in zip(dumps, run["grains"]):
        profs.append(coarse.profile_1d(zi, diam, sp, Lx, Ly, z, c))
        ti, ui, ci = _dump_stats(d, zi, diam, scene)
        t.append(ti)
        u_mean.append(ui)
        z_com.append(ci)
        if "vx" in d:
            us.append(coarse.velocity_1d(zi, diam, d["vx"], Lx, Ly, z, c))
            at_base = np.abs(zi) <= BASE_LAYER / 2
            base_mom += float(np.sum(diam[at_base] ** 3 * d["vx"][at_base]))
            base_mass += float(np.sum(diam[at_base] ** 3))
    return {"z": z, "c": c, "profiles": profs, "u": us, "t": np.array(t), "z_com": np.array(z_com),
            "u_mean": np.array(u_mean), "scene": scene, "state": run["state"], "base_top": z_base,
            "n_large": int(np.sum(_large(dumps[0]))), "u_base": base_mom / base_mass if base_mass > 0 else float("nan")}


def sample_layers(run_dir: Path) -> list[dict]:
    """The §3.1 layers of each sample of a finished chute run's window, and the large grains in each (figure 5c
    counts layers over time; the "What DEM accuracy costs" page asks where they lie and whether they hold).

    Per sample, its fine (c = 0.2 d^s) profile against its broad (c = 0.8 d^l) one below the window's free surface
    (:func:`bidiseg.layers.of_chute_profile`).  A layer's large grains are those with centres within d^l / 3 of its
    height; their lanes across the slope are counted with a gap of d^l / 2 (:func:`bidiseg.layers.lanes`).

    Parameters
    ----------
    run_dir : Path
        A finished chute run (or one read as if stopped, :func:`bidiseg.dem.run.as_if_stopped`).

    Returns
    -------
    list of dict
        Per sample: ``sample`` (its number), ``t`` (flow time), ``layers`` (:class:`bidiseg.layers.Layers`, heights
        in d^s above the base top), ``large`` and ``lanes`` (per layer), and ``Ly`` (the box's period across the
        slope, d^s).
    """
    run = _read_samples(Path(run_dir))
    broad, fine = _profiles_of(run, None), _profiles_of(run, paper.C_FINE)
    R = run["scene"].particles.R
    h = coarse.free_surface(broad["z"], coarse.time_average(broad["profiles"]).Phi, 0.1)
    Ly = float(run["Lxy"][1])
    out = []
    for i, pb, pf, t, d, (zi, _, _) in zip(run["sample"], broad["profiles"], fine["profiles"], broad["t"],
                                           run["dumps"], run["grains"]):
        found = layers.of_chute_profile(fine["z"], pf.phi_s, broad["z"], pb.phi_s, h, d_l=R)
        large = _large(d)
        near = [large & (np.abs(zi - zl) < R / 3) for zl in found.z]
        out.append({"sample": i, "t": float(t), "layers": found, "large": [int(m.sum()) for m in near],
                    "lanes": [layers.lanes(d["y"][m], Ly, R / 2) for m in near], "Ly": Ly})
    return out


#: the worker's flow-stage record, per chunk, as series variables over ``step``
HISTORY_VARS = ("t_history", "u_history", "z_com_history")


def flow_history(state: dict, scene: Scene, z_base: float) -> dict[str, np.ndarray]:
    """The approach to steady state that the worker recorded once per chunk of the flow stage (state.json
    ``history``): time from the start of the flow, mass-weighted mean down-slope velocity of the flowing grains
    (d^s per (d^s/g)^(1/2)) and the large grains' centre of mass in d^s above the base top (as ``z_com``).

    Parameters
    ----------
    state : dict
        The run's state.json.
    scene : Scene
        Its scene (for the settle time).
    z_base : float
        The base top (:func:`base_top`), the origin of z.

    Returns
    -------
    dict
        ``t_history``, ``u_history``, ``z_com_history``: 1-d arrays of one length (empty without a history).
    """
    h = np.asarray(state.get("history") or np.zeros((0, 3)), float).reshape(-1, 3)
    return {"t_history": h[:, 0] - scene.flow.settle_time, "u_history": h[:, 1], "z_com_history": h[:, 2] - z_base}


#: thickness (d^s) of the layer at the base top whose grains give the base velocity u(0) of the slip: the flowing
#: grains with centres within half of it of z = 0 (the base's hollows below, the first layer above)
BASE_LAYER = 1.0


def flow_quality(z: np.ndarray, Phi: np.ndarray, u: np.ndarray, h: float, u_base: float | None = None) -> dict[str, float]:
    """§2.1 flow checks of one time-averaged run: h, the bulk solids fraction (median Phi over the middle half of
    the depth, h/4 < z < 3h/4) and the base slip u(0) / u(0.95 h) (the issue's target: <= 0.05).

    u(0) is the velocity of the grains at the base top, ``u_base`` (mass-weighted over the flowing grains with
    centres within :data:`BASE_LAYER` / 2 of z = 0, from the particles).  The coarse-grained profile's own u(0)
    is also returned (``slip_cg``): with the broad width c = 0.8 d^l it averages the grains up to ~c above the base,
    so it reports a no-slip flow sheared at its base as slipping (0.09 on the deep R = 6 runs, whose grains at the
    base top move at 2-3 % of the surface speed).

    Parameters
    ----------
    z, Phi, u : ndarray
        Grid, solids fraction and velocity profile.
    h : float
        Flow depth.
    u_base : float, optional
        The grains' velocity at the base top; without it (archives made before it was stored) ``slip`` is the
        coarse-grained one.

    Returns
    -------
    dict
        ``h``, ``bulk_Phi``, ``slip``, ``slip_cg`` (NaN where undefined).
    """
    z, Phi, u = np.asarray(z), np.asarray(Phi), np.asarray(u)
    mid = (z > h / 4) & (z < 3 * h / 4)
    ok_u = np.isfinite(u)
    if not np.isfinite(h) or not mid.any() or not ok_u.any():
        return {"h": float(h), "bulk_Phi": float("nan"), "slip": float("nan"), "slip_cg": float("nan")}
    u95 = float(np.interp(0.95 * h, z[ok_u], u[ok_u]))
    slip_cg = float(u[np.flatnonzero(ok_u)[0]]) / u95 if u95 else float("nan")
    slip = slip_cg if u_base is None else (u_base / u95 if u95 else float("nan"))
    return {"h": float(h), "bulk_Phi": float(np.nanmedian(Phi[mid])), "slip": slip, "slip_cg": slip_cg}


def chute_profile(run_dir: Path, c: float | None = None) -> xr.Dataset:
    """Time-averaged phi_s(z), Phi(z), u(z) of one finished chute run, with what the steady-state gate needs
    (each sample's phi_s(z), the large grains' centre of mass and the sample times) and the flow quality (h, bulk
    Phi, base slip, number of large grains).

    Parameters
    ----------
    run_dir : Path
    c : float, optional
        Coarse-graining width in d^s; default 0.8 d^l.

    Returns
    -------
    xarray.Dataset
    """
    return _chute_profile(_read_samples(Path(run_dir)), c)


def _chute_profile(run: dict, c: float | None) -> xr.Dataset:
    """:func:`chute_profile` of a run already read."""
    sp = _profiles_of(run, c)
    state, z, c, profs, us = sp["state"], sp["z"], sp["c"], sp["profiles"], sp["u"]
    R = sp["scene"].particles.R
    avg = coarse.time_average(profs)
    h = coarse.free_surface(z, avg.Phi, 0.1)
    valid = (z >= 1.5 * R) & (z <= h)
    phi_s = np.where(valid, avg.phi_s, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        per_sample = np.array([np.where(valid, p.Phi_s / (p.Phi_s + p.Phi_l), np.nan) for p in profs])
    if us:
        us_arr = np.array(us)
        n_ok = np.sum(np.isfinite(us_arr), axis=0)
        u = np.where(n_ok > 0, np.nansum(us_arr, axis=0) / np.maximum(n_ok, 1), np.nan)
    else:
        u = np.full_like(z, np.nan)
    u = np.where(z <= h, u, np.nan)
    q = flow_quality(z, avg.Phi, u, h, u_base=sp["u_base"] if us else None)
    hist = flow_history(sp["state"], sp["scene"], sp["base_top"])
    return xr.Dataset(
        {"phi_s": ("z", phi_s), "Phi": ("z", avg.Phi), "u": ("z", u), "h": h,
         "phi_s_samples": (("sample", "z"), per_sample), "z_com": ("sample", sp["z_com"]),
         "u_mean": ("sample", sp["u_mean"]), "t_sample": ("sample", sp["t"]), "bulk_Phi": q["bulk_Phi"],
         "slip": q["slip"], "slip_cg": q["slip_cg"], "n_large": sp["n_large"]}
        | {k: ("step", v) for k, v in hist.items()},
        coords={"z": z},
        attrs={"base_top": sp["base_top"], "c": c, "n_samples": len(profs), "steady_at": state.get("steady_at"),
               "wall_seconds": state["wall"], "n_atoms": state["n_atoms"], "t_c": sp["scene"].contact.t_c,
               "name": sp["scene"].name},
    )


def tc_run(run_dir: Path) -> xr.Dataset:
    """One run of the deep tier's contact-time test (catalogue.tc_pair) as the ``tcrun`` dataset: its
    :func:`chute_profile` (time-averaged and per-sample phi^s, Phi, u, the flow history and quality) with provenance.

    Parameters
    ----------
    run_dir : Path
        The finished run.

    Returns
    -------
    xarray.Dataset
        The ``tcrun`` schema; attributes R, theta, phibar, t_c, c, the flow quality and the run's cost.
    """
    scene, _, prov = run_info(Path(run_dir))
    ds = chute_profile(Path(run_dir))
    for k in ("h", "bulk_Phi", "slip", "slip_cg", "n_large"):
        ds.attrs[k] = float(ds[k])
    ds = ds.drop_vars(["h", "bulk_Phi", "slip", "slip_cg", "n_large", "u_mean"])  # tcrun v2 as archived
    ds.attrs["steady_detected_at"] = json.dumps(ds.attrs.pop("steady_at"))  # null: a fixed window, no detector
    return ds.assign_attrs(_provenance(scene, last_launch(prov)) | {
        "R": scene.particles.R, "theta": scene.flow.theta, "phibar": scene.particles.phibar,
        "title": f"contact-time test run {scene.name} (t_c = {scene.contact.t_c:g} (d^s/g)^(1/2))"})


def series(run_dirs: list[Path], c: float | None = None) -> xr.Dataset:
    """Assemble the runs of one (R, theta, tier) into the ``profiles`` schema, with provenance.

    Parameters
    ----------
    run_dirs : list of Path
        Finished chute runs sharing R, theta and tier; at most one per (phibar, initial condition).
    c : float, optional
        Coarse-graining width in d^s (default 0.8 d^l).

    Returns
    -------
    xarray.Dataset
        One run per phibar (every run small-on-top): the ``profiles`` schema.  At a tier that runs both initial
        conditions of §2.1 (``deep``, ``paper``: ``both_ics``), or with any run large on top, see
        :func:`two_sided_series`: the series profile is their mean, each
        start's profiles and samples are kept along ``initial_condition``, and ``steady_certificate`` says which
        phibar are certified steady.
    """
    from .catalogue import TIERS

    scenes = [run_info(Path(d))[0] for d in run_dirs]
    # two-sided when the tier runs both starts (even while only one has finished: its certificate then says the
    # other start is missing) or any run started large on top
    if any(TIERS.get(sc.tier, {}).get("both_ics") or sc.flow.initial_condition != "small_on_top" for sc in scenes):
        return two_sided_series(run_dirs, c)
    return _one_sided_series(run_dirs, c)


#: §2.1's two starts, in the order of the ``initial_condition`` dimension
INITIAL_CONDITIONS = ("small_on_top", "large_on_top")
#: per-run variables of a series, kept per start as ``<name>_ic`` in a two-sided series
PER_START_VARS = ("phi_s", "h", "bulk_Phi", "slip", "slip_cg", "n_large")
#: per-sample variables, which gain an ``initial_condition`` dimension after phibar in a two-sided series
PER_SAMPLE_VARS = ("phi_s_samples", "z_com", "u_mean", "t_sample")


def runs_in(ds: xr.Dataset) -> set[tuple[float, str]]:
    """The (phibar, initial condition) runs a series holds: per start where it has an ``initial_condition``
    dimension (a start with no finite phi^s is absent), else one small-on-top run per phibar.

    Parameters
    ----------
    ds : xarray.Dataset
        A ``profiles`` series (:func:`series`), one- or two-sided.

    Returns
    -------
    set of (float, str)
        (phibar, ``"small_on_top"`` or ``"large_on_top"``) of each run present.
    """
    if "phi_s_ic" not in ds.data_vars:
        return {(float(pb), "small_on_top") for pb in ds.phibar.values}
    ok = np.any(np.isfinite(ds.phi_s_ic.values), axis=-1)
    return {(float(pb), str(ic)) for i, pb in enumerate(ds.phibar.values)
            for j, ic in enumerate(ds.initial_condition.values) if ok[i, j]}


def two_sided_series(run_dirs: list[Path], c: float | None = None) -> xr.Dataset:
    """A series whose phibar were each run from both starts of §2.1 (small on top, large on top).

    ``phi_s``, ``Phi``, ``u``, ``h``, ``bulk_Phi``, ``slip``, ``n_large`` are the mean over the starts present;
    ``<var>_ic`` keep each start's value (``phi_s_ic``, ``h_ic``, ... over ``initial_condition``), and the
    per-sample data (``phi_s_samples``, ``z_com``, ``t_sample``) gain an ``initial_condition`` dimension.  The
    attribute ``steady_certificate`` is JSON keyed by phibar (``"0.5"``): :func:`bidiseg.steadiness.certificate`
    of its starts (each start's segregation-rate test, the largest absolute difference of phi^s between them, their
    noise, ``certified``).  The per-run attributes (scene, deck hash, wall time, ...) hold, per phibar, an object
    keyed by start.  A phibar run from one start only is kept, with NaN for the other, and is never certified.

    Parameters
    ----------
    run_dirs : list of Path
        Finished chute runs sharing R, theta, tier and c; at most one per (phibar, initial condition).
    c : float, optional
        Coarse-graining width in d^s (default 0.8 d^l).

    Returns
    -------
    xarray.Dataset
        The ``profiles`` schema with an ``initial_condition`` dimension (:data:`INITIAL_CONDITIONS`, both always
        present, NaN for a start not run).

    Raises
    ------
    ValueError
        If the starts' series differ in R, theta, tier or c.
    """
    from .. import steadiness

    by_ic: dict[str, list[Path]] = {}
    for d in run_dirs:
        by_ic.setdefault(run_info(Path(d))[0].flow.initial_condition, []).append(Path(d))
    parts = {ic: _one_sided_series(by_ic[ic], c) for ic in INITIAL_CONDITIONS if ic in by_ic}
    first = next(iter(parts.values()))
    for ic, ds in parts.items():
        for a in ("R", "theta", "tier", "c"):
            if ds.attrs[a] != first.attrs[a]:
                raise ValueError(f"the {ic} runs differ from the others in {a}: {ds.attrs[a]!r} vs {first.attrs[a]!r}")
    phibar = np.array(sorted({float(pb) for ds in parts.values() for pb in ds.phibar.values}))
    nz = max(ds.sizes["z"] for ds in parts.values())
    n_samp = max(ds.sizes["sample"] for ds in parts.values())
    n_step = max(ds.sizes["step"] for ds in parts.values())
    ics = list(INITIAL_CONDITIONS)  # always both, NaN for a start not run: merged series line up

    def stacked(var: str) -> np.ndarray:
        """(phibar, initial_condition, ...) array of ``var`` over the starts, NaN where a start is missing."""
        tail = {"z": nz, "sample": n_samp, "step": n_step}
        dims = first[var].dims[1:]
        out = np.full((len(phibar), len(ics)) + tuple(tail[d] for d in dims), np.nan)
        for j, ic in enumerate(ics):
            ds = parts.get(ic)
            for k, pb in enumerate(phibar if ds is not None else ()):
                if pb in ds.phibar.values:
                    v = np.asarray(ds[var].sel(phibar=pb).values, float)
                    out[(k, j) + tuple(slice(0, n) for n in v.shape)] = v
        return out

    def ic_mean(a: np.ndarray) -> np.ndarray:
        """Mean over the starts present (NaN where none is)."""
        n = np.sum(np.isfinite(a), axis=1)
        return np.where(n > 0, np.nansum(a, axis=1) / np.maximum(n, 1), np.nan)

    data = {}
    for var in ("phi_s", "Phi", "u", "h", "bulk_Phi", "slip", "slip_cg", "n_large"):
        arr = stacked(var)
        data[var] = (("phibar",) + first[var].dims[1:], ic_mean(arr))
        if var in PER_START_VARS:
            data[f"{var}_ic"] = (("phibar", "initial_condition") + first[var].dims[1:], arr)
    for var in (*PER_SAMPLE_VARS, *HISTORY_VARS):
        data[var] = (("phibar", "initial_condition") + first[var].dims[1:], stacked(var))
    cert = {}
    for k, pb in enumerate(phibar):
        runs = {}
        for j, ic in enumerate(ics):
            s = data["phi_s_samples"][1][k, j]
            keep = np.any(np.isfinite(s), axis=1)
            if keep.any():
                runs[ic] = (s[keep], data["t_sample"][1][k, j][keep], data["z_com"][1][k, j][keep],
                            data["u_mean"][1][k, j][keep])
        try:
            cert[f"{pb:g}"] = steadiness.certificate(runs)
        except ValueError as err:
            cert[f"{pb:g}"] = {"initial_conditions": sorted(runs), "certified": False, "reason": str(err)}
    attrs = dict(first.attrs)
    for a in (*PER_RUN_LISTS, *PER_RUN_DICTS):
        if a not in first.attrs:
            continue
        per = {ic: _per_run(ds) for ic, ds in parts.items()}
        vals = [{ic: per[ic].get(f"{pb:g}", {}).get(a) for ic in per} for pb in phibar]
        attrs[a] = json.dumps(vals if a in PER_RUN_LISTS else dict(zip((f"{pb:g}" for pb in phibar), vals)))
    attrs["steady_certificate"] = json.dumps(cert)
    attrs["title"] = attrs["title"].replace("Steady phi_s(z) profiles", "Steady phi_s(z) profiles from both starts")
    return xr.Dataset(data, coords={"phibar": phibar, "initial_condition": ics, "z": np.arange(nz) * DZ}, attrs=attrs)


def _one_sided_series(run_dirs: list[Path], c: float | None = None) -> xr.Dataset:
    """:func:`series` of runs with one start each (one run per phibar)."""
    infos = _series_infos(run_dirs, "profiles")
    pbs = [i[0].particles.phibar for i in infos]
    if len(set(pbs)) != len(pbs):
        raise ValueError(f"two runs share a phibar in one start's series: {sorted(pbs)}")
    return _assemble(infos, [chute_profile(d, c) for d in run_dirs], c)


def _series_infos(run_dirs: list[Path], product: str) -> list[tuple[Scene, dict, dict]]:
    """run_info of every run of a series, which must share R, theta and tier and make ``product``."""
    infos = [run_info(d) for d in run_dirs]
    for d, (s, _, _) in zip(run_dirs, infos):
        _require(s, product, d)
    s0 = infos[0][0]
    if any((s.particles.R, s.flow.theta, s.tier) != (s0.particles.R, s0.flow.theta, s0.tier) for s, _, _ in infos):
        raise ValueError("a series must share R, theta and tier (never mix tiers silently)")
    return infos


def _assemble(infos: list[tuple[Scene, dict, dict]], profs: list[xr.Dataset], c: float | None) -> xr.Dataset:
    """:func:`series` from the runs' info and their :func:`chute_profile` datasets (in the same order)."""
    scenes = [i[0] for i in infos]
    R, theta, tier = scenes[0].particles.R, scenes[0].flow.theta, scenes[0].tier
    nz = max(len(p.z) for p in profs)
    z = np.arange(nz) * DZ
    order = np.argsort([s.particles.phibar for s in scenes])

    def stack(var: str) -> np.ndarray:
        out = np.full((len(profs), nz), np.nan)
        for k, j in enumerate(order):
            v = profs[j][var].values
            out[k, : len(v)] = v
        return out

    n_samp = max(p.sizes["sample"] for p in profs)
    n_step = max(p.sizes.get("step", 0) for p in profs)

    def stack_history(var: str) -> np.ndarray:
        out = np.full((len(profs), n_step), np.nan)
        for k, j in enumerate(order):
            v = profs[j][var].values
            out[k, : len(v)] = v
        return out

    def stack_samples(var: str) -> np.ndarray:
        with_z = "z" in profs[0][var].dims
        out = np.full((len(profs), n_samp) + ((nz,) if with_z else ()), np.nan)
        for k, j in enumerate(order):
            v = profs[j][var].values
            if with_z:
                out[k, : v.shape[0], : v.shape[1]] = v
            else:
                out[k, : len(v)] = v
        return out

    def per_run(var: str) -> np.ndarray:
        return np.array([float(profs[j][var]) for j in order])

    phibar = np.array([scenes[j].particles.phibar for j in order])
    launch = [last_launch(infos[j][2]) for j in order]
    ds = xr.Dataset(
        {"phi_s": (("phibar", "z"), stack("phi_s")), "Phi": (("phibar", "z"), stack("Phi")),
         "u": (("phibar", "z"), stack("u")), "h": ("phibar", per_run("h")),
         "phi_s_samples": (("phibar", "sample", "z"), stack_samples("phi_s_samples")),
         "z_com": (("phibar", "sample"), stack_samples("z_com")),
         "u_mean": (("phibar", "sample"), stack_samples("u_mean")),
         "t_sample": (("phibar", "sample"), stack_samples("t_sample")),
         "bulk_Phi": ("phibar", per_run("bulk_Phi")), "slip": ("phibar", per_run("slip")),
         "slip_cg": ("phibar", per_run("slip_cg")), "n_large": ("phibar", per_run("n_large"))}
        | {var: (("phibar", "step"), stack_history(var)) for var in HISTORY_VARS},
        coords={"phibar": phibar, "z": z},
        attrs={
            "R": R, "theta": theta, "c": paper.c_broad(R) if c is None else c, "base_offset": 1.5 * R,
            "source": "regenerated", "tier": tier,
            "scene": json.dumps({f"{scenes[j].particles.phibar:g}": f"{scenes[j].name}-{scenes[j].key()}" for j in order}),
            "lammps_version": launch[0]["lammps_version"],
            "deck_hash": json.dumps({f"{scenes[j].particles.phibar:g}": launch[k]["deck_hash"] for k, j in enumerate(order)}),
            "seeds": json.dumps([scenes[j].seed for j in order]),
            "ranks": json.dumps([lc["ranks"] for lc in launch]),
            "threads": json.dumps([lc["threads"] for lc in launch]),
            "steady_detected_at": json.dumps([profs[j].attrs["steady_at"] for j in order]),
            "wall_seconds": json.dumps([round(profs[j].attrs["wall_seconds"], 1) for j in order]),
            "n_atoms": json.dumps([profs[j].attrs["n_atoms"] for j in order]),
            # the samples a resampling run judged and kept (its rule, Steady.resample) and the keys it continued
            "sample_window": json.dumps({f"{scenes[j].particles.phibar:g}": _window_record(infos[j][1]) for j in order}),
            "adopted": json.dumps({f"{scenes[j].particles.phibar:g}": infos[j][2].get("adopted", []) for j in order}),
            "bidiseg_version": __version__,
            "title": f"Steady phi_s(z) profiles, R = {R:g}, theta = {theta:g} deg, regenerated at tier {tier!r}",
            "note": "Regenerated by bidiseg with LAMMPS; NOT the paper's data (see the paper's Zenodo record).",
        },
    )
    return ds


def _window_record(state: dict) -> dict:
    """The samples a run took, when its detector found it steady (``steady_at``, None when its flow stage ended at
    t_max) and, if it resampled, the window it kept (``state.json`` ``sample_window``)."""
    return {"samples_taken": state.get("samples", 0), "steady_at": state.get("steady_at"),
            **state.get("sample_window", {})}


def make_products(run_dir: Path) -> list[Path]:
    """Per-run product: the coarse-grained profile, written next to the dumps (profile.nc).

    Parameters
    ----------
    run_dir : Path
        A finished chute run; its :func:`chute_profile` is written to ``run_dir/profile.nc``.

    Returns
    -------
    list of Path
        The files written.
    """
    ds = chute_profile(Path(run_dir))
    out = Path(run_dir) / "profile.nc"
    tmp = out.with_name(".profile.nc.tmp")
    ds.to_netcdf(tmp, engine="h5netcdf")
    tmp.replace(out)
    return [out]


#: coarse-graining widths of the figure-19 scan, in units of d^l (log-spaced from 0.02 d^l to 1.2 d^l)
C_SCAN = np.geomspace(0.02, 1.2, 40)


def cgscan(run_dirs: list[Path]) -> xr.Dataset:
    """Figure 19 (Appendix B): for each run of a series, phi^s at mid-depth (z = h/2; the paper takes z = 50 d^s
    in flows about twice as deep as the mini tier's) against the coarse-graining width c, and the fine
    (c = 0.2 d^s, :data:`bidiseg.paper.C_FINE`) steady profile that resolves the layers.

    Each run's dumps are read once, and one run at a time is held in memory.

    Parameters
    ----------
    run_dirs : list of Path
        Finished chute runs sharing R, theta and tier.

    Returns
    -------
    xarray.Dataset
        ``phi_s`` on (phibar, c), ``z_probe`` per phibar, ``phi_s_fine`` on (phibar, z), with the series'
        provenance.
    """
    infos = _series_infos(run_dirs, "cgscan")
    if len({i[0].flow.initial_condition for i in infos}) > 1:
        raise ValueError("a cgscan is of one start (small on top, §2.1): pass only those runs")
    order = np.argsort([i[0].particles.phibar for i in infos])
    R, theta = infos[0][0].particles.R, infos[0][0].flow.theta
    c = C_SCAN * R
    broad: dict[int, xr.Dataset] = {}
    scan = np.full((len(order), len(c)), np.nan)
    fine_k, z_probe = [], []
    for k, j in enumerate(order):
        run = _read_samples(Path(run_dirs[j]), "cgscan")
        b = broad[j] = _chute_profile(run, None)
        h = float(b["h"])
        z_probe.append(h / 2)
        zp = h / 2 + np.array([-DZ, 0.0, DZ])
        scan[k] = [_averaged(run, zp, ck).phi_s[1] for ck in c]
        zk = b.z.values
        fine_k.append(np.where(zk <= h, _averaged(run, zk, paper.C_FINE).phi_s, np.nan))
    nz = max(len(p.z) for p in broad.values())
    z = np.arange(nz) * DZ
    fine = np.full((len(order), nz), np.nan)
    for k, f in enumerate(fine_k):
        fine[k, : len(f)] = f
    base = _assemble(infos, [broad[j] for j in range(len(run_dirs))], None)
    attrs = {a: base.attrs[a] for a in ("source", "tier", "scene", "lammps_version", "deck_hash", "seeds", "ranks",
                                        "threads", "bidiseg_version", "note")}
    return xr.Dataset(
        {"phi_s": (("phibar", "c"), scan), "z_probe": ("phibar", np.array(z_probe)),
         "phi_s_fine": (("phibar", "z"), fine)},
        coords={"phibar": base.phibar.values, "c": c, "z": z},
        attrs=attrs | {"R": R, "theta": theta, "c_fine": paper.C_FINE,
                       "title": f"phi_s against coarse-graining width, R = {R:g}, theta = {theta:g} deg"},
    )


#: transient frames kept from a space-time run (figure 5: before layering, t = 120; then every 100)
SNAPSHOT_EVERY = 100.0


def _frames(run_dir: Path, scene: Scene) -> list[Path]:
    """The last steady sample; for a run with space-time dumps also its frames at t = 120 and every 100."""
    frames = dump_files(run_dir, SAMPLE)[-1:]
    st = dump_files(run_dir, SPACETIME)
    if st:
        every = scene.outputs.spacetime_every
        t = (np.arange(len(st)) + 1) * every
        on_grid = np.abs(t / SNAPSHOT_EVERY - np.round(t / SNAPSHOT_EVERY)) < 1e-9
        keep = {int(np.argmin(abs(t - 120.0)))} | set(np.flatnonzero(on_grid).tolist())
        frames = [st[k] for k in sorted(keep)] + frames
    return frames


def snapshots(run_dir: Path) -> xr.Dataset:
    """Particle positions for renders (figures 3, 5, 8, 12, 18): the last steady sample and, for a run with
    space-time output, transient frames; z is measured from the flow's z origin (a chute: the top of the frozen
    base; a shear box: its bottom) and t from the start of the flow.

    Parameters
    ----------
    run_dir : Path

    Returns
    -------
    xarray.Dataset
        x, y, z, d and species (1 = large) on (frame, particle), t per frame.
    """
    run_dir = Path(run_dir)
    scene, _, prov = run_info(run_dir)
    _require(scene, "snapshots", run_dir)
    dumps = [read_dump(f) for f in _frames(run_dir, scene)]
    box = _box_from_dump(dumps[-1])
    z_base = float(scene.flow.z_origin(run_dir, box))
    n = len(dumps[0]["x"])
    if any(len(d["x"]) != n for d in dumps):
        raise RuntimeError(f"{run_dir}: the number of flowing grains changed between frames")
    t0 = scene.flow.time_origin()
    t = np.array([d["_step"] * scene.contact.dt - t0 for d in dumps])

    def stack(key: str, shift: float = 0.0) -> np.ndarray:
        return np.array([d[key] - shift for d in dumps], dtype=np.float32)

    R = scene.particles.R
    Lx, Ly = scene.flow.lateral_box(R, box)
    return xr.Dataset(
        {"x": (("frame", "particle"), stack("x")), "y": (("frame", "particle"), stack("y")),
         "z": (("frame", "particle"), stack("z", z_base)), "d": (("frame", "particle"), stack("diameter")),
         "species": (("frame", "particle"), np.array([_large(d) for d in dumps], dtype=np.int8))},
        coords={"t": ("frame", t)},
        attrs=_provenance(scene, last_launch(prov)) | {
            "R": R, "Lx": Lx, "Ly": Ly, "phibar": scene.particles.phibar, "z_origin": z_base,
            "title": f"particle snapshots of {scene.name}"} | scene.flow.product_attrs(),
    )


def _box_from_dump(d: dict) -> dict:
    """A dump's box (:func:`read_dump`: its own bounds and tilts) -> the box dict of bidiseg.rdf."""
    (xlo, xhi), (ylo, yhi), (zlo, zhi) = d["_box"]
    xy, xz, yz = d["_tilt"]
    return {"Lx": xhi - xlo, "Ly": yhi - ylo, "Lz": zhi - zlo, "xy": xy, "xz": xz, "yz": yz,
            "xlo": xlo, "ylo": ylo, "zlo": zlo}


def spacetime(run_dir: Path, c: float = paper.C_FINE) -> xr.Dataset:
    """phi_s(t, z) and u(t, z) at fine coarse-graining (figures 5-7) from the space-time dumps of a run
    (chute: spacetime_*.txt during the flow; shear: sample_*.txt).

    Parameters
    ----------
    run_dir : Path
    c : float
        Coarse-graining width in d^s (default 0.2 d^s, :data:`bidiseg.paper.C_FINE`).

    Returns
    -------
    xarray.Dataset
        phi_s and u on (t, z); z from the flow's z origin, t counted in the flow's dump interval.
    """
    scene, state, prov = run_info(run_dir)
    _require(scene, "spacetime", run_dir)
    R = scene.particles.R
    files = dump_files(run_dir, SPACETIME) or dump_files(run_dir, SAMPLE)
    if not files:
        raise RuntimeError(f"{run_dir}: no space-time dumps (the scene did not request them)")
    first = read_dump(files[0])
    box = _box_from_dump(first)
    z0 = scene.flow.z_origin(run_dir, box)
    z = np.arange(0.0, scene.flow.spacetime_top(first, z0, c, box), DZ)
    every = scene.flow.spacetime_every(scene.outputs)
    t = (np.arange(len(files)) + 1) * every
    phi, u = [], []
    for f in files:
        dd = read_dump(f)
        zi = dd["z"] - z0
        sp = _large(dd).astype(float)
        p = coarse.profile_1d(zi, dd["diameter"], sp, box["Lx"], box["Ly"], z, c)
        phi.append(p.phi_s)
        u.append(coarse.velocity_1d(zi, dd["diameter"], dd["vx"], box["Lx"], box["Ly"], z, c) if "vx" in dd
                 else np.full_like(z, np.nan))
    launch = last_launch(prov)
    return xr.Dataset(
        {"phi_s": (("t", "z"), np.array(phi)), "u": (("t", "z"), np.array(u))},
        coords={"t": t, "z": z},
        attrs=_provenance(scene, launch) | {"R": R, "c": c},
    )


#: figure 9: the paper's unlayered state is at strain 22 and its g(r) averages 29 snapshots over 14 / gammadot
RDF_WINDOW, RDF_EARLY_END = 14.0, 22.0


def default_rdf_windows(strain: np.ndarray) -> tuple[tuple[float, float], ...]:
    """An early window ending at strain 22 (unlayered in the paper) and the run's last 14 strain units.

    Parameters
    ----------
    strain : ndarray
        The strain of each snapshot, increasing.

    Returns
    -------
    tuple of (float, float)
        One or two (start, end) windows; one when the run is too short for them not to overlap.
    """
    end = float(strain[-1])
    early = (max(float(strain[0]), RDF_EARLY_END - RDF_WINDOW), min(RDF_EARLY_END, end))
    late = (max(float(strain[0]), end - RDF_WINDOW), end)
    return (early, late) if late[0] > early[1] else (late,)


def field2d(run_dir: Path, c: float = paper.C_FINE, strain_window: float = 25.0) -> xr.Dataset:
    """phi_s(y, z) of a Lees–Edwards run (B3, B4), averaged over the snapshots of its last ``strain_window``
    (figure 8b: c = 0.2 d^s; the paper averages 50 frames over 25 / gammadot).

    Parameters
    ----------
    run_dir : Path
    c : float
        Coarse-graining width in d^s.
    strain_window : float
        Strain over which snapshots are averaged (at least one snapshot).

    Returns
    -------
    xarray.Dataset
        phi_s on (y, z).

    Raises
    ------
    ValueError
        For a run whose kind of flow makes no field2d (a chute).
    """
    scene, _, prov = run_info(run_dir)
    _require(scene, "field2d", run_dir)
    files = dump_files(run_dir, SAMPLE)
    every = scene.outputs.sample_every * scene.flow.gammadot
    keep = files[-max(1, int(round(strain_window / every))):]
    box = _box_from_dump(read_dump(keep[0]))
    y = np.arange(0.0, box["Ly"], DZ)
    z = np.arange(0.0, box["Lz"], DZ)
    Ps, Pl = np.zeros((len(y), len(z))), np.zeros((len(y), len(z)))
    for f in keep:
        d = read_dump(f)
        b = _box_from_dump(d)
        yi = np.mod(d["y"] - b["ylo"], b["Ly"])
        a, bb = coarse.field_2d(yi, d["z"] - b["zlo"], d["diameter"], _large(d).astype(float), b["Lx"], b["Ly"],
                                y, z, c)
        Ps += a
        Pl += bb
    tot = Ps + Pl
    phi = np.full_like(tot, np.nan)
    np.divide(Ps, tot, out=phi, where=tot > 0)
    return xr.Dataset(
        {"phi_s": (("y", "z"), phi)}, coords={"y": y, "z": z},
        attrs=_provenance(scene, last_launch(prov)) | {"R": scene.particles.R, "c": c, "n_snapshots": len(keep),
                                                         "strain_window": strain_window},
    )


def rdf_dataset(run_dir: Path, dr: float = 0.01, windows: tuple[tuple[float, float], ...] | None = None) -> xr.Dataset:
    """Large-pair g(r) (3.1) of a shear run, time-averaged over its snapshots (the paper: 29 over 14/gammadot),
    one ``state`` per strain window.

    Parameters
    ----------
    run_dir : Path
    dr : float
        Bin width in d^s.
    windows : tuple of (float, float), optional
        Strain windows; default :func:`default_rdf_windows`.

    Returns
    -------
    xarray.Dataset
        g on (state, r).
    """
    from .. import rdf as rdf_mod

    scene, state, prov = run_info(run_dir)
    _require(scene, "rdf", run_dir)
    files = dump_files(run_dir, SAMPLE)
    if not files:
        raise RuntimeError(f"{run_dir}: no snapshots")
    every = scene.outputs.sample_every
    strain = (np.arange(len(files)) + 1) * every * scene.flow.gammadot
    windows = windows or default_rdf_windows(strain)
    R = scene.particles.R
    g, labels = [], []
    for lo, hi in windows:
        sel = [f for f, s in zip(files, strain) if lo - 1e-9 <= s <= hi + 1e-9]
        frames, boxes = [], []
        for f in sel:
            d = read_dump(f)
            box = _box_from_dump(d)
            large = _large(d)
            frames.append(rdf_mod.wrap(np.column_stack([d["x"][large], d["y"][large], d["z"][large]]), box))
            boxes.append(box)
        r_max = min(min(b["Lx"], b["Ly"], b["Lz"]) for b in boxes) / 2 * 0.999
        res = rdf_mod.compute(frames, boxes, r_max=min(r_max, 3 * R), dr=dr)
        g.append(res.g)
        labels.append(f"strain {lo:g}-{hi:g}")
    launch = last_launch(prov)
    return xr.Dataset(
        {"g": (("state", "r"), np.array(g))},
        coords={"r": res.r, "state": labels},
        attrs=_provenance(scene, launch) | {"R": R, "dr": dr, "n_snapshots": len(files), "window": json.dumps(windows)},
    )


def last_launch(prov: dict) -> dict:
    """The last launch of a run's ``provenance.json``, its ``deck_hash`` naming every deck the run was launched
    with (``"a+b"`` in launch order when a resumed run ran a changed deck, e.g. a new neighbour skin).

    Parameters
    ----------
    prov : dict
        The run's provenance (``{"launches": [...]}``).

    Returns
    -------
    dict
        A copy of the last launch.
    """
    launch = dict(prov["launches"][-1])
    hashes = list(dict.fromkeys(lc["deck_hash"] for lc in prov["launches"]))
    launch["deck_hash"] = "+".join(hashes)
    return launch


def _provenance(scene: Scene, launch: dict) -> dict:
    return {"source": "regenerated", "tier": scene.tier, "scene": f"{scene.name}-{scene.key()}",
            "lammps_version": launch["lammps_version"], "deck_hash": launch["deck_hash"], "seeds": json.dumps([scene.seed]),
            "ranks": json.dumps([launch["ranks"]]), "threads": json.dumps([launch["threads"]]),
            "bidiseg_version": __version__,
            "note": "Regenerated by bidiseg with LAMMPS; NOT the paper's data (see the paper's Zenodo record)."}


#: attributes of a series dataset that hold one value per phibar: JSON lists in phibar order, or JSON objects
#: keyed by f"{phibar:g}"
PER_RUN_LISTS = ("seeds", "ranks", "threads", "steady_detected_at", "wall_seconds", "n_atoms")
#: the per-run attributes held as JSON objects keyed by f"{phibar:g}" (the others, :data:`PER_RUN_LISTS`, as lists)
PER_RUN_DICTS = ("scene", "deck_hash", "steady_certificate", "sample_window", "adopted")


def _per_run(ds: xr.Dataset) -> dict[str, dict[str, object]]:
    """phibar label -> {attribute: value} for the per-run attributes of a series."""
    labels = [f"{pb:g}" for pb in ds.phibar.values]
    out: dict[str, dict[str, object]] = {lab: {} for lab in labels}
    for a in PER_RUN_LISTS:
        if a in ds.attrs:
            vals = json.loads(ds.attrs[a])
            if len(vals) != len(labels):
                raise ValueError(f"attribute {a} has {len(vals)} entries for {len(labels)} phibar values")
            for lab, v in zip(labels, vals):
                out[lab][a] = v
    for a in PER_RUN_DICTS:
        if a in ds.attrs:
            vals = json.loads(ds.attrs[a])
            for lab in labels:
                if isinstance(vals, dict) and lab in vals:
                    out[lab][a] = vals[lab]
    return out


def _legacy_slip(ds: xr.Dataset) -> xr.Dataset:
    """A series archived before profiles v4 holds the coarse-grained slip as ``slip``: move it to ``slip_cg`` (and
    leave ``slip``, the grains' one, NaN), so a merged series never mixes the two definitions."""
    if "slip" not in ds.data_vars or "slip_cg" in ds.data_vars:
        return ds
    out = ds.assign(slip_cg=ds["slip"], slip=ds["slip"] * np.nan)
    if "slip_ic" in ds.data_vars:
        out = out.assign(slip_cg_ic=ds["slip_ic"], slip_ic=ds["slip_ic"] * np.nan)
    return out


def extends(old_run: dict, new_run: dict) -> bool:
    """Whether a phibar's new runs carry its archived runs further: every archived start is among the new ones,
    as the same run (scene key) or continued under a new key (its ``adopted`` records name the archived key).  A
    second start added, or a pair sampled on (:func:`bidiseg.steadiness.continuation`), is more of the same runs,
    so it replaces the archived phibar whatever its certificate says; a re-run is judged by the steady gate.

    Parameters
    ----------
    old_run, new_run : dict
        The per-run attributes of the phibar in the archived and the new series (:data:`PER_RUN_DICTS`).

    Returns
    -------
    bool
    """
    old_sc, new_sc = old_run.get("scene"), new_run.get("scene")
    if not (isinstance(old_sc, dict) and isinstance(new_sc, dict) and any(old_sc.values())):
        return False
    adopted = new_run.get("adopted") if isinstance(new_run.get("adopted"), dict) else {}

    def key(name: str) -> str:
        return name.rsplit("-", 1)[-1]

    return all(new_sc.get(ic) and (key(new_sc[ic]) == key(name)
                                   or key(name) in {key(a["from"]) for a in adopted.get(ic) or []})
               for ic, name in old_sc.items() if name)


def merge_series(old: xr.Dataset, new: xr.Dataset, replace_if=None) -> tuple[xr.Dataset, list[str]]:
    """Merge a newly assembled series into the archived one: no phibar the archive had is ever dropped.

    A phibar only in ``new`` is added; one in both is taken from ``new`` only when ``replace_if(phibar, new_run)``
    says so (``bidiseg archive`` passes the steady gate, bidiseg.steadiness.series_gate; the default here, for
    series without per-sample data, is the worker's detector: ``steady_detected_at`` not null), else the archived
    run is kept.  Both must share R, theta, tier and the coarse-graining width.

    Parameters
    ----------
    old : xarray.Dataset
        The archived series.
    new : xarray.Dataset
        The newly assembled series (its attributes and non-phibar coordinates are the merged series').
    replace_if : callable, optional
        ``replace_if(phibar, run) -> bool``, ``run`` being the new run's per-run attributes
        (:data:`PER_RUN_LISTS`, :data:`PER_RUN_DICTS`) as a dict.

    Returns
    -------
    xarray.Dataset
        The merged series, phibar sorted.
    list of str
        One log line per phibar of ``new``: added, replaced, or the archived run kept.

    Raises
    ------
    ValueError
        If the series differ in R, theta, tier or c, or a variable does not have phibar as its first dimension.
    """
    old = _legacy_slip(old)

    def differ(x, y) -> bool:
        try:
            return abs(float(x) - float(y)) > 1e-9 * max(1.0, abs(float(x)))
        except (TypeError, ValueError):
            return x != y

    for a in ("R", "theta", "tier", "c"):
        if a in old.attrs and a in new.attrs and differ(old.attrs[a], new.attrs[a]):
            raise ValueError(f"cannot merge series with different {a}: {old.attrs[a]!r} and {new.attrs[a]!r}")
    runs_old, runs_new = _per_run(old), _per_run(new)
    if replace_if is None:
        def replace_if(pb, run):
            return run.get("steady_detected_at") is not None
    take: dict[float, tuple[xr.Dataset, dict]] = {float(pb): (old, runs_old[f"{pb:g}"]) for pb in old.phibar.values}
    log = []
    for pb in new.phibar.values:
        lab, run = f"{pb:g}", runs_new[f"{pb:g}"]
        if float(pb) in take and not replace_if(float(pb), run):
            log.append(f"phibar {lab}: kept the archived run (the new one did not pass the steady gate)")
            continue
        log.append(f"phibar {lab}: " + ("replaced by the new run" if float(pb) in take else "added"))
        take[float(pb)] = (new, run)
    phibar = np.array(sorted(take))
    nz = max(old.sizes["z"], new.sizes["z"])
    z = np.arange(nz) * DZ
    out_vars = {}
    for var in dict.fromkeys([*old.data_vars, *new.data_vars]):
        src_ds = new if var in new.data_vars else old
        dims = src_ds[var].dims
        if dims[0] != "phibar":
            raise ValueError(f"variable {var!r} of a series must have phibar first, has {dims}")
        size = {d: max(ds.sizes.get(d, 0) for ds in (old, new)) for d in dims[1:]}
        size["z"] = nz if "z" in dims else 0
        arr = np.full((len(phibar),) + tuple(size[d] for d in dims[1:]), np.nan)
        for k, pb in enumerate(phibar):
            ds_pb = take[pb][0]
            if var not in ds_pb.data_vars:
                continue  # e.g. per-sample data of a run archived before they were kept
            v = np.asarray(ds_pb[var].sel(phibar=pb).values, float)
            arr[(k,) + tuple(slice(0, n) for n in v.shape)] = v
        out_vars[var] = (dims, arr)
    coords = {"phibar": phibar, "z": z} | {c: new[c].values for c in new.coords if c not in ("phibar", "z")}
    attrs = dict(new.attrs)
    runs = [take[pb][1] for pb in phibar]
    for a in PER_RUN_LISTS:
        if a in new.attrs or a in old.attrs:
            attrs[a] = json.dumps([r.get(a) for r in runs])
    for a in PER_RUN_DICTS:
        if a in new.attrs or a in old.attrs:
            attrs[a] = json.dumps({f"{pb:g}": r.get(a) for pb, r in zip(phibar, runs)})
    if "lammps_version" in old.attrs and old.attrs["lammps_version"] != new.attrs.get("lammps_version"):
        attrs["lammps_version"] = json.dumps(sorted({old.attrs["lammps_version"], new.attrs.get("lammps_version")}))
    return xr.Dataset(out_vars, coords=coords, attrs=attrs), log


def run_summary(run_dir: Path, c: float | None = None) -> dict:
    """One finished chute run as the steady-state tests see it (from :func:`chute_profile`): per-sample phi^s(z),
    the large grains' centre of mass per sample, the flow quality and the run's cost.

    Parameters
    ----------
    run_dir : Path
        A finished chute run.
    c : float, optional
        Coarse-graining width in d^s; default 0.8 d^l.

    Returns
    -------
    dict
        Arrays ``z``, ``phi_s``, ``phi_s_samples``, ``z_com``, ``t_sample``; floats ``h``, ``bulk_Phi``, ``slip``,
        ``n_large``; and ``name``, ``wall_seconds``, ``n_atoms``, ``t_c``, ``steady_at`` from the run's attributes.
    """
    p = chute_profile(Path(run_dir), c)
    out = {k: p[k].values for k in ("z", "phi_s", "phi_s_samples", "z_com", "t_sample")}
    out |= {k: float(p[k]) for k in ("h", "bulk_Phi", "slip", "slip_cg", "n_large")}
    return out | {k: p.attrs[k] for k in ("name", "wall_seconds", "n_atoms", "t_c", "steady_at")}


def compare_runs(a: dict | xr.Dataset, b: dict | xr.Dataset) -> dict:
    """Two runs on their common z grid: the change of bulk Phi and the agreement of their time-averaged phi^s
    against the sampling noise (bidiseg.steadiness.agreement); the deep tier's t_c test (issue 13).

    Parameters
    ----------
    a, b : dict or xarray.Dataset
        Run summaries (:func:`run_summary`) or ``tcrun`` datasets (:func:`tc_run`).

    Returns
    -------
    dict
        ``delta_bulk_Phi`` (absolute), ``max_abs_delta_phi_s``, ``rms_delta_phi_s``, ``noise``, ``chi``, ``agree``
        (chi <= :data:`bidiseg.steadiness.K_SIGMA`) and ``converged``: the change of bulk Phi below
        :data:`bidiseg.dem.catalogue.TC_BULK_PHI_TOL` and the profiles agreeing.
    """
    from .. import steadiness
    from .catalogue import TC_BULK_PHI_TOL

    a, b = _as_summary(a), _as_summary(b)
    n = min(len(a["z"]), len(b["z"]))
    ag = steadiness.agreement(a["phi_s_samples"][:, :n], b["phi_s_samples"][:, :n])
    d_Phi = abs(a["bulk_Phi"] - b["bulk_Phi"])
    return {"delta_bulk_Phi": d_Phi, "max_abs_delta_phi_s": ag.max_abs_diff, "rms_delta_phi_s": ag.rms_diff,
            "noise": ag.noise, "chi": ag.chi, "agree": ag.agree,
            "converged": bool(d_Phi < TC_BULK_PHI_TOL and ag.agree)}


#: how many times the spread between two random starts a change must be to be called decisive: one pair of seeds
#: estimates that spread only once, so a change of 1-2 times it is "comparable", not decisive
NULL_MARGIN = 2.0


def against_null(cmp: dict, null: dict) -> dict:
    """Judge a comparison of two runs (:func:`compare_runs`) against the null: the same comparison between two
    random starts of one set-up, which measures how far two realisations differ (a transient differs by more than
    its within-run sampling noise).  Each quantity is judged on its own.

    Parameters
    ----------
    cmp : dict
        The comparison under test (e.g. t_c against t_c / 2).
    null : dict
        The comparison of two seeds at one t_c.

    Returns
    -------
    dict
        ``phi_s`` and ``bulk_Phi`` (rms of delta phi^s; absolute delta bulk Phi): ``"exceeds"`` when the change under
        test is at least :data:`NULL_MARGIN` times the null's, ``"comparable"`` between 1 and that, ``"within"``
        up to 1; ``phi_s_ratio`` and ``bulk_Phi_ratio``: test / null (1 when both are 0).
    """
    out = {}
    for name, key in (("phi_s", "rms_delta_phi_s"), ("bulk_Phi", "delta_bulk_Phi")):
        test, spread = cmp[key], null[key]
        ratio = test / spread if spread > 0 else (float("inf") if test > 0 else 1.0)
        out[name] = "exceeds" if ratio >= NULL_MARGIN else "comparable" if ratio > 1 else "within"
        out[f"{name}_ratio"] = ratio
    return out


def _as_summary(x: dict | xr.Dataset) -> dict:
    """A run summary from a :func:`run_summary` dict or a ``tcrun`` dataset (flow quality in its attributes)."""
    if isinstance(x, dict):
        return x
    return {"z": x.z.values, "phi_s_samples": x.phi_s_samples.values, "bulk_Phi": float(x.attrs["bulk_Phi"])}
