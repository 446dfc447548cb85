"""The data layer: schemas, atomic writes, the registry, and the Zenodo path against a mock record on 127.0.0.1.

The mock replaces exactly two constants of pooch (the doi.org resolution and Zenodo's API base URL),
because these machines have no internet; everything after that is pooch's own DOI code: the registry
is read from the record's API JSON (legacy form, with absolute download links to the mock), downloads go
through pooch's DOIDownloader with checksum verification.
"""

import hashlib
import http.server
import json
import threading
import time

import numpy as np
import pooch
import pytest
import xarray as xr

from bidiseg import data
from bidiseg.data import zenodo

RECORD = "17910940"


def profiles_ds(source="regenerated"):
    z = np.arange(0, 10.0, 0.5)
    pb = np.array([0.3, 0.7])
    ds = xr.Dataset(
        {"phi_s": (("phibar", "z"), np.full((2, len(z)), 0.5)), "Phi": (("phibar", "z"), np.full((2, len(z)), 0.6)),
         "u": (("phibar", "z"), np.ones((2, len(z)))), "h": ("phibar", [9.0, 9.0])},
        coords={"phibar": pb, "z": z},
        attrs={"R": 3.0, "theta": 25.0, "c": 2.4, "base_offset": 4.5, "source": source, "bidiseg_version": "test"},
    )
    if source == "regenerated":
        ds.attrs.update(scene="s", tier="smoke", lammps_version="x", deck_hash="d", seeds="[1]", ranks="[1]", threads="[1]")
    return ds


# --- schemas and the store ---------------------------------------------------------------------------


def test_round_trip_and_registry(tmp_path):
    p = data.save(profiles_ds(), "profiles", "smoke/profiles_R3_theta25.nc", {"R": 3, "theta": 25, "tier": "smoke"}, tmp_path)
    assert p.exists() and not list(tmp_path.rglob("*.tmp"))
    ds = data.load("profiles", R=3, theta=25, root=tmp_path)
    assert ds.attrs["loaded_from"] == "shipped" and ds["phi_s"].attrs["units"] == "1" and ds["z"].attrs["units"] == "d^s"
    assert data.verify(tmp_path) == [("smoke/profiles_R3_theta25.nc", True)]



def test_a_seed_twin_is_found_only_by_its_seed(tmp_path):
    """A second seed's file must never stand in for the seed-1 run (it once did: the t_c null compared a run with
    itself); a selection matching two files is refused, naming them and what tells them apart."""
    a, b = profiles_ds(), profiles_ds()
    b["phi_s"][:] = 0.25
    sel = {"R": 3, "theta": 25, "tier": "smoke"}
    data.save(b, "profiles", "smoke/p_a_seed2.nc", {**sel, "seed": 2}, tmp_path)  # registered (and sorted) first
    data.save(a, "profiles", "smoke/p_seed1.nc", sel, tmp_path)
    assert float(data.load("profiles", root=tmp_path, **sel)["phi_s"][0, 0]) == 0.5
    assert float(data.load("profiles", root=tmp_path, seed=1, **sel)["phi_s"][0, 0]) == 0.5
    assert float(data.load("profiles", root=tmp_path, seed=2, **sel)["phi_s"][0, 0]) == 0.25
    data.save(a, "profiles", "smoke/p_theta_other.nc", {"R": 3, "theta": 27, "tier": "smoke"}, tmp_path)
    with pytest.raises(ValueError, match=r"2 files in the archive match .*p_seed1.nc.*p_theta_other.nc.*\(theta\)"):
        data.load("profiles", root=tmp_path, R=3, tier="smoke")

@pytest.mark.parametrize(
    "mutate,msg",
    [
        (lambda ds: ds.drop_vars("u"), "missing variable 'u'"),
        (lambda ds: ds.assign(h=("z", np.zeros(20))), "variable 'h' has dims"),
        (lambda ds: ds.drop_attrs() if hasattr(ds, "drop_attrs") else ds.assign_attrs(source="zenodo"), "attribute"),
    ],
)
def test_schema_violations_name_the_variable(tmp_path, mutate, msg):
    with pytest.raises(data.SchemaError, match=msg):
        data.write_dataset(mutate(profiles_ds()), "profiles", tmp_path / "x.nc")
    assert not list(tmp_path.iterdir())  # nothing left behind


