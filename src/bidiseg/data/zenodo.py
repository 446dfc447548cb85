"""The paper's archive on Zenodo (doi 10.5281/zenodo.17910940), fetched with pooch's DOI support.

The registry (file names and checksums) is read from the record through pooch's Zenodo repository
class, with a 5 s timeout on every request; downloads go to a temporary file that replaces the cached
copy only after its checksum matches, so a bad or truncated download never leaves a partial file.
A file already in the cache is read by :func:`cached` without any network access, checked against
``KNOWN_HASHES`` when its checksum is pinned there.

Expected layout (unverified here: these machines have no internet).  The loader names each file it needs
and fails with that name when the record differs:
``phi_s_R{R}_theta{theta}.csv``: first column z (d^s), then one column per phibar, header ``z,0.1,0.2,...``.
"""

from __future__ import annotations

import os
import socket
from pathlib import Path

import numpy as np
import xarray as xr

from .. import __version__
from .store import HashMismatchError

DOI = "10.5281/zenodo.17910940"
TIMEOUT = 5.0
#: pinned checksums of the record's files (pooch form, "md5:<hex>" as the record's API lists them): a cached
#: copy is verified against them offline, and a download must match them.  Empty until read from the record
#: (these machines have no internet); a file not listed here is checked against the record when downloaded only.
KNOWN_HASHES: dict[str, str] = {}
HINT = ("use the archive shipped in data/ (`bidiseg data list`) or regenerate the data with LAMMPS "
        "(`bidiseg regenerate SCENE --tier laptop`)")


def cache_dir() -> Path:
    if os.environ.get("BIDISEG_DATA_DIR"):
        return Path(os.environ["BIDISEG_DATA_DIR"])
    import pooch  # imported lazily: pooch pulls in tqdm.auto, which warns inside notebooks

    return Path(pooch.os_cache("bidiseg"))


def expected_file(name: str, R: float, theta: float) -> str:
    if name != "profiles":
        raise LookupError(f"the Zenodo loader knows no layout for dataset {name!r} (only 'profiles' so far)")
    return f"phi_s_R{R:g}_theta{theta:g}.csv"


def cached(fname: str) -> Path | None:
    """The cached copy of ``fname`` (no network access), or None if there is none.

    Raises HashMismatchError if ``KNOWN_HASHES`` pins a checksum the copy does not match."""
    import pooch

    path = cache_dir() / fname
    if not path.is_file():
        return None
    known = KNOWN_HASHES.get(fname)
    if known is not None and not pooch.hashes.hash_matches(str(path), known):
        algorithm = known.split(":")[0] if ":" in known else "sha256"
        raise HashMismatchError(f"{path}: {algorithm} {pooch.file_hash(str(path), alg=algorithm)} does not match the "
                                f"known hash {known}; delete it, or load with source='zenodo' to download it again")
    return path


def fetch(fname: str, progressbar: bool = True, timeout: float = TIMEOUT) -> Path:
    """Download one file of the record (or take it from the cache after checking the record), checksum-verified
    against ``KNOWN_HASHES`` if pinned there, else against the record."""
    import pooch
    import requests

    p = pooch.create(path=cache_dir(), base_url=f"doi:{DOI}/", registry=None, retry_if_failed=0)
    old = socket.getdefaulttimeout()
    socket.setdefaulttimeout(timeout)
    try:
        repo = pooch.downloaders.doi_to_repository(DOI, timeout=timeout)
        repo.populate_registry(p)
        if fname not in p.registry:
            raise FileNotFoundError(f"Zenodo record doi:{DOI} has no file {fname!r} (it holds {sorted(p.registry)}); "
                                    "the archive layout differs from what bidiseg.data.zenodo expects")
        p.registry[fname] = KNOWN_HASHES.get(fname, p.registry[fname])
        return Path(p.fetch(fname, downloader=pooch.DOIDownloader(progressbar=progressbar, timeout=timeout)))
    except (TimeoutError, requests.exceptions.ConnectionError, requests.exceptions.Timeout) as err:
        raise ConnectionError(f"cannot reach Zenodo (doi:{DOI}): {err.__class__.__name__}; {HINT}") from err
    finally:
        socket.setdefaulttimeout(old)


def to_profiles(path: Path, R: float, theta: float) -> xr.Dataset:
    """Convert the expected CSV into the ``profiles`` schema (phi_s only: Phi, u absent from the file are NaN)."""
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    if header[0] != "z" or len(header) < 2:
        raise ValueError(f"{path.name}: expected a header 'z,<phibar>,...', got {header[:3]}")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    z, phi = data[:, 0], data[:, 1:].T
    phibar = np.array([float(h) for h in header[1:]])
    h = np.array([z[np.isfinite(p)].max() for p in phi])
    nan = np.full_like(phi, np.nan)
    return xr.Dataset(
        {"phi_s": (("phibar", "z"), phi), "Phi": (("phibar", "z"), nan), "u": (("phibar", "z"), nan),
         "h": ("phibar", h)},
        coords={"phibar": phibar, "z": z},
        attrs={"R": R, "theta": theta, "c": 0.8 * R, "base_offset": 1.5 * R, "source": "zenodo",
               "doi": DOI, "zenodo_file": path.name, "bidiseg_version": __version__},
    )
