"""The paper's archive on Zenodo (doi 10.5281/zenodo.17910940): which of its files make which dataset, and fetching them.

The paper's data-availability statement: "The coarse-grained small-particle concentration phi^s, velocity u and
RDF g(r) obtained from DEM simulations and used to create plots in this paper are archived at Zenodo".  So the
record holds three kinds of data, and :data:`LAYOUT` says how each becomes one of our datasets:

========  =========  ===============================  =====================================================
dataset   fills      record file (pattern)            columns (first row a header)
========  =========  ===============================  =====================================================
profiles  ``phi_s``  ``phi_s_R{R}_theta{theta}.csv``  ``z,<phibar>,<phibar>,...``: z, then phi^s per run
profiles  ``u``      ``u_R{R}_theta{theta}.csv``      ``z,<phibar>,...``: z, then u per run (optional part)
rdf       ``g``      ``g_r_R{R}_Phi{Phi}.csv``        ``r,<state>,<state>,...``: r, then g(r) per state
========  =========  ===============================  =====================================================

**Assumed, not read from the record** (these machines have no internet): the file names, the CSV layout, and
the units -- lengths z and r in d^s, u in (g d^s)^(1/2), z measured from the top of the rough base as in figure 2,
a blank or ``nan`` cell where the flow has no grains.  ``{R}``, ``{theta}`` and ``{Phi}`` match any decimal
number (``R6`` and ``R6.0`` both match R = 6), names are matched case-insensitively.  When the real record
differs, the loader's error lists the record's files, and only the patterns (or a converter) here need editing.
The record has no total solids fraction Phi(z) (NaN in ``profiles``), and the free-surface height h is taken as
the highest z where phi^s is given.

Network: every request has a connect timeout of :data:`CONNECT_TIMEOUT` and a read timeout of ``timeout``
(default :data:`TIMEOUT`).  Timeouts and HTTP 5xx answers are retried with exponential backoff
(:data:`BACKOFF`, doubled after each failure) until the total deadline (default 2 x ``timeout``); connection
refused, DNS failure and HTTP 4xx fail at once.  Downloads go to a temporary file that replaces the cached copy
only after its checksum matches the record's (or :data:`KNOWN_HASHES`), so a bad download never leaves a partial
file.  A file already in the cache is read by :func:`cached` without any network access.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from .. import __version__, paper
from .store import FLAG_SELECTORS, HashMismatchError

__all__ = ["DOI", "TIMEOUT", "CONNECT_TIMEOUT", "BACKOFF", "KNOWN_HASHES", "HINT", "LAYOUT", "ASSEMBLE",
           "NotInRecordError", "Part", "profile_csv", "rdf_csv", "parts", "record_selectors", "listing", "locate",
           "assemble", "cache_dir", "cached_files", "cached", "from_cache", "with_retries", "record", "fetch",
           "from_record"]

#: the paper's Zenodo record
DOI = "10.5281/zenodo.17910940"
#: s, the read timeout of one request
TIMEOUT = 5.0
#: s: an unreachable host fails within this, without retries
CONNECT_TIMEOUT = 3.0
#: s, the first wait before a retry; doubled after each failed attempt
BACKOFF = 0.5
#: pinned checksums of the record's files (pooch form, "md5:<hex>" as the record's API lists them): a cached
#: copy is verified against them offline, and a download must match them.  Empty until read from the record
#: (these machines have no internet); a file not listed here is checked against the record when downloaded only.
KNOWN_HASHES: dict[str, str] = {}
#: what to do instead, appended to every network error
HINT = ("use the archive shipped in data/ (`bidiseg data list`) or regenerate the data with LAMMPS "
        "(`bidiseg regenerate SCENE --tier mini`)")


class NotInRecordError(FileNotFoundError, LookupError):
    """The paper's record (as described by :data:`LAYOUT`) holds no such file or dataset."""