def test_wrong_units_on_load_are_rejected(tmp_path):
    path = data.write_dataset(profiles_ds(), "profiles", tmp_path / "p.nc")
    ds = xr.load_dataset(path, engine="h5netcdf")
    ds["u"].attrs["units"] = "m/s"
    ds.to_netcdf(tmp_path / "bad.nc", engine="h5netcdf")
    with pytest.raises(data.SchemaError, match="'u' has units 'm/s'"):
        data.read_dataset(tmp_path / "bad.nc", "profiles")


def test_regenerated_data_must_carry_provenance(tmp_path):
    ds = profiles_ds()
    del ds.attrs["deck_hash"]
    with pytest.raises(data.SchemaError, match="deck_hash"):
        data.write_dataset(ds, "profiles", tmp_path / "p.nc")


def test_corrupt_file_is_detected(tmp_path):
    data.save(profiles_ds(), "profiles", "a.nc", {"R": 3, "theta": 25, "tier": "smoke"}, tmp_path)
    with open(tmp_path / "a.nc", "r+b") as fh:
        fh.seek(200)
        fh.write(b"\x00garbage")
    with pytest.raises(data.HashMismatchError, match="does not match the registry"):
        data.load("profiles", R=3, theta=25, root=tmp_path)
    assert data.verify(tmp_path) == [("a.nc", False)]


# --- the Zenodo path, against a mock record -------------------------------------------------------------


def csv_bytes():
    z = np.arange(0.0, 20.0, 1.0)
    rows = ["z,0.3,0.7"] + [f"{zz},{0.3 + 0.01 * i},{0.7 - 0.01 * i}" for i, zz in enumerate(z)]
    return ("\n".join(rows) + "\n").encode()


class Mock:
    """A Zenodo-like record served on 127.0.0.1: the API JSON and the files, with knobs for failures."""

    def __init__(self):
        self.files = {"phi_s_R6_theta25.csv": csv_bytes()}
        self.checksums = {}
        self.truncate = False
        self.hang = False
        mock = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def log_message(self, *a):
                pass

            def do_GET(self):
                if mock.hang:
                    time.sleep(30)
                    return
                port = self.server.server_address[1]
                if self.path.startswith(f"/api/records/{RECORD}"):
                    files = [{"key": k, "checksum": mock.checksums.get(k, "md5:" + hashlib.md5(v).hexdigest()),
                              "links": {"self": f"http://127.0.0.1:{port}/files/{k}"}} for k, v in mock.files.items()]
                    body = json.dumps({"id": int(RECORD), "files": files}).encode()
                elif self.path.startswith("/files/"):
                    body = mock.files.get(self.path.split("/")[-1])
                    if body is None:
                        self.send_error(404)
                        return
                else:
                    self.send_error(404)
                    return
                self.send_response(200)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body[: len(body) // 2] if (mock.truncate and self.path.startswith("/files/")) else body)

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.port = self.server.server_address[1]
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self):
        self.server.shutdown()


@pytest.fixture
def mock_zenodo(monkeypatch, tmp_path):
    m = Mock()
    monkeypatch.setattr(pooch.downloaders, "doi_to_url", lambda doi, **kw: f"https://zenodo.org/records/{RECORD}")
    monkeypatch.setattr(pooch.downloaders.ZenodoRepository, "base_api_url", f"http://127.0.0.1:{m.port}/api/records")
    monkeypatch.setenv("BIDISEG_DATA_DIR", str(tmp_path / "cache"))
    yield m
    m.close()


def test_fetch_from_the_mock_record_and_convert(mock_zenodo, tmp_path):
    empty_archive = tmp_path / "archive"
    empty_archive.mkdir()
    ds = data.load("profiles", R=6, theta=25, root=empty_archive)
    assert ds.attrs["loaded_from"] == "zenodo" and ds.attrs["source"] == "zenodo"
    np.testing.assert_allclose(ds["phi_s"].sel(phibar=0.3).values[:3], [0.3, 0.31, 0.32])
    assert (tmp_path / "cache" / "phi_s_R6_theta25.csv").exists()


def test_hash_mismatch_is_rejected_and_the_cached_file_kept(mock_zenodo, tmp_path):
    good = zenodo.fetch("phi_s_R6_theta25.csv", progressbar=False)
    before = good.read_bytes()
    mock_zenodo.files["phi_s_R6_theta25.csv"] = b"z,0.3\n1,2\n"  # the server now serves other bytes ...
    mock_zenodo.checksums["phi_s_R6_theta25.csv"] = "md5:" + hashlib.md5(b"something else").hexdigest()  # ... and a wrong sum
    with pytest.raises(ValueError, match="hash"):
        zenodo.fetch("phi_s_R6_theta25.csv", progressbar=False)
    assert good.read_bytes() == before
    assert sorted(p.name for p in (tmp_path / "cache").iterdir()) == ["phi_s_R6_theta25.csv"]


