"""The numerics the book pages once carried, now in src: each page loads, plots and asserts."""

import numpy as np
import pytest
import xarray as xr

from bidiseg import claims, fitting, graph, model, modelcheck, paper, phase, rdf, steady
from bidiseg.runid import RunId


def test_running_mean_and_first_peak_of_g():
    r = np.arange(0.005, 14, 0.01)
    g = 1 + 3 * np.exp(-((r - 7.0) / 0.15) ** 2) + 0.5 * np.sin(40 * r)  # a peak at d^l + d^s and bin-scale noise
    assert np.allclose(rdf.running_mean(r, np.ones_like(r), 0.2, mode="valid"), 1)
    assert len(rdf.running_mean(r, g, 0.2)) == len(r) and len(rdf.running_mean(r, g, 0.2, mode="valid")) < len(r)
    pos, height = rdf.first_peak(r, g, d_l=6)
    assert abs(pos - 7.0) < 0.05 and height > 2.5
    flat_pos, flat_height = rdf.first_peak(r, np.ones_like(r), d_l=6)
    assert flat_height == pytest.approx(1.0)  # no preferred separation: no peak above the far field
    with pytest.raises(ValueError):
        rdf.first_peak(r[r < 8], g[r < 8], d_l=6)  # no far field to compare with


def test_decreasing_allows_the_noise_but_not_a_rise_or_a_flat_column():
    z = np.linspace(0, 1, 50)
    assert phase.decreasing(0.8 - 0.6 * z)
    assert phase.decreasing(0.8 - 0.6 * z + 0.04 * (np.arange(50) % 2))  # noise below 0.05
    assert not phase.decreasing(0.8 - 0.6 * z + 0.2 * (z > 0.5) * (z < 0.52))  # a rise of 0.2 on the way up
    assert not phase.decreasing(np.full(50, 0.5)) and not phase.decreasing(0.2 + 0.6 * z)


def test_check_page_claim_fails_exactly_when_the_registry_disagrees(monkeypatch):
    from bidiseg.dem import catalogue

    monkeypatch.setattr(catalogue, "CLAIM_DEVIATIONS", {"mini": {("c", RunId(6, Phi=0.63)): "the reason"}})
    assert claims.check_page_claim("mini", "c", RunId(6, Phi=0.63), False) == (
        "paper: c: does not hold at tier mini: the reason")
    assert claims.check_page_claim("mini", "c", RunId(6, Phi=0.54), True) == "paper: c: holds"
    with pytest.raises(AssertionError, match="registered deviation='the reason'"):
        claims.check_page_claim("mini", "c", RunId(6, Phi=0.63), True)  # cured: the entry must go
    with pytest.raises(AssertionError, match="registered deviation=None"):
        claims.check_page_claim("mini", "c", RunId(6, Phi=0.54), False, 0.4)  # a new, unregistered failure


def _series(R, flux, noise=0.0, seed=0):
    z = np.arange(0, 40.25, 0.5)
    pbs = np.array(paper.PHIBARS)
    phi = np.array(steady.Solver(flux).profiles(pbs, [z] * 9, 40.0))
    phi = np.clip(phi + noise * np.random.default_rng(seed).standard_normal(phi.shape), 0, 1)
    return xr.Dataset({"phi_s": (("phibar", "z"), phi), "h": ("phibar", np.full(9, 40.0))},
                      coords={"phibar": pbs, "z": z}, attrs={"R": R, "theta": 25})


def test_table1_check_passes_its_model_and_fails_the_other_size_ratios():
    ds = _series(6, model.CubicFlux(**paper.TABLE1[(6, "cubic")]))
    cmp = modelcheck.table1_against(ds, "smoke")
    assert cmp.rms["cubic"] < 1e-8 and cmp.good.all()
    cmp.check(exempt=(0.6,))  # the quintic differs from the cubic at 0.6 only (figure 15f)
    top = cmp.surfaces(0.6)
    assert top["cubic"] > 0.6 and top["quintic"] < 0.6 and cmp.surfaces(0.65) is None
    with pytest.raises(AssertionError):
        cmp.check()  # without the exemption the quintic's surface at 0.6 is a mismatch
    other = modelcheck.table1_against(_series(6, model.CubicFlux(**paper.TABLE1[(3, "cubic")])), "smoke")
    with pytest.raises(AssertionError):
        other.check(exempt=(0.6,))  # R = 3 profiles (large on top everywhere) against R = 6's model


def test_table1_check_leaves_out_the_registered_deviations():
    ds = _series(3, model.CubicFlux(**paper.TABLE1[(3, "cubic")]))
    ds["phi_s"][8] = 0.9  # a run that has not segregated, registered at mini (3, 25, 0.9)
    cmp = modelcheck.table1_against(ds, "mini")
    assert sorted(cmp.known) == [0.7, 0.8, 0.9] and cmp.good.sum() == 6
    assert cmp.rms["cubic"] < 1e-8
    assert any("phibar=0.9 left out" in line for line in cmp.check())


def test_flux_points_recover_the_flux_of_a_model_profile():
    flux = model.CubicFlux(**paper.TABLE1[(6, "cubic")])
    ds = _series(6, flux)
    pts = claims.flux_points(ds, 0.4)
    assert len(pts) > 3 and np.all(np.diff(ds.z.values[:3]) > 0)
    inner = (pts[:, 0] > 0.05) & (pts[:, 0] < 0.95)
    assert np.allclose(pts[inner, 1], flux(pts[inner, 0]), atol=2e-3)
    assert fitting.thin(np.arange(10.0), 5.0).tolist() == [0, 5]  # the paper's spacing at R = 6
    # a two-start series: its mean phi_s runs on above its mean h where one start's surface is higher
    tail = ds.copy(deep=True)
    tail["h"].loc[{"phibar": 0.4}] = h = float(ds.h.sel(phibar=0.4)) - 1.5
    assert np.isfinite(tail.phi_s.sel(phibar=0.4).values[ds.z.values > h]).any()
    cut = tail.copy(deep=True)
    cut["phi_s"] = cut.phi_s.where(cut.z <= h)
    got = claims.flux_points(tail, 0.4)
    assert len(got) > 3 and np.array_equal(got, claims.flux_points(cut, 0.4))  # the tail above h is not data


def test_inventory_lists_each_page_with_data(tmp_path):
    (tmp_path / "registry.txt").write_text("")
    rows = graph.inventory("smoke", root=tmp_path)
    pages = [r["page"] for r in rows]
    assert "fig13" not in pages and {"fig02", "fig04", "table1", "dem_accuracy"} <= set(pages)
    assert all(r["found"] == [] and r["lacking"] == {} for r in rows)