# --- the layout --------------------------------------------------------------------------------------------


def _table(path: Path, first: str) -> tuple[np.ndarray, list[str], np.ndarray]:
    """A CSV file ``first,<label>,<label>,...``: the first column, the labels, and one row of values per label."""
    with open(path) as fh:
        header = [h.strip() for h in fh.readline().strip().split(",")]
    if header[0].lower() != first or len(header) < 2:
        raise ValueError(f"{path.name}: expected a header '{first},<label>,...', got {','.join(header[:3])!r}")
    values = np.genfromtxt(path, delimiter=",", skip_header=1, ndmin=2)  # blank cells and 'nan' -> NaN
    if values.shape[1] != len(header):
        raise ValueError(f"{path.name}: {values.shape[1]} columns but {len(header)} header labels")
    return values[:, 0], header[1:], values[:, 1:].T


def profile_csv(path: Path, variable: str) -> xr.DataArray:
    """``z,<phibar>,...`` -> ``variable`` (phibar, z): phi^s or u of each run against the height z.

    Parameters
    ----------
    path : Path
        The CSV file.
    variable : str
        The name of the array.

    Returns
    -------
    xarray.DataArray
        Dims (phibar, z).
    """
    z, labels, values = _table(path, "z")
    try:
        phibar = [float(lab) for lab in labels]
    except ValueError as err:
        raise ValueError(f"{path.name}: the header after 'z' must be phibar values, got {labels[:3]}") from err
    return xr.DataArray(values, dims=("phibar", "z"), coords={"phibar": phibar, "z": z}, name=variable)


def rdf_csv(path: Path, variable: str) -> xr.DataArray:
    """``r,<state>,...`` -> ``g`` (state, r): one g(r) per state (e.g. the strain window it averages).

    Parameters
    ----------
    path : Path
        The CSV file.
    variable : str
        The name of the array.

    Returns
    -------
    xarray.DataArray
        Dims (state, r).
    """
    r, labels, values = _table(path, "r")
    return xr.DataArray(values, dims=("state", "r"), coords={"state": labels, "r": r}, name=variable)


@dataclass(frozen=True)
class Part:
    """One kind of record file: the dataset and variable it fills, its name pattern, its converter.

    Attributes
    ----------
    dataset : str
        The dataset the file fills.
    variable : str
        The variable of it the file fills.
    pattern : str
        The file name; ``{name}`` stands for a selector's number.
    convert : callable
        ``convert(path, variable)`` -> xarray.DataArray.
    required : bool
        Whether the dataset needs this file.
    """

    dataset: str
    variable: str
    pattern: str  # a file name; {name} stands for a selector's number
    convert: Callable[[Path, str], xr.DataArray]
    required: bool = True

    @property
    def keys(self) -> list[str]:
        """The selectors the pattern names, in order."""
        return re.findall(r"{(\w+)}", self.pattern)

    def name_for(self, selectors: dict) -> str:
        """The file name the pattern gives for these selectors (for messages)."""
        return self.pattern.format(**{k: f"{float(selectors[k]):g}" for k in self.keys})

    def matches(self, fname: str, selectors: dict) -> bool:
        """Whether a record file name fits the pattern with numbers equal to the selectors'."""
        regex = "".join(f"(?P<{p}>[0-9]+(?:\\.[0-9]*)?)" if i % 2 else re.escape(p)
                        for i, p in enumerate(re.split(r"{(\w+)}", self.pattern)))
        m = re.fullmatch(regex, Path(fname).name, flags=re.IGNORECASE)
        return m is not None and all(abs(float(m[k]) - float(selectors[k])) < 1e-9 for k in self.keys)


#: the record's files, by the dataset they fill (assumed: see the module's description)
LAYOUT: tuple[Part, ...] = (
    Part("profiles", "phi_s", "phi_s_R{R}_theta{theta}.csv", profile_csv),
    Part("profiles", "u", "u_R{R}_theta{theta}.csv", profile_csv, required=False),
    Part("rdf", "g", "g_r_R{R}_Phi{Phi}.csv", rdf_csv),
)


