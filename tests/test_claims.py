"""The claims ledger follows the data, and every check rejects the answer it should reject.

Synthetic data stand in for each tier: profiles from the Table 1 models plus noise are reproduced; a uniform
(no-segregation) series, the other size ratio's profiles, a series made with other parameters are not; a drifting
run is inconclusive.  Beside them: layered and unlayered space-time fields, stepped and linear velocity profiles,
g(r) with and without a contact peak, R scans and intruders the right way up and flipped, chains along and across
the flow.  The paper's quotes are checked verbatim against its text when it is available."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import xarray as xr

from bidiseg import claims, data, fitting, model, paper, steady

Z = np.arange(0, 100.01, 0.5)
H = 100.0
PROVENANCE = {"source": "regenerated", "scene": "synthetic", "lammps_version": "-", "deck_hash": "-", "seeds": "[]",
              "ranks": "[]", "threads": "[]", "note": "synthetic test data, NOT the paper's data"}
TABLE2_PHIBARS = {(R, th): tuple(r.phibar for r in paper.TABLE2 if r.R == R and r.theta == th) for R in (3, 6)
                  for th in (23, 27)}


# --- synthetic data -------------------------------------------------------------------------------------------------


def save_series(tier, root, mean, R=6, theta=25, phibars=paper.PHIBARS, drift=0.0, noise=0.01, seed=7):
    """A steady-looking profiles series (10 samples around ``mean[i]``, flat centre of mass unless ``drift``)."""
    rng = np.random.default_rng(seed)
    n, nz = len(phibars), len(Z)
    valid = Z >= 1.5 * R
    k = np.arange(10)[None, :, None]
    samples = mean[:, None, :] + drift * (k / 9 - 0.5) + noise * rng.standard_normal((n, 10, nz))
    samples = np.where(valid, np.clip(samples, 0, 1), np.nan)
    avg = samples.mean(axis=1)
    t = np.tile(np.arange(10) * 100.0, (n, 1))
    z_com = 30 + 0.2 * rng.standard_normal((n, 10)) + (drift * 100 * np.arange(10) / 9)[None, :]
    ds = xr.Dataset(
        {"phi_s": (("phibar", "z"), avg), "Phi": (("phibar", "z"), np.full((n, nz), 0.58)),
         "u": (("phibar", "z"), np.ones((n, nz))), "h": ("phibar", np.full(n, H)),
         "phi_s_samples": (("phibar", "sample", "z"), samples), "z_com": (("phibar", "sample"), z_com),
         "t_sample": (("phibar", "sample"), t)},
        coords={"phibar": np.array(phibars), "z": Z},
        attrs={"R": float(R), "theta": float(theta), "c": 0.8 * R, "base_offset": 1.5 * R, "tier": tier} | PROVENANCE,
    )
    data.save(ds, "profiles", f"{tier}/profiles_R{R}_theta{theta}.nc", {"R": R, "theta": theta, "tier": tier}, root)


def synthetic(R_model, tier, root, uniform=False, drift=0.0, noise=0.01, R=6, phibars=paper.PHIBARS, theta=25,
              kind="cubic", params=None, seed=7):
    """The steady model (5.15) with the Table 1 ``kind`` flux of R_model (or ``params``), stored as the R series."""
    f = model.flux_from_params(kind, params or paper.TABLE1[(R_model, kind)])
    mean = np.array([np.full(len(Z), pb) if uniform else steady.profile(f, phibar=pb, z=Z, h=H, D0=paper.D0)
                     for pb in phibars])
    save_series(tier, root, mean, R, theta, phibars, drift, noise, seed)


def both_series(tier, root, R3_from, R6_from, kind="cubic", angles=(25,), uniform=False, seed=7):
    for R, src in ((3, R3_from), (6, R6_from)):
        for th in angles:
            synthetic(src, tier, root, R=R, theta=th, kind=kind, uniform=uniform, seed=seed + R,
                      phibars=paper.PHIBARS if th == 25 else TABLE2_PHIBARS[(R, th)])


def layered_series(tier, root, R, lo, hi, spacing, layered=True, phibars=paper.PHIBARS):
    """A steady profiles series and its fine (c = 0.2 d^s) cgscan: §3.1 layers every ``spacing`` from z = 20 whose
    broad phi^s runs from ``lo`` to ``hi``; ``layered=False`` keeps the fine profile smooth (no layer)."""
    zk = 20 + spacing * np.arange(int(60 // spacing))
    broad = np.interp(Z, zk, np.linspace(lo, hi, len(zk)))
    fine = 1 - 0.95 * np.exp(-((Z[:, None] - zk[None, :]) ** 2) / 2).sum(axis=1) if layered else broad
    n = len(phibars)
    save_series(tier, root, np.tile(broad, (n, 1)), R=R, phibars=phibars)
    cs = np.array([0.2, 0.8 * R])
    ds = xr.Dataset({"phi_s": (("phibar", "c"), np.full((n, 2), 0.5)), "z_probe": ("phibar", np.full(n, 50.0)),
                     "phi_s_fine": (("phibar", "z"), np.tile(np.where(Z >= 1.5 * R, fine, np.nan), (n, 1)))},
                    coords={"phibar": np.array(phibars), "c": cs, "z": Z},
                    attrs={"R": float(R), "theta": 25.0, "c_fine": 0.2, "tier": tier} | PROVENANCE)
    data.save(ds, "cgscan", f"{tier}/cgscan_R{R}_theta25.nc", {"R": R, "theta": 25, "tier": tier}, root)


LAYERS_Z = 3.5 + 7.0 * np.arange(5)  # five layers d^l + d^s apart in a 36 d^s column


def spacetime(tier, root, t, layered_after, u="stepped", **sel):
    """phi^s(t, z) and u(t, z) at c = 0.2 d^s, R = 6: unlayered (phi^s ~ 0.6) until ``layered_after`` (None: never),
    then five layers.  ``u``: "stepped" (shear in the small-particle bands), "linear", or "antiphase" (shear inside the
    layers); u is linear while unlayered."""
    rng = np.random.default_rng(11)
    z = np.round(np.arange(0, 36.0, 0.1), 10)
    fine = 1 - 0.9 * np.exp(-((z[:, None] - LAYERS_Z[None, :]) ** 2) / 2).sum(axis=1)
    rate = {"stepped": 0.2 + fine, "antiphase": 1.2 - fine, "linear": np.ones_like(z)}[u]
    u_layered = np.concatenate([[0], np.cumsum((rate[1:] + rate[:-1]) / 2 * 0.1)]) / rate.mean()
    layered = np.array([layered_after is not None and ti >= layered_after for ti in t])
    phi = np.where(layered[:, None], fine, 0.6) + 0.01 * rng.standard_normal((len(t), len(z)))
    vel = np.where(layered[:, None], u_layered, z) + 0.01 * rng.standard_normal((len(t), len(z)))
    ds = xr.Dataset({"phi_s": (("t", "z"), phi), "u": (("t", "z"), vel)}, coords={"t": t, "z": z},
                    attrs={"R": 6.0, "c": 0.2, "tier": tier} | PROVENANCE)
    name = "_".join(f"{k}{v:g}" for k, v in sorted(sel.items()))
    data.save(ds, "spacetime", f"{tier}/spacetime_{name}.nc", sel | {"R": 6, "tier": tier}, root)


T_CHUTE, T_SHEAR = np.arange(10, 800.1, 10.0), np.arange(0.5, 40.01, 0.5)
R_GRID = np.arange(0.005, 12.0, 0.01)


def g_of(contact=0.0, peak=3.0, gap=0.5, below=6.7, width=0.1):
    """A large-pair g(r) at R = 6: zero below contact, a spike of height ``contact`` at r = d^l, ``gap`` up to
    ``below`` (0 there in the layered state), a peak of height ``peak`` and width ``width`` at d^l + d^s, 1 beyond."""
    r = R_GRID
    g = np.where(r < 5.97, 0.0, np.where(r < below, gap, 1.0)) + peak * np.exp(-((r - 7) ** 2) / (2 * width**2))
    return g + contact * np.exp(-((r - 6.02) ** 2) / (2 * 0.02**2))


UNLAYERED_G, LAYERED_G = g_of(contact=4.0, peak=2.0), g_of(gap=0.0)


def rdf_file(tier, root, Phi, early, late):
    ds = xr.Dataset({"g": (("state", "r"), np.vstack([early, late]))},
                    coords={"state": ["strain 8-22", "strain 26-40"], "r": R_GRID},
                    attrs={"R": 6.0, "dr": 0.01, "n_snapshots": 80, "window": "[[8, 22], [26, 40]]", "tier": tier}
                    | PROVENANCE)
    data.save(ds, "rdf", f"{tier}/rdf_Phi{Phi:g}_R6.nc", {"R": 6, "Phi": Phi, "tier": tier}, root)


def save_snapshot(tier, root, frames, sel, R, L, extra_attrs=None):
    """frames: a list of (x, y, z, d, species) arrays, one per frame, 100 time units apart."""
    stack = [np.array([f[i] for f in frames]) for i in range(5)]
    ds = xr.Dataset({k: (("frame", "particle"), v.astype(np.int8 if k == "species" else np.float32))
                     for k, v in zip(("x", "y", "z", "d", "species"), stack)},
                    coords={"t": ("frame", 100.0 * np.arange(len(frames)))},
                    attrs={"R": float(R), "Lx": float(L[0]), "Ly": float(L[1]), "z_origin": 0.0, "tier": tier}
                    | PROVENANCE | (extra_attrs or {}))
    name = "_".join(f"{k}{v:g}" for k, v in sorted(sel.items()))
    data.save(ds, "snapshots", f"{tier}/snapshots_R{R:g}_{name}.nc", sel | {"R": R, "tier": tier}, root)


def chute_snapshot(tier, root, R, order, phibar=0.7, frames=4, drift=0.0, intruder=False):
    """Grains at evenly spaced heights (smooth coarse-grained columns) in a 16 x 16 d^s box, 48 d^s deep: large grains
    on top ("large_top"), at the base ("small_top") or mixed through the depth ("mixed"); an intruder at 0.9 or 0.2
    of the depth ("top", "base").  ``drift`` moves the large grains up by that much per frame."""
    rng = np.random.default_rng(5)
    L, depth, V = 16.0, 48.0, 0.6 * 16.0 * 16.0 * 48.0
    n_s = int(round((1.0 if intruder else phibar) * V / (np.pi / 6)))
    if intruder:
        z_l, z_s = np.array([{"top": 0.9, "base": 0.2}[order] * depth]), np.linspace(0, depth, n_s)
    else:
        n_l, band = max(1, int(round((1 - phibar) * V / (np.pi / 6 * R**3)))), (1 - phibar) * depth
        z_l, z_s = {"large_top": (np.linspace(depth - band, depth, n_l), np.linspace(0, depth - band, n_s)),
                    "small_top": (np.linspace(0, band, n_l), np.linspace(band, depth, n_s)),
                    "mixed": (np.linspace(0, depth, n_l), np.linspace(0, depth, n_s))}[order]
    d = np.concatenate([np.full(len(z_l), float(R)), np.ones(n_s)])
    species = np.concatenate([np.ones(len(z_l)), np.zeros(n_s)])
    xy = rng.uniform(0, L, (2, len(d)))
    out = []
    for k in range(frames):
        z = np.concatenate([z_l + drift * k, z_s]) + 0.05 * rng.standard_normal(len(d))
        out.append((xy[0], xy[1], z, d, species))
    sel = {"intruder": 1, "theta": 25} if intruder else {"phibar": phibar, "theta": 25}
    save_snapshot(tier, root, out, sel, R, (L, L), {"theta": 25.0, "phibar": 1.0 if intruder else phibar})


def shear_snapshot(tier, root, arrangement):
    """Large grains of a Lees-Edwards box (R = 6, 84 x 84 d^s) in the five layers of LAYERS_Z: chains along x (7 d^s
    apart, chains 12 d^s apart), the same chains along y, or the same number of grains at random in each layer."""
    rng = np.random.default_rng(13)
    L = 84.0
    along, across = np.meshgrid(7.0 * np.arange(12), 12.0 * np.arange(7), indexing="ij")
    xs, ys, zs = [], [], []
    for k, zk in enumerate(LAYERS_Z):
        a, b = along.ravel(), (across.ravel() + 6.0 * (k % 2)) % L
        x, y = {"x": (a, b), "y": (b, a), "random": tuple(rng.uniform(0, L, (2, a.size)))}[arrangement]
        xs.append(x)
        ys.append(y)
        zs.append(np.full(a.size, zk) + 0.3 * rng.standard_normal(a.size))
    n = sum(len(x) for x in xs)
    small = rng.uniform(0, L, (3, 50))
    frame = (np.concatenate(xs + [small[0]]), np.concatenate(ys + [small[1]]), np.concatenate(zs + [small[2] * 36 / L]),
             np.concatenate([np.full(n, 6.0), np.ones(50)]), np.concatenate([np.ones(n), np.zeros(50)]))
    save_snapshot(tier, root, [frame], {"Phi": 0.63}, 6, (L, L), {"phibar": 0.5})


# --- the archive of synthetic tiers ----------------------------------------------------------------------------------


def build(root):
    both_series("model", root, 3, 6, angles=(25, 23, 27))  # the Table 1 cubic at each R
    both_series("uniform", root, 3, 6, angles=(25, 23, 27), uniform=True)
    for kind in ("cubic", "quintic"):
        both_series("otherR" if kind == "cubic" else "otherR_quintic", root, 6, 3, kind=kind, angles=(25, 23, 27))
    synthetic(6, "drift", root, drift=0.2)
    synthetic(3, "flat", root, R=3, uniform=True, noise=0.0)
    for seed in range(6):  # one flux (R = 6's) at both R: equal magnitudes, six noise draws
        both_series(f"same{seed}", root, 6, 6, seed=10 * seed)
    both_series("quintic", root, 3, 6, kind="quintic", angles=(25, 23, 27))
    synthetic(3, "phi_n_08", root, R=3, params={"A": 0.132, "phi_n": 0.8})
    for pb in paper.PHIBARS:  # figure 18: the snapshots of the runs of the "model" and "otherR" series
        chute_snapshot("model", root, 3, "large_top", phibar=pb)
        chute_snapshot("model", root, 6, "large_top" if pb < 0.6 else "small_top", phibar=pb)
        chute_snapshot("otherR", root, 3, "large_top" if pb < 0.6 else "small_top", phibar=pb)
        chute_snapshot("otherR", root, 6, "large_top", phibar=pb)
    # figures 12, 19: layers over the paper's ranges, the other R's ranges at a wider spacing, no layers
    for tier, ranges, spacing, layered in (("layers", {3: (0.32, 0.76), 6: (0.28, 0.86)}, {3: 4.0, 6: 7.0}, True),
                                           ("layers_swapped", {3: (0.28, 0.86), 6: (0.32, 0.76)}, {3: 4.0, 6: 8.5}, True),
                                           ("unlayered", {3: (0.32, 0.76), 6: (0.28, 0.86)}, {3: 4.0, 6: 7.0}, False)):
        for R in (3, 6):
            layered_series(tier, root, R, *ranges[R], spacing[R], layered)
    # figures 5-7, 10: space-time runs
    for tier, after, u in (("st", (300, 15), "stepped"), ("st_linear", (300, 15), "linear"),
                           ("st_antiphase", (300, 15), "antiphase"), ("st_always", (0, 0), "stepped"),
                           ("st_never", (None, None), "stepped")):
        spacetime(tier, root, T_CHUTE, after[0], u, phibar=0.4, theta=25)
        spacetime(tier, root, T_SHEAR, after[1], u, Phi=0.63)
    spacetime("st", root, T_SHEAR, None, Phi=0.54)
    spacetime("st_always", root, T_SHEAR, 0, Phi=0.54)
    spacetime("st_never", root, T_SHEAR, 0, Phi=0.54)  # flipped: the dilute run layered, the dense one not
    # figures 9, 10: g(r)
    rdf_file("rdf", root, 0.63, UNLAYERED_G, LAYERED_G)
    for Phi, c in zip((0.54, 0.57, 0.60), (3.0, 2.0, 1.0)):
        rdf_file("rdf", root, Phi, UNLAYERED_G, g_of(contact=c))
        rdf_file("rdf_rising", root, Phi, UNLAYERED_G, g_of(contact=1.0 / c))
    rdf_file("rdf_rising", root, 0.63, UNLAYERED_G, g_of(contact=4.0))
    rdf_file("rdf_contact", root, 0.63, UNLAYERED_G, UNLAYERED_G)
    rdf_file("rdf_halved", root, 0.63, UNLAYERED_G, g_of(contact=1.0, gap=0.2))  # a smaller contact peak remains
    rdf_file("rdf_flat", root, 0.63, UNLAYERED_G, g_of(peak=0.0, gap=1.0))
    rdf_file("rdf_contact_only", root, 0.63, UNLAYERED_G, g_of(contact=4.0, peak=0.0, gap=1.0))
    # figure 3: the R scan at phibar = 0.7 (R = 3, 6 gated by their series), figure 4: intruders, figure 8: chains
    for tier, phases in (("scan", claims.FIG3_SURFACE),
                         ("scan_flipped", {R: {"large": "small_top", "small": "large_top"}.get(s, s)
                                           for R, s in claims.FIG3_SURFACE.items()}),
                         ("scan_one_phase", dict.fromkeys(claims.FIG3_SURFACE, "large")),
                         ("scan_no_mixing", claims.FIG3_SURFACE | {5.4: "large"}), ("scan_drift", claims.FIG3_SURFACE)):
        both_series(tier, root, 3, 6)
        for R, s in phases.items():
            order = {"large": "large_top", "small": "small_top", "neither": "mixed"}.get(s, s)
            chute_snapshot(tier, root, R, order, drift=2.0 if (tier == "scan_drift" and R == 2) else 0.0)
    for tier, sinks in (("intruders", lambda R: R >= 4), ("intruders_rising", lambda R: False),
                        ("intruders_late", lambda R: R >= 4.4)):
        for R in claims.INTRUDER_R:
            chute_snapshot(tier, root, R, "base" if sinks(R) else "top", intruder=True)
    for tier, arrangement in (("chains", "x"), ("chains_across", "y"), ("chains_random", "random")):
        shear_snapshot(tier, root, arrangement)


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    root = tmp_path_factory.mktemp("archive")
    build(root)
    cache = {}

    def verdicts(tier, ids):
        """The verdicts of ``ids`` at ``tier``, evaluated together (one fit per series and flux)."""
        todo = [cid for cid in ids if (tier, cid) not in cache]
        if todo:
            cache.update({(tier, v.id): v for v in claims.evaluate(tier, root=root, only=todo)})
        return {cid: cache[(tier, cid)] for cid in ids}

    verdicts.root = root
    return verdicts


def expect(archive, tier, want, ids):
    got = archive(tier, ids)
    wrong = {cid: (v.status, v.measured, v.reason) for cid, v in got.items() if v.status != want}
    assert not wrong, f"tier {tier}: expected {want}: {wrong}"


MODEL_IDS = ["fig14.R3.cubic_model", "fig15.R6.cubic_model"] + [f"fig17.R{R}.theta{th}.cubic" for R in (3, 6)
                                                              for th in (23, 27)]
QUINTIC_MODEL_IDS = [i.replace("cubic", "quintic") for i in MODEL_IDS]
QUINTIC_PARAMS = [f"table1.R{R}.quintic.{p}" for R in (3, 6) for p in ("B1", "B2", "B3", "B4")]


# --- profiles: figures 2, 14-17 and Table 1 --------------------------------------------------------------------------


def test_the_table1_models_plus_noise_are_reproduced(archive):
    expect(archive, "model", "reproduced", MODEL_IDS + [
        "fig02.R3.large_on_top", "fig02.R6.small_on_top_above_phi_n", "fig02.R6.large_on_top_below_phi_n",
        "fig02.R6.uniform_at_0.6", "table1.R3.cubic.A", "table1.R3.cubic.phi_n", "table1.R6.cubic.A",
        "table1.R6.cubic.phi_n", "table1.R3.phi_n_above_one", "fig16.R6.root_near_0.6", "fig16.R3.larger_magnitude"])
    expect(archive, "quintic", "reproduced", QUINTIC_MODEL_IDS + QUINTIC_PARAMS + [
        "fig14.R3.quintic_improves", "fig15.R6.quintic_improves", "fig15f.R6.large_surface_at_0.6",
        "fig15.R6.quintic_surfaces"])


def test_a_series_with_runs_not_regenerated_is_refuted_but_never_reproduced_by_the_runs_it_has(tmp_path):
    """Table 2's series regenerated in part (the deep tier today: R = 3 at phibar 0.5 only).  The Table 1 model on
    the runs present is not a reproduction of figure 14 (inconclusive, naming the runs missing); the other size
    ratio's model there refutes it, run by run.  Claims about the whole series -- the quintic's improvement, Table 1's
    fit, the layer spacing, the flux's root, the layering range -- are neither shown nor refuted by a part, except a
    layer outside the paper's range.  (The old rule said "reproduced" for the model, the fit, the spacing and the
    root, and "not reproduced" for the quintic and the narrower range.)"""
    def verdicts(tier, ids):
        return {v.id: v for v in claims.evaluate(tier, root=tmp_path, only=ids)}

    synthetic(3, "part", tmp_path, R=3, phibars=(0.3, 0.5, 0.7))
    synthetic(6, "part", tmp_path, R=6, phibars=(0.2, 0.3, 0.4, 0.7, 0.8, 0.9))
    synthetic(6, "partother", tmp_path, R=3, phibars=(0.5,))
    synthetic(3, "partuniform", tmp_path, R=3, phibars=(0.5,), uniform=True)
    got = verdicts("part", ["fig14.R3.cubic_model", "fig14.R3.quintic_improves", "table1.R3.cubic.A",
                            "table1.R3.cubic.phi_n", "table1.R3.phi_n_above_one", "fig16.R6.root_near_0.6"])
    assert {k: v.status for k, v in got.items()} == dict.fromkeys(got, "inconclusive"), got
    assert "not regenerated: phibar [0.1, 0.2, 0.4, 0.6, 0.8, 0.9]" in got["fig14.R3.cubic_model"].reason
    assert got["table1.R3.cubic.A"].measured["distance_in_stderr"] < 2  # fitted, shown, not judged
    other = verdicts("partother", ["fig14.R3.cubic_model"])["fig14.R3.cubic_model"]
    assert other.status == "not_reproduced" and other.measured["null_closer_at"] == [0.5], other
    flat = verdicts("partuniform", ["fig14.R3.cubic_model"])["fig14.R3.cubic_model"]  # no segregation at all
    assert flat.status == "not_reproduced" and flat.measured["null_closer_at"] == [0.5], flat
    for tier, (lo, hi), layered, want in (("layers_in", (0.45, 0.65), True, "inconclusive"),
                                          ("layers_out", (0.45, 0.95), True, "not_reproduced"),
                                          ("layers_none", (0.45, 0.65), False, "inconclusive")):
        layered_series(tier, tmp_path, 3, lo, hi, 4.0, layered=layered, phibars=(0.5,))
        (v,) = claims.evaluate(tier, root=tmp_path, only=["fig19.layering_range_R3"])
        assert v.status == want, (tier, v)
    layered_series("spacing", tmp_path, 6, 0.4, 0.7, 7.0, phibars=(0.4, 0.5))
    (v,) = claims.evaluate("spacing", root=tmp_path, only=["fig12.layer_spacing"])
    assert v.status == "inconclusive" and v.measured["median_spacing"] == pytest.approx(7.0, abs=0.5), v


def test_uniform_profiles_are_not_reproduced(archive):
    expect(archive, "uniform", "not_reproduced", MODEL_IDS + QUINTIC_MODEL_IDS + [
        "fig02.R3.large_on_top", "fig02.R6.small_on_top_above_phi_n", "fig02.R6.large_on_top_below_phi_n",
        "fig02.R6.uniform_at_0.6", "fig15f.R6.large_surface_at_0.6", "fig15.R6.quintic_surfaces",
        "fig16.R3.larger_magnitude"])


def test_the_other_size_ratio_is_not_reproduced_where_R_matters(archive):
    """R = 3 physics stored as the R = 6 series and the reverse (the other R's Table 1 model, as data)."""
    expect(archive, "otherR", "not_reproduced", MODEL_IDS + [
        "fig02.R3.large_on_top", "fig02.R6.small_on_top_above_phi_n", "fig02.R6.uniform_at_0.6",
        "table1.R3.cubic.A", "table1.R3.cubic.phi_n", "table1.R6.cubic.A", "table1.R6.cubic.phi_n",
        "table1.R3.phi_n_above_one", "fig16.R6.root_near_0.6", "fig16.R3.larger_magnitude"])
    expect(archive, "otherR_quintic", "not_reproduced", QUINTIC_MODEL_IDS + [
        f"table1.R{R}.quintic.{p}" for R in (3, 6) for p in ("B2", "B3", "B4")])


def test_the_cubic_neither_improves_on_itself_nor_gets_the_surface_at_0_6(archive):
    """Profiles made by the cubic: the quintic is no closer, and at phibar = 0.6 (phi_n = 0.597) the surface is
    small, which is what figure 15(f) says the DEM does not show."""
    expect(archive, "model", "not_reproduced", ["fig14.R3.quintic_improves", "fig15.R6.quintic_improves",
                                                "fig15f.R6.large_surface_at_0.6", "fig15.R6.quintic_surfaces"])


def test_equal_flux_magnitudes_are_not_reproduced(archive):
    """Whatever the noise draw: "mean |f| at R = 3 > at R = 6" alone passed this null in 2 of 8 draws."""
    for seed in range(6):
        expect(archive, f"same{seed}", "not_reproduced", ["fig16.R3.larger_magnitude"])


def test_a_neutral_concentration_below_one_is_not_reproduced_at_R3(archive):
    """A series made with phi_n = 0.8 (and Table 1's A): phi_n > 1 and Table 1's phi_n fail, A still holds."""
    expect(archive, "phi_n_08", "not_reproduced", ["table1.R3.phi_n_above_one", "table1.R3.cubic.phi_n"])
    expect(archive, "phi_n_08", "reproduced", ["table1.R3.cubic.A"])


def test_undetermined_fits_are_inconclusive(archive, monkeypatch):
    """Flat profiles (exactly, or within noise) determine no parameter; nor does a fit along the quintic's ridge
    (B1 -> 0, B3, B4 -> infinity, the mini tier's stored R = 6 fit once), though its B1 and B2 carry small
    standard errors."""
    expect(archive, "flat", "inconclusive", ["table1.R3.cubic.A", "table1.R3.cubic.phi_n", "table1.R3.phi_n_above_one"])
    expect(archive, "uniform", "inconclusive", ["table1.R6.cubic.A", "table1.R6.cubic.phi_n"])  # A within 2 se of 0
    ridge = SimpleNamespace(params={"B1": 3.0e-6, "B2": 0.6063, "B3": 285821.1, "B4": -64928.2},
                            stderr={"B1": 0.009, "B2": 0.0018, "B3": 8.4e8, "B4": 1.9e8}, success=True, message="")
    monkeypatch.setattr(fitting, "fit_profiles", lambda *a, **k: ridge)
    got = claims.evaluate("quintic", root=archive.root, only=[f"table1.R6.quintic.{p}" for p in ("B1", "B2", "B3", "B4")])
    assert all(v.status == "inconclusive" and "fit undetermined" in v.reason for v in got), got


def test_drifting_runs_are_inconclusive_whatever_their_outcome(archive):
    for cid in ("fig15.R6.cubic_model", "fig02.R6.small_on_top_above_phi_n", "table1.R6.cubic.phi_n"):
        got = archive("drift", [cid])[cid]
        assert got.status == "inconclusive" and "not steady" in got.reason, got


# --- layering, velocity steps, g(r): figures 5-10, 12, 19 -------------------------------------------------------------


def test_layering_over_the_papers_ranges_is_reproduced_and_the_nulls_are_not(archive):
    expect(archive, "layers", "reproduced", ["fig19.layering_range_R6", "fig19.layering_range_R3", "fig12.layer_spacing"])
    expect(archive, "layers_swapped", "not_reproduced", ["fig19.layering_range_R6", "fig19.layering_range_R3",
                                                         "fig12.layer_spacing"])
    expect(archive, "unlayered", "not_reproduced", ["fig19.layering_range_R6", "fig19.layering_range_R3",
                                                    "fig12.layer_spacing"])


def test_layers_forming_late_are_reproduced_and_always_or_never_layered_runs_are_not(archive):
    ids = ["fig05.no_layers_before_120", "fig07.layers_form"]
    expect(archive, "st", "reproduced", ids + ["fig10.no_layering_at_0.54", "fig10.layering_grows_with_Phi"])
    expect(archive, "st_always", "not_reproduced", ids + ["fig10.no_layering_at_0.54", "fig10.layering_grows_with_Phi"])
    expect(archive, "st_never", "not_reproduced", ids + ["fig10.layering_grows_with_Phi"])
    expect(archive, "st_never", "inconclusive", ["fig10.no_layering_at_0.54"])  # the dense run is not layered


def test_stepped_velocity_beats_the_linear_profile(archive):
    ids = ["fig06.stepped_velocity", "fig07.stepped_velocity"]
    expect(archive, "st", "reproduced", ids)
    expect(archive, "st_linear", "not_reproduced", ids)
    expect(archive, "st_antiphase", "not_reproduced", ids)
    expect(archive, "st_never", "inconclusive", ids)  # no layers for the steps to follow


def test_g_of_r_claims_reject_a_contact_peak_and_a_flat_rdf(archive):
    ids = ["fig09.contact_peak_vanishes", "fig09.no_pairs_below_6.7", "fig09.first_peak_at_dl_plus_ds",
           "fig10.contact_falls_with_Phi"]
    expect(archive, "rdf", "reproduced", ids)
    expect(archive, "rdf_contact", "not_reproduced", ids[:2])  # the late state keeps its contact peak
    expect(archive, "rdf_halved", "not_reproduced", ids[:2])  # or a smaller one: it has not vanished
    expect(archive, "rdf_rising", "not_reproduced", ["fig10.contact_falls_with_Phi"])
    expect(archive, "rdf_flat", "not_reproduced", ["fig09.first_peak_at_dl_plus_ds"])
    expect(archive, "rdf_contact_only", "not_reproduced", ids[:3])


def test_chains_along_the_flow_beat_random_and_transverse_neighbours(archive):
    expect(archive, "chains", "reproduced", ["fig08.chains_along_flow"])
    expect(archive, "chains_random", "not_reproduced", ["fig08.chains_along_flow"])
    expect(archive, "chains_across", "not_reproduced", ["fig08.chains_along_flow"])


# --- snapshots: figures 3, 4, 18 --------------------------------------------------------------------------------


def test_the_R_scan_is_reproduced_the_right_way_up_only(archive):
    expect(archive, "scan", "reproduced", ["fig03.surface_flips_with_R"])
    expect(archive, "scan_flipped", "not_reproduced", ["fig03.surface_flips_with_R"])
    expect(archive, "scan_one_phase", "not_reproduced", ["fig03.surface_flips_with_R"])
    expect(archive, "scan_no_mixing", "not_reproduced", ["fig03.surface_flips_with_R"])  # large on top at R = 5.4
    got = archive("scan_drift", ["fig03.surface_flips_with_R"])["fig03.surface_flips_with_R"]  # a lone run drifts
    assert got.status == "inconclusive" and "R [2]" in got.reason and "not steady" in got.reason, got


def test_intruders_sinking_from_R4_are_reproduced_and_rising_ones_are_not(archive):
    expect(archive, "intruders", "reproduced", ["fig04.intruders_sink_above_4"])
    expect(archive, "intruders_rising", "not_reproduced", ["fig04.intruders_sink_above_4"])
    expect(archive, "intruders_late", "not_reproduced", ["fig04.intruders_sink_above_4"])  # R = 4, 4.2 stay up


def test_figure18_surfaces(archive):
    expect(archive, "model", "reproduced", ["fig18.R3.large_surface_everywhere", "fig18.R6.surface_switches"])
    expect(archive, "otherR", "not_reproduced", ["fig18.R3.large_surface_everywhere", "fig18.R6.surface_switches"])


def test_a_lone_snapshot_of_one_frame_is_not_gated_in(archive, tmp_path):
    chute_snapshot("one", tmp_path, 2, "large_top", frames=1)
    got = claims.evaluate("one", root=tmp_path, only=["fig03.surface_flips_with_R"])[0]
    assert got.status == "inconclusive" and "1 frame(s)" in got.reason, got


def test_absent_data_is_inconclusive_and_names_the_dataset(archive):
    got = archive("model", ["fig09.contact_peak_vanishes"])["fig09.contact_peak_vanishes"]
    assert got.status == "inconclusive" and "not in the archive" in got.reason


# --- the ledger itself ------------------------------------------------------------------------------------------------


#: the ledger's ASCII for the paper text's mathematics (its plain text mixes LaTeX and Unicode)
PLAIN = [("\\(", "("), ("\\)", ")"), ("$", ""), ("*", ""), ("\\overline{\\phi^s}", "phibar"), ("\\bar{\\phi}^s", "phibar"),
         ("\\phi_n^s", "phi_n"), ("ϕ_n^s", "phi_n"), ("\\phi^s", "phi^s"), ("ϕ^s", "phi^s"), ("\\Phi", "Phi"),
         ("Φ", "Phi"), ("\\gtrsim", ">~"), ("\\lesssim", "<~"), ("\\leq", "<="), ("\\geq", ">="), ("\\approx", "~"),
         ("≈", "~"), ("≤", "<="), ("≥", ">="), ("≲", "<~"), ("≳", ">~")]


def plain(text):
    text = re.sub(r"\[([^\]]*)\]\(#\)", r"\1", text)  # [figure 5\(a\)](#) -> figure 5(a)
    for a, b in PLAIN:
        text = text.replace(a, b)
    return re.sub(r"\s+([,.;:)])", r"\1", " ".join(text.split()))


PAPER_TEXT = Path(os.environ.get("BIDISEG_PAPER_TEXT", "/work/shared/paper/000_4e9f305ea9d826df.txt"))


@pytest.mark.skipif(not PAPER_TEXT.exists(), reason="the paper's text is not on this machine (BIDISEG_PAPER_TEXT)")
def test_every_quote_is_verbatim_from_the_paper():
    text = plain(PAPER_TEXT.read_text())
    bad = {c.id: f for c in claims.CLAIMS.values() for f in plain(c.quote).split("...") if f.strip() not in text}
    assert not bad, bad


def test_table1_as_printed_matches_the_published_values():
    for (R, kind), params in paper.TABLE1.items():
        for name, value in params.items():
            assert float(claims._printed(name, R)) == value, (R, kind, name)
    assert claims._half_unit("0.310") == 0.0005 and claims._half_unit("1.28") == 0.005


def test_the_ledger_has_the_papers_claims():
    assert 30 <= len(claims.CLAIMS) <= 70
    figs = {c.figure for c in claims.CLAIMS.values()}
    assert {"fig02", "fig03", "fig04", "fig05", "fig06", "fig07", "fig08", "fig09", "fig10", "fig12", "fig14", "fig15",
            "fig16", "fig17", "fig18", "fig19", "table1"} <= figs
    for c in claims.CLAIMS.values():
        assert c.quote and c.measured and c.test and c.null and c.datasets, c.id


def test_shipped_ledger_from_the_cli_matches_the_committed_expectations():
    out = subprocess.run([sys.executable, "-m", "bidiseg.cli", "claims", "--tier", "mini", "--json"],
                         capture_output=True, text=True, check=True).stdout
    rows = json.loads(out)
    assert len(rows) == len(claims.CLAIMS)
    assert set(rows[0]) == {"id", "figure", "claim", "status", "measured", "expected", "tier", "datasets", "reason"}
    expected = json.loads(claims.expected_path("mini").read_text())
    assert {r["id"]: r["status"] for r in rows} == expected
