"""LAMMPS commands assembled from a scene's effects, and nothing else.

``setup`` (units, the flow's boundaries, the contact law, neighbour lists), then the stages of the scene's flow
(:meth:`bidiseg.dem.flow.Flow.deck_stages`): inclined plane = ``settle`` (normal gravity onto a flat granular
wall) then ``flow`` (base frozen, gravity tilted to theta); simple shear = ``compress`` (remap x + viscous damping
to Phi) then ``shear`` (velocity ramp + fix deform xz erate remap v flip yes).  The contact law renders its own
pair and wall text (:class:`bidiseg.dem.scene.Contact`).  Output commands are issued by the worker only for the
outputs the scene requests.  ``deck_text`` renders the full sequence for inspection and hashing.
"""

from __future__ import annotations

import hashlib
from typing import TYPE_CHECKING

from .species import Species

if TYPE_CHECKING:
    from .scene import Scene

__all__ = ["NEIGHBOR_SKIN", "DEFAULT_SKIN", "neighbor_skin", "CO_MOVING", "co_moving_fraction", "pair_commands",
           "wall_commands", "setup_commands",
           "deck_text", "deck_hash"]

#: the neighbour skin (d^s) of the multi-style lists, everywhere but the tiers named in :data:`NEIGHBOR_SKIN`:
#: 0.3 beat 0.1 and 0.6 on the mini flows (../shared/notes/lammps-facts.md)
DEFAULT_SKIN = 0.3

#: A tier's own neighbour skin.  Performance only (the lists hold every pair within cutoff + skin whatever it is):
#: a deep flow's surface moves ~0.08 d^s per step at t_c = 0.04, so skin 0.3 rebuilds the lists every 2 steps
#: and they take 47 % of the time.  benchmarks/dem_skin.py on the deep R = 6, phibar = 0.5 flow at t = 800
#: (13,155 grains, mean u 68), per CPU second: skin 0.3 1.37 M atom-steps, 0.45 x1.18, 0.6 x1.25, 0.8 x1.23; again
#: on the R = 6, phibar = 0.7 large-on-top flow at t = 1520 (26,926 grains; results/dem_skin.json): 0.3 1.01 M,
#: 0.45 x1.10, 0.6 x1.20, 0.8 x1.15, and in the co-moving frame (:data:`CO_MOVING`) 0.6 is still the best.
NEIGHBOR_SKIN = {"deep": 0.6}


def neighbor_skin(scene: Scene) -> float:
    """The neighbour skin the scene's deck uses: its tier's (:data:`NEIGHBOR_SKIN`) or :data:`DEFAULT_SKIN`.

    Parameters
    ----------
    scene : Scene
        The run.

    Returns
    -------
    float
        Skin in d^s.
    """
    return NEIGHBOR_SKIN.get(scene.tier, DEFAULT_SKIN)


#: A tier's co-moving frame: its chutes step each chunk in a frame moving down-slope at this fraction of the flowing
#: grains' mean velocity (:meth:`bidiseg.dem.scene.InclinedPlane.frame_commands`), and return to the lab frame before
#: anything is measured, dumped or written.  Performance only, like the skin: Galilean invariance (gravity, contacts
#: and damping see relative velocities; the frozen base and the wall move at minus the frame speed), so the lists are
#: rebuilt when the fastest grain *relative to the frame* has moved skin/2.  The base, at rest in the lab, then moves
#: too, so the best frame is about half the surface speed, ~0.8 of the mean (a Bagnold profile's mean is 0.6 of its
#: surface).  Measured on the deep R = 6, phibar = 0.7 large-on-top flow at t = 1520 (26,926 grains, mean u 74),
#: 1000 steps at skin 0.6, CPU seconds: lab 22.7 (250 builds), frame 50 19.5 (166), 60 19.2 (161), 70 19.6 (166);
#: benchmarks/dem_skin.py, 0.8 of the mean against the lab: 1.42 against 1.21 M atom-steps per CPU s (151 against
#: 250 builds), x1.17; at skin 0.3 x1.31, 0.45 x1.25, 0.8 x1.16.
CO_MOVING = {"deep": 0.8, "paper": 0.8}