def parts(name: str) -> list[Part]:
    """The parts of dataset ``name`` in the record.

    Parameters
    ----------
    name : str
        A dataset.

    Returns
    -------
    list of Part
        Its parts in :data:`LAYOUT`.

    Raises
    ------
    NotInRecordError
        If the record holds no such dataset.
    """
    found = [p for p in LAYOUT if p.dataset == name]
    if not found:
        raise NotInRecordError(f"the paper's Zenodo record holds no {name!r} data (its layout, "
                               f"bidiseg.data.zenodo.LAYOUT, has {', '.join(sorted({p.dataset for p in LAYOUT}))})")
    return found


def record_selectors(name: str, selectors: dict) -> dict:
    """The selectors the record files ``name`` by; ``tier`` (ours, not the paper's) is dropped.

    Parameters
    ----------
    name : str
        A dataset of the record.
    selectors : dict
        The caller's selectors.

    Returns
    -------
    dict
        The selectors of the record's file names.

    Raises
    ------
    NotInRecordError
        For a flag such as ``long=1`` (a bidiseg box, not the paper's) or a selector the layout lacks.
    TypeError
        Naming a selector the layout needs and the call did not give.
    """
    keys = parts(name)[0].keys
    out = {}
    for k, v in selectors.items():
        if k == "tier" or v is None or (k in FLAG_SELECTORS and not v):
            continue
        if k not in keys:
            raise NotInRecordError(f"the paper's Zenodo record files {name} by {', '.join(keys)} only: "
                                   f"it has no {name} for {k}={v!r}")
        out[k] = v
    missing = [k for k in keys if k not in out]
    if missing:
        raise TypeError(f"{name} from the paper's record needs selector(s) {', '.join(missing)}=")
    return out


def listing(names: Iterable[str], limit: int = 240) -> str:
    """File names on one line, cut after about ``limit`` characters with a count of the rest.

    Parameters
    ----------
    names : iterable of str
        File names.
    limit : int
        About how many characters to show.

    Returns
    -------
    str
        The sorted names, comma-separated.
    """
    names = sorted(names)
    shown, size = [], 0
    for n in names:
        if shown and size + len(n) > limit:
            break
        shown.append(n)
        size += len(n) + 2
    rest = len(names) - len(shown)
    return (", ".join(shown) or "no files") + (f", ... (+{rest} more)" if rest else "")


def locate(name: str, selectors: dict, names: Iterable[str], where: str) -> dict[Part, str]:
    """The files among ``names`` that make dataset ``name`` at ``selectors``: {part: file name}.

    Parameters
    ----------
    name : str
        A dataset of the record.
    selectors : dict
        Its selectors.
    names : iterable of str
        The file names available.
    where : str
        Where they are, for messages.

    Returns
    -------
    dict
        Part -> file name.

    Raises
    ------
    NotInRecordError
        Naming the expected file and listing ``names``, when a required part has no match.
    ValueError
        When two files match one part.
    """
    names = list(names)
    sel = record_selectors(name, selectors)
    found = {}
    for part in parts(name):
        hits = [n for n in names if part.matches(n, sel)]
        if len(hits) > 1:
            raise ValueError(f"{where}: several files match {part.pattern!r} for {sel}: {listing(hits)}")
        if hits:
            found[part] = hits[0]
        elif part.required:
            raise NotInRecordError(f"{part.name_for(sel)} is not in {where} (no file matches {part.pattern!r}; "
                                   f"it holds {listing(names)})")
    return found


# --- assembling our datasets -------------------------------------------------------------------------------


