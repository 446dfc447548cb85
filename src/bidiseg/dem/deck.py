"""LAMMPS commands assembled from a scene's effects, and nothing else.

``setup`` (units, box, contact law, neighbour lists), then one block per flow effect:
inclined plane = ``settle`` (normal gravity onto a flat granular wall) then ``flow`` (base frozen, gravity
tilted to theta); simple shear = ``compress`` (remap x + viscous damping to Phi) then ``shear``
(velocity ramp + fix deform xz erate remap v flip yes).  Output commands are issued by the worker only for
the outputs the scene requests.  ``deck_text`` renders the full sequence for inspection and hashing.
"""

from __future__ import annotations

import hashlib
from math import cos, pi, radians, sin

from .scene import Contact, InclinedPlane, Scene, SimpleShear

SMALL, LARGE = 1, 2


def _mass(d: float) -> float:
    return pi / 6 * d**3  # rho_* = 1


def pair_commands(scene: Scene) -> list[str]:
    """pair granular: hooke + linear_history tangential, mass_velocity damping, per species pair k_n."""
    c: Contact = scene.contact
    R = scene.particles.R
    m = {SMALL: _mass(1.0), LARGE: _mass(R)}
    sync = " synchronized_verlet" if c.synchronized_verlet else ""
    cmds = ["pair_style granular"]
    for i, j in ((SMALL, SMALL), (SMALL, LARGE), (LARGE, LARGE)):
        m_eff = m[i] * m[j] / (m[i] + m[j])
        kn = c.k_n(m_eff)
        cmds.append(
            f"pair_coeff {i} {j} hooke {kn:.10g} {c.eta_n0:.10g} tangential linear_history "
            f"{c.kt_over_kn * kn:.10g} {c.gt_over_gn:.10g} {c.mu:.10g} damping mass_velocity{sync}"
        )
    return cmds


def wall_commands(scene: Scene, group: str = "all") -> list[str]:
    """A flat frictional granular wall at z = 0 (supports the base while it settles, catches percolators)."""
    c = scene.contact
    kn = c.k_n(_mass(1.0))  # wall: m_eff = the particle's own mass; use the small-particle value
    return [
        f"fix wall {group} wall/gran granular hooke {kn:.10g} {c.eta_n0:.10g} tangential linear_history "
        f"{c.kt_over_kn * kn:.10g} {c.gt_over_gn:.10g} {c.mu:.10g} damping mass_velocity zplane 0.0 NULL"
    ]


def setup_commands(scene: Scene, data_file: str | None, restart_file: str | None = None) -> list[str]:
    chute = isinstance(scene.flow, InclinedPlane)
    cmds = ["units lj", "atom_style sphere", "atom_modify map array", "dimension 3"]
    if chute:
        cmds += ["boundary p p f", "processors * * 1"]  # never split along the tall, mostly empty z
    else:
        cmds += ["boundary p p p", "processors * * 1"]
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
        "group small type 1",
        "group large type 2",
    ]
    return cmds


def chute_groups(n_base: int) -> list[str]:
    return [
        f"group base id 1:{n_base}" if n_base else "group base empty",
        "group flow subtract all base",
        "group flowL intersect flow large",
    ]


def settle_commands(scene: Scene) -> list[str]:
    """Inclined plane, stage 1: everything settles under normal gravity onto the wall."""
    cmds = wall_commands(scene) + ["fix grav all gravity 1.0 vector 0 0 -1", "fix nve all nve/sphere"]
    rate = scene.flow.settle_damping
    if rate > 0:  # drag proportional to mass (rho_* = 1): fix viscous gamma is per particle, scaled per type
        R = scene.particles.R
        cmds.append(f"fix settledrag all viscous {rate * _mass(1.0):.10g} scale {LARGE} {R**3:.10g}")
    return cmds


def flow_commands(scene: Scene, fresh: bool) -> list[str]:
    """Inclined plane, stage 2: freeze the settled base (no integration, zero velocity), tilt gravity."""
    assert isinstance(scene.flow, InclinedPlane)
    th = radians(scene.flow.theta)
    cmds = []
    if fresh:
        cmds += ["unfix nve", "unfix grav", "unfix wall", "velocity base set 0 0 0", "fix freeze base setforce 0 0 0"]
        if scene.flow.settle_damping > 0:
            cmds += ["unfix settledrag"]
    else:
        cmds += ["fix freeze base setforce 0 0 0"]
    cmds += wall_commands(scene, "flow")
    u0 = scene.flow.initial_surface_velocity
    if fresh and u0 > 0:
        R = scene.particles.R
        zb = (R if scene.flow.base == "mixed" else scene.flow.base_thickness * R)  # base top, approximately
        h = scene.particles.mass_per_area / 0.58  # flow depth at Phi ~ 0.58
        cmds += [
            # zeta = (z - zb)/h clamped to [0, 1] with ternary (LAMMPS has no math min/max)
            f"variable zeta atom (z-{zb:.10g})/{h:.10g}",
            f"variable useed atom ternary(v_zeta<0,0,ternary(v_zeta>1,{u0:.10g},{u0:.10g}*(1-abs(1-v_zeta)^1.5)))",
            "velocity flow set v_useed NULL NULL units box",
        ]
    cmds += [
        "neigh_modify exclude group base base",
        f"fix grav flow gravity 1.0 vector {sin(th):.15g} 0 {-cos(th):.15g}",
        "fix nve flow nve/sphere",
        "variable vx equal vcm(flow,x)",  # mass-weighted mean down-slope velocity of the flowing grains
        "variable comL equal xcm(flowL,z)",  # large-particle centre of mass height
    ]
    return cmds


def compress_commands(scene: Scene, L_target: tuple[float, float, float]) -> list[str]:
    """Simple shear, stage 1: shrink the loose box to the target (Phi) with remap x and viscous damping."""
    Lx, Ly, Lz = L_target
    return [
        "fix nve all nve/sphere",
        "fix visc all viscous 0.5",
        f"fix comp all deform 1 x final 0 {Lx:.10g} y final 0 {Ly:.10g} z final 0 {Lz:.10g} remap x",
    ]


def shear_commands(scene: Scene, fresh: bool) -> list[str]:
    """Simple shear, stage 2: linear velocity ramp u = gammadot z, then fix deform xz erate, remap v."""
    assert isinstance(scene.flow, SimpleShear)
    g = scene.flow.gammadot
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


def deck_text(scene: Scene) -> str:
    """The full command sequence of a fresh run, as text (for the deck hash and for reading)."""
    cmds = setup_commands(scene, "placement.data")
    if isinstance(scene.flow, InclinedPlane):
        cmds += ["# stage: settle"] + settle_commands(scene) + ["# stage: flow"] + flow_commands(scene, True)
    else:
        cmds += ["# stage: compress"] + compress_commands(scene, (0, 0, 0)) + ["# stage: shear"]
        cmds += shear_commands(scene, True)
    return "\n".join(cmds) + "\n"


def deck_hash(scene: Scene) -> str:
    return hashlib.sha256(deck_text(scene).encode()).hexdigest()[:16]