def test_truncated_download_leaves_no_partial_file(mock_zenodo, tmp_path):
    mock_zenodo.truncate = True
    with pytest.raises(Exception):  # noqa: B017 - requests raises ChunkedEncodingError/ConnectionError
        zenodo.fetch("phi_s_R6_theta25.csv", progressbar=False)
    cache = tmp_path / "cache"
    assert not cache.exists() or list(cache.iterdir()) == []


def test_a_file_the_record_lacks_is_named(mock_zenodo):
    with pytest.raises(FileNotFoundError, match="phi_s_R3_theta25.csv"):
        zenodo.fetch("phi_s_R3_theta25.csv", progressbar=False)


def test_unreachable_host_fails_fast_with_advice(monkeypatch, tmp_path):
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now: connection refused
    monkeypatch.setattr(pooch.downloaders, "doi_to_url", lambda doi, **kw: f"https://zenodo.org/records/{RECORD}")
    monkeypatch.setattr(pooch.downloaders.ZenodoRepository, "base_api_url", f"http://127.0.0.1:{port}/api/records")
    monkeypatch.setenv("BIDISEG_DATA_DIR", str(tmp_path / "cache"))
    t0 = time.monotonic()
    with pytest.raises(ConnectionError, match="shipped in data/"):
        zenodo.fetch("phi_s_R6_theta25.csv", progressbar=False)
    assert time.monotonic() - t0 < 5


def test_a_host_that_never_answers_times_out_within_5s(mock_zenodo):
    mock_zenodo.hang = True
    t0 = time.monotonic()
    with pytest.raises(ConnectionError, match="regenerate"):
        zenodo.fetch("phi_s_R6_theta25.csv", progressbar=False, timeout=2.0)
    assert time.monotonic() - t0 < 5


def test_real_dns_failure_is_reported_not_hung(monkeypatch, tmp_path):
    """No network here: the real doi.org lookup fails at once; the error says what to do."""
    monkeypatch.setenv("BIDISEG_DATA_DIR", str(tmp_path / "cache"))
    t0 = time.monotonic()
    with pytest.raises(ConnectionError, match="shipped in data/"):
        zenodo.fetch("phi_s_R6_theta25.csv", progressbar=False)
    assert time.monotonic() - t0 < 5


def test_a_pinned_hash_is_what_a_download_must_match(mock_zenodo, monkeypatch, tmp_path):
    """zenodo.KNOWN_HASHES overrides the record's checksum: a record serving other bytes is refused, no file kept."""
    monkeypatch.setattr(zenodo, "KNOWN_HASHES", {"phi_s_R6_theta25.csv": "md5:" + hashlib.md5(b"the pinned bytes").hexdigest()})
    with pytest.raises(ValueError, match="hash"):
        zenodo.fetch("phi_s_R6_theta25.csv", progressbar=False)
    cache = tmp_path / "cache"
    assert not cache.exists() or list(cache.iterdir()) == []
    monkeypatch.setattr(zenodo, "KNOWN_HASHES", {"phi_s_R6_theta25.csv": "md5:" + hashlib.md5(csv_bytes()).hexdigest()})
    assert zenodo.fetch("phi_s_R6_theta25.csv", progressbar=False).read_bytes() == csv_bytes()


def test_source_zenodo_still_asks_the_record_when_cached(mock_zenodo, tmp_path):
    empty_archive = tmp_path / "archive"
    empty_archive.mkdir()
    zenodo.fetch("phi_s_R6_theta25.csv", progressbar=False)
    assert data.load("profiles", source="zenodo", root=empty_archive, R=6, theta=25).attrs["loaded_from"] == "zenodo"
    assert data.load("profiles", source="auto", root=empty_archive, R=6, theta=25).attrs["loaded_from"] == "cache"


def test_export_refuses_an_unknown_dataset_and_bad_selectors(tmp_path, capsys):
    from bidiseg import cli

    for argv, words in ((["data", "export", "bogus", "--to", str(tmp_path / "x.csv")], "unknown dataset 'bogus'"),
                        (["data", "export", "profiles", "--select", "{R:6}", "--to", str(tmp_path / "x.csv")], "not JSON"),
                        (["data", "export", "profiles", "--select", "[6]", "--to", str(tmp_path / "x.csv")], "JSON object")):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert words in err and err.count("\n") == 1
    assert not list(tmp_path.iterdir())
