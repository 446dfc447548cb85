"""The paper's Zenodo record: the layout table, retries and deadlines, and the book's source switch.

Against a record served on 127.0.0.1 (``_zenodo_mock``): these machines have no internet.  The end-to-end test
exports the shipped archive (``data/mini``) in the layout ``bidiseg.data.zenodo.LAYOUT`` assumes, serves it,
and checks that fetching and converting gives back the shipped numbers.
"""

import socket
import time

import numpy as np
import pytest
import xarray as xr
from _zenodo_mock import RECORD, Record, export_profiles, export_rdf, point_pooch_at

from bidiseg import data, graph, report
from bidiseg.data import zenodo

MINI = data.archive_root() / "mini"


def shipped(fname):
    return xr.load_dataset(MINI / fname, engine="h5netcdf")


@pytest.fixture
def cache(monkeypatch, tmp_path):
    monkeypatch.setenv("BIDISEG_DATA_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("BIDISEG_SOURCE", raising=False)
    return tmp_path / "cache"


@pytest.fixture
def record(monkeypatch, cache):
    """A record made from the shipped mini profiles at 25 degrees and the g(r) at Phi = 0.63 and 0.54."""
    files = {**export_profiles(shipped("profiles_R3_theta25.nc")), **export_profiles(shipped("profiles_R6_theta25.nc")),
             **export_rdf(shipped("rdf_Phi0.63_R6.nc"), 0.63), **export_rdf(shipped("rdf_Phi0.54_R6.nc"), 0.54)}
    rec = Record(files)
    point_pooch_at(monkeypatch, rec.api)
    yield rec
    rec.close()


def closed_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now: connection refused
    return port


def no_network(monkeypatch):
    def refuse(*a, **k):
        raise OSError("network disabled in this test")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket, "getaddrinfo", refuse)


# --- the layout table ----------------------------------------------------------------------------------------


def test_patterns_match_numbers_not_spellings():
    """{R}, {theta}, {Phi} compare as numbers; the rest of the name must match whole (case aside)."""
    phi, _, g = zenodo.LAYOUT
    assert phi.matches("phi_s_R6_theta25.csv", {"R": 6, "theta": 25})
    assert phi.matches("PHI_S_R6.0_theta25.CSV", {"R": 6.0, "theta": 25})
    assert not phi.matches("phi_s_R6_theta25_c0.2.csv", {"R": 6, "theta": 25})
    assert not phi.matches("phi_s_R3_theta25.csv", {"R": 6, "theta": 25})
    assert g.matches("g_r_R6_Phi0.63.csv", {"R": 6, "Phi": 0.63}) and not g.matches("g_r_R6_Phi0.63.csv", {"R": 6, "Phi": 0.6})
    assert phi.name_for({"R": 3.0, "theta": 25}) == "phi_s_R3_theta25.csv"


def test_selectors_the_record_does_not_file_by_are_named():
    assert zenodo.record_selectors("rdf", {"R": 6, "Phi": 0.63, "tier": "mini", "long": 0}) == {"R": 6, "Phi": 0.63}
    with pytest.raises(zenodo.NotInRecordError, match="no rdf for long=1"):
        zenodo.record_selectors("rdf", {"R": 6, "Phi": 0.63, "long": 1})  # bidiseg's long box is not the paper's
    with pytest.raises(zenodo.NotInRecordError, match="holds no 'snapshots' data"):
        zenodo.record_selectors("snapshots", {"R": 6})
    with pytest.raises(TypeError, match="needs selector.* theta="):
        zenodo.record_selectors("profiles", {"R": 6})


