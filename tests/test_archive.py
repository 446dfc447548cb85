"""Regression on the shipped archive: every file verifies against the registry, carries provenance, and
refitting each series reproduces the parameters stored with it (data/<tier>/fits.json)."""

import json
import re
from pathlib import Path

import pytest

from bidiseg import data, fitting, graph, paper

ROOT = Path(__file__).resolve().parents[1] / "data"
FITS = sorted(ROOT.glob("*/fits.json"))
CASES = [(f, file, kind) for f in FITS for file, e in json.loads(f.read_text()).items() for kind in e["fits"]]


def test_every_shipped_file_verifies_and_is_labelled_regenerated():
    results = data.verify(ROOT)
    assert results and all(ok for _, ok in results), results
    for e in data.Registry(ROOT).entries():
        ds = data.load(e["dataset"], root=ROOT, **e["selectors"])
        assert ds.attrs["source"] == "regenerated" and ds.attrs["tier"] == e["selectors"]["tier"]
        assert "NOT the paper's data" in ds.attrs["note"]


@pytest.mark.parametrize("fits_file,file,kind", CASES, ids=[f"{c[1]}-{c[2]}" for c in CASES])
def test_refit_reproduces_the_stored_parameters(fits_file, file, kind):
    entry = json.loads(fits_file.read_text())[file]
    assert entry["sha256"] == data.Registry(ROOT).hashes()[file]  # fitted to exactly this file
    ds = graph.fitting_subset(data.load("profiles", root=ROOT, **entry["selectors"]), entry["excluded_phibar"])
    R = int(ds.attrs["R"])
    stored = entry["fits"][kind]
    if "failed" in stored:  # stored as not identifiable from these profiles: the refit must fail the same way
        with pytest.raises(RuntimeError, match=re.escape(stored["failed"].split(" (")[0])):
            fitting.fit_profiles(ds, flux=kind, x0=paper.TABLE1.get((R, kind)))
        return
    fit = fitting.fit_profiles(ds, flux=kind, x0=paper.TABLE1.get((R, kind)))
    for k, v in stored["params"].items():
        assert fit.params[k] == pytest.approx(v, rel=1e-6, abs=1e-9), k
    dist = {k: f"{fit.params[k]:.3g} (Table 1: {paper.TABLE1[(R, kind)][k]})" for k in fit.params}
    print(f"{file} {kind}: {dist}, rms {fit.rms:.3f} over {fit.n} points")


def test_fits_cover_exactly_the_25_degree_series():
    # §6: Table 1 is fitted to the 25-degree profiles; the 23/27-degree series only test it (figure 17)
    for fits_file in FITS:
        tier = fits_file.parent.name
        series = {e["file"] for e in data.Registry(ROOT).entries()
                  if e["dataset"] == "profiles" and e["selectors"]["tier"] == tier}
        fitted = set(json.loads(fits_file.read_text()))
        assert fitted == {f for f in series if "_theta25" in f}, (fitted, series)
