"""The claims ledger follows the data: synthetic profiles from the Table 1 model plus noise are reproduced, a
uniform (no-segregation) series and the other size ratio's profiles are not, a drifting run is inconclusive."""

import json
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from bidiseg import claims, data, model, paper, steady

Z = np.arange(0, 100.01, 0.5)
H = 100.0


def synthetic(R_model: int, tier: str, root, uniform=False, drift=0.0, noise=0.01, R=6, phibars=paper.PHIBARS):
    """A steady-looking profiles series (10 samples, flat centre of mass) of the Table 1 cubic at R_model."""
    rng = np.random.default_rng(7)
    f = model.CubicFlux(**paper.TABLE1[(R_model, "cubic")])
    n, nz = len(phibars), len(Z)
    mean = np.array([np.full(nz, pb) if uniform else steady.profile(f, phibar=pb, z=Z, h=H, D0=paper.D0)
                     for pb in phibars])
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
        attrs={"R": float(R), "theta": 25.0, "c": 0.8 * R, "base_offset": 1.5 * R, "source": "regenerated",
               "tier": tier, "scene": "synthetic", "lammps_version": "-", "deck_hash": "-", "seeds": "[]",
               "ranks": "[]", "threads": "[]", "note": "synthetic test data, NOT the paper's data"},
    )
    data.save(ds, "profiles", f"{tier}/profiles_R{R}_theta25.nc", {"R": R, "theta": 25, "tier": tier}, root)


USED = ["fig15.R6.cubic_model", "fig02.R6.small_on_top_above_phi_n", "fig02.R6.large_on_top_below_phi_n",
        "table1.R6.cubic.phi_n", "table1.R6.cubic.A", "fig09.contact_peak_vanishes", "fig16.R6.root_near_0.6",
        "fig02.R6.uniform_at_0.6"]


def verdict(vs, cid):
    return next(v for v in vs if v.id == cid)


@pytest.fixture(scope="module")
def ledgers(tmp_path_factory):
    root = tmp_path_factory.mktemp("archive")
    synthetic(6, "model", root)
    synthetic(6, "uniform", root, uniform=True)
    synthetic(3, "otherR", root)  # R = 3 physics stored as the R = 6 series
    synthetic(6, "drift", root, drift=0.2)
    return {t: claims.evaluate(t, root=root, only=USED) for t in ("model", "uniform", "otherR", "drift")}


def test_model_plus_noise_is_reproduced(ledgers):
    v = ledgers["model"]
    assert verdict(v, "fig15.R6.cubic_model").status == "reproduced", verdict(v, "fig15.R6.cubic_model")
    assert verdict(v, "fig02.R6.small_on_top_above_phi_n").status == "reproduced"
    phi_n = verdict(v, "table1.R6.cubic.phi_n")
    assert phi_n.status == "reproduced", phi_n
    assert verdict(v, "table1.R6.cubic.A").status == "reproduced"
    assert verdict(v, "fig16.R6.root_near_0.6").status == "reproduced", verdict(v, "fig16.R6.root_near_0.6")
    assert verdict(v, "fig02.R6.uniform_at_0.6").status == "reproduced", verdict(v, "fig02.R6.uniform_at_0.6")


def test_uniform_profiles_are_not_reproduced(ledgers):
    v = ledgers["uniform"]
    for cid in ("fig15.R6.cubic_model", "fig02.R6.small_on_top_above_phi_n", "fig02.R6.large_on_top_below_phi_n",
                "fig02.R6.uniform_at_0.6"):
        assert verdict(v, cid).status == "not_reproduced", verdict(v, cid)


def test_the_other_size_ratio_is_not_reproduced_where_R_matters(ledgers):
    v = ledgers["otherR"]
    for cid in ("fig15.R6.cubic_model", "fig02.R6.small_on_top_above_phi_n", "table1.R6.cubic.phi_n",
                "fig16.R6.root_near_0.6", "fig02.R6.uniform_at_0.6"):
        assert verdict(v, cid).status == "not_reproduced", verdict(v, cid)


def test_drifting_runs_are_inconclusive_whatever_their_outcome(ledgers):
    v = ledgers["drift"]
    for cid in ("fig15.R6.cubic_model", "fig02.R6.small_on_top_above_phi_n", "table1.R6.cubic.phi_n"):
        got = verdict(v, cid)
        assert got.status == "inconclusive" and "not steady" in got.reason, got


def test_absent_data_is_inconclusive_and_names_the_dataset(ledgers):
    got = verdict(ledgers["model"], "fig09.contact_peak_vanishes")
    assert got.status == "inconclusive" and "not in the archive" in got.reason


def test_the_ledger_has_the_papers_claims():
    assert 30 <= len(claims.CLAIMS) <= 60
    figs = {c.figure for c in claims.CLAIMS.values()}
    assert {"fig02", "fig03", "fig04", "fig09", "fig10", "fig15", "fig17", "fig19", "table1"} <= figs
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