def _profiles(arrays: dict[str, xr.DataArray], sel: dict) -> xr.Dataset:
    phi = arrays["phi_s"]
    u = arrays.get("u")
    if u is not None and not (np.array_equal(u.z, phi.z) and np.allclose(u.phibar, phi.phibar)):
        raise ValueError("the record's u file has other z or phibar values than its phi_s file")
    nan = xr.full_like(phi, np.nan)
    h = [float(phi.z[np.isfinite(p)].max()) if np.isfinite(p).any() else np.nan for p in phi.values]
    R, theta = float(sel["R"]), float(sel["theta"])
    return xr.Dataset({"phi_s": phi, "u": nan if u is None else u.assign_coords(phibar=phi.phibar), "Phi": nan,
                       "h": ("phibar", h)},
                      attrs={"R": R, "theta": theta, "c": paper.c_broad(R), "base_offset": 1.5 * R})


def _rdf(arrays: dict[str, xr.DataArray], sel: dict) -> xr.Dataset:
    g = arrays["g"]
    return xr.Dataset({"g": g}, attrs={"R": float(sel["R"]), "Phi": float(sel["Phi"]),
                                       "dr": float(np.median(np.diff(g.r.values))),
                                       "n_snapshots": 29, "window": "14/gammadot before each state (paper, section 3.2)"})


#: dataset -> the function that assembles it from its record files' arrays
ASSEMBLE: dict[str, Callable[[dict[str, xr.DataArray], dict], xr.Dataset]] = {"profiles": _profiles, "rdf": _rdf}


def assemble(name: str, files: dict[Part, Path], selectors: dict) -> xr.Dataset:
    """Our dataset ``name`` from its record files (schema attributes set; validation is the caller's).

    Parameters
    ----------
    name : str
        A dataset of the record.
    files : dict
        Part -> local path of its file.
    selectors : dict
        The dataset's selectors.

    Returns
    -------
    xarray.Dataset
        With ``source="zenodo"`` and the record's DOI.
    """
    sel = record_selectors(name, selectors)
    arrays = {part.variable: part.convert(Path(path), part.variable) for part, path in files.items()}
    ds = ASSEMBLE[name](arrays, sel)
    absent = [p.variable for p in parts(name) if p not in files]
    ds.attrs.update(source="zenodo", doi=DOI, zenodo_file=", ".join(Path(p).name for p in files.values()),
                    bidiseg_version=__version__)
    if name == "profiles":
        absent.append("Phi")
    if absent:
        ds.attrs["absent_from_record"] = ", ".join(absent)
    return ds


# --- the cache ---------------------------------------------------------------------------------------------


def _pooch():
    import warnings

    with warnings.catch_warnings():  # pooch imports tqdm.auto, which may warn inside notebooks
        warnings.simplefilter("ignore")
        import pooch
    return pooch


def cache_dir() -> Path:
    """The local cache of the record's files.

    Returns
    -------
    Path
        ``BIDISEG_DATA_DIR``, else pooch's ``os_cache("bidiseg")``.
    """
    if os.environ.get("BIDISEG_DATA_DIR"):
        return Path(os.environ["BIDISEG_DATA_DIR"])
    return Path(_pooch().os_cache("bidiseg"))


def cached_files() -> list[str]:
    """Names of the files in the cache (no network access).

    Returns
    -------
    list of str
        Sorted file names.
    """
    d = cache_dir()
    return sorted(p.name for p in d.iterdir() if p.is_file()) if d.is_dir() else []


def cached(fname: str) -> Path | None:
    """The cached copy of ``fname`` (no network access), or None if there is none.

    Parameters
    ----------
    fname : str
        A file of the record.

    Returns
    -------
    Path or None
        The cached file.

    Raises
    ------
    HashMismatchError
        If ``KNOWN_HASHES`` pins a checksum the copy does not match.
    """
    path = cache_dir() / fname
    if not path.is_file():
        return None
    known = KNOWN_HASHES.get(fname)
    if known is not None:
        pooch = _pooch()
        if not pooch.hashes.hash_matches(str(path), known):
            algorithm = known.split(":")[0] if ":" in known else "sha256"
            raise HashMismatchError(f"{path}: {algorithm} {pooch.file_hash(str(path), alg=algorithm)} does not match "
                                    f"the known hash {known}; delete it, or load with source='zenodo' to download it again")
    return path