def test_end_to_end_the_shipped_numbers_come_back_through_the_record(record, cache, monkeypatch):
    """fetch -> convert -> load equals the shipped datasets: phi_s, u, g and r to rtol 1e-12 (the CSV holds 17
    significant digits) with NaN in the same places, h to within one z step (the record has no Phi, so h is the
    highest z with a phi_s value); then the same numbers offline from the cache."""
    empty = cache.parent / "archive"
    empty.mkdir()
    for loaded_from in ("zenodo", "cache"):
        for R in (3, 6):
            ref = shipped(f"profiles_R{R}_theta25.nc")
            ds = data.load("profiles", source=loaded_from, root=empty, R=R, theta=25)
            assert (ds.attrs["source"], ds.attrs["loaded_from"], ds.attrs["doi"]) == ("zenodo", loaded_from, zenodo.DOI)
            assert ds.attrs["zenodo_file"] == f"phi_s_R{R}_theta25.csv, u_R{R}_theta25.csv"
            np.testing.assert_allclose(ds.phibar, ref.phibar, rtol=1e-12)
            for var in ("phi_s", "u"):
                np.testing.assert_allclose(ds[var].values, ref[var].values, rtol=1e-12, atol=0)  # NaN where NaN
            dz = float(ref.z[1] - ref.z[0])
            assert np.all((ref.h.values - ds.h.values >= 0) & (ref.h.values - ds.h.values < dz))
            assert np.isnan(ds.Phi.values).all() and ds.attrs["absent_from_record"] == "Phi"
        for Phi in (0.63, 0.54):
            ref = shipped(f"rdf_Phi{Phi:g}_R6.nc")
            g = data.load("rdf", source=loaded_from, root=empty, R=6, Phi=Phi)
            assert g.attrs["source"] == "zenodo" and list(g.state.values) == list(ref.state.values)
            np.testing.assert_allclose(g.r, ref.r, rtol=1e-12)
            np.testing.assert_allclose(g.g.values, ref.g.values, rtol=1e-12, atol=0)
            assert abs(g.attrs["dr"] - ref.attrs["dr"]) < 1e-9
        if loaded_from == "zenodo":
            record.close()
            no_network(monkeypatch)  # the second round reads the cache with the network gone


def test_a_record_without_our_files_lists_its_own_on_one_line(monkeypatch, cache):
    rec = Record({f"figure{k:02d}_panel_{p}.dat": b"1\n" for k in range(1, 20) for p in "ab"})
    point_pooch_at(monkeypatch, rec.api)
    try:
        with pytest.raises(LookupError) as err:
            data.load("profiles", source="zenodo", R=6, theta=25)
    finally:
        rec.close()
    msg = str(err.value)
    assert "phi_s_R6_theta25.csv is not in the Zenodo record" in msg and "figure01_panel_a.dat" in msg
    assert "\n" not in msg and "more)" in msg and len(msg) < 600, msg


# --- retries, deadlines and failing fast ---------------------------------------------------------------------


@pytest.mark.parametrize("where", ["api", "file"])
def test_503_twice_then_200_succeeds(record, where):
    path = f"/api/records/{RECORD}" if where == "api" else record.file_path("g_r_R6_Phi0.63.csv")
    record.fail[path] = [503, 503]
    t0 = time.monotonic()
    g = zenodo.from_record("rdf", {"R": 6, "Phi": 0.63})
    elapsed = time.monotonic() - t0
    assert [s for p, s in record.log if p == path] == [503, 503, 200]
    assert g.g.shape[0] == 2 and 1.5 <= elapsed < 3.0, elapsed  # waits 0.5 s and 1 s
    print(f"503, 503, 200 on the {where}: {elapsed:.2f} s")


def test_http_404_is_not_retried(record):
    path = record.file_path("g_r_R6_Phi0.63.csv")
    record.fail[path] = [404]
    with pytest.raises(ConnectionError, match="HTTP 404 after 1 attempt"):
        zenodo.from_record("rdf", {"R": 6, "Phi": 0.63})
    assert [s for p, s in record.log if p == path] == [404]


def test_connection_refused_fails_at_once(monkeypatch, cache):
    point_pooch_at(monkeypatch, f"http://127.0.0.1:{closed_port()}/api/records")
    t0 = time.monotonic()
    with pytest.raises(ConnectionError, match="ConnectionError after 1 attempt.*shipped in data/"):
        zenodo.fetch("phi_s_R6_theta25.csv", progressbar=False, deadline=60)
    elapsed = time.monotonic() - t0
    assert elapsed < 5, elapsed
    print(f"connection refused: {elapsed:.3f} s")


def test_dns_failure_fails_at_once(monkeypatch, cache):
    point_pooch_at(monkeypatch, "http://zenodo.invalid/api/records")  # .invalid never resolves (RFC 2606)
    t0 = time.monotonic()
    with pytest.raises(ConnectionError, match="after 1 attempt") as err:
        zenodo.fetch("phi_s_R6_theta25.csv", progressbar=False, deadline=60)
    elapsed = time.monotonic() - t0
    assert "resolve" in str(err.value.__cause__), err.value.__cause__
    assert elapsed < 5, elapsed
    print(f"DNS failure: {elapsed:.3f} s")


