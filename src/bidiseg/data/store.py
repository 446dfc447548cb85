"""Reading and writing archive files: atomic netCDF writes, sha256 registry, verified reads."""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
from collections.abc import Iterator
from pathlib import Path

import xarray as xr

from ..cbook import sha256
from .schema import annotate, validate

__all__ = ["HashMismatchError", "Registry", "write_dataset", "read_dataset", "FLAG_SELECTORS",
           "DEFAULT_SELECTORS"]

#: selectors that mark a different kind of run of the same (R, Phi or phibar): an entry carrying one is found only
#: when it is asked for (the long Lees-Edwards box, a single intruder)
FLAG_SELECTORS = ("long", "intruder")

#: selectors with a default value: an entry that does not carry one has the default, and so has a query that
#: does not give it (a run's placement seed is 1 unless named, as in its scene key), so a second seed's file is
#: found only when its seed is asked for
DEFAULT_SELECTORS = {"seed": 1}


class HashMismatchError(ValueError):
    """A file's sha256 differs from the registry's."""


def write_dataset(ds: xr.Dataset, name: str, path: Path) -> Path:
    """Validate against the schema and write netCDF4 (h5netcdf) atomically: temp file, fsync, rename.

    Parameters
    ----------
    ds : xarray.Dataset
        The dataset (annotated with the schema's units first).
    name : str
        Its schema.
    path : Path
        The file; its directory is made if absent.

    Returns
    -------
    Path
        ``path``.
    """
    ds = validate(annotate(ds, name), name)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        ds.to_netcdf(tmp, engine="h5netcdf", invalid_netcdf=False)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_dataset(path: Path, name: str, expected_sha256: str | None = None) -> xr.Dataset:
    """Read a file, checking its hash (if given) before parsing and its schema after.

    Parameters
    ----------
    path : Path
        A netCDF file.
    name : str
        Its schema.
    expected_sha256 : str, optional
        The registry's hash of the file.

    Returns
    -------
    xarray.Dataset
        The dataset, loaded into memory.

    Raises
    ------
    HashMismatchError
        If the file's hash differs from ``expected_sha256``.
    ValueError
        If the file is not readable netCDF (a :class:`~bidiseg.data.schema.SchemaError` if it does not match).
    """
    path = Path(path)
    if expected_sha256 is not None:
        got = sha256(path)
        if got != expected_sha256:
            raise HashMismatchError(f"{path}: sha256 {got} does not match the registry ({expected_sha256}); "
                               "the file is corrupt or was changed: restore it or run `bidiseg data verify`")
    try:
        ds = xr.load_dataset(path, engine="h5netcdf")
    except OSError as err:
        raise ValueError(f"{path}: not a readable netCDF file ({err})") from err
    return validate(ds, name)


class Registry:
    """``data/registry.txt`` (pooch format: ``file sha256:hex``) and ``data/index.json`` (what each file holds).

    Parameters
    ----------
    root : Path
        The archive directory.
    """

    def __init__(self, root: Path):
        self.root = Path(root)
        self.reg_path = self.root / "registry.txt"
        self.index_path = self.root / "index.json"

    def hashes(self) -> dict[str, str]:
        """File -> sha256 hex of every registered file (empty without a registry)."""
        if not self.reg_path.exists():
            return {}
        out = {}
        for line in self.reg_path.read_text().splitlines():
            if line.strip() and not line.startswith("#"):
                f, h = line.split()
                out[f] = h.split(":", 1)[1]
        return out

    def entries(self) -> list[dict]:
        """The index: one dict per file (``file``, ``dataset``, ``selectors``, ``source``, ``key``)."""
        return json.loads(self.index_path.read_text()) if self.index_path.exists() else []

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """An exclusive lock on the registry and index (``.registry.lock``): every read-modify-write of them
        holds it, so processes saving into one archive never lose each other's entries."""
        self.root.mkdir(parents=True, exist_ok=True)
        with open(self.root / ".registry.lock", "a") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)

    def _write(self, hashes: dict[str, str], entries: list[dict]) -> None:
        entries.sort(key=lambda e: e["file"])
        _atomic_text(self.reg_path, "".join(f"{f} sha256:{h}\n" for f, h in sorted(hashes.items())))
        _atomic_text(self.index_path, json.dumps(entries, indent=1) + "\n")

    def add(self, rel: str, name: str, selectors: dict, source: str, key: str | None = None) -> None:
        """Register ``rel`` (hash, dataset, selectors, source; ``key`` = its build-graph product key).  A file
        re-registered without a key loses its old one (it is no longer that product)."""
        with self.lock():
            hashes = self.hashes()
            hashes[rel] = sha256(self.root / rel)
            entries = [e for e in self.entries() if e["file"] != rel]
            entry = {"file": rel, "dataset": name, "selectors": selectors, "source": source}
            if key is not None:
                entry["key"] = key
            entries.append(entry)
            self._write(hashes, entries)

    def set_key(self, rel: str, key: str) -> None:
        """Record the product key of a registered file."""
        with self.lock():
            entries = self.entries()
            hit = [e for e in entries if e["file"] == rel]
            if not hit:
                raise LookupError(f"{rel} is not registered in {self.index_path}")
            hit[0]["key"] = key
            self._write(self.hashes(), entries)

    def find(self, name: str, selectors: dict) -> list[dict]:
        """The index entries of dataset ``name`` matching ``selectors`` (numbers compared to 1e-9; a flag such as
        ``long`` or ``intruder`` must agree; a :data:`DEFAULT_SELECTORS` key absent on either side takes its
        default)."""

        def match(e: dict) -> bool:
            flags_agree = all(bool(e["selectors"].get(f)) == bool(selectors.get(f)) for f in FLAG_SELECTORS)
            defaults_agree = all(_same(e["selectors"].get(k, d), d if selectors.get(k) is None else selectors[k])
                                 for k, d in DEFAULT_SELECTORS.items())
            return e["dataset"] == name and flags_agree and defaults_agree and all(
                _same(e["selectors"].get(k), v) for k, v in selectors.items()
                if v is not None and k not in DEFAULT_SELECTORS
            )

        return [e for e in self.entries() if match(e)]


def _same(a, b) -> bool:
    try:
        return abs(float(a) - float(b)) < 1e-9
    except (TypeError, ValueError):
        return a == b


def _atomic_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
