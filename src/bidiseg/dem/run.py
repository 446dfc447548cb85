"""Running a scene: the worker in a subprocess, a progress bar in simulated time with an ETA from the
measured throughput, and resume after an interrupt (the worker restarts from its last restart file)."""

from __future__ import annotations

import json
import shlex
import shutil
import subprocess
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .engine import LAUNCHER_ENV, environment, launch_line, resolve_launcher
from .layout import SAMPLE, base_file, dump_file, dump_files
from .scene import Scene

__all__ = ["run_dir", "expected_time", "state", "status", "run_status", "inflight_status", "run_time_left",
           "projected_end", "as_if_stopped",
           "adopt", "regenerate"]


def run_dir(scene: Scene, root: Path) -> Path:
    """The run directory of ``scene`` under ``root``: ``<name>-<tier>-<key>``.

    Parameters
    ----------
    scene : Scene
        The run.
    root : Path
        The directory of run directories.

    Returns
    -------
    Path
        ``root/<name>-<tier>-<key>`` (:meth:`bidiseg.dem.scene.Scene.key`); it need not exist.
    """
    return Path(root) / f"{scene.name}-{scene.tier}-{scene.key()}"


def expected_time(scene: Scene) -> float:
    """Upper bound of the simulated time of a run, for the progress bar (:meth:`bidiseg.dem.flow.Flow.expected_time`:
    for a chute settle + t_max + sampling, for a shear box compress + t_max).

    Parameters
    ----------
    scene : Scene
        The run.

    Returns
    -------
    float
        Simulated time, (d^s/g)^(1/2) (a shear box: 1/gammadot).
    """
    return scene.flow.expected_time(scene)


def status(root: Path) -> list[dict]:
    """Where every run under ``root`` stands, from its own files (no LAMMPS): for long runs that span sessions.

    Parameters
    ----------
    root : Path
        The directory of run directories.

    Returns
    -------
    list of dict
        Per run directory, in name order: ``run``, ``tier``, ``stage``, ``t`` (simulated time reached) and
        ``t_bound`` (:func:`expected_time`, its upper bound), ``samples`` of ``n_samples``, ``wall`` (s),
        ``n_atoms``, ``dt``, the last recorded mean down-slope velocity ``u`` and large-grain centre of mass
        ``z_com`` (box z): a sampling run's latest sample dump (then ``u_from`` names it), else a resampling run's
        latest judged sample, else the flow stage's last chunk,
        ``steady_at``, ``steady_test`` (the flow stage's steady test now, :meth:`bidiseg.dem.scene.Steady.plateau`,
        or None), ``rate`` (simulated time per wall second so far) and ``t_earliest`` (the earliest time it can
        end: steady at the next test, then its samples), ``resample`` (the scene's) and ``sample_window`` (a
        resampled run's last judgement of its latest samples, or None), the scene's ``R``, ``phibar`` and
        ``initial_condition`` (None for a flow without one), and ``t_flow`` (``t`` from the flow's time origin, as
        products count it).  A directory without a readable scene or state is
        listed with its ``stage`` as the reason (a scene without a state yet: ``starting``, and whether a worker is
        running in it).
    """
    rows = []
    for d in sorted(p for p in Path(root).iterdir() if p.is_dir()):
        try:
            sc = Scene.from_spec(json.loads((d / "scene.json").read_text()))
            if not (d / "state.json").exists():  # placed: the worker saves its state after its first chunk
                how = "settling, worker running" if _worker_running(d) else "placed, no worker running"
                rows.append({"run": d.name, "stage": f"starting ({how}; no state saved yet)"})
                continue
            st = json.loads((d / "state.json").read_text())
        except (OSError, ValueError, KeyError, TypeError) as err:
            rows.append({"run": d.name, "stage": f"unreadable ({type(err).__name__})"})
            continue
        rows.append(_latest_sample(d, sc, st, run_status(d.name, sc, st)))
    return rows


