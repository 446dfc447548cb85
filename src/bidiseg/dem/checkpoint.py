"""Checkpoints of runs in flight, committed with the repository, so a DEM run outlives the machine it ran on.

A run directory (``RUNS/<scene>-<tier>-<key>/``) resumes from ``restart.bin`` + ``state.json`` + ``dumps/``.
Those live outside the repository; when the machine is not kept, a run that spans sessions would start again
from t = 0.  :func:`save` packs each unfinished run into ``data/inflight/<run>.tar.xz`` (a consistent
snapshot: the restart and the state of one and the same chunk) and records its SHA-256 in
``data/inflight/MANIFEST.json`` (a resampling run's samples before its window are left out: never read again; a
finished start whose pair may yet be sampled on, :func:`continuable`, is kept too);
:func:`restore` unpacks one, verified, into an empty run directory, which
:func:`bidiseg.dem.run.regenerate` does by itself when the directory is missing.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import tarfile
import time
from pathlib import Path

from ..cbook import sha256 as file_sha256
from .layout import DUMPS, SAMPLE, dump_name

__all__ = ["RESUME_FILES", "inflight_root", "CheckpointError", "save", "restore", "unpack", "verify_restart",
           "restore_all", "peek", "continuable"]

#: the files a run resumes from (``placement.data`` is only needed for a fresh start)
RESUME_FILES = ("scene.json", "provenance.json", "state.json", "restart.bin")


def inflight_root() -> Path:
    """``BIDISEG_INFLIGHT``, else ``data/inflight`` beside the archive (see :func:`bidiseg.data.archive_root`).

    Returns
    -------
    Path
        The directory holding the checkpoints and their ``MANIFEST.json``.
    """
    env = os.environ.get("BIDISEG_INFLIGHT")
    if env:
        return Path(env)
    from ..data import archive_root

    return archive_root() / "inflight"


class CheckpointError(RuntimeError):
    """A checkpoint or restart that cannot be trusted (checksum mismatch, missing file, unpack target in use)."""


def _snapshot(run: Path, tries: int = 20) -> dict[str, bytes]:
    """Read the resume files of ``run`` such that restart and state come from the same chunk.

    The worker writes ``restart.tmp``, then the state naming its SHA-256, then renames it to ``restart.bin``; a run
    stopped between the last two is taken with ``restart.tmp`` (older workers: no checksum, then the restart must be
    no newer than the state and neither may change while read)."""
    for _ in range(tries):
        m0 = {n: (run / n).stat().st_mtime_ns for n in ("restart.bin", "state.json")}
        blobs = {n: (run / n).read_bytes() for n in RESUME_FILES if (run / n).exists()}
        m1 = {n: (run / n).stat().st_mtime_ns for n in ("restart.bin", "state.json")}
        state = json.loads(blobs["state.json"])
        want = state.get("restart_sha256")
        if want is not None:
            if hashlib.sha256(blobs["restart.bin"]).hexdigest() == want:
                return blobs
            tmp = run / "restart.tmp"  # stopped between writing the state and renaming its restart: that one
            if tmp.exists() and hashlib.sha256(data := tmp.read_bytes()).hexdigest() == want:
                blobs["restart.bin"] = data
                return blobs
        elif m0 == m1 and m0["restart.bin"] <= m0["state.json"]:
            return blobs
        time.sleep(0.5)
    raise CheckpointError(f"{run}: restart.bin and state.json kept changing or disagree; is the run writing?")


def _set_aside(state: dict) -> set[str]:
    """Names of the sample dumps before a resampling run's window (``state["sample_window"]["first"]``): its window
    only moves on, so the worker never reads them again, and a checkpoint leaves them out (they stay in the run
    directory)."""
    win = state.get("sample_window")
    return set() if win is None else {f"{dump_name(SAMPLE, i)}.txt" for i in range(int(win["first"]))}


def _pack(run: Path, blobs: dict[str, bytes]) -> bytes:
    skip = _set_aside(json.loads(blobs["state.json"]))
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:xz", preset=6) as tar:
        for name, data in blobs.items():
            info = tarfile.TarInfo(name)
            info.size, info.mtime = len(data), int(time.time())
            tar.addfile(info, io.BytesIO(data))
        dumps = run / DUMPS
        for p in sorted(dumps.glob("*.txt")) if dumps.is_dir() else []:
            if p.name not in skip:
                tar.add(p, arcname=f"{DUMPS}/{p.name}")
    return buf.getvalue()


def _manifest(dest: Path) -> dict:
    p = dest / "MANIFEST.json"
    return json.loads(p.read_text()) if p.exists() else {}


def _write_manifest(dest: Path, man: dict) -> None:
    tmp = dest / "MANIFEST.tmp"
    tmp.write_text(json.dumps(man, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, dest / "MANIFEST.json")


def save(runs: Path, dest: Path | None = None, prune: bool = True) -> list[Path]:
    """Checkpoint every unfinished run under ``runs`` into ``dest``; return the archives written.

    With ``prune``, the checkpoints of runs that have since finished (stage ``done`` under ``runs``) are removed,
    except those that may yet be sampled on (:func:`continuable`): they are packed once more, finished, and kept.
    A run continued under a new key (:func:`bidiseg.dem.run.adopt`) replaces its predecessor's checkpoint, and a
    stale copy of that predecessor under ``runs`` is never checkpointed.  The manifest is written after each archive;
    checkpoints are removed only after the manifest no longer lists them.
    A run without a ``restart.bin`` yet is skipped.  Each archive's SHA-256, size, stage, wall time, number of
    samples, its restart's SHA-256 and time of saving are recorded in ``dest/MANIFEST.json``; a finished run is
    packed again only when its restart changed.

    Parameters
    ----------
    runs : Path
        The directory of run directories.
    dest : Path, optional
        Where the checkpoints go; default :func:`inflight_root`.
    prune : bool
        Remove the checkpoints of finished runs.

    Returns
    -------
    list of Path
        The ``<run>.tar.xz`` archives written.

    Raises
    ------
    CheckpointError
        If a run's restart and state cannot be read from one and the same chunk (the run keeps writing).
    """
    dest = Path(dest or inflight_root())
    dest.mkdir(parents=True, exist_ok=True)
    man, written, drops, stale = _manifest(dest), [], [], _superseded(runs)
    for run in sorted(p for p in Path(runs).iterdir() if (p / "state.json").exists()):
        if run.name in stale:  # a stale copy of a run continued under a new key: never checkpointed again
            drops.append(run.name)
            continue
        state = json.loads((run / "state.json").read_text())
        if state.get("stage") == "done" and not continuable(run, state):
            if prune:
                drops += [run.name, *_adopted_from(run)]
            continue
        kept = man.get(run.name, {})
        if state.get("stage") == "done" and kept.get("stage") == "done" and \
                kept.get("restart_sha256") == state.get("restart_sha256"):
            continue  # kept finished, its restart unchanged since (a repaired restart is packed again)
        if not (run / "restart.bin").exists():
            continue
        blobs = _snapshot(run)
        data = _pack(run, blobs)
        tmp = dest / f"{run.name}.tar.xz.tmp"
        tmp.write_bytes(data)
        os.replace(tmp, dest / f"{run.name}.tar.xz")
        st = json.loads(blobs["state.json"])
        man[run.name] = {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data), "stage": st["stage"],
                         "restart_sha256": st.get("restart_sha256"),
                         "wall_s": round(st.get("wall", 0.0), 1), "samples": st.get("samples", 0),
                         "saved": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        _write_manifest(dest, man)  # each archive with its hash at once: a save cut short leaves none unlisted
        written.append(dest / f"{run.name}.tar.xz")
        drops += _adopted_from(run)  # its predecessor's checkpoint (bidiseg.dem.run.adopt): superseded
    # the superseded and finished checkpoints go last: out of the manifest first, then their files
    for name in drops:
        man.pop(name, None)
    _write_manifest(dest, man)
    for name in set(drops) - set(man):
        (dest / f"{name}.tar.xz").unlink(missing_ok=True)
    return written


def continuable(run: Path, state: dict | None = None) -> bool:
    """Whether a finished run may yet be sampled on, so its checkpoint is kept (:func:`save`): a run of a two-sided
    tier (both initial conditions, :data:`bidiseg.dem.catalogue.TIERS`) that resamples and stopped by its rate test,
    not at its bound, whose pair is not certified in the archive and has rounds of sampling on left
    (:data:`bidiseg.steadiness.MAX_CONTINUATIONS`).  If its pair's certificate fails, both starts continue under
    more samples (:func:`bidiseg.steadiness.continuation`, :func:`bidiseg.dem.run.adopt`), on a fresh machine from
    here.  A run whose files cannot be read is not.

    Parameters
    ----------
    run : Path
        A run directory (its ``scene.json``, ``state.json`` and ``provenance.json``).
    state : dict, optional
        Its state, if already read.

    Returns
    -------
    bool
    """
    from ..steadiness import MAX_CONTINUATIONS
    from .catalogue import TIERS
    from .run import _bound_reached

    try:
        spec = json.loads((run / "scene.json").read_text())
        state = state if state is not None else json.loads((run / "state.json").read_text())
        if not (bool(TIERS.get(spec.get("tier"), {}).get("both_ics")) and bool(spec["steady"].get("resample"))
                and state.get("stage") == "done" and not _bound_reached(state)):
            return False
        prov = json.loads((run / "provenance.json").read_text()) if (run / "provenance.json").exists() else {}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return False
    rounds = sum(a.get("min_samples_to", 0) > a.get("min_samples_from", 0) for a in prov.get("adopted", []))
    return rounds < MAX_CONTINUATIONS and not _certified_in_archive(spec, run.name)


def _certified_in_archive(spec: dict, name: str) -> bool:
    """Whether the archived profiles series of a run's (R, theta) certifies its phibar with this very run."""
    from ..data import archive_root

    path = archive_root() / spec["tier"] / f"profiles_R{spec['particles']['R']:g}_theta{spec['flow']['theta']:g}.nc"
    if not path.exists():
        return False
    import xarray as xr

    with xr.open_dataset(path) as ds:
        attrs = dict(ds.attrs)
    pb, ic = f"{spec['particles']['phibar']:g}", spec["flow"].get("initial_condition", "small_on_top")
    cert = json.loads(attrs.get("steady_certificate", "{}")).get(pb, {})
    held = (json.loads(attrs.get("scene", "{}")).get(pb) or {})
    held = held.get(ic) if isinstance(held, dict) else None
    return bool(cert.get("certified")) and bool(held) and held.rsplit("-", 1)[-1] == name.rsplit("-", 1)[-1]