def from_cache(name: str, selectors: dict) -> xr.Dataset:
    """Dataset ``name`` from the record's files in the cache, without network access.

    Parameters
    ----------
    name : str
        A dataset of the record.
    selectors : dict
        Its selectors.

    Returns
    -------
    xarray.Dataset
        Assembled, not yet validated.

    Raises
    ------
    NotInRecordError
        If a file it needs is not in the cache.
    """
    found = locate(name, selectors, cached_files(), f"the cache {cache_dir()}")
    return assemble(name, {part: cached(f) for part, f in found.items()}, selectors)


# --- the network -------------------------------------------------------------------------------------------


def _retryable(err: Exception) -> bool:
    """Timeouts and HTTP 5xx are worth another attempt; a refused connection, DNS failure or 4xx is not."""
    import requests

    if isinstance(err, requests.exceptions.ConnectTimeout):  # the host is unreachable: offline, firewalled
        return False
    if isinstance(err, requests.exceptions.Timeout):
        return True
    response = getattr(err, "response", None)
    return isinstance(err, requests.exceptions.HTTPError) and response is not None and response.status_code >= 500


def with_retries(call: Callable[[tuple[float, float]], object], end: float, what: str, timeout: float = TIMEOUT):
    """``call((connect, read))`` until it succeeds, retrying timeouts and HTTP 5xx with exponential backoff until
    the monotonic time ``end``; no attempt's timeouts reach past ``end``.  Failures become one-line
    ConnectionErrors naming ``what`` and the attempts.

    Parameters
    ----------
    call : callable
        ``call((connect_timeout, read_timeout))``, raising a ``requests`` exception on failure.
    end : float
        The deadline, on ``time.monotonic()``.
    what : str
        What is fetched, for messages.
    timeout : float
        Read timeout of one attempt, s.

    Returns
    -------
    object
        What ``call`` returns.

    Raises
    ------
    ConnectionError
        When an attempt fails for good or the deadline passes.
    """
    import requests

    t0, wait, attempt = time.monotonic(), BACKOFF, 0
    while True:
        attempt += 1
        read = max(min(timeout, end - time.monotonic()), 0.05)
        try:
            return call((min(CONNECT_TIMEOUT, read), read))
        except requests.exceptions.RequestException as err:
            left = end - time.monotonic()
            if not _retryable(err) or left <= 0.05:
                status = getattr(getattr(err, "response", None), "status_code", None)
                why = f"HTTP {status}" if status else err.__class__.__name__
                raise ConnectionError(f"cannot get {what} from Zenodo (doi:{DOI}): {why} after {attempt} attempt(s) "
                                      f"in {time.monotonic() - t0:.1f} s; {HINT}") from err
            time.sleep(min(wait, left))
            wait *= 2


def _deadline(timeout: float, deadline: float | None) -> float:
    return time.monotonic() + (2 * timeout if deadline is None else deadline)


def _record(end: float, timeout: float) -> dict[str, tuple[str, str]]:
    """The record's files, name -> (download URL, checksum), from doi.org and Zenodo's records API."""
    import requests

    pooch = _pooch()
    url = with_retries(lambda t: pooch.downloaders.doi_to_url(DOI, timeout=t), end, "the record's address", timeout)

    def api(t):
        response = requests.get(f"{pooch.downloaders.ZenodoRepository.base_api_url}/{url.rstrip('/').split('/')[-1]}",
                                timeout=t)
        response.raise_for_status()
        return response.json()

    meta = with_retries(api, end, "the record's file list", timeout)
    out = {}
    for f in meta.get("files", []):
        name = f.get("key") or f.get("filename")
        link = (f.get("links") or {}).get("self") or f"https://zenodo.org/records/{meta.get('id')}/files/{name}?download=1"
        out[name] = (link, f.get("checksum"))
    return out


