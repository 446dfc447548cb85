"""Where a run directory keeps its dumps, and what they are called: one place for the names the worker writes and
the products, checkpoints and resumes read.

A run directory holds ``dumps/base.txt`` (the frozen base, :func:`base_file`), and numbered dumps of each kind,
``dumps/<kind>_NNN.txt``
(:func:`dump_name`):
``sample`` (the profiles' snapshots, Appendix B) and ``spacetime`` (the chute's space-time diagram, figure 5).
"""

from __future__ import annotations

import operator
from pathlib import Path

__all__ = ["DUMPS", "BASE", "SAMPLE", "SPACETIME", "dump_name", "dump_file", "dump_files", "dump_number",
           "base_file"]

#: the run directory's sub-directory of dumps
DUMPS = "dumps"
#: the frozen base's dump (one, unnumbered)
BASE = "base"
#: the kinds of numbered dump
SAMPLE, SPACETIME = "sample", "spacetime"
#: digits of each kind's number (zero-padded; :func:`dump_files` orders by the number itself, past these widths too)
_WIDTH = {SAMPLE: 3, SPACETIME: 5}


def dump_name(kind: str, i: int) -> str:
    """The ``i``-th dump of ``kind``, without its ``.txt`` (as the worker's ``write_dump`` takes it).

    Parameters
    ----------
    kind : str
        :data:`SAMPLE` or :data:`SPACETIME`.
    i : int
        Its number, from 0 (an integer: a float raises TypeError).

    Returns
    -------
    str
        ``<kind>_NNN`` (five digits for :data:`SPACETIME`).
    """
    return f"{kind}_{operator.index(i):0{_WIDTH[kind]}d}"


def dump_file(run_dir: Path, kind: str, i: int) -> Path:
    """The path of the ``i``-th dump of ``kind`` in a run directory.

    Parameters
    ----------
    run_dir : Path
        The run directory.
    kind : str
        :data:`SAMPLE` or :data:`SPACETIME`.
    i : int
        Its number, from 0.

    Returns
    -------
    Path
        ``run_dir/dumps/<dump_name>.txt`` (which need not exist).
    """
    return Path(run_dir) / DUMPS / f"{dump_name(kind, i)}.txt"


def dump_files(run_dir: Path, kind: str) -> list[Path]:
    """Every dump of ``kind`` a run directory holds.

    Parameters
    ----------
    run_dir : Path
        The run directory.
    kind : str
        :data:`SAMPLE` or :data:`SPACETIME`.

    Returns
    -------
    list of Path
        In number order (``sample_1000`` after ``sample_999``); empty if there are none.
    """
    files = (Path(run_dir) / DUMPS).glob(f"{kind}_*.txt")
    return sorted((p for p in files if p.stem[len(kind) + 1:].isdigit()), key=dump_number)


def dump_number(path: Path) -> int:
    """The number of a numbered dump (``sample_012.txt`` -> 12), the inverse of :func:`dump_file`.

    Parameters
    ----------
    path : Path
        A dump's path.

    Returns
    -------
    int
        Its number.

    Raises
    ------
    ValueError
        If the name is not ``<kind>_<digits>.txt``.
    """
    kind, _, num = Path(path).stem.rpartition("_")
    if Path(path).suffix != ".txt" or not kind or not num.isdigit():
        raise ValueError(f"path must name a numbered dump <kind>_<digits>.txt, got {Path(path).name}")
    return int(num)


def base_file(run_dir: Path) -> Path:
    """The frozen base's dump of a chute run directory.

    Parameters
    ----------
    run_dir : Path
        The run directory.

    Returns
    -------
    Path
        ``run_dir/dumps/base.txt`` (which need not exist).
    """
    return Path(run_dir) / DUMPS / f"{BASE}.txt"