def _adopted_from(run: Path) -> list[str]:
    """The run directories ``run`` continued (``provenance.json`` ``adopted``, :func:`bidiseg.dem.run.adopt`)."""
    p = run / "provenance.json"
    return [a["from"] for a in json.loads(p.read_text()).get("adopted", [])] if p.exists() else []


def restore(run: Path, src: Path | None = None) -> bool:
    """Unpack the checkpoint of ``run`` (matched by directory name) if one exists; return True if unpacked.

    Refuses (:class:`CheckpointError`) to unpack over an existing run directory that holds a state, or an archive
    whose SHA-256 differs from its manifest entry.  An existing empty directory is replaced.

    Parameters
    ----------
    run : Path
        The run directory to restore; its name is the checkpoint's.
    src : Path, optional
        Where the checkpoints are; default :func:`inflight_root`.

    Returns
    -------
    bool
        True if a checkpoint was unpacked, False if there is none for ``run``.

    Raises
    ------
    CheckpointError
        As above.
    """
    src = Path(src or inflight_root())
    entry = _manifest(src).get(run.name)
    if entry is None:
        return False
    if (run / "state.json").exists():
        raise CheckpointError(f"{run} already holds a run; remove it to restore its checkpoint from {src}")
    arc = src / f"{run.name}.tar.xz"
    data = arc.read_bytes()
    if hashlib.sha256(data).hexdigest() != entry["sha256"]:
        raise CheckpointError(f"{arc} does not match its SHA-256 in {src / 'MANIFEST.json'}")
    tmp = run.with_name(run.name + ".restoring")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:xz") as tar:
        tar.extractall(tmp, filter="data")
    (tmp / DUMPS).mkdir(exist_ok=True)
    run.parent.mkdir(parents=True, exist_ok=True)
    if run.exists():  # an empty directory (e.g. made by a failed start): replace it
        shutil.rmtree(run)
    os.replace(tmp, run)
    return True


