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

__all__ = ["pair_commands", "wall_commands", "setup_commands", "deck_text", "deck_hash"]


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
    # multi-style neighbour lists and comm (small and large as separate types): 2.9x faster at R = 6.
    # The comm mode is saved in restart files, so it is set again explicitly after reading one.
    cmds += ["neighbor 0.3 multi", "comm_modify mode multi vel yes reduce/multi"]
    if restart_file:
        cmds += [f"read_restart {restart_file}", "neighbor 0.3 multi", "comm_modify mode multi vel yes reduce/multi"]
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
