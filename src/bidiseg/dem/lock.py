"""One worker per run directory: the worker holds an exclusive ``fcntl`` lock on ``<run>/.lock`` while it runs, and
anything that moves or rewrites a run directory (:func:`bidiseg.dem.run.adopt`) takes the same lock first."""

from __future__ import annotations

import fcntl
from pathlib import Path
from typing import IO

__all__ = ["RunLockedError", "hold"]


class RunLockedError(RuntimeError):
    """Another process (a running worker) holds the run directory's lock."""


def hold(run: Path) -> IO:
    """Take the run directory's lock without waiting; it is held until the returned file is closed (or the process
    exits, whatever way it ends).

    Parameters
    ----------
    run : Path
        The run directory (it must exist).

    Returns
    -------
    file
        The open lock file; close it to release the lock.

    Raises
    ------
    RunLockedError
        If another process holds it.
    """
    fh = open(Path(run) / ".lock", "a")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise RunLockedError(f"{run}: a worker is running in it (it holds {run / '.lock'})") from None
    return fh
