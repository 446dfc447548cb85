"""A Zenodo-like record on 127.0.0.1 for the tests, and the export of shipped datasets into the record's layout.

:class:`Record` serves the records API (``/api/records/<id>``, the JSON form Zenodo's InvenioRDM API answers:
``files`` with ``key``, ``checksum`` "md5:<hex>" and ``links.self``) and the files
(``/api/records/<id>/files/<name>/content``), with knobs: HTTP statuses to answer before serving a path, and a
hang that never answers.  :func:`point_pooch_at` redirects the two addresses bidiseg takes from pooch (the doi.org
resolution and Zenodo's API base URL) to it; everything else is the real code path.
"""

from __future__ import annotations

import hashlib
import http.server
import json
import threading

import numpy as np
import pooch

RECORD = "17910940"


class Record:
    """A record holding ``files`` (name -> bytes).  ``fail[path]`` is a list of HTTP statuses answered (one per
    request) before ``path`` is served; ``hang = True`` makes every request wait without answering until
    :meth:`close`.  ``log`` lists (path, status) of every request, "hang" for the unanswered ones."""

    def __init__(self, files: dict[str, bytes]):
        self.files = dict(files)
        self.fail: dict[str, list[int]] = {}
        self.hang = False
        self.log: list[tuple[str, int | str]] = []
        self._closing = threading.Event()
        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), self._handler())
        self.port = self.server.server_address[1]
        self.api = f"http://127.0.0.1:{self.port}/api/records"
        threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True).start()

    def file_path(self, name: str) -> str:
        return f"/api/records/{RECORD}/files/{name}/content"

    def _json(self) -> bytes:
        files = [{"key": k, "size": len(v), "checksum": "md5:" + hashlib.md5(v).hexdigest(),
                  "links": {"self": f"http://127.0.0.1:{self.port}{self.file_path(k)}"}} for k, v in self.files.items()]
        return json.dumps({"id": int(RECORD), "doi": f"10.5281/zenodo.{RECORD}", "files": files}).encode()

    def _answer(self, path: str) -> tuple[int, bytes]:
        if self.fail.get(path):
            return self.fail[path].pop(0), b"<html>Service Unavailable</html>"
        if path == f"/api/records/{RECORD}":
            return 200, self._json()
        name = path.removeprefix(f"/api/records/{RECORD}/files/").removesuffix("/content")
        return (200, self.files[name]) if name in self.files else (404, b"not found")

    def _handler(self):
        record = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def log_message(self, *a):
                pass

            def do_GET(self):
                if record.hang:
                    record.log.append((self.path, "hang"))
                    record._closing.wait(30)
                    return
                status, body = record._answer(self.path)
                record.log.append((self.path, status))
                self.send_response(status)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

        return Handler

    def close(self):
        self._closing.set()
        self.server.shutdown()
        self.server.server_close()


def point_pooch_at(monkeypatch, api: str) -> None:
    """doi.org resolves the paper's DOI to the record, and Zenodo's records API lives at ``api``."""
    monkeypatch.setattr(pooch.downloaders, "doi_to_url", lambda doi, **kw: f"https://zenodo.org/records/{RECORD}")
    monkeypatch.setattr(pooch.downloaders.ZenodoRepository, "base_api_url", api)


# --- shipped datasets in the record's layout (bidiseg.data.zenodo.LAYOUT) -----------------------------------


def _cell(v: float) -> str:
    return repr(float(v)) if np.isfinite(v) else ""  # 17 significant digits; a blank cell where there is no flow


def table_csv(first: str, coord, labels, rows) -> bytes:
    """``first,<label>,...`` then one line per coordinate value: the layout every record file is assumed to have."""
    lines = [",".join([first, *labels])]
    lines += [",".join([_cell(c), *(_cell(v) for v in row)]) for c, row in zip(coord, np.asarray(rows).T)]
    return ("\n".join(lines) + "\n").encode()


def export_profiles(ds) -> dict[str, bytes]:
    """A ``profiles`` dataset as the record's phi_s and u files."""
    tag = f"R{float(ds.attrs['R']):g}_theta{float(ds.attrs['theta']):g}"
    labels = [f"{float(pb):g}" for pb in ds.phibar.values]
    return {f"{var}_{tag}.csv": table_csv("z", ds.z.values, labels, ds[var].values) for var in ("phi_s", "u")}


def export_rdf(ds, Phi: float) -> dict[str, bytes]:
    """An ``rdf`` dataset as the record's g(r) file (one column per state)."""
    name = f"g_r_R{float(ds.attrs['R']):g}_Phi{Phi:g}.csv"
    return {name: table_csv("r", ds.r.values, [str(s) for s in ds.state.values], ds.g.values)}