def _latest_sample(d: Path, sc: Scene, st: dict, row: dict) -> dict:
    """``row`` with ``u`` and ``z_com`` from a sampling run's latest sample dump when no judged window holds it yet
    (``u_from`` names it): the state keeps only judged windows' values, so a run's first ``n_samples`` would show
    its flow stage's last chunk.  Left as it was when that dump cannot be read or gives no finite value (and for
    a checkpoint, :func:`inflight_status`, whose dumps are packed)."""
    from .products import sample_stats

    n = st.get("samples", 0)
    if st.get("stage") != "sample" or n == 0 or (st.get("sample_window") or {}).get("last", -1) >= n - 1:
        return row
    try:
        _, u, z = sample_stats(d, sc, [n - 1])
    except (OSError, ValueError, KeyError):
        return row
    if not (np.isfinite(u[0]) and np.isfinite(z[0])):  # a dump without velocities or without large grains
        return row
    return row | {"u": float(u[0]), "z_com": float(z[0]), "u_from": f"sample {n - 1}"}


def inflight_status(src: Path | None = None) -> list[dict]:
    """:func:`status` of the checkpoints committed in ``data/inflight`` (their scene and state, read from each
    archive without unpacking it), verified against the manifest: where the runs in flight stood when saved.

    Parameters
    ----------
    src : Path, optional
        The checkpoint directory (default :func:`bidiseg.dem.checkpoint.inflight_root`).

    Returns
    -------
    list of dict
        As :func:`status`, plus ``saved`` (when the checkpoint was written), in name order.
    """
    from .checkpoint import _manifest, inflight_root, peek

    src = Path(src or inflight_root())
    rows = []
    for name, entry in sorted(_manifest(src).items()):
        spec, st = peek(name, src)
        rows.append(run_status(name, Scene.from_spec(spec), st) | {"saved": entry.get("saved")})
    return rows


def run_status(name: str, sc: Scene, st: dict) -> dict:
    """One row of :func:`status` from a run's scene and state.

    Parameters
    ----------
    name : str
        The run directory's name.
    sc : Scene
    st : dict
        Its ``state.json``.

    Returns
    -------
    dict
        The keys listed in :func:`status`.
    """
    hist = st.get("history") or []
    last = st.get("sample_window") or {}  # a resampling run's latest judged sample, else the flow stage's last chunk
    t = hist[-1][0] if hist else None
    if st.get("stage") in ("sample", "done") and "stage_start" in st:  # sampling: one sample per sample_every
        t = st["stage_start"] + st.get("samples", 0) * sc.outputs.sample_every
    wall = st.get("wall", 0.0)
    test = None
    if st.get("stage") == "flow" and hist:
        test = sc.steady.plateau(hist, t, st.get("stage_start", 0.0), sc.particles.R)
    return {"run": name, "tier": sc.tier, "stage": st.get("stage"), "t": t, "t_bound": expected_time(sc),
            "samples": st.get("samples", 0), "n_samples": sc.outputs.n_samples, "min_samples": sc.steady.min_samples,
            "wall": wall,
            "n_atoms": st.get("n_atoms"), "dt": sc.contact.dt,
            "u": _finite(last.get("u_last"), hist[-1][1] if hist else None),
            "z_com": _finite(last.get("z_com_last"), hist[-1][2] if hist else None),
            "steady_at": st.get("steady_at"), "steady_test": test,
            "rate": t / wall if t and wall > 0 else None, "t_earliest": _earliest_end(sc, st, t),
            "resample": sc.steady.resample, "sample_window": st.get("sample_window"),
            "R": sc.particles.R, "phibar": sc.particles.phibar,
            "initial_condition": getattr(sc.flow, "initial_condition", None),
            "t_flow": None if t is None else t - sc.flow.time_origin()}


def _finite(value, fallback):
    """``value`` when it is a finite number, else ``fallback`` (a window recorded without velocities has NaN)."""
    return value if isinstance(value, (int, float)) and np.isfinite(value) else fallback


def run_time_left(row: dict) -> tuple[float, float] | None:
    """Wall hours a run can still take, at its rate so far (:func:`status` row): from ending at ``t_earliest``
    to running to its bound (in the sampling stage of a run that does not resample the end is known: both are
    ``t_earliest``).

    Parameters
    ----------
    row : dict
        A :func:`status` row.

    Returns
    -------
    tuple of float or None
        (fewest, most) wall hours; None without a rate or when done.  The rate averages every launch so far.
    """
    if not row.get("rate") or row.get("t_earliest") is None:
        return None
    end = row["t_earliest"] if row["stage"] == "sample" and not row.get("resample") else row["t_bound"]
    return (max(row["t_earliest"] - row["t"], 0) / row["rate"] / 3600, max(end - row["t"], 0) / row["rate"] / 3600)


