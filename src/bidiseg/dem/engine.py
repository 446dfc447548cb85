"""Finding and loading LAMMPS (pip ``lammps`` + the ``mpich`` wheel) from inside the package.

liblammps needs ``libmpi.so.12``, which the mpich wheel installs in ``<prefix>/lib``: that directory is put
on the loader path of every LAMMPS process we start, and preloaded (RTLD_GLOBAL) before an in-process
``import lammps``, so users never touch LD_LIBRARY_PATH.
"""

from __future__ import annotations

import ctypes
import os
import shlex
import shutil
import string
import sys
from functools import lru_cache
from pathlib import Path

__all__ = ["LAMMPS_PIN", "preload_mpi", "environment", "mpiexec", "LAUNCHER_ENV", "LAUNCHER_FIELDS", "check_launcher",
           "resolve_launcher", "launch_line", "lammps_version"]

#: the version of the pip ``lammps`` package the DEM extra installs
LAMMPS_PIN = "2025.7.22.4.0"


def _mpi_libdir() -> Path:
    for cand in (Path(sys.prefix) / "lib", Path(sys.base_prefix) / "lib"):
        if (cand / "libmpi.so.12").exists():
            return cand
    raise RuntimeError(
        "libmpi.so.12 not found: install the DEM extra (pip install 'lammps==2025.7.22.4.0' mpich) in this environment"
    )


def preload_mpi() -> None:
    """Load libmpi.so.12 globally so that ``import lammps`` finds it.

    Raises
    ------
    RuntimeError
        If libmpi.so.12 is not in the environment's ``lib`` (the mpich wheel is not installed).
    """
    ctypes.CDLL(str(_mpi_libdir() / "libmpi.so.12"), mode=ctypes.RTLD_GLOBAL)


def environment(threads: int = 1) -> dict[str, str]:
    """Environment for a LAMMPS child process: loader path, OpenMP threads (passive waiting, see facts).

    Parameters
    ----------
    threads : int
        OpenMP threads (``OMP_NUM_THREADS``).

    Returns
    -------
    dict
        A copy of ``os.environ`` with the mpich library directory prepended to ``LD_LIBRARY_PATH``,
        ``OMP_NUM_THREADS`` and ``OMP_WAIT_POLICY=PASSIVE``.
    """
    env = dict(os.environ)
    libdir = str(_mpi_libdir())
    env["LD_LIBRARY_PATH"] = libdir + (":" + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    env["OMP_NUM_THREADS"] = str(threads)
    env["OMP_WAIT_POLICY"] = "PASSIVE"  # spinning threads collapse throughput when another process holds a core
    return env


def mpiexec() -> str:
    """The ``mpiexec`` to start a multi-rank worker with: the environment's own (the mpich wheel's), else PATH's.

    Returns
    -------
    str
        Path of the executable.

    Raises
    ------
    RuntimeError
        If there is none.
    """
    exe = Path(sys.prefix) / "bin" / "mpiexec"
    if exe.exists():
        return str(exe)
    found = shutil.which("mpiexec")
    if not found:
        raise RuntimeError("mpiexec not found (it comes with the mpich wheel)")
    return found


#: environment variable holding a launcher template (``--launcher`` wins over it)
LAUNCHER_ENV = "BIDISEG_LAUNCHER"

#: the placeholders a launcher template may use
LAUNCHER_FIELDS = ("ranks", "threads")


def check_launcher(template: str, name: str = "--launcher") -> list[str]:
    """Split a launcher template into words (``shlex``, no shell) and check its placeholders.

    Parameters
    ----------
    template : str
        A command prefix such as ``"srun -n {ranks} -c {threads}"``; only ``{ranks}`` and ``{threads}`` may appear.
    name : str
        Where the template came from (``--launcher`` or ``BIDISEG_LAUNCHER``), for the error message.

    Returns
    -------
    list of str
        The words of the template, placeholders not yet filled in.

    Raises
    ------
    ValueError
        One line naming ``name``: unbalanced quotes, an empty template, or a placeholder other than
        ``{ranks}`` / ``{threads}`` (or one with a format spec).
    """
    try:
        words = shlex.split(template)
    except ValueError as err:
        raise ValueError(f"{name} {template!r}: {err}") from None
    if not words:
        raise ValueError(f"{name} is empty: give a command prefix such as 'srun -n {{ranks}}'")
    allowed = ", ".join("{" + f + "}" for f in LAUNCHER_FIELDS)
    for word in words:
        try:
            fields = [(f, spec, conv) for _, f, spec, conv in string.Formatter().parse(word) if f is not None]
        except ValueError:  # a lone '{' or '}'
            raise ValueError(f"{name} {template!r}: unbalanced brace in {word!r} (placeholders: {allowed}; "
                             "write {{ or }} for a literal brace)") from None
        for f, spec, conv in fields:
            if f not in LAUNCHER_FIELDS or spec or conv:
                written = "{" + f + ("!" + conv if conv else "") + (":" + spec if spec else "") + "}"
                raise ValueError(f"{name} {template!r}: unknown placeholder {written} (allowed: {allowed})")
    return words


def resolve_launcher(flag: str | None = None) -> str | None:
    """The launcher template in force: ``flag`` (``--launcher``) if given, else ``$BIDISEG_LAUNCHER`` if set and
    not blank, else None (``mpiexec`` from the mpich wheel).  The template is checked (:func:`check_launcher`).

    Parameters
    ----------
    flag : str, optional
        The ``--launcher`` value.

    Returns
    -------
    str or None
        The template, or None for ``mpiexec``.

    Raises
    ------
    ValueError
        If the template in force is malformed (:func:`check_launcher`).
    """
    if flag is not None:
        check_launcher(flag, "--launcher")
        return flag
    env = os.environ.get(LAUNCHER_ENV, "")
    if env.strip():
        check_launcher(env, f"{LAUNCHER_ENV} (--launcher)")
        return env
    return None


def launch_line(ranks: int, module_args: list[str], launcher: str | None = None, threads: int = 1) -> list[str]:
    """The command that runs the worker: ``mpiexec -n ranks python -m bidiseg.dem.worker ...``.

    Parameters
    ----------
    ranks : int
        MPI ranks; with one rank and no launcher the worker runs without mpiexec.
    module_args : list of str
        The worker's arguments (``RUN_DIR --threads N``).
    launcher : str, optional
        A launcher template (``"srun -n {ranks}"``, see :func:`check_launcher`) that replaces ``mpiexec -n ranks``;
        its ``{ranks}`` and ``{threads}`` are filled in.  Resolve ``--launcher`` / ``BIDISEG_LAUNCHER`` with
        :func:`resolve_launcher` first.
    threads : int
        OpenMP threads per rank, for ``{threads}``.

    Returns
    -------
    list of str
        The argument vector (no shell).
    """
    py = [sys.executable, "-m", "bidiseg.dem.worker", *module_args]
    if launcher is not None:
        prefix = [w.format(ranks=ranks, threads=threads) for w in check_launcher(launcher)]
        return [*prefix, *py]
    return py if ranks == 1 else [mpiexec(), "-n", str(ranks), *py]


@lru_cache(maxsize=1)
def lammps_version() -> str:
    """The LAMMPS version string of the installed library (e.g. '22 Jul 2025 / 20250722').

    Starts (and closes) one LAMMPS instance on the first call; the result is cached.

    Returns
    -------
    str
        ``lammps.version()`` as a string.
    """
    preload_mpi()
    import lammps

    lmp = lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    try:
        return str(lmp.version())
    finally:
        lmp.close()