def unpack(pack: Path, into: Path) -> Path:
    """A pack (of data/inflight or data/setaside, ``<run name>.tar.xz``) unpacked for reading as ``into/<run name>``,
    which must not exist.  Unlike :func:`restore` it checks no manifest: for scripts that read a pack kept in the
    repository (``scripts/window_drift.py``, ``benchmarks/layer_lock.py``), never to resume a run.

    Parameters
    ----------
    pack : Path
        The ``.tar.xz`` pack.
    into : Path
        Where its run directory goes.

    Returns
    -------
    Path
        The run directory.
    """
    pack = Path(pack)
    if not pack.name.endswith(".tar.xz"):
        raise ValueError(f"pack must be a <run name>.tar.xz file, got {pack}")
    d = Path(into) / pack.name.removesuffix(".tar.xz")
    if d.exists():
        raise FileExistsError(f"{d} exists: unpack {pack.name} elsewhere")
    with tarfile.open(pack) as tar:
        tar.extractall(d, filter="data")
    return d


def verify_restart(run: Path) -> None:
    """Raise :class:`CheckpointError` if ``run/restart.bin`` differs from the SHA-256 its state records.

    The message names the recovering command.  States written before checksums existed carry none and pass
    (their checksum is added at the next write).  The worker writes the state before it renames
    ``restart.tmp`` to ``restart.bin``; a run interrupted between the two is completed here.

    Parameters
    ----------
    run : Path
        A run directory with ``state.json`` and ``restart.bin``.

    Raises
    ------
    CheckpointError
        If neither ``restart.bin`` nor ``restart.tmp`` has the recorded checksum.
    """
    state = json.loads((run / "state.json").read_text())
    want = state.get("restart_sha256")
    if want is None or file_sha256(run / "restart.bin") == want:
        return
    tmp = run / "restart.tmp"
    if tmp.exists() and file_sha256(tmp) == want:
        os.replace(tmp, run / "restart.bin")
    else:
        raise CheckpointError(
            f"{run / 'restart.bin'} is corrupt (SHA-256 differs from state.json): restore it with "
            f"`rm -r {run} && bidiseg checkpoint restore --runs {run.parent}` if a checkpoint exists, "
            f"else `rm -r {run}` to start the run afresh")


