"""Contact-law checks on two and three particles, in-process LAMMPS (no files).

``collide`` measures a binary collision: contact duration / t_c, normal restitution and the kinetic
energy (translational + rotational) before and after, for any diameters and impact parameter with spin:
the per-pair k_n must give the same t_c for small-small, small-large and large-large, and a frictional,
spinning contact at a large size ratio must not gain energy (cf. arXiv 2410.14798).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import deck
from .engine import preload_mpi
from .scene import Contact, ParticleSet, Scene, SimpleShear


@dataclass
class Collision:
    contact_time_over_tc: float
    restitution: float
    energy_ratio: float  # final / initial kinetic (translational + rotational)
    max_energy_ratio: float  # the largest ratio seen at any step


def _lammps(R: float, contact: Contact, d: list[float]):
    preload_mpi()
    from lammps import lammps

    sc = Scene("check", SimpleShear(), ParticleSet(R=R, phibar=0.5, mass_per_area=None, solids_fraction=0.5), contact)
    L = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    L.commands_list(["units lj", "atom_style sphere", "atom_modify map array", "boundary f f f", "comm_modify vel yes",
                     "region box block -60 60 -60 60 -60 60", "create_box 2 box"])
    return L, sc


def _energy(L) -> float:
    return float(L.extract_compute("ke", 0, 0) + L.extract_compute("rke", 0, 0))


def collide(d1: float, d2: float, contact: Contact, v: float = 1.0, b: float = 0.0, omega: float = 0.0) -> Collision:
    """Particle 2 (diameter d2) hits particle 1 at speed v, impact parameter b, with spin omega about z."""
    R = max(d1, d2, 1.0)
    L, sc = _lammps(R, contact, [d1, d2])
    D = (d1 + d2) / 2
    try:
        L.commands_list([
            f"create_atoms {1 if d1 < R else 2} single 0 0 0",
            f"create_atoms {1 if d2 < R else 2} single {np.sqrt(D**2 - b**2) + 0.002:.12g} {b:.12g} 0",
            f"set atom 1 diameter {d1} density 1", f"set atom 2 diameter {d2} density 1",
            *deck.pair_commands(sc),
            f"timestep {contact.dt}", "neighbor 0.3 bin", "fix nve all nve/sphere",
            f"set atom 2 vx {-v} omega 0 0 {omega}", "compute ke all ke", "compute rke all erotate/sphere",
            "variable dx equal x[2]-x[1]", "variable dy equal y[2]-y[1]", "run 0",
        ])
        E0 = _energy(L)
        steps, Emax = 0, E0
        for _ in range(3 * contact.steps_per_tc + 200):
            L.command("run 1 pre no post no")
            if np.hypot(L.extract_variable("dx"), L.extract_variable("dy")) < D:
                steps += 1
            Emax = max(Emax, _energy(L))
        vel = L.numpy.extract_atom("v")[:2].copy()
        E1 = _energy(L)
    finally:
        L.close()
    return Collision(steps * contact.dt / contact.t_c, (vel[1, 0] - vel[0, 0]) / v, E1 / E0, Emax / E0)
