"""Cluster job scripts for a build: ``bidiseg build FIG... --tier T --emit-jobs DIR``.

Instead of running the missing scenes here, write one batch script per missing scene (each runs
``bidiseg regenerate SCENE``), one archive script (``bidiseg archive``: the analyses, once every scene job has
finished) and ``submit.sh``, which submits them all with the dependency in place:

* ``slurm``: ``#SBATCH`` headers; ``submit.sh`` uses ``sbatch --parsable`` and ``--dependency=afterok:...``;
* ``pbs``: ``#PBS`` headers (PBS Pro ``select`` syntax); ``submit.sh`` uses ``qsub`` and ``-W depend=afterok:...``;
* ``sh``: plain scripts; ``submit.sh`` runs them one after the other on this machine.

A scene job's time limit comes from the plan's one-core cost estimate (:func:`bidiseg.graph.estimate_seconds`),
see :func:`time_limit`.  A job stopped by its limit loses nothing: submitted again, the run resumes from its last
restart file.
"""

from __future__ import annotations

import math
import os
import re
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Job", "time_limit", "format_time", "missing_scenes", "bidiseg_command", "workdir", "scene_job",
           "archive_job", "headers", "job_script", "submit_script", "emit", "SCHEDULERS", "TIME_MARGIN",
           "PARALLEL_EFFICIENCY", "STARTUP_SECONDS", "ARCHIVE_SECONDS"]

#: the batch systems scripts are written for
SCHEDULERS = ("slurm", "pbs", "sh")

#: the time limit is this many times the plan's estimate: graph.THROUGHPUT was measured alone on one core, and the
#: same runs went 2x slower while other jobs shared the machine
TIME_MARGIN = 2.0
#: assumed parallel efficiency of a run on more than one core (MPI ranks x OpenMP threads)
PARALLEL_EFFICIENCY = 0.5
#: added to every limit: Python and LAMMPS start-up, placement, the first restart file
STARTUP_SECONDS = 600.0
#: time limit of the archive step (coarse-graining and fitting the finished runs of a tier)
ARCHIVE_SECONDS = 3600.0


@dataclass(frozen=True)
class Job:
    """One batch script: its file stem, scheduler job name, resources, time limit, what it does and its commands."""

    stem: str
    name: str
    ranks: int
    threads: int
    seconds: float
    comment: list[str]
    commands: list[list[str]]


def time_limit(core_seconds: float, ranks: int = 1, threads: int = 1) -> float:
    """Wall-time limit of a scene job.

    Parameters
    ----------
    core_seconds : float
        The plan's one-core estimate (atoms x steps / measured throughput).
    ranks, threads : int
        MPI ranks and OpenMP threads per rank of the job.

    Returns
    -------
    float
        ``TIME_MARGIN * core_seconds / (efficiency * cores) + STARTUP_SECONDS`` in seconds, rounded up to whole
        minutes, with efficiency 1 on one core and ``PARALLEL_EFFICIENCY`` on more.
    """
    cores = ranks * threads
    efficiency = 1.0 if cores == 1 else PARALLEL_EFFICIENCY
    return 60.0 * math.ceil((TIME_MARGIN * core_seconds / (efficiency * cores) + STARTUP_SECONDS) / 60.0)


def format_time(seconds: float) -> str:
    """``HH:MM:SS`` (hours may exceed 24), as both sbatch ``--time`` and PBS ``walltime`` accept.

    Parameters
    ----------
    seconds : float
        A duration, rounded up to whole seconds.

    Returns
    -------
    str
        The duration as ``HH:MM:SS``.
    """
    s = int(math.ceil(seconds))
    return f"{s // 3600:02d}:{s % 3600 // 60:02d}:{s % 60:02d}"


def missing_scenes(items: list) -> dict[str, tuple[object, float]]:
    """Scene name -> (scene, one-core estimate) of every scene a plan still has to run, each once, in plan order
    (several datasets can share a run).

    Parameters
    ----------
    items : list
        The plan's items (:func:`bidiseg.graph.plan`).

    Returns
    -------
    dict
        Scene name -> (scene, one-core seconds).
    """
    out: dict[str, tuple[object, float]] = {}
    for it in items:
        for sc in it.scenes_missing:
            out.setdefault(sc.name, (sc, it.scene_seconds[sc.name]))
    return out


def bidiseg_command() -> list[str]:
    """How the scripts call bidiseg: the console script beside this interpreter, else ``python -m bidiseg.cli``.

    Returns
    -------
    list of str
        The command's words.
    """
    script = Path(sys.executable).parent / "bidiseg"
    return [str(script)] if script.exists() else [sys.executable, "-m", "bidiseg.cli"]


def workdir() -> Path:
    """The directory the scripts ``cd`` to: the source checkout this package runs from (the directory holding
    its ``pyproject.toml``), else the current directory.

    Returns
    -------
    Path
        An absolute directory.
    """
    checkout = Path(__file__).resolve().parents[2]
    return checkout if (checkout / "pyproject.toml").exists() else Path.cwd().resolve()


