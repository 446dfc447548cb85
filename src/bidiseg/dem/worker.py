"""The LAMMPS worker: runs one scene in a run directory, in chunks, restartable.

``python -m bidiseg.dem.worker RUN_DIR [--threads N]`` (under ``mpiexec -n R`` for R ranks).  The run
directory holds ``scene.json``; the worker writes ``placement.data``, ``restart.bin`` + ``state.json`` after
every chunk (temp name, then rename: an interrupt never leaves a partial restart), dumps under ``dumps/``
and one JSON progress line per chunk on stdout.  Started again after an interrupt, it resumes from the last
restart.  Stages: inclined plane = settle -> flow (until steady or t_max) -> sample; simple shear =
compress -> shear (for the requested strain) with snapshots.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from . import deck, place
from .checkpoint import file_sha256, verify_restart
from .engine import preload_mpi
from .scene import InclinedPlane, Scene


def _atomic_json(path: Path, obj: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(obj, indent=1))
    os.replace(tmp, path)


class Worker:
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
        self.threads = threads
        (run_dir / "dumps").mkdir(exist_ok=True)
        self.state_path = run_dir / "state.json"
        self.state = json.loads(self.state_path.read_text()) if self.state_path.exists() else None
        self.dt = self.scene.contact.dt
        self.chunk = self._chunk_length()

    def _chunk_length(self) -> float:
        o, s = self.scene.outputs, self.scene.steady
        chunk = min(s.window / 5.0, o.sample_every / 2.0)
        if o.spacetime:
            chunk = min(chunk, o.spacetime_every)
        return chunk

    # -- LAMMPS helpers --
    def cmds(self, lines: list[str]) -> None:
        for line in lines:
            self.lmp.command(line)

    def time(self) -> float:
        return float(self.lmp.get_thermo("step")) * self.dt

    def run_for(self, duration: float, first: bool) -> float:
        """Run ``duration`` with a full setup every chunk.  Skipping it ("run N pre no") is unsafe here:
        fix deform takes its tilt from the start of each run and resets it only in setup, so chunked Lees-Edwards
        runs never accumulated shear; the setup costs one neighbour build per chunk of thousands of steps."""
        steps = int(round(duration / self.dt))
        t0 = time.perf_counter()
        self.lmp.command(f"run {steps} post no")
        return time.perf_counter() - t0

    def save(self) -> None:
        tmp = self.dir / "restart.tmp"
        self.lmp.command(f"write_restart {tmp}")
        if self.rank == 0:  # state first, naming the new restart's checksum: a crash between leaves both recoverable
            self.state["restart_sha256"] = file_sha256(tmp)
            _atomic_json(self.state_path, self.state)
            os.replace(tmp, self.dir / "restart.bin")

    def progress(self, wall: float, steps_atoms: float) -> None:
        if self.rank == 0:
            line = {"t": self.time(), "stage": self.state["stage"], "rate": steps_atoms / max(wall, 1e-9),
                    "steady": self.state.get("steady_at")}
            print(json.dumps(line), flush=True)

    def dump(self, name: str, group: str, velocity: bool) -> None:
        cols = "id type diameter x y z" + (" vx vy vz" if velocity else "")
        tmp = self.dir / "dumps" / f"{name}.tmp"
        self.lmp.command(f"write_dump {group} custom {tmp} {cols} modify sort id")
        if self.rank == 0:
            os.replace(tmp, self.dir / "dumps" / f"{name}.txt")

    # -- stages --
    def start(self) -> bool:
        """Fresh start or resume; returns True if fresh."""
        restart = self.dir / "restart.bin"
        if self.state is not None and restart.exists():
            verify_restart(self.dir)
            self.cmds(deck.setup_commands(self.scene, None, str(restart)))
            return False
        pl = place.place(self.scene)
        if self.rank == 0:
            place.write_data(pl, self.dir / "placement.data", triclinic=not isinstance(self.scene.flow, InclinedPlane))
        self.lmp.command("variable dummy equal 0")  # barrier-free sync point before read_data
        self.cmds(deck.setup_commands(self.scene, str(self.dir / "placement.data")))
        self.state = {"stage": "settle" if isinstance(self.scene.flow, InclinedPlane) else "compress",
                      "n_base": pl.n_base, "n_atoms": pl.n, "history": [], "samples": 0, "spacetime": 0,
                      "stage_start": 0.0, "wall": 0.0, "box": list(pl.box)}
        return True

    def run_chute(self, fresh: bool) -> None:
        sc, st = self.scene, self.state
        self.cmds(deck.chute_groups(st["n_base"]))
        n_flow = st["n_atoms"] - st["n_base"]
        first = True
        if st["stage"] == "settle":
            self.cmds(deck.settle_commands(sc))
            while self.time() < sc.flow.settle_time - 1e-9:
                wall = self.run_for(min(self.chunk, sc.flow.settle_time - self.time()), first)
                first = False
                st["wall"] += wall
                self.save()
                self.progress(wall, st["n_atoms"] * self.chunk / self.dt)
            st["stage"], st["stage_start"] = "flow", self.time()
            self.cmds(deck.flow_commands(sc, fresh=True))
        else:
            self.cmds(deck.flow_commands(sc, fresh=False))
        while st["stage"] == "flow":
            wall = self.run_for(self.chunk, first)
            first = False
            st["wall"] += wall
            t = self.time()
            vx = float(self.lmp.extract_variable("vx"))
            com = float(self.lmp.extract_variable("comL"))
            st["history"].append([t, vx, com])
            if sc.outputs.spacetime and t - st["stage_start"] >= (st["spacetime"] + 1) * sc.outputs.spacetime_every - 1e-9:
                self.dump(f"spacetime_{st['spacetime']:05d}", "flow", sc.outputs.velocity)
                st["spacetime"] += 1
            if self._steady(t) or t - st["stage_start"] >= sc.steady.t_max:
                st["steady_at"] = t if self._steady(t) else None
                st["stage"], st["stage_start"] = "sample", t
            self.save()
            self.progress(wall, n_flow * self.chunk / self.dt)
        self.dump("base", "base", False)
        while st["stage"] == "sample":
            wall = self.run_for(self.chunk, first)
            first = False
            st["wall"] += wall
            t = self.time()
            if t - st["stage_start"] >= (st["samples"] + 1) * sc.outputs.sample_every - 1e-9:
                self.dump(f"sample_{st['samples']:03d}", "flow", sc.outputs.velocity)
                st["samples"] += 1
                if st["samples"] >= sc.outputs.n_samples:
                    st["stage"] = "done"
            self.save()
            self.progress(wall, n_flow * self.chunk / self.dt)

    def _steady(self, t: float) -> bool:
        """Plateau: means over the last two windows differ by < rel_velocity (velocity) and < com d^l (COM)."""
        s = self.scene.steady
        h = np.array(self.state["history"])
        t0 = self.state["stage_start"]
        if t - t0 < max(s.t_min, 2 * s.window):
            return False
        w1 = (h[:, 0] > t - s.window) & (h[:, 0] <= t)
        w0 = (h[:, 0] > t - 2 * s.window) & (h[:, 0] <= t - s.window)
        v1, v0 = h[w1, 1].mean(), h[w0, 1].mean()
        c1, c0 = h[w1, 2].mean(), h[w0, 2].mean()
        return abs(v1 - v0) <= s.rel_velocity * abs(v1) and abs(c1 - c0) <= s.com * self.scene.particles.R

    def run_shear(self, fresh: bool) -> None:
        sc, st = self.scene, self.state
        R = sc.particles.R
        target = (sc.flow.Lx * R, sc.flow.Ly * R, sc.flow.Lz * R)
        first = True
        if st["stage"] == "compress":
            self.cmds(deck.compress_commands(sc, target))
            wall = self.run_for(sc.flow.compress_time, first)
            first = False
            st["wall"] += wall
            st["stage"], st["stage_start"] = "shear", self.time()
            self.cmds(deck.shear_commands(sc, fresh=True))
            self.save()
        else:
            self.cmds(deck.shear_commands(sc, fresh=False))
        strain_total = sc.steady.t_max * sc.flow.gammadot
        while st["stage"] == "shear":
            wall = self.run_for(self.chunk, first)
            first = False
            st["wall"] += wall
            t = self.time() - st["stage_start"]
            if t >= (st["samples"] + 1) * sc.outputs.sample_every - 1e-9:
                self.dump(f"sample_{st['samples']:03d}", "all", sc.outputs.velocity)
                st["samples"] += 1
            if t * sc.flow.gammadot >= strain_total - 1e-9:
                st["stage"] = "done"
            st["natoms_now"] = int(self.lmp.get_natoms())
            self.save()
            self.progress(wall, st["n_atoms"] * self.chunk / self.dt)

    def run(self) -> None:
        fresh = self.start()
        if self.state["stage"] != "done":
            (self.run_chute if isinstance(self.scene.flow, InclinedPlane) else self.run_shear)(fresh)
        if self.rank == 0:
            self.state["ranks"], self.state["threads"] = self.nprocs, self.threads
            _atomic_json(self.state_path, self.state)
        self.lmp.close()


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m bidiseg.dem.worker")
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    Worker(a.run_dir, a.threads).run()


if __name__ == "__main__":
    main(sys.argv[1:])
