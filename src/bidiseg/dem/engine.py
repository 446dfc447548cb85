"""Finding and loading LAMMPS (pip ``lammps`` + the ``mpich`` wheel) from inside the package.

liblammps needs ``libmpi.so.12``, which the mpich wheel installs in ``<prefix>/lib``: that directory is put
on the loader path of every LAMMPS process we start, and preloaded (RTLD_GLOBAL) before an in-process
``import lammps``, so users never touch LD_LIBRARY_PATH.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import sys
from functools import lru_cache
from pathlib import Path

LAMMPS_PIN = "2025.7.22.4.0"


def _mpi_libdir() -> Path:
    for cand in (Path(sys.prefix) / "lib", Path(sys.base_prefix) / "lib"):
        if (cand / "libmpi.so.12").exists():
            return cand
    raise RuntimeError(
        "libmpi.so.12 not found: install the DEM extra (pip install 'lammps==2025.7.22.4.0' mpich) in this environment"
    )


def preload_mpi() -> None:
    """Load libmpi.so.12 globally so that ``import lammps`` finds it."""
    ctypes.CDLL(str(_mpi_libdir() / "libmpi.so.12"), mode=ctypes.RTLD_GLOBAL)


def environment(threads: int = 1) -> dict[str, str]:
    """Environment for a LAMMPS child process: loader path, OpenMP threads (passive waiting, see facts)."""
    env = dict(os.environ)
    libdir = str(_mpi_libdir())
    env["LD_LIBRARY_PATH"] = libdir + (":" + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    env["OMP_NUM_THREADS"] = str(threads)
    env["OMP_WAIT_POLICY"] = "PASSIVE"  # spinning threads collapse throughput when another process holds a core
    return env


def mpiexec() -> str:
    exe = Path(sys.prefix) / "bin" / "mpiexec"
    if exe.exists():
        return str(exe)
    found = shutil.which("mpiexec")
    if not found:
        raise RuntimeError("mpiexec not found (it comes with the mpich wheel)")
    return found


def launch_line(ranks: int, module_args: list[str]) -> list[str]:
    """The command that runs the worker: ``mpiexec -n ranks python -m bidiseg.dem.worker ...``.

    The same line runs on a cluster with more ranks (``--ranks N``); with one rank no mpiexec is needed.
    """
    py = [sys.executable, "-m", "bidiseg.dem.worker", *module_args]
    return py if ranks == 1 else [mpiexec(), "-n", str(ranks), *py]


@lru_cache(maxsize=1)
def lammps_version() -> str:
    """The LAMMPS version string of the installed library (e.g. '22 Jul 2025 / 20250722')."""
    preload_mpi()
    import lammps

    lmp = lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    try:
        return str(lmp.version())
    finally:
        lmp.close()