def projected_end(d: Path) -> dict | None:
    """Where a resampling run still sampling will stop, projected from its own samples
    (:func:`bidiseg.steadiness.projected_stop`: its velocity's relaxation fitted to them, the rule applied to
    simulated further samples), and the wall hours to it at the run's rate so far.

    Parameters
    ----------
    d : Path
        A run directory (with its sample dumps).

    Returns
    -------
    dict or None
        ``t_stop`` (10th, 50th, 90th percentile, flow time), ``stopped`` (fraction of trials stopping before the
        bound), ``u_inf`` and ``tau`` of the velocity fit, ``hours`` (to the median, at the run's rate); when the
        samples do not resolve the velocity's relaxation (still rising on a straight line, say) or a dump cannot
        be read, these are NaN and ``why`` gives the reason; None for a run not sampling under resampling or with fewer than
        ``n_samples`` samples.
    """
    from .. import steadiness
    from .products import sample_stats

    sc = Scene.from_spec(json.loads((d / "scene.json").read_text()))
    st = json.loads((d / "state.json").read_text())
    o = sc.outputs
    if st.get("stage") != "sample" or not sc.steady.resample or st.get("samples", 0) < o.n_samples:
        return None
    n_bound = max(o.n_samples, sc.steady.min_samples)  # no window is judged before this many samples
    bound = sc.flow_bound
    judged = max((st.get("sample_window") or {}).get("last", st["samples"] - 2) + 1, n_bound - 1)
    first = _first_kept(d, st)  # a run restored from a checkpoint lacks the dumps before its window
    try:
        t, u, z = sample_stats(d, sc, range(first, st["samples"]))
        p = steadiness.projected_stop(t, u, z, o.sample_every, bound, n=o.n_samples, judged=judged - first)
    except (RuntimeError, ValueError, OSError) as e:  # e.g. the velocity's relaxation unresolved: say so
        return {"t_stop": (np.nan,) * 3, "stopped": np.nan, "u_inf": np.nan, "tau": np.nan, "hours": np.nan,
                "why": str(e)}
    rate = run_status(d.name, sc, st)["rate"]
    hours = (p["t_stop"][1] - t[-1]) / rate / 3600 if rate and np.isfinite(p["t_stop"][1]) else float("nan")
    return {"t_stop": p["t_stop"], "stopped": p["stopped"], "u_inf": p["u"].x_inf, "tau": p["u"].tau,
            "hours": hours}


def as_if_stopped(d: Path, into: Path) -> Path:
    """A run as its products would read it had it stopped now: ``d`` itself when finished; for a start still
    sampling, a copy under ``into`` marked finished, its latest ``n_samples`` samples as its window (for a first look
    at a pair, ``scripts/pair_look.py``; the products read finished runs only, :func:`bidiseg.dem.products.run_info`).

    The copy holds the scene, state and provenance, the base dump and those sample dumps; ``d`` is only read, and a
    sample the worker is writing is not taken (``state.json`` counts a sample once its dump is complete).

    Parameters
    ----------
    d : Path
        A run directory, finished or sampling.
    into : Path
        Where the copy goes (as ``into/<run name>``, which must not exist).

    Returns
    -------
    Path
        ``d`` or the copy.

    Raises
    ------
    ValueError
        If the run is neither finished nor sampling with at least ``n_samples`` samples.
    """
    d = Path(d)
    st = json.loads((d / "state.json").read_text())
    if st.get("stage") == "done":
        return d
    n = Scene.from_spec(json.loads((d / "scene.json").read_text())).outputs.n_samples
    taken = int(st.get("samples", 0))
    if st.get("stage") != "sample" or taken < n:
        raise ValueError(f"{d.name}: stage {st.get('stage')!r}, {taken} samples: a start needs {n} samples to be "
                         "read as if stopped")
    out = Path(into) / d.name
    (out / "dumps").mkdir(parents=True)
    for name in ("scene.json", "provenance.json"):
        shutil.copy2(d / name, out / name)
    shutil.copy2(base_file(d), base_file(out))
    for i in range(taken - n, taken):
        shutil.copy2(dump_file(d, SAMPLE, i), dump_file(out, SAMPLE, i))
    st["stage"] = "done"
    st["sample_window"] = {"first": taken - n, "last": taken - 1}  # not the worker's verdict on an earlier window
    (out / "state.json").write_text(json.dumps(st))
    return out