def _stem(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


def scene_job(scene_name: str, core_seconds: float, tier: str, runs: Path, ranks: int, threads: int,
              launcher: str | None) -> Job:
    """The job that runs one scene: ``bidiseg regenerate SCENE --tier T --root RUNS --ranks R --threads N``.

    Parameters
    ----------
    scene_name : str
        The scene.
    core_seconds : float
        Its one-core cost estimate (gives the time limit, :func:`time_limit`).
    tier : str
        Fidelity tier.
    runs : Path
        Directory of the run directories.
    ranks, threads : int
        MPI ranks and OpenMP threads per rank.
    launcher : str or None
        Launcher template passed to ``bidiseg regenerate --launcher``.

    Returns
    -------
    Job
        The scene's job.
    """
    cmd = [*bidiseg_command(), "regenerate", scene_name, "--tier", tier, "--root", str(runs),
           "--ranks", str(ranks), "--threads", str(threads), "--quiet"]
    if launcher is not None:
        cmd += ["--launcher", launcher]
    limit = time_limit(core_seconds, ranks, threads)
    cores = ranks * threads
    comment = [f"Scene {scene_name} at tier {tier}: ~{core_seconds / 3600:.2f} core-hours (bidiseg plan).",
               f"Time limit {format_time(limit)} = {TIME_MARGIN:g} x estimate / "
               f"({1.0 if cores == 1 else PARALLEL_EFFICIENCY:g} x {cores} core{'s' if cores > 1 else ''}) "
               f"+ {STARTUP_SECONDS / 60:g} min.",
               "Stopped by the limit, the run resumes from its last restart file when this job is submitted again."]
    return Job(_stem(scene_name), _stem(f"{scene_name}-{tier}"), ranks, threads, limit, comment, [cmd])


def archive_job(figs: list[str], tier: str, runs: Path) -> Job:
    """The job that stores every finished run into the archive (``bidiseg archive``), then prints the plan.

    Parameters
    ----------
    figs : list of str
        Book pages built.
    tier : str
        Fidelity tier.
    runs : Path
        Directory of the run directories.

    Returns
    -------
    Job
        The archive job.
    """
    bid = bidiseg_command()
    comment = [f"Store every finished run under {runs} into the archive (tier {tier}), after the scene jobs;",
               f"then `bidiseg plan {' '.join(figs)}` says what is present and what is still missing."]
    commands = [[*bid, "archive", "--tier", tier, "--runs", str(runs)],
                [*bid, "plan", *figs, "--tier", tier, "--runs", str(runs)]]
    return Job("archive", _stem(f"archive-{tier}"), 1, 1, ARCHIVE_SECONDS, comment, commands)


def headers(job: Job, scheduler: str, log_dir: Path) -> list[str]:
    """The scheduler's directives for ``job`` (none for ``sh``).

    Parameters
    ----------
    job : Job
        The job.
    scheduler : {"slurm", "pbs", "sh"}
        The batch system.
    log_dir : Path
        Where the scheduler writes the job's output.

    Returns
    -------
    list of str
        ``#SBATCH`` or ``#PBS`` lines.
    """
    if scheduler == "slurm":
        return [f"#SBATCH --job-name={job.name}", f"#SBATCH --ntasks={job.ranks}",
                f"#SBATCH --cpus-per-task={job.threads}", f"#SBATCH --time={format_time(job.seconds)}",
                f"#SBATCH --output={log_dir / job.stem}.%j.out"]
    if scheduler == "pbs":
        return [f"#PBS -N {job.name}",
                f"#PBS -l select=1:ncpus={job.ranks * job.threads}:mpiprocs={job.ranks}:ompthreads={job.threads}",
                f"#PBS -l walltime={format_time(job.seconds)}", f"#PBS -o {log_dir / job.stem}.out", "#PBS -j oe"]
    return []


def job_script(job: Job, scheduler: str, log_dir: Path, cwd: Path, archive_root: Path) -> str:
    """The text of one batch script: headers, what it does, ``cd`` to the checkout, then the command.

    Parameters
    ----------
    job : Job
        The job.
    scheduler : {"slurm", "pbs", "sh"}
        The batch system.
    log_dir : Path
        Where the scheduler writes the job's output.
    cwd : Path
        The directory the script changes to.
    archive_root : Path
        The data archive, exported as ``BIDISEG_ARCHIVE``.

    Returns
    -------
    str
        The script.
    """
    lines = ["#!/bin/bash", *headers(job, scheduler, log_dir), "#", *("# " + c for c in job.comment),
             "set -euo pipefail", f"cd {shlex.quote(str(cwd))}",
             f"export BIDISEG_ARCHIVE={shlex.quote(str(archive_root))}", *map(shlex.join, job.commands)]
    return "\n".join(lines) + "\n"


def submit_script(scheduler: str, scene_jobs: list[Job], archive: Job, what: str) -> str:
    """``submit.sh``: submit every scene job, then the archive job once all of them have succeeded.

    Parameters
    ----------
    scheduler : {"slurm", "pbs", "sh"}
        The batch system.
    scene_jobs : list of Job
        The scene jobs.
    archive : Job
        The archive job, run after them.
    what : str
        The command the scripts stand for (a comment).

    Returns
    -------
    str
        The script.
    """
    lines = ["#!/bin/bash", f"# Submit the jobs of `{what}`: {len(scene_jobs)} scene job(s), then the archive step.",
             "set -euo pipefail", 'cd "$(dirname "$0")"']
    ids = [f"$j{i}" for i in range(1, len(scene_jobs) + 1)]
    for i, job in enumerate(scene_jobs, 1):
        if scheduler == "slurm":
            lines += [f"j{i}=$(sbatch --parsable {job.stem}.sh)", f"j{i}=${{j{i}%%;*}}"]  # "id" or "id;cluster"
        elif scheduler == "pbs":
            lines.append(f"j{i}=$(qsub {job.stem}.sh)")
        else:
            lines.append(f"./{job.stem}.sh")
        if scheduler != "sh":
            lines.append(f'echo "{job.stem}: job $j{i}"')
    after = ":".join(ids)
    if scheduler == "slurm":
        dep = f"--dependency=afterok:{after} " if ids else ""
        lines += [f"ja=$(sbatch --parsable {dep}{archive.stem}.sh)", 'echo "archive: job ${ja%%;*}' +
                  (f' (after {after})"' if ids else '"')]
    elif scheduler == "pbs":
        dep = f"-W depend=afterok:{after} " if ids else ""
        lines += [f"ja=$(qsub {dep}{archive.stem}.sh)", 'echo "archive: job $ja' + (f' (after {after})"' if ids else '"')]
    else:
        lines.append(f"./{archive.stem}.sh")
    return "\n".join(lines) + "\n"


def _write_executable(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (a temporary name, then a rename), mode 0755."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text)
        tmp.chmod(0o755)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _check_dir(out: Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise ValueError(f"--emit-jobs {out}: exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise ValueError(f"--emit-jobs {out}: directory is not empty (--force writes into it, replacing "
                         "scripts of the same name)")


def emit(figs: list[str], tier: str, out: Path, runs: Path = Path("runs"), ranks: int = 1, threads: int = 1,
         launcher: str | None = None, scheduler: str = "slurm", force: bool = False,
         root: Path | None = None) -> list[Path]:
    """Write the job scripts that build ``figs`` at ``tier`` on a cluster, instead of running anything.

    Parameters
    ----------
    figs : list of str
        Book pages, e.g. ``["fig06"]``.
    tier : str
        Fidelity tier.
    out : Path
        Directory for the scripts (made if absent; refused if it holds anything, unless ``force``).
    runs : Path
        Directory of the run directories, as the jobs will see it (written as an absolute path).
    ranks, threads : int
        MPI ranks and OpenMP threads per rank of every scene job.
    launcher : str, optional
        Launcher template for the worker (``"srun -n {ranks}"``); default ``$BIDISEG_LAUNCHER``, else mpiexec.
    scheduler : {"slurm", "pbs", "sh"}
        Which batch system the scripts are for.
    force : bool
        Write into a non-empty ``out``.
    root : Path, optional
        The data archive (default :func:`bidiseg.data.archive_root`); the jobs export it as ``BIDISEG_ARCHIVE``.

    Returns
    -------
    list of Path
        The scripts written: one per missing scene, ``archive.sh`` and ``submit.sh``.

    Raises
    ------
    ValueError
        A bad scheduler, launcher template or ``out``, or nothing to build (every dataset is in the archive).  When
        every scene has run but a dataset is not yet in the archive, only the archive step is written.
    """
    from . import data, graph
    from .dem.engine import resolve_launcher

    if scheduler not in SCHEDULERS:
        raise ValueError(f"--scheduler {scheduler!r}: choose one of {', '.join(SCHEDULERS)}")
    launcher = resolve_launcher(launcher)
    out, runs = Path(out).resolve(), Path(runs).resolve()
    _check_dir(out, force)
    root = Path(root or data.archive_root()).resolve()
    items = graph.plan(figs, tier, root, runs)
    what = f"bidiseg build {' '.join(figs)} --tier {tier}"
    if not items:
        raise ValueError(f"nothing to build: {' '.join(figs)} read(s) no dataset")
    if all(it.present for it in items):
        raise ValueError(f"nothing to build: every dataset of {' '.join(figs)} at tier {tier} is in the archive "
                         f"{root} (`bidiseg plan {' '.join(figs)} --tier {tier}`)")
    scenes = [scene_job(name, sec, tier, runs, ranks, threads, launcher)
              for name, (_, sec) in missing_scenes(items).items()]
    archive = archive_job(figs, tier, runs)
    out.mkdir(parents=True, exist_ok=True)
    cwd = workdir()
    written = []
    for job in [*scenes, archive]:
        path = out / f"{job.stem}.sh"
        _write_executable(path, job_script(job, scheduler, out, cwd, root))
        written.append(path)
    path = out / "submit.sh"
    _write_executable(path, submit_script(scheduler, scenes, archive, what))
    return [*written, path]