def peek(name: str, src: Path | None = None) -> tuple[dict, dict]:
    """The scene spec and state of the committed checkpoint ``name``, read from its archive without unpacking it.

    Parameters
    ----------
    name : str
        The run directory's name (the checkpoint's).
    src : Path, optional
        Where the checkpoints are; default :func:`inflight_root`.

    Returns
    -------
    tuple of dict
        (``scene.json``, ``state.json``) as saved.

    Raises
    ------
    CheckpointError
        If the checkpoint is not in the manifest, its archive is missing, or it does not match its SHA-256.
    """
    src = Path(src or inflight_root())
    entry = _manifest(src).get(name)
    arc = src / f"{name}.tar.xz"
    if entry is None or not arc.exists():
        raise CheckpointError(f"no checkpoint {name} in {src}" if entry is None else f"{arc} is in its manifest but missing")
    data = arc.read_bytes()
    if hashlib.sha256(data).hexdigest() != entry["sha256"]:
        raise CheckpointError(f"{arc} does not match its SHA-256 in {src / 'MANIFEST.json'}")
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:xz") as tar:
        return json.load(tar.extractfile("scene.json")), json.load(tar.extractfile("state.json"))


def _superseded(runs: Path) -> set[str]:
    """Names of the runs that a run under ``runs`` continued (:func:`bidiseg.dem.run.adopt`): stale if restored."""
    return {name for run in Path(runs).iterdir() if run.is_dir() for name in _adopted_from(run)} if Path(runs).is_dir() else set()


def restore_all(runs: Path, src: Path | None = None) -> list[Path]:
    """Restore every checkpoint in ``src`` whose run directory under ``runs`` holds no run yet (and that no run
    there has continued under a new key, :func:`bidiseg.dem.run.adopt`).

    Parameters
    ----------
    runs : Path
        The directory of run directories.
    src : Path, optional
        Where the checkpoints are; default :func:`inflight_root`.

    Returns
    -------
    list of Path
        The run directories restored.

    Raises
    ------
    CheckpointError
        If an archive does not match its manifest checksum (see :func:`restore`).
    """
    src = Path(src or inflight_root())
    out, stale = [], _superseded(runs)
    for name in sorted(_manifest(src)):
        run = Path(runs) / name
        if name not in stale and not (run / "state.json").exists() and restore(run, src):
            out.append(run)
    return out