def _first_kept(d: Path, st: dict) -> int:
    """The first sample from which a run directory holds every sample dump to its last: 0, or for a run restored
    from a checkpoint (which leaves out the dumps before its window, :mod:`bidiseg.dem.checkpoint`) its window's
    first sample."""
    have = {p.name for p in dump_files(d, SAMPLE)}
    first = st["samples"]
    while first > 0 and dump_file(d, SAMPLE, first - 1).name in have:
        first -= 1
    return first


def _earliest_end(scene: Scene, st: dict, t: float | None) -> float | None:
    """The earliest simulated time the run can end: its samples after the first possible steady test (flow) or
    after the samples left (sampling); None when done or not started."""
    o, s = scene.outputs, scene.steady
    if t is None or st.get("stage") == "done":
        return None
    if st.get("stage") == "sample":  # resampling: one more sample at least once n are taken
        return max(st["stage_start"] + max(o.n_samples, s.min_samples) * o.sample_every,
                   t + o.sample_every if s.resample and st.get("samples", 0) >= o.n_samples else t)
    t0 = st.get("stage_start", 0.0)
    return max(t, t0 + max(s.t_min, 2 * s.window)) + max(o.n_samples, s.min_samples) * o.sample_every


def state(scene: Scene, root: Path) -> dict | None:
    """The run's ``state.json``, or None before its worker first saved.

    Parameters
    ----------
    scene : Scene
        The run.
    root : Path
        The directory of run directories.

    Returns
    -------
    dict or None
        The worker's state (``stage``, ``history``, ``samples``, ``wall``, ...), or None.
    """
    p = run_dir(scene, root) / "state.json"
    return json.loads(p.read_text()) if p.exists() else None


def _record_launch(d: Path, scene: Scene, ranks: int, threads: int, cmd: list[str], launcher: str | None) -> None:
    """Append this launch (deck hash, LAMMPS version, package version, ranks, threads, neighbour skin, co-moving frame,
    the command line that starts the worker and the launcher template it came from) to provenance.json."""
    import datetime

    from .. import __version__
    from .deck import co_moving_fraction, deck_hash, neighbor_skin
    from .engine import lammps_version

    p = d / "provenance.json"
    prov = json.loads(p.read_text()) if p.exists() else {"launches": []}
    prov["launches"].append({
        "deck_hash": deck_hash(scene), "lammps_version": lammps_version(), "bidiseg_version": __version__,
        "ranks": ranks, "threads": threads, "neighbor_skin": neighbor_skin(scene),
        "co_moving_frame": co_moving_fraction(scene),
        "started": datetime.datetime.now(datetime.UTC).isoformat(),
        "launch_line": shlex.join(cmd), "launcher": launcher,
    })
    tmp = p.with_suffix(".tmp")
    tmp.write_text(json.dumps(prov, indent=1))
    tmp.replace(p)


#: the detector fields a continuation may raise (:func:`_continues`), with the value a spec without them holds (t_max
#: is always there): none enters a LAMMPS command, each only moves the run's end later
_CONTINUABLE = {"t_max": 0.0, "resample": False, "min_samples": 0}


def _rest(spec: dict) -> dict:
    return {**spec, "steady": {k: v for k, v in spec["steady"].items() if k not in _CONTINUABLE}}


def _continues(old: dict, new: dict) -> bool:
    """Whether the run of spec ``old`` is, so far, the run of spec ``new``: they differ only by a smaller t_max,
    resampling turned on and/or a smaller min_samples (:class:`bidiseg.dem.scene.Steady`), never the other way."""
    pairs = [(float(old["steady"].get(k, v)), float(new["steady"].get(k, v))) for k, v in _CONTINUABLE.items()]
    return _rest(old) == _rest(new) and all(a <= b for a, b in pairs) and any(a < b for a, b in pairs)


