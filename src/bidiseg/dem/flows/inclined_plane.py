"""The inclined plane (chute) of §2.1: gravity at theta to the slope normal over a rough frozen base.

Periodic in x (down-slope) and y, a flat frictional wall at z = 0 under the base.  Placement: the base (layered or
§2.1's mixed monolayer) at the bottom, then the flowing grains as a layer of large grains with the small grains on
top (or the reverse, §2.1's check).  Stages: ``settle`` (normal gravity onto the wall) -> ``flow`` (base frozen,
gravity tilted to theta, until steady or t_max) -> ``sample`` (n_samples dumps ``sample_every`` apart).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import cos, pi, radians, sin
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..deck import co_moving_fraction, neighbor_skin, wall_commands
from ..flow import Flow
from ..layout import BASE, SAMPLE, SPACETIME, base_file, dump_name
from ..place import Placement, draw_diameters, lattice, monolayer
from ..species import Species, sphere_mass

if TYPE_CHECKING:
    from ..scene import Outputs, ParticleSet, Scene
    from ..worker import Worker

__all__ = ["InclinedPlane", "BASES", "INITIAL_CONDITIONS", "MIXED_BASE_AREA_FRACTION", "MIXED_BASE_FILL",
           "mixed_base", "layered_base"]

#: the kinds of frozen base (:class:`InclinedPlane` ``base``)
BASES = ("layered", "mixed")
#: §2.1's two starts: small grains on top of the large, or the reverse
INITIAL_CONDITIONS = ("small_on_top", "large_on_top")

#: The mixed base (§2.1): area fraction of its large-grain monolayer, and the fraction of the voids of the slab
#: 0 < z < d^l that its small grains fill (at packing 0.58): the large grains' caps stand ~0.2 d^l proud.
MIXED_BASE_AREA_FRACTION = 0.45
MIXED_BASE_FILL = 0.8


def mixed_base(rng: np.random.Generator, R: float, poly_l: float, poly_s: float, Lx: float, Ly: float):
    """§2.1's rough base: a random monolayer of large grains on the plane, small grains poured into its gaps.

    Parameters
    ----------
    rng : numpy.random.Generator
    R : float
        Size ratio.
    poly_l, poly_s : float
        Polydispersity of the large and small grains (diameters uniform in d (1 +- poly)).
    Lx, Ly : float
        Lateral box in d^s.

    Returns
    -------
    tuple
        (positions (N, 3), diameters, atom types, top of the placed base).
    """
    A = Lx * Ly
    n_l = max(1, int(round(MIXED_BASE_AREA_FRACTION * A / (pi / 4 * R**2))))
    db_l = R * (1 + poly_l * (2 * rng.random(n_l) - 1)) if poly_l > 0 else np.full(n_l, R)
    xb_l = monolayer(db_l, Lx, Ly, rng)
    voids = A * R - np.sum(pi / 6 * db_l**3)
    db_s = draw_diameters(rng, 1.0, poly_s, 0.58 * MIXED_BASE_FILL * voids)
    xb_s, z = lattice(db_s, Lx, Ly, 1.05 * db_l.max(), rng)  # poured from above the large grains
    x = np.vstack([xb_l, xb_s])
    d = np.concatenate([db_l, db_s])
    t = np.concatenate([np.full(len(db_l), Species.LARGE), np.full(len(db_s), Species.SMALL)])
    return x, d, t, z


def layered_base(rng: np.random.Generator, R: float, poly_l: float, poly_s: float, Lx: float, Ly: float,
                 thickness: float):
    """The mini-era base: a 50/50 (by volume) mixture of ``thickness`` d^l at Phi ~ 0.6, large lattice first.

    Parameters
    ----------
    rng : numpy.random.Generator
    R : float
        Size ratio.
    poly_l, poly_s : float
        Polydispersity of the large and small grains (diameters uniform in d (1 +- poly)).
    Lx, Ly : float
        Lateral box in d^s.
    thickness : float
        Thickness of the base in d^l (its volume, 0.6 thickness R Lx Ly, is half large, half small).

    Returns
    -------
    tuple
        (positions (N, 3), diameters, atom types, top of the placed base), as :func:`mixed_base`.
    """
    Vb = 0.6 * thickness * R * Lx * Ly
    db_l = draw_diameters(rng, R, poly_l, 0.5 * Vb)
    db_s = draw_diameters(rng, 1.0, poly_s, 0.5 * Vb)
    xb_l, z = lattice(db_l, Lx, Ly, 0.0, rng)
    xb_s, z = lattice(db_s, Lx, Ly, z, rng)
    x = np.vstack([xb_l, xb_s])
    d = np.concatenate([db_l, db_s])
    t = np.concatenate([np.full(len(db_l), Species.LARGE), np.full(len(db_s), Species.SMALL)])
    return x, d, t, z


@dataclass(frozen=True)
class InclinedPlane(Flow):
    """Gravity at angle theta to the slope normal; periodic in x (down-slope) and y; a rough frozen base.

    Parameters
    ----------
    theta : float
        Slope angle in degrees.
    Lx, Ly : float
        Lateral box in d^l.
    base_thickness : float
        Thickness of the layered base in d^l (a thin base lets the flow accelerate).
    settle_time : float
        Duration of the settling stage.
    initial_surface_velocity : float
        0 = start at rest (the paper).  > 0: seed a Bagnold profile u = u0 (1 - (1 - z/h)^(3/2)) when the slope
        tilts, to shorten the spin-up (the steady state does not depend on the initial condition, §2.1).
    kind : str
        ``"inclined_plane"``.
    base : str
        ``"layered"`` (the mini-era base: a large-grain lattice with small grains settled on it, base_thickness
        d^l) or ``"mixed"`` (§2.1: one frozen monolayer of large grains with its gaps filled by frozen small
        grains, so the base is rough at both scales and small grains of the flow cannot enter it).
    initial_condition : str
        §2.1: ``"small_on_top"`` (a layer of small grains on a layer of large ones, the paper's) or
        ``"large_on_top"`` (the paper's check that the steady state does not depend on the start).
    settle_damping : float
        Viscous drag rate (1/time, force = -rate m v) while settling, so a paper-depth column lands at its
        terminal speed g/rate instead of ~(2 g H)^1/2: a 250 d^s fall at t_c = 0.04 pushed base grains through
        the wall.
    """

    theta: float = 25.0
    Lx: float = 12.0
    Ly: float = 8.0
    base_thickness: float = 2.0
    settle_time: float = 30.0
    initial_surface_velocity: float = 0.0
    kind: str = "inclined_plane"
    base: str = "layered"
    initial_condition: str = "small_on_top"
    settle_damping: float = 0.0

    stages = ("settle", "flow", "sample")
    boundary = "p p f"
    triclinic = False
    products = ("profiles", "cgscan", "snapshots", "spacetime")
    keyless_defaults = {"base": "layered", "initial_condition": "small_on_top", "settle_damping": 0.0}

    def __post_init__(self) -> None:
        if self.base not in BASES:
            raise ValueError(f"base must be one of {BASES}, got {self.base!r}")
        if self.initial_condition not in INITIAL_CONDITIONS:
            raise ValueError(f"initial_condition must be one of {INITIAL_CONDITIONS}, got {self.initial_condition!r}")

    def check(self, particles: ParticleSet) -> None:
        """The amount of material is a mass per area."""
        if particles.mass_per_area is None:
            raise ValueError("an inclined-plane scene needs particles.mass_per_area")

    def box(self, R: float) -> tuple[float, float]:
        """Lx, Ly in d^s."""
        return self.Lx * R, self.Ly * R

    def place(self, scene: Scene, rng: np.random.Generator) -> Placement:
        """The base, then the flowing grains in two layers (§2.1's start, or large on top); box height 1.5 z + 10 R."""
        p, R = scene.particles, scene.particles.R
        Lx, Ly = self.box(R)
        V = p.mass_per_area * Lx * Ly  # rho_* = 1: mass = volume
        if p.intruder:
            d_l = np.array([R])
            d_s = draw_diameters(rng, 1.0, p.poly_s, V - pi / 6 * R**3)
        else:
            d_s = draw_diameters(rng, 1.0, p.poly_s, p.phibar * V)
            d_l = draw_diameters(rng, R, p.poly_l, (1 - p.phibar) * V)
        if self.base == "mixed":
            xb, db, tb, z = mixed_base(rng, R, p.poly_l, p.poly_s, Lx, Ly)
        else:
            xb, db, tb, z = layered_base(rng, R, p.poly_l, p.poly_s, Lx, Ly, self.base_thickness)
        # the flowing grains (§2.1): small on a layer of large (the paper's start), or large on small
        order = [(d_l, Species.LARGE), (d_s, Species.SMALL)]
        if self.initial_condition == "large_on_top":
            order.reverse()
        xs, ds, ts = [xb], [db], [tb]
        for dv, tv in order:
            xv, z = lattice(dv, Lx, Ly, z, rng)
            xs.append(xv)
            ds.append(dv)
            ts.append(np.full(len(dv), tv))
        x, d, t = np.vstack(xs), np.concatenate(ds), np.concatenate(ts)
        return Placement(x, d, t, (Lx, Ly, 1.5 * z + 10 * R), len(db))

    # -- the deck --
    @staticmethod
    def groups(n_base: int) -> list[str]:
        """LAMMPS groups: the base (the first ``n_base`` atoms), the flowing grains and their large ones."""
        return [
            f"group base id 1:{n_base}" if n_base else "group base empty",
            "group flow subtract all base",
            "group flowL intersect flow large",
        ]

    def settle_commands(self, scene: Scene) -> list[str]:
        """Stage 1: everything settles under normal gravity onto the wall."""
        cmds = wall_commands(scene) + ["fix grav all gravity 1.0 vector 0 0 -1", "fix nve all nve/sphere"]
        rate = self.settle_damping
        if rate > 0:  # drag proportional to mass (rho_* = 1): fix viscous gamma is per particle, scaled per type
            R = scene.particles.R
            cmds.append(f"fix settledrag all viscous {rate * sphere_mass(1.0):.10g} scale {Species.LARGE} {R**3:.10g}")
        return cmds

    def flow_commands(self, scene: Scene, fresh: bool) -> list[str]:
        """Stage 2: freeze the settled base (no integration, zero velocity), tilt gravity.

        Parameters
        ----------
        scene : Scene
        fresh : bool
            True straight after settling (the settle fixes are removed, the base stopped, the seed profile set);
            False when resuming from a restart file, which holds no fixes.

        Returns
        -------
        list of str
        """
        th = radians(self.theta)
        cmds = []
        if fresh:
            cmds += ["unfix nve", "unfix grav", "unfix wall", "velocity base set 0 0 0", "fix freeze base setforce 0 0 0"]
            if self.settle_damping > 0:
                cmds += ["unfix settledrag"]
        else:
            cmds += ["fix freeze base setforce 0 0 0"]
        cmds += wall_commands(scene, "flow")
        u0 = self.initial_surface_velocity
        if fresh and u0 > 0:
            R = scene.particles.R
            zb = (R if self.base == "mixed" else self.base_thickness * R)  # base top, approximately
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
        if co_moving_fraction(scene) is not None:  # flowing grains whose bottom is within the skin of the wall
            pa, skin = scene.particles, neighbor_skin(scene)
            reach_s, reach_l = 0.5 * (1 + pa.poly_s) + skin, 0.5 * pa.R * (1 + pa.poly_l) + skin  # largest radii
            cmds += [f"region nearwallS block INF INF INF INF INF {reach_s:.10g} units box",
                     f"region nearwallL block INF INF INF INF INF {reach_l:.10g} units box",
                     "variable nearwall equal count(flow,nearwallS)+count(flowL,nearwallL)"]
        return cmds

    # -- the co-moving frame (performance only: deck.CO_MOVING) --
    @staticmethod
    def frame_speed(worker: Worker) -> float:
        """The speed of the frame the next chunk steps in: ``deck.CO_MOVING`` of the mean flow velocity, or 0 (the
        lab frame) for other tiers, before the flow moves down-slope, and while a flowing grain is within reach of
        the wall at z = 0 (its centre below its species' largest radius plus the skin; a small grain resting on the
        base is not: the wall is re-created to move with the frame, which would drop that contact's history;
        :meth:`run_chunk` counts the chunks that end with one there).

        Parameters
        ----------
        worker : bidiseg.dem.worker.Worker
            The running worker, in the lab frame.

        Returns
        -------
        float
            V, d^s/(d^s/g)^(1/2).
        """
        f = co_moving_fraction(worker.scene)
        if f is None or float(worker.lmp.extract_variable("nearwall")) > 0:
            return 0.0
        return max(f * float(worker.lmp.extract_variable("vx")), 0.0)

    @staticmethod
    def frame_commands(scene: Scene, V: float, enter: bool) -> list[str]:
        """Into (``enter``) or out of the frame moving down-slope at ``V``: the flowing grains' x velocity shifted by
        -V (+V back), the frozen base moved at -V (``fix move``; stopped again on leaving) and the wall at z = 0
        sheared at -V.  Galilean invariance: every contact, damping and gravity force is the lab frame's; positions
        differ by the uniform translation -V t along the periodic x, which no profile sees.

        Parameters
        ----------
        scene : Scene
            The run (its contact law renders the wall).
        V : float
            The frame speed (> 0).
        enter : bool
            True into the frame, False back to the lab.

        Returns
        -------
        list of str
        """
        wall = wall_commands(scene, "flow")[0]
        cmds = [f"variable frame_vx atom vx{'-' if enter else '+'}{V:.17g}",
                "velocity flow set v_frame_vx NULL NULL units box", "unfix wall"]
        if enter:
            return cmds + [f"{wall} shear x {-V:.17g}", f"velocity base set {-V:.17g} 0 0 units box",
                           f"fix frame base move linear {-V:.17g} 0 0 units box"]
        return cmds + [wall, "unfix frame", "velocity base set 0 0 0 units box"]

    def run_chunk(self, worker: Worker, step, *args) -> float:
        """``step(*args)`` in the co-moving frame (:meth:`frame_speed`), back in the lab frame after it: restarts,
        dumps and the measured velocity are always the lab frame's.  A chunk that ends with a flowing grain within
        reach of the wall (so the wall re-created on leaving drops its history) is counted in the state's
        ``frame_wall_exits``.

        Parameters
        ----------
        worker : bidiseg.dem.worker.Worker
            The running worker, in the lab frame.
        step : callable
            The worker's ``run_for`` or ``run_toward``.
        *args
            Its arguments.

        Returns
        -------
        float
            The wall time ``step`` returned.
        """
        V = self.frame_speed(worker)
        if V > 0:
            worker.cmds(self.frame_commands(worker.scene, V, True))
        wall = step(*args)
        if V > 0:
            if float(worker.lmp.extract_variable("nearwall")) > 0:
                worker.state["frame_wall_exits"] = worker.state.get("frame_wall_exits", 0) + 1
            worker.cmds(self.frame_commands(worker.scene, V, False))
        return wall

    def deck_stages(self, scene: Scene) -> list[tuple[str, list[str]]]:
        """``settle`` then ``flow`` (the sampling stage issues no commands of its own)."""
        return [("settle", self.settle_commands(scene)), ("flow", self.flow_commands(scene, True))]

    # -- the run --
    def run(self, worker: Worker, fresh: bool) -> None:
        """settle -> flow (until steady or t_max; space-time dumps if asked) -> sample; dumps the base once."""
        w, sc, st = worker, worker.scene, worker.state
        w.cmds(self.groups(st["n_base"]))
        n_flow = st["n_atoms"] - st["n_base"]
        first = True
        if st["stage"] == "settle":
            w.cmds(self.settle_commands(sc))
            while not w.reached(self.settle_time):
                wall = w.run_toward(self.settle_time, first)
                first = False
                st["wall"] += wall
                w.save()
                w.progress(wall, st["n_atoms"] * w.last_steps)
            st["stage"], st["stage_start"] = "flow", w.time()
            w.cmds(self.flow_commands(sc, fresh=True))
        else:
            w.cmds(self.flow_commands(sc, fresh=False))
        while st["stage"] == "flow":
            wall = self.run_chunk(w, w.run_for, w.chunk, first)
            first = False
            st["wall"] += wall
            t = w.time()
            vx = float(w.lmp.extract_variable("vx"))
            com = float(w.lmp.extract_variable("comL"))
            st["history"].append([t, vx, com])
            if sc.outputs.spacetime and t - st["stage_start"] >= (st["spacetime"] + 1) * sc.outputs.spacetime_every - 1e-9:
                w.dump(dump_name(SPACETIME, st["spacetime"]), "flow", sc.outputs.velocity)
                st["spacetime"] += 1
            if w.steady_reached(t) or t - st["stage_start"] >= sc.steady.t_max:
                st["steady_at"] = t if w.steady_reached(t) else None
                st["stage"], st["stage_start"] = "sample", t
            w.save()
            w.progress(wall, n_flow * w.last_steps)
        if not base_file(w.dir).exists():  # once: in the co-moving frame the base's x drifts from chunk to chunk
            w.dump(BASE, "base", False)
        while st["stage"] == "sample":
            if self.sampled_enough(w):  # judged on resuming too: a run adopted into resampling may be done
                st["stage"] = "done"
                w.save()
                break
            t_next = st["stage_start"] + (st["samples"] + 1) * sc.outputs.sample_every
            wall = self.run_chunk(w, w.run_toward, t_next, first)
            first = False
            st["wall"] += wall
            if w.reached(t_next):
                w.dump(dump_name(SAMPLE, st["samples"]), "flow", sc.outputs.velocity)
                st["samples"] += 1
            w.save()
            w.progress(wall, n_flow * w.last_steps)

    def sampled_enough(self, worker: Worker) -> bool:
        """Whether the sampling is over: ``n_samples`` taken (and ``steady.min_samples``), and with
        ``steady.resample`` the last ``n_samples`` level (:func:`bidiseg.steadiness.drift_test` on their dumps) or
        the flow time at its bound (``t_max + max(n_samples, min_samples) * sample_every``).  Records
        ``state["sample_window"]``: the first and last sample judged, the test's numbers, the last sample's mean
        velocity and large-grain centre of mass (``u_last``, ``z_com_last``) and whether the bound ended it.

        Parameters
        ----------
        worker : bidiseg.dem.worker.Worker
            The running worker (its state and dumps).

        Returns
        -------
        bool
        """
        from ... import steadiness
        from ..products import sample_stats

        sc, st = worker.scene, worker.state
        n = sc.outputs.n_samples
        if st["samples"] < max(n, sc.steady.min_samples):
            return False
        if not sc.steady.resample:
            return True
        if st["samples"] > 999:
            raise RuntimeError(f"{worker.dir}: more than 999 samples; the sample dumps' names hold three digits")
        if worker.nprocs > 1:  # every rank reads the dumps rank 0 renamed: a collective command orders them
            worker.lmp.command("run 0 post no")
        first = st["samples"] - n
        t, u, z_com = sample_stats(worker.dir, sc, range(first, st["samples"]))
        test = steadiness.drift_test(t, z_com, u if sc.outputs.velocity else None)
        bound = worker.time() - self.time_origin() >= sc.flow_bound - 1e-9
        st["sample_window"] = {"first": first, "last": st["samples"] - 1,
                               **{k: float(v) for k, v in test.items() if k != "steady"},
                               "u_last": float(u[-1]), "z_com_last": float(z_com[-1]),
                               "steady": test["steady"], "bound": bool(bound and not test["steady"])}
        return bool(test["steady"] or bound)

    def expected_time(self, scene: Scene) -> float:
        """settle + t_max + sampling (at least ``steady.min_samples`` samples): settle + ``scene.flow_bound``."""
        return self.settle_time + scene.flow_bound

    # -- products --
    def time_origin(self) -> float:
        """The flow starts when settling ends."""
        return self.settle_time

    def z_origin(self, run_dir: Path, box: dict) -> float:
        """The top of the frozen base (:func:`bidiseg.dem.products.base_top`)."""
        from ..products import base_top

        return base_top(run_dir)

    def lateral_box(self, R: float, box: dict) -> tuple[float, float]:
        """The scene's own Lx, Ly (the dump's box is the same, to its printed digits)."""
        return self.box(R)

    def spacetime_top(self, first: dict, z0: float, c: float, box: dict) -> float:
        """Above the highest grain of the first dump by 3c + 1 d^s."""
        return first["z"].max() - z0 + 3 * c + 1

    def spacetime_every(self, outputs: Outputs) -> float:
        """The space-time dumps of the flow stage."""
        return outputs.spacetime_every

    def product_attrs(self) -> dict[str, float]:
        """The slope angle."""
        return {"theta": self.theta}