def test_a_record_that_never_answers_stops_at_the_deadline(record, cache):
    record.hang = True
    t0 = time.monotonic()
    with pytest.raises(ConnectionError, match=r"ReadTimeout after [3-9] attempt"):
        zenodo.fetch("phi_s_R6_theta25.csv", progressbar=False, timeout=0.5, deadline=2.5)
    elapsed = time.monotonic() - t0
    assert 2.4 <= elapsed < 3.0, elapsed
    assert len(record.log) >= 3  # retried, each attempt within what was left of the deadline
    assert not cache.exists() or not list(cache.iterdir())
    print(f"always timing out, deadline 2.5 s: stopped after {elapsed:.2f} s, {len(record.log)} attempts")


# --- the book's source switch: BIDISEG_SOURCE ---------------------------------------------------------------


def test_book_pages_read_the_record_when_bidiseg_source_is_zenodo(record, cache, monkeypatch):
    """graph.require_one (every book page) reads the record; what the record lacks comes from data/, marked,
    and the banner says so outside its dropdown."""
    monkeypatch.setenv("BIDISEG_SOURCE", "zenodo")
    prof = graph.require_one(graph.Need.of("profiles", R=6, theta=25), "mini")
    g = graph.require_one(graph.Need.of("rdf", R=6, Phi=0.63), "mini")
    assert {prof.attrs["loaded_from"], g.attrs["loaded_from"], prof.attrs["source"], g.attrs["source"]} == {"zenodo"}
    snap = graph.require_one(graph.Need.of("snapshots", R=6, theta=25, phibar=0.4), "mini")  # not a record dataset
    other = graph.require_one(graph.Need.of("profiles", R=6, theta=23), "mini")  # a dataset, not in this record
    assert (snap.attrs["source"], snap.attrs["loaded_from"]) == ("regenerated", "shipped")
    assert "holds no 'snapshots'" in snap.attrs["not_in_paper_record"]
    assert "phi_s_R6_theta23.csv is not in the Zenodo record" in other.attrs["not_in_paper_record"]
    text = str(getattr(report.banner(prof, snap), "data", report.banner(prof, snap)))
    head = text.split("<details>")[0]
    assert f"Data from the paper's archive, Zenodo doi:{zenodo.DOI}" in head and "**Not the paper's data:**" in head
    assert "u_R6_theta25.csv" in text
    found, absent = graph.available("fig09", "mini")
    assert [n.sel.get("long") for n, _ in found] == [None] and [n.sel.get("long") for n in absent] == [1]


def test_bidiseg_source_cache_builds_offline_and_never_falls_back_silently(record, cache, monkeypatch):
    monkeypatch.setenv("BIDISEG_SOURCE", "cache")
    need = graph.Need.of("profiles", R=6, theta=25)
    with pytest.raises(LookupError) as err:  # not fetched yet: an error, not the shipped data
        graph.require_one(need, "mini")
    assert "phi_s_R6_theta25.csv is not in the cache" in str(err.value.__cause__)
    zenodo.from_record("profiles", {"R": 6, "theta": 25})  # fetch once
    record.close()
    no_network(monkeypatch)
    ds = graph.require_one(need, "mini")
    assert (ds.attrs["source"], ds.attrs["loaded_from"]) == ("zenodo", "cache")


def test_bidiseg_source_zenodo_offline_fails_instead_of_using_the_shipped_data(monkeypatch, cache):
    point_pooch_at(monkeypatch, f"http://127.0.0.1:{closed_port()}/api/records")
    monkeypatch.setenv("BIDISEG_SOURCE", "zenodo")
    with pytest.raises(ConnectionError, match="cannot get the record's file list from Zenodo"):  # the page fails
        graph.require_one(graph.Need.of("profiles", R=6, theta=25), "mini")


def test_a_bad_bidiseg_source_is_named(monkeypatch):
    monkeypatch.setenv("BIDISEG_SOURCE", "zenodoo")
    with pytest.raises(ValueError, match="BIDISEG_SOURCE must be shipped, cache or zenodo, got 'zenodoo'"):
        data.load("profiles", R=6, theta=25, tier="mini")