def _bound_reached(st: dict) -> bool:
    """Whether a run's trajectory already depends on its t_max: it left the flow (or shear) stage by reaching it,
    or stopped resampling at its bound.  A chute that went on to sample because it was steady (``steady_at`` set)
    has not."""
    return (st.get("stage") in ("sample", "done") and st.get("steady_at") is None) or bool(
        st.get("sample_window", {}).get("bound"))


def _worker_running(d: Path) -> bool:
    """Whether a worker process is running in ``d``, for workers started before they held :mod:`.lock` (Linux:
    a command line naming the directory, as given or resolved)."""
    needles = {str(d).encode(), str(Path(d).resolve()).encode()}
    for cmd in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            blob = cmd.read_bytes()
        except OSError:
            continue
        if b"bidiseg.dem.worker" in blob and any(n in blob for n in needles):
            return True
    return False


def _candidates(scene: Scene, root: Path, inflight: Path) -> list[tuple[str, dict, dict, bool]]:
    """(name, spec, state, on disk) of every run of ``scene``'s name and tier under ``root`` or committed in
    ``inflight`` that it continues (:func:`_continues`, bound not reached); each directory's name must be its own
    spec's key.  A checkpoint is read without unpacking it; one that cannot be read is reported, not skipped."""
    from .checkpoint import CheckpointError, _manifest, peek

    prefix, out, unreadable = f"{scene.name}-{scene.tier}-", [], []
    on_disk = {p.name for p in Path(root).glob(prefix + "*") if (p / "scene.json").exists() and (p / "state.json").exists()}
    names = on_disk | {n for n in _manifest(inflight) if n.startswith(prefix)}
    for name in sorted(names - {run_dir(scene, root).name}):
        if name in on_disk:
            spec = json.loads((Path(root) / name / "scene.json").read_text())
            st = json.loads((Path(root) / name / "state.json").read_text())
        else:
            try:
                spec, st = peek(name, inflight)
            except (CheckpointError, OSError, KeyError, ValueError) as err:
                unreadable.append(f"{name}: {err}")
                continue
        if name == prefix + Scene.from_spec(spec).key() and _continues(spec, scene.spec()) and not _bound_reached(st):
            out.append((name, spec, st, name in on_disk))
    if not out and unreadable:
        raise CheckpointError(f"{scene.name}: cannot tell whether these checkpoints continue it: {'; '.join(unreadable)}")
    return out


def _record_adoption(d: Path, old_name: str, old: dict, st: dict, spec: dict) -> None:
    """Write the new spec and the ``adopted`` record into the moved run directory (atomic writes; idempotent)."""
    import datetime

    prov_p = d / "provenance.json"
    prov = json.loads(prov_p.read_text()) if prov_p.exists() else {"launches": []}
    if not any(a.get("from") == old_name for a in prov.get("adopted", [])):
        prov.setdefault("adopted", []).append({
            "from": old_name, "t": st["history"][-1][0] if st.get("history") else None, "stage": st.get("stage"),
            "samples": st.get("samples"), "t_max_from": old["steady"]["t_max"], "t_max_to": spec["steady"]["t_max"],
            "resample_from": bool(old["steady"].get("resample", False)),
            "resample_to": bool(spec["steady"].get("resample", False)),
            "min_samples_from": old["steady"].get("min_samples", 0), "min_samples_to": spec["steady"].get("min_samples", 0),
            "when": datetime.datetime.now(datetime.UTC).isoformat()})
    writes = [(prov_p, json.dumps(prov, indent=1))]
    if spec["steady"].get("resample") and st.get("stage") == "done":
        # finished by the old rule: the worker judges its last samples on resuming and goes on sampling if they are
        # not level, or if fewer than min_samples are taken (a pair sampled on, bidiseg.steadiness.continuation)
        writes.append((d / "state.json", json.dumps({**st, "stage": "sample"}, indent=1)))
    writes.append((d / "scene.json", json.dumps(spec, indent=1, sort_keys=True)))
    for path, text in writes:
        tmp = path.with_suffix(".tmp")
        tmp.write_text(text)
        tmp.replace(path)


