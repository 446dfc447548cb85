"""Lees–Edwards simple shear of §3.2: u = (gammadot z, 0, 0), fully periodic, no gravity, no walls.

Placement: a loose random mixture filling the box.  Stages: ``compress`` (remap x + viscous damping shrink the
box to the target solids fraction Phi) -> ``shear`` (velocity ramp, then ``fix deform xz erate remap v flip yes``
for the requested strain, with a snapshot every ``sample_every``).  Time is in 1/gammadot.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..flow import Flow
from ..layout import SAMPLE, dump_name
from ..place import Placement, draw_diameters, lattice
from ..species import Species

if TYPE_CHECKING:
    from ..scene import Outputs, ParticleSet, Scene
    from ..worker import Worker

__all__ = ["SimpleShear"]


@dataclass(frozen=True)
class SimpleShear(Flow):
    """Lees–Edwards simple shear u = (gammadot z, 0, 0): fix deform xz erate, fully periodic, no gravity, no walls.

    Parameters
    ----------
    gammadot : float
        Shear rate.
    Lx, Ly, Lz : float
        Box in d^l.
    compress_time : float
        In 1/gammadot: shrink the loose placement to Phi before shearing.
    kind : str
        ``"simple_shear"``.
    """

    gammadot: float = 1.0
    Lx: float = 48.0
    Ly: float = 10.0
    Lz: float = 12.0
    compress_time: float = 5.0
    kind: str = "simple_shear"

    stages = ("compress", "shear")
    boundary = "p p p"
    triclinic = True
    products = ("spacetime", "rdf", "field2d", "snapshots")

    def check(self, particles: ParticleSet) -> None:
        """The amount of material is a solids fraction of the box."""
        if particles.solids_fraction is None:
            raise ValueError("a simple-shear scene needs particles.solids_fraction")

    def box(self, R: float) -> tuple[float, float, float]:
        """Lx, Ly, Lz in d^s (the target of the compression)."""
        return self.Lx * R, self.Ly * R, self.Lz * R

    def place(self, scene: Scene, rng: np.random.Generator) -> Placement:
        """A loose box (the deck compresses it): a large-grain lattice, then a small-grain lattice above it."""
        p, R = scene.particles, scene.particles.R
        Lx, Ly, Lz = self.box(R)
        V = p.solids_fraction * Lx * Ly * Lz
        d_s = draw_diameters(rng, 1.0, p.poly_s, p.phibar * V)
        d_l = draw_diameters(rng, R, p.poly_l, (1 - p.phibar) * V)
        x_l, z = lattice(d_l, Lx, Ly, 0.0, rng)
        x_s, z = lattice(d_s, Lx, Ly, z, rng)
        x = np.vstack([x_l, x_s])
        d = np.concatenate([d_l, d_s])
        t = np.concatenate([np.full(len(d_l), Species.LARGE), np.full(len(d_s), Species.SMALL)])
        return Placement(x, d, t, (Lx, Ly, max(z, Lz)), 0)

    # -- the deck --
    @staticmethod
    def compress_commands(L_target: tuple[float, float, float]) -> list[str]:
        """Stage 1: shrink the loose box to ``L_target`` (d^s) with remap x and viscous damping."""
        Lx, Ly, Lz = L_target
        return [
            "fix nve all nve/sphere",
            "fix visc all viscous 0.5",
            f"fix comp all deform 1 x final 0 {Lx:.10g} y final 0 {Ly:.10g} z final 0 {Lz:.10g} remap x",
        ]

    def shear_commands(self, fresh: bool) -> list[str]:
        """Stage 2: linear velocity ramp u = gammadot z (fresh only), then fix deform xz erate, remap v.

        Parameters
        ----------
        fresh : bool
            True straight after compressing; False when resuming from a restart file.

        Returns
        -------
        list of str
        """
        g = self.gammadot
        cmds = []
        if fresh:
            cmds += ["unfix comp", "unfix visc", "velocity all ramp vx 0.0 $(v_gd*lz) z 0.0 $(lz) sum yes units box"]
        else:
            cmds += ["fix nve all nve/sphere"]
        cmds += [
            f"fix shear all deform 1 xz erate {g:.10g} remap v flip yes",
            "variable vx equal vcm(all,x)",
            "variable comL equal xcm(large,z)",
        ]
        return [f"variable gd equal {g:.10g}"] + cmds

    def deck_stages(self, scene: Scene) -> list[tuple[str, list[str]]]:
        """``compress`` then ``shear``.  The deck text shows the compression target as 0 0 0 (it always has: the
        deck hashes of archived runs are taken of that text); the worker compresses to :meth:`box`."""
        return [("compress", self.compress_commands((0, 0, 0))), ("shear", self.shear_commands(True))]

    # -- the run --
    def run(self, worker: Worker, fresh: bool) -> None:
        """compress (one chunk of compress_time) -> shear to strain gammadot t_max, a snapshot every sample_every."""
        w, sc, st = worker, worker.scene, worker.state
        first = True
        if st["stage"] == "compress":
            w.cmds(self.compress_commands(self.box(sc.particles.R)))
            wall = w.run_for(self.compress_time, first)
            first = False
            st["wall"] += wall
            st["stage"], st["stage_start"] = "shear", w.time()
            w.cmds(self.shear_commands(fresh=True))
            w.save()
        else:
            w.cmds(self.shear_commands(fresh=False))
        strain_total = sc.steady.t_max * self.gammadot
        t_end = st["stage_start"] + strain_total / self.gammadot
        while st["stage"] == "shear":
            t_next = st["stage_start"] + (st["samples"] + 1) * sc.outputs.sample_every
            wall = w.run_toward(min(t_next, t_end), first)
            first = False
            st["wall"] += wall
            if w.reached(t_next):
                w.dump(dump_name(SAMPLE, st["samples"]), "all", sc.outputs.velocity)
                st["samples"] += 1
            if w.reached(t_end):
                st["stage"] = "done"
            st["natoms_now"] = int(w.lmp.get_natoms())
            w.save()
            w.progress(wall, st["n_atoms"] * w.last_steps)

    def expected_time(self, scene: Scene) -> float:
        """compress + t_max."""
        return self.compress_time + scene.steady.t_max

    # -- products --
    def z_origin(self, run_dir: Path, box: dict) -> float:
        """The bottom of the box."""
        return box["zlo"]

    def lateral_box(self, R: float, box: dict) -> tuple[float, float]:
        """The dump's Lx, Ly (the box was compressed to them)."""
        return box["Lx"], box["Ly"]

    def spacetime_top(self, first: dict, z0: float, c: float, box: dict) -> float:
        """The box height."""
        return box["Lz"]

    def spacetime_every(self, outputs: Outputs) -> float:
        """The snapshots of the shear stage."""
        return outputs.sample_every
