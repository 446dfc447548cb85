"""Contact-law checks on two and three particles, in-process LAMMPS (no files).

``collide`` measures a binary collision: contact duration / t_c, normal restitution and the kinetic
energy (translational + rotational) before and after, for any diameters and impact parameter with spin:
the per-pair k_n must give the same t_c for small-small, small-large and large-large, and a frictional,
spinning contact at a large size ratio must not gain energy (cf. arXiv 2410.14798).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .engine import preload_mpi
from .scene import Contact
from .species import Species

__all__ = ["Collision", "collide"]


@dataclass
class Collision:
    """What :func:`collide` measured.

    Attributes
    ----------
    contact_time_over_tc : float
        Duration of the contact over t_c.
    restitution : float
        Normal restitution (relative normal velocity after over before).
    energy_ratio : float
        Final over initial kinetic energy (translational + rotational).
    max_energy_ratio : float
        The largest ratio seen at any step.
    """

    contact_time_over_tc: float
    restitution: float
    energy_ratio: float
    max_energy_ratio: float


def _lammps():
    preload_mpi()
    from lammps import lammps

    L = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    L.commands_list(["units lj", "atom_style sphere", "atom_modify map array", "boundary f f f", "comm_modify vel yes",
                     "region box block -60 60 -60 60 -60 60", f"create_box {len(Species)} box"])
    return L


def _energy(L) -> float:
    return float(L.extract_compute("ke", 0, 0) + L.extract_compute("rke", 0, 0))


def collide(d1: float, d2: float, contact: Contact, v: float = 1.0, b: float = 0.0, omega: float = 0.0) -> Collision:
    """Particle 2 (diameter d2) hits particle 1 at speed v, impact parameter b, with spin omega about z.

    Parameters
    ----------
    d1, d2 : float
        Diameters in d^s; the larger one sets R (a grain smaller than R is small, else large).
    contact : Contact
        The contact law (its pair commands, with k_n per species pair at size ratio R).
    v : float
        Impact speed.
    b : float
        Impact parameter.
    omega : float
        Spin of particle 2 about z.

    Returns
    -------
    Collision
    """
    R = max(d1, d2, 1.0)
    L = _lammps()
    D = (d1 + d2) / 2

    def species(d: float) -> int:
        return int(Species.SMALL if d < R else Species.LARGE)

    try:
        L.commands_list([
            f"create_atoms {species(d1)} single 0 0 0",
            f"create_atoms {species(d2)} single {np.sqrt(D**2 - b**2) + 0.002:.12g} {b:.12g} 0",
            f"set atom 1 diameter {d1} density 1", f"set atom 2 diameter {d2} density 1",
            *contact.pair_commands(R),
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