def adopt(scene: Scene, root: Path, inflight: Path | None = None) -> Path | None:
    """Continue, as ``scene``, the run of a predecessor that differs from it only by a smaller ``steady.t_max``, by
    resampling turned on (``steady.resample``) and/or by a smaller ``steady.min_samples``.

    Raising a run's bound changes its key but not its trajectory: the deck is the same (t_max enters no LAMMPS
    command) and the worker decides when to stop only when the bound is reached.  Turning resampling on, or asking
    for more samples (a pair sampled on, :func:`bidiseg.steadiness.continuation`), changes when sampling stops, not
    what is run; a resampling predecessor that finished by the old rule is set back to sampling (the worker judges
    its last samples first, and finishes at once if the new rule is met).  So a run of the old key that has
    not reached its bound (still settling or flowing, or gone on to sample because it was steady) is the new
    scene's run so far.  Under its lock (:mod:`.lock`), it is first renamed to the new run directory, then its
    ``scene.json`` is rewritten and the adoption recorded in its ``provenance.json`` (``adopted``: the old directory,
    the time reached, both bounds); an adoption interrupted between the two is finished by the next call.  A
    predecessor found only as a committed checkpoint (data/inflight) is restored first.

    Parameters
    ----------
    scene : Scene
        The run to continue.
    root : Path
        The directory of run directories.
    inflight : Path, optional
        Where committed checkpoints are (default :func:`bidiseg.dem.checkpoint.inflight_root`).

    Returns
    -------
    Path or None
        The new run directory, or None when there is nothing to adopt (no predecessor, or one past its bound).

    Raises
    ------
    RuntimeError
        If a worker is running in the predecessor, more than one predecessor qualifies, or the new run directory
        already holds files.
    bidiseg.dem.checkpoint.CheckpointError
        If no predecessor qualifies but a checkpoint of the scene's name could not be read.
    """
    from .checkpoint import inflight_root, restore
    from .lock import hold

    root, d, spec = Path(root), run_dir(scene, root), scene.spec()
    if (d / "scene.json").exists():  # an adoption interrupted after its rename: finish it
        old = json.loads((d / "scene.json").read_text())
        if not _continues(old, spec):
            return None
        st = json.loads((d / "state.json").read_text()) if (d / "state.json").exists() else {}
        _record_adoption(d, f"{scene.name}-{scene.tier}-{Scene.from_spec(old).key()}", old, st, spec)
        return d
    inflight = Path(inflight or inflight_root())
    found = _candidates(scene, root, inflight)
    if not found:
        return None
    if len(found) > 1:
        raise RuntimeError(f"{scene.name}: more than one run to continue ({', '.join(f[0] for f in found)}): "
                           "remove all but one")
    name, old, st, on_disk = found[0]
    src = root / name
    if not on_disk:
        restore(src, inflight)
    if d.exists() and any(d.iterdir()):
        raise RuntimeError(f"{d} already holds files; remove it to continue {src} there")
    if _worker_running(src):
        raise RuntimeError(f"{src}: a worker is running in it; stop it before continuing it as {d.name}")
    lock = hold(src)  # RunLockedError (a RuntimeError) if a worker holds it
    try:
        if d.exists():
            d.rmdir()
        src.replace(d)
    finally:
        lock.close()
    _record_adoption(d, name, old, st, spec)
    return d


def _launcher_or_none(launcher: str | None) -> str | None:
    """The launcher template in force (``launcher``, else ``$BIDISEG_LAUNCHER``), its program found on PATH."""
    template = resolve_launcher(launcher)
    if template is not None:
        program = shlex.split(template)[0]
        if shutil.which(program) is None:
            name = "--launcher" if launcher is not None else f"{LAUNCHER_ENV} (--launcher)"
            raise ValueError(f"{name} {template!r}: {program!r} is not an executable on PATH")
    return template