def co_moving_fraction(scene: Scene) -> float | None:
    """The scene's co-moving frame speed as a fraction of the mean flow velocity (:data:`CO_MOVING`), or None.

    Parameters
    ----------
    scene : Scene
        The run.

    Returns
    -------
    float or None
        None for tiers that step in the lab frame and for flows other than the inclined plane.
    """
    return CO_MOVING.get(scene.tier) if scene.flow.kind == "inclined_plane" else None


def pair_commands(scene: Scene) -> list[str]:
    """pair granular: hooke + linear_history tangential, mass_velocity damping, per species pair k_n.

    Parameters
    ----------
    scene : Scene
        The run (its contact law and size ratio).

    Returns
    -------
    list of str
        ``pair_style granular`` and one ``pair_coeff`` per species pair
        (:meth:`bidiseg.dem.scene.Contact.pair_commands`).
    """
    return scene.contact.pair_commands(scene.particles.R)


def wall_commands(scene: Scene, group: str = "all") -> list[str]:
    """A flat frictional granular wall at z = 0 (supports the base while it settles, catches percolators).

    Parameters
    ----------
    scene : Scene
        The run (its contact law).
    group : str
        The LAMMPS group it acts on.

    Returns
    -------
    list of str
        One ``fix wall/gran`` command (:meth:`bidiseg.dem.scene.Contact.wall_command`).
    """
    return [scene.contact.wall_command(group)]


def setup_commands(scene: Scene, data_file: str | None, restart_file: str | None = None) -> list[str]:
    """Units, box boundaries, neighbour lists and comm, the particles (placement or restart), the contact law,
    the time step and the species groups.

    Parameters
    ----------
    scene : Scene
        The run.
    data_file : str or None
        The placement data file of a fresh run.
    restart_file : str, optional
        A restart file to resume from instead (then ``data_file`` is ignored).

    Returns
    -------
    list of str
        LAMMPS input lines, in order.
    """
    cmds = ["units lj", "atom_style sphere", "atom_modify map array", "dimension 3"]
    # never split along z: for a chute, the tall, mostly empty direction
    cmds += [f"boundary {scene.flow.boundary}", "processors * * 1"]
    # multi-style neighbour lists and comm (small and large as separate types): 2.9x faster at R = 6; the tier's skin.
    # The comm mode is saved in restart files, so it is set again explicitly after reading one.
    neigh = [f"neighbor {neighbor_skin(scene):g} multi", "comm_modify mode multi vel yes reduce/multi"]
    cmds += neigh
    if restart_file:
        cmds += [f"read_restart {restart_file}", *neigh]
    else:
        cmds += [f"read_data {data_file}"]
    cmds += pair_commands(scene)
    cmds += [
        "neigh_modify delay 0 every 1 check yes",
        f"timestep {scene.contact.dt:.10g}",
        f"group small type {Species.SMALL:d}",
        f"group large type {Species.LARGE:d}",
    ]
    return cmds


def deck_text(scene: Scene) -> str:
    """The full command sequence of a fresh run, as text (for the deck hash and for reading).

    Parameters
    ----------
    scene : Scene
        The run.

    Returns
    -------
    str
        The set-up, then each stage of the flow after a ``# stage: <name>`` line.
    """
    cmds = setup_commands(scene, "placement.data")
    for name, stage in scene.flow.deck_stages(scene):
        cmds += [f"# stage: {name}"] + stage
    return "\n".join(cmds) + "\n"


def deck_hash(scene: Scene) -> str:
    """The first 16 hex digits of the sha256 of :func:`deck_text`.

    Parameters
    ----------
    scene : Scene
        The run.

    Returns
    -------
    str
        16 hex digits, recorded with each launch in the run's provenance.
    """
    return hashlib.sha256(deck_text(scene).encode()).hexdigest()[:16]