def record(timeout: float = TIMEOUT, deadline: float | None = None) -> dict[str, tuple[str, str]]:
    """The record's files: name -> (download URL, checksum "md5:<hex>"), read from Zenodo.

    Parameters
    ----------
    timeout : float
        Read timeout of each request, s.
    deadline : float, optional
        Total time for all attempts, s (default 2 x ``timeout``).

    Returns
    -------
    dict
        File name -> (download URL, checksum).
    """
    return _record(_deadline(timeout, deadline), timeout)


@contextlib.contextmanager
def _quiet(progressbar: bool):
    """pooch logs each download on stderr; a book page treats stderr as an error, so it is silenced there."""
    logger = _pooch().get_logger()
    old = logger.level
    if not progressbar:
        logger.setLevel(logging.WARNING)
    try:
        yield
    finally:
        logger.setLevel(old)


def _download(fname: str, files: dict[str, tuple[str, str]], end: float, timeout: float, progressbar: bool) -> Path:
    if fname not in files:
        raise NotInRecordError(f"Zenodo record doi:{DOI} has no file {fname!r} (it holds {listing(files)}); "
                               "the archive layout differs from what bidiseg.data.zenodo expects")
    url, checksum = files[fname]
    pooch = _pooch()

    def get(t):
        downloader = pooch.HTTPDownloader(progressbar=progressbar, timeout=t)
        return Path(pooch.retrieve(url, KNOWN_HASHES.get(fname, checksum), fname=fname, path=cache_dir(),
                                   downloader=downloader))

    with _quiet(progressbar):
        return with_retries(get, end, fname, timeout)


def fetch(fname: str, progressbar: bool = True, timeout: float = TIMEOUT, deadline: float | None = None) -> Path:
    """Download one file of the record (or keep the cached copy if its checksum matches the record's).

    Parameters
    ----------
    fname : str
        The file's name in the record.
    progressbar : bool
        Show a progress bar and pooch's log line (both on stderr).
    timeout : float
        Read timeout of each request, s.
    deadline : float, optional
        Total time for the record's file list and the download with their retries, s (default 2 x ``timeout``).

    Returns
    -------
    Path
        The cached file.

    Raises
    ------
    NotInRecordError
        The record has no such file (the message lists the record's files).
    ConnectionError
        Zenodo could not be reached, or kept failing until the deadline.
    ValueError
        The download's checksum differs from ``KNOWN_HASHES`` or the record's; the cached copy is kept."""
    end = _deadline(timeout, deadline)
    return _download(fname, _record(end, timeout), end, timeout, progressbar)


def from_record(name: str, selectors: dict, progressbar: bool = False, timeout: float = TIMEOUT,
                deadline: float | None = None) -> xr.Dataset:
    """Dataset ``name`` at ``selectors`` from the paper's record: its file list, the matching files downloaded
    (or verified in the cache), converted.  Same parameters and errors as :func:`fetch`; the deadline covers the
    whole dataset.

    Parameters
    ----------
    name : str
        A dataset of the record.
    selectors : dict
        Its selectors.
    progressbar, timeout, deadline
        As for :func:`fetch`.

    Returns
    -------
    xarray.Dataset
        Assembled, not yet validated.
    """
    end = _deadline(timeout, deadline)
    parts(name)  # a dataset the layout lacks fails before any network access
    record_selectors(name, selectors)
    files = _record(end, timeout)
    found = locate(name, selectors, files, f"the Zenodo record doi:{DOI}")
    return assemble(name, {part: _download(f, files, end, timeout, progressbar) for part, f in found.items()}, selectors)