def regenerate(scene: Scene, root: Path, ranks: int = 1, threads: int = 1, progress: bool = True,
               max_seconds: float | None = None, launcher: str | None = None) -> Path:
    """Run (or resume) ``scene`` under ``root``; return its run directory once the worker has finished.

    ``max_seconds`` stops the worker after that much wall time (its last restart survives: run again to resume).
    ``launcher`` is a template such as ``"srun -n {ranks}"`` that starts the worker instead of ``mpiexec -n ranks``
    (default: ``$BIDISEG_LAUNCHER`` if set; see :func:`bidiseg.dem.engine.check_launcher`).

    A missing run directory is first restored from its committed checkpoint, if any
    (:func:`bidiseg.dem.checkpoint.restore`), else continued from a run of the scene with a smaller t_max
    (:func:`adopt`); each launch is appended to the run's ``provenance.json``.

    Parameters
    ----------
    scene : Scene
        The run.
    root : Path
        The directory of run directories (the run's is :func:`run_dir`).
    ranks : int
        MPI ranks.
    threads : int
        OpenMP threads per rank.
    progress : bool
        Show a progress bar in simulated time.
    max_seconds : float, optional
        Wall-time limit of this launch, in seconds.
    launcher : str, optional
        Launcher template, e.g. ``"srun -n {ranks}"``.

    Returns
    -------
    Path
        The run directory (finished, or stopped by ``max_seconds``).

    Raises
    ------
    ValueError
        If the launcher's program is not on PATH.
    RuntimeError
        If the directory holds a different scene, or the worker failed (the message ends with its stderr).
    bidiseg.dem.checkpoint.CheckpointError
        If the committed checkpoint restored into a missing run directory does not match its checksum.
    """
    launcher = _launcher_or_none(launcher)  # a bad template fails before any run directory is made
    d = run_dir(scene, root)
    if not (d / "state.json").exists():
        from .checkpoint import restore

        # a checkpoint committed by an earlier session (data/inflight), else a run of the same scene with a smaller
        # t_max that has not reached it (the same trajectory: adopt)
        if not (restore(d) or adopt(scene, root)) and scene.steady.min_samples:
            raise RuntimeError(
                f"{scene.name}: declared to be sampled on (steady.min_samples = {scene.steady.min_samples}, "
                "catalogue.CONTINUED) but no run of it was found to continue (its run directory under "
                f"{root} or its checkpoint in data/inflight); it is not started from t = 0: restore the run, or "
                "remove the declaration")
    elif (d / "scene.json").exists() and json.loads((d / "scene.json").read_text()) != scene.spec():
        adopt(scene, root)  # finishes an adoption interrupted after its rename; anything else is refused below
    d.mkdir(parents=True, exist_ok=True)
    spec = scene.spec()
    sj = d / "scene.json"
    if sj.exists():
        if json.loads(sj.read_text()) != spec:
            raise RuntimeError(f"{sj} holds a different scene (hash collision?): remove {d} to start afresh")
    else:
        tmp = sj.with_suffix(".tmp")
        tmp.write_text(json.dumps(spec, indent=1, sort_keys=True))
        tmp.replace(sj)
    st = state(scene, root)
    if st and st.get("stage") == "done":
        return d
    cmd = launch_line(ranks, [str(d), "--threads", str(threads)], launcher=launcher, threads=threads)
    _record_launch(d, scene, ranks, threads, cmd, launcher)
    total = expected_time(scene)
    bar = tqdm(total=round(total), unit="t", desc=scene.name, disable=not progress, dynamic_ncols=True)
    errlog = open(d / "worker.err", "a")
    proc = subprocess.Popen(cmd, env=environment(threads), stdout=subprocess.PIPE, stderr=errlog, text=True)
    import time

    t_start = time.monotonic()
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            try:
                msg = json.loads(line)
            except json.JSONDecodeError:
                continue
            bar.n = min(round(msg["t"]), bar.total)
            bar.set_postfix(stage=msg["stage"], Matom_steps_s=f"{msg['rate'] / 1e6:.1f}")
            bar.refresh()
            if max_seconds is not None and time.monotonic() - t_start > max_seconds:
                proc.terminate()
                break
        rc = proc.wait()
    finally:
        bar.close()
        errlog.close()
    st = state(scene, root)
    if max_seconds is not None and (st is None or st.get("stage") != "done"):
        return d
    if rc != 0 or st is None or st.get("stage") != "done":
        tail = (d / "worker.err").read_text()[-2000:]
        raise RuntimeError(f"LAMMPS worker for {scene.name} failed (exit {rc}):\n{tail}")
    return d
