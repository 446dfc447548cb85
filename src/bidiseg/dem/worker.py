"""The LAMMPS worker: runs one scene in a run directory, in chunks, restartable.

``python -m bidiseg.dem.worker RUN_DIR [--threads N]`` (under ``mpiexec -n R`` for R ranks).  The run
directory holds ``scene.json``; the worker writes ``placement.data``, ``restart.bin`` + ``state.json`` after
every chunk (temp name, then rename: an interrupt never leaves a partial restart), dumps under ``dumps/``
and one JSON progress line per chunk on stdout.  Started again after an interrupt, it resumes from the last
restart.  The scene's flow drives its own stages (:meth:`bidiseg.dem.flow.Flow.run`; inclined plane = settle ->
flow (until steady or t_max) -> sample; simple shear = compress -> shear (for the requested strain) with
snapshots) with the primitives here: commands, chunked runs, saves, dumps, progress lines.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from . import deck, place
from .checkpoint import file_sha256, verify_restart
from .engine import preload_mpi
from .layout import DUMPS
from .scene import Scene

__all__ = ["Worker", "main"]


def _atomic_json(path: Path, obj: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(obj, indent=1))
    os.replace(tmp, path)


class Worker:
    """One scene's LAMMPS instance in its run directory.

    Parameters
    ----------
    run_dir : Path
        Holds ``scene.json``; the worker writes its placement, restarts, state and dumps there.
    threads : int
        OpenMP threads (the ``omp`` suffix when > 1).
    """

    def __init__(self, run_dir: Path, threads: int = 1):
        self.dir = run_dir
        self.scene = Scene.from_spec(json.loads((run_dir / "scene.json").read_text()))
        preload_mpi()
        from lammps import lammps

        args = ["-log", "none", "-screen", "none", "-nocite"]
        if threads > 1:
            args += ["-sf", "omp", "-pk", "omp", str(threads)]
        self.lmp = lammps(cmdargs=args)
        self.rank = int(self.lmp.extract_setting("world_rank"))
        self.nprocs = int(self.lmp.extract_setting("world_size"))
        if self.rank == 0:  # one worker per run directory, held until this process ends (bidiseg.dem.lock)
            from .lock import hold

            self._lock = hold(run_dir)
        self.threads = threads
        (run_dir / DUMPS).mkdir(exist_ok=True)
        self.state_path = run_dir / "state.json"
        self.state = json.loads(self.state_path.read_text()) if self.state_path.exists() else None
        self.dt = self.scene.contact.dt
        self.chunk = self._chunk_length()
        self.last_steps = 0
        self.steps_run = 0  # steps this process has run (run_for)
        self.resumed = False  # read from restart.bin (start): with no step run since, that file is still the state

    def _chunk_length(self) -> float:
        o, s = self.scene.outputs, self.scene.steady
        chunk = min(s.window / 5.0, o.sample_every / 2.0)
        if o.spacetime:
            chunk = min(chunk, o.spacetime_every)
        return chunk

    # -- LAMMPS helpers --
    def cmds(self, lines: list[str]) -> None:
        """Send LAMMPS commands one by one.

        Parameters
        ----------
        lines : list of str
            LAMMPS input lines.
        """
        for line in lines:
            self.lmp.command(line)

    def time(self) -> float:
        """The simulated time now: the current step times dt.

        Returns
        -------
        float
            Time, (d^s/g)^(1/2) (a shear box: 1/gammadot).
        """
        return float(self.lmp.get_thermo("step")) * self.dt

    def run_for(self, duration: float, first: bool) -> float:
        """Run ``duration`` with a full setup every chunk.  Skipping it ("run N pre no") is unsafe here:
        fix deform takes its tilt from the start of each run and resets it only in setup, so chunked Lees-Edwards
        runs never accumulated shear; the setup costs one neighbour build per chunk of thousands of steps.

        Parameters
        ----------
        duration : float
            Simulated time to run (rounded to whole steps of dt).
        first : bool
            Whether this is the first chunk of a stage (unused: every chunk is set up in full).

        Returns
        -------
        float
            The wall time the chunk took, in seconds.
        """
        steps = int(round(duration / self.dt))
        t0 = time.perf_counter()
        self.lmp.command(f"run {steps} post no")
        self.last_steps = steps
        self.steps_run += steps
        return time.perf_counter() - t0

    def run_toward(self, t_next: float, first: bool) -> float:
        """Run one chunk, or less so as to end exactly at ``t_next`` (the next dump's time), and at least one step:
        dumps ``sample_every`` apart land on their times, not on the first chunk boundary after them.

        Parameters
        ----------
        t_next : float
            The simulated time (as :meth:`time`) not to run past.
        first : bool
            As :meth:`run_for`.

        Returns
        -------
        float
            The wall time the chunk took, in seconds.
        """
        return self.run_for(max(min(self.chunk, t_next - self.time()), self.dt), first)

    def reached(self, t_next: float) -> bool:
        """Whether the simulated time is at ``t_next`` (within half a step) or past it."""
        return self.time() >= t_next - 0.5 * self.dt

    def save(self) -> None:
        """Write ``restart.bin`` and ``state.json`` consistently.

        The restart goes to ``restart.tmp``; rank 0 then writes the state naming its SHA-256 and renames the
        restart to ``restart.bin`` (:func:`bidiseg.dem.checkpoint.verify_restart` completes an interrupted rename).
        A resumed run that has not stepped yet (e.g. one adopted into sampling whose window is already level) keeps
        the restart it was read from: ``write_restart`` before any ``run`` writes the grains without their contact
        history (measured on the deep R = 6, phibar = 0.5 small-on-top start, session 19: its forces then equal a
        history-free state's), so only the state is written.
        """
        if self.resumed and self.steps_run == 0:
            if self.rank == 0:
                _atomic_json(self.state_path, self.state)
            return
        tmp = self.dir / "restart.tmp"
        self.lmp.command(f"write_restart {tmp}")
        if self.rank == 0:  # state first, naming the new restart's checksum: a crash between leaves both recoverable
            self.state["restart_sha256"] = file_sha256(tmp)
            _atomic_json(self.state_path, self.state)
            os.replace(tmp, self.dir / "restart.bin")

    def progress(self, wall: float, steps_atoms: float) -> None:
        """Print one JSON progress line (rank 0): time ``t``, ``stage``, ``rate`` in atom-steps/s and ``steady``.

        Parameters
        ----------
        wall : float
            Wall time of the chunk just run, in seconds.
        steps_atoms : float
            Atom-steps done in it (atoms times steps).
        """
        if self.rank == 0:
            line = {"t": self.time(), "stage": self.state["stage"], "rate": steps_atoms / max(wall, 1e-9),
                    "steady": self.state.get("steady_at")}
            print(json.dumps(line), flush=True)

    def dump(self, name: str, group: str, velocity: bool) -> None:
        """Write ``dumps/<name>.txt`` (``write_dump custom``, sorted by id): id, type, diameter, x, y, z.

        Parameters
        ----------
        name : str
            File name without ``.txt``.
        group : str
            LAMMPS group dumped (e.g. ``flow``, ``base``, ``all``).
        velocity : bool
            Also write vx, vy, vz.
        """
        cols = "id type diameter x y z" + (" vx vy vz" if velocity else "")
        tmp = self.dir / DUMPS / f"{name}.tmp"
        self.lmp.command(f"write_dump {group} custom {tmp} {cols} modify sort id")
        if self.rank == 0:
            os.replace(tmp, self.dir / DUMPS / f"{name}.txt")

    # -- stages --
    def start(self) -> bool:
        """Fresh start or resume; returns True if fresh.

        A run with a state and ``restart.bin`` resumes from the restart (verified first); otherwise the grains are
        placed (:func:`bidiseg.dem.place.place`), written to ``placement.data`` and read by a new deck.

        Returns
        -------
        bool
            True for a fresh start, False for a resume.
        """
        restart = self.dir / "restart.bin"
        if self.state is not None and restart.exists():
            verify_restart(self.dir)
            self.cmds(deck.setup_commands(self.scene, None, str(restart)))
            self.resumed = True
            return False
        pl = place.place(self.scene)
        if self.rank == 0:
            place.write_data(pl, self.dir / "placement.data", triclinic=self.scene.flow.triclinic)
        self.lmp.command("variable dummy equal 0")  # barrier-free sync point before read_data
        self.cmds(deck.setup_commands(self.scene, str(self.dir / "placement.data")))
        self.state = {"stage": self.scene.flow.stages[0],
                      "n_base": pl.n_base, "n_atoms": pl.n, "history": [], "samples": 0, "spacetime": 0,
                      "stage_start": 0.0, "wall": 0.0, "box": list(pl.box)}
        return True

    def steady_reached(self, t: float) -> bool:
        """Plateau of ``state["history"]`` ([t, vx, com] rows): the means over the last two windows differ by
        <= rel_velocity (velocity) and <= com d^l (the large grains' centre of mass); :meth:`bidiseg.dem.scene.Steady.plateau`.

        Parameters
        ----------
        t : float
            The time now; never steady before ``stage_start + max(t_min, 2 window)``.

        Returns
        -------
        bool
            True when both the velocity and the centre of mass have reached a plateau
            (:class:`bidiseg.dem.scene.Steady`).
        """
        test = self.scene.steady.plateau(self.state["history"], t, self.state["stage_start"], self.scene.particles.R)
        return bool(test and test["steady"])

    def run(self) -> None:
        """Start or resume, let the flow run its stages to ``done``, record the ranks and threads; the run
        directory's lock is released however this ends."""
        try:
            fresh = self.start()
            if self.state["stage"] != "done":
                self.scene.flow.run(self, fresh)
            if self.rank == 0:
                self.state["ranks"], self.state["threads"] = self.nprocs, self.threads
                _atomic_json(self.state_path, self.state)
            self.lmp.close()
        finally:
            if getattr(self, "_lock", None) is not None:
                self._lock.close()
                self._lock = None


def main(argv: list[str] | None = None) -> None:
    """The command line ``python -m bidiseg.dem.worker RUN_DIR [--threads N]``: run the worker to the end.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default: ``sys.argv[1:]``).
    """
    ap = argparse.ArgumentParser(prog="python -m bidiseg.dem.worker")
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    Worker(a.run_dir, a.threads).run()


if __name__ == "__main__":
    main(sys.argv[1:])
