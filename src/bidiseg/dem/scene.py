"""Declarative DEM scenes, composed of effects (§2.1, §3.2, Appendix A).

A :class:`Scene` is one flow effect (a :class:`~bidiseg.dem.flow.Flow`: :class:`InclinedPlane` or
:class:`SimpleShear`, found by kind in the flow registry), one :class:`ParticleSet`, one :class:`Contact` law and
the :class:`Outputs` it asks for.  The LAMMPS deck
(:mod:`bidiseg.dem.deck`) is assembled from these and nothing else: a scene that asks for no velocity dumps none; a
simple-shear scene has no gravity and no base.  Units: d^s = 1, rho_* = 1, g = 1 (time in (d^s/g)^1/2);
simple shear uses gammadot = 1 (time in 1/gammadot).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from math import log, pi
from typing import ClassVar

import numpy as np

from .flow import Flow, without_defaults
from .flows.inclined_plane import BASES, INITIAL_CONDITIONS, InclinedPlane
from .flows.simple_shear import SimpleShear
from .species import Species, sphere_mass

__all__ = ["Scene", "ParticleSet", "Contact", "Outputs", "Steady", "Flow", "InclinedPlane", "SimpleShear", "BASES",
           "INITIAL_CONDITIONS"]


@dataclass(frozen=True)
class ParticleSet:
    """Bidisperse spheres: size ratio R = d^l/d^s, small-particle fraction, +-polydispersity per species.

    For a chute, ``mass_per_area`` (rho_* d^s; the paper: 60) fixes the amount; for simple shear,
    ``solids_fraction`` Phi does.  ``intruder`` = a single large particle (phibar = 1^-).
    """

    R: float
    phibar: float
    mass_per_area: float | None = 60.0
    solids_fraction: float | None = None
    poly_s: float = 0.1
    poly_l: float = 0.1
    intruder: bool = False

    def __post_init__(self) -> None:
        if not (self.R >= 1):
            raise ValueError(f"R must be >= 1, got {self.R}")
        if not self.intruder and not (0 < self.phibar < 1):
            raise ValueError(f"phibar must lie in (0, 1), got {self.phibar}")
        if (self.mass_per_area is None) == (self.solids_fraction is None):
            raise ValueError("give exactly one of mass_per_area (chute) and solids_fraction (shear box)")


@dataclass(frozen=True)
class Contact:
    """Linear spring–dashpot with static friction (§2.1): fixed binary collision time t_c and restitution e
    for every species pair (k_n from the pair's reduced mass), k_t = 2/7 k_n, gamma_t = gamma_n / 2, mu = 0.5,
    dt = t_c / 50; ``synchronized_verlet`` (arXiv 2410.14798) for large size ratios.

    The contact renders its own LAMMPS text: :meth:`pair_commands` (``pair_style granular`` and one ``pair_coeff``
    per species pair) and :meth:`wall_command` (a ``wall/gran`` fix with the same law).
    """

    t_c: float = 0.005
    e: float = 0.8
    mu: float = 0.5
    kt_over_kn: float = 2.0 / 7.0
    gt_over_gn: float = 0.5
    steps_per_tc: int = 50
    synchronized_verlet: bool = True

    @property
    def dt(self) -> float:
        """The time step t_c / steps_per_tc."""
        return self.t_c / self.steps_per_tc

    @property
    def eta_n0(self) -> float:
        """Normal damping rate for LAMMPS ``damping mass_velocity``: eta_n = eta_n0 m_eff, eta_n0 = -2 ln(e)/t_c."""
        return -2.0 * log(self.e) / self.t_c

    def k_n(self, m_eff: float) -> float:
        """Normal stiffness giving collision time t_c at reduced mass m_eff: m_eff (pi^2 + ln^2 e) / t_c^2."""
        return m_eff * (pi**2 + log(self.e) ** 2) / self.t_c**2

    def granular_model(self, m_eff: float) -> str:
        """The ``granular`` model words for reduced mass ``m_eff``: hooke normal, linear_history tangential,
        mass_velocity damping (shared by the pair style and the wall).

        Parameters
        ----------
        m_eff : float
            Reduced mass of the contact (the particle's own mass for a wall).

        Returns
        -------
        str
        """
        kn = self.k_n(m_eff)
        return (f"hooke {kn:.10g} {self.eta_n0:.10g} tangential linear_history "
                f"{self.kt_over_kn * kn:.10g} {self.gt_over_gn:.10g} {self.mu:.10g} damping mass_velocity")

    def pair_commands(self, R: float) -> list[str]:
        """``pair_style granular`` and a ``pair_coeff`` per species pair, k_n from the pair's mean-size masses.

        Parameters
        ----------
        R : float
            Size ratio d^l / d^s (d^s = 1, rho_* = 1).

        Returns
        -------
        list of str
        """
        m = {sp: sphere_mass(sp.diameter(R)) for sp in Species}
        sync = " synchronized_verlet" if self.synchronized_verlet else ""
        cmds = ["pair_style granular"]
        for i, j in ((Species.SMALL, Species.SMALL), (Species.SMALL, Species.LARGE), (Species.LARGE, Species.LARGE)):
            m_eff = m[i] * m[j] / (m[i] + m[j])
            cmds.append(f"pair_coeff {i:d} {j:d} {self.granular_model(m_eff)}{sync}")
        return cmds

    def wall_command(self, group: str = "all") -> str:
        """A flat frictional wall at z = 0 acting on ``group``, with m_eff the mass of a small grain.

        Parameters
        ----------
        group : str
            LAMMPS group the wall acts on.

        Returns
        -------
        str
            The ``fix wall ... wall/gran granular ... zplane 0.0 NULL`` command.
        """
        return f"fix wall {group} wall/gran granular {self.granular_model(sphere_mass(1.0))} zplane 0.0 NULL"


@dataclass(frozen=True)
class Outputs:
    """What the scene must produce.  Only requested dumps are written."""

    profiles: bool = True  # steady, time-averaged phi_s(z), Phi(z)
    velocity: bool = True  # u(z)
    spacetime: bool = False  # phi_s(t, z) at fine c (figures 5-7)
    spacetime_every: float = 10.0
    rdf: bool = False  # large-pair g(r) snapshots
    snapshots: bool = False  # particle positions for renders
    n_samples: int = 10  # steady averaging: 10 snapshots ...
    sample_every: float = 100.0  # ... 100 time units apart (Appendix B)


@dataclass(frozen=True)
class Steady:
    """Steady state is detected, not assumed: the run goes on until the depth-averaged velocity and the
    large-particle centre of mass change by less than these between two consecutive windows.

    With ``resample`` the detector only starts the sampling: the run goes on sampling until its last
    ``Outputs.n_samples`` samples pass :func:`bidiseg.steadiness.drift_test` (the large grains' centre of mass and
    the mean velocity level over them, as the certificate's rate test asks), or its flow time reaches
    ``t_max + n_samples * sample_every``; the earlier samples are set aside (``state.json["sample_window"]``).
    Sampling does not change the trajectory, so this costs no more than the run needs.

    ``min_samples`` (with ``resample``) keeps the sampling going until that many samples are taken, whatever the
    last ``n_samples`` do, and moves the bound to ``t_max + max(n_samples, min_samples) * sample_every``: how a pair
    whose two starts failed their certificate is sampled on (:data:`bidiseg.dem.catalogue.CONTINUED`,
    :func:`bidiseg.steadiness.continuation`); the run of the smaller ``min_samples`` is this one's so far
    (:func:`bidiseg.dem.run.adopt`).
    """

    window: float = 100.0
    rel_velocity: float = 0.03
    com: float = 0.1  # in d^l
    t_min: float = 200.0
    t_max: float = 3000.0
    resample: bool = False
    min_samples: int = 0

    #: fields added after runs were archived: left out of the spec (and so of the key) while they hold this default
    keyless_defaults: ClassVar[dict[str, object]] = {"resample": False, "min_samples": 0}

    def __post_init__(self) -> None:
        if not isinstance(self.min_samples, int) or isinstance(self.min_samples, bool) or not 0 <= self.min_samples <= 999:
            raise ValueError(f"steady.min_samples must be an integer in 0-999 (sample dumps hold three digits), "
                             f"got {self.min_samples!r}")
        if self.min_samples and not self.resample:
            raise ValueError("steady.min_samples extends a resampling run's sampling: it needs steady.resample")

    def spec(self) -> dict:
        """The detector's fields as a dict, without the ``keyless_defaults`` that hold their default.

        Returns
        -------
        dict
        """
        return without_defaults(asdict(self), self.keyless_defaults)

    def plateau(self, history, t: float, t0: float, R: float) -> dict | None:
        """The steady test now: the means of the flow's history over the last two windows.

        Parameters
        ----------
        history : array_like, shape (n, 3)
            Rows [t, mean down-slope velocity, large-grain centre of mass height] of the flow stage.
        t : float
            The time now.
        t0 : float
            Start of the flow stage; the test is not made before ``t0 + max(t_min, 2 window)``.
        R : float
            Size ratio (the centre-of-mass tolerance is in d^l).

        Returns
        -------
        dict or None
            None before the test can be made; else ``dv_rel`` (the absolute change of the mean velocity over its last mean),
            ``dcom_dl`` (the absolute change of the centre of mass, in d^l), the tolerances ``rel_velocity`` and ``com``, and
            ``steady``: both within them.
        """
        if t - t0 < max(self.t_min, 2 * self.window):
            return None
        h = np.asarray(history, dtype=float)
        if h.ndim != 2 or h.shape[1] != 3:
            raise ValueError(f"history must have rows [t, velocity, centre of mass], got shape {h.shape}")
        w1 = (h[:, 0] > t - self.window) & (h[:, 0] <= t)
        w0 = (h[:, 0] > t - 2 * self.window) & (h[:, 0] <= t - self.window)
        if not (w1.any() and w0.any()):
            return {"dv_rel": float("nan"), "dcom_dl": float("nan"), "rel_velocity": self.rel_velocity, "com": self.com,
                    "steady": False}
        v1, v0 = h[w1, 1].mean(), h[w0, 1].mean()
        c1, c0 = h[w1, 2].mean(), h[w0, 2].mean()
        dv = abs(v1 - v0) / abs(v1) if v1 != 0 else float("inf")
        dc = abs(c1 - c0) / R
        return {"dv_rel": float(dv), "dcom_dl": float(dc), "rel_velocity": self.rel_velocity, "com": self.com,
                "steady": bool(dv <= self.rel_velocity and dc <= self.com)}


@dataclass(frozen=True)
class Scene:
    """One DEM run, declared: its flow, particles, contact law, outputs and steady-state detection.

    Parameters
    ----------
    name : str
        Run name (e.g. ``chute_R6_phi0.5_th25``).
    flow : Flow
        The flow effect; its kind is looked up in the flow registry when a spec is read back.
    particles : ParticleSet
    contact : Contact
    outputs : Outputs
    steady : Steady
    tier : str
        Fidelity tier (:mod:`.catalogue`).
    seed : int
        Placement seed.
    """

    name: str
    flow: Flow
    particles: ParticleSet
    contact: Contact = field(default_factory=Contact)
    outputs: Outputs = field(default_factory=Outputs)
    steady: Steady = field(default_factory=Steady)
    tier: str = "paper"
    seed: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.flow, Flow):
            raise TypeError(f"flow must be a Flow (one of {Flow.registered()}), got {type(self.flow).__name__}")
        self.flow.check(self.particles)
        if self.steady.resample and self.outputs.n_samples < 4:
            raise ValueError(f"steady.resample judges the last outputs.n_samples samples' drift: it needs >= 4, "
                             f"got n_samples = {self.outputs.n_samples}")

    def spec(self) -> dict:
        """The canonical, JSON-serialisable description (what the content hash is taken of).

        The flow's and the detector's ``keyless_defaults`` are omitted while they hold their default value
        (:meth:`Flow.spec`, :meth:`Steady.spec`), so
        fields added after runs were archived keep every existing key (tests/data/scene_keys.json freezes them).

        Returns
        -------
        dict
        """
        spec = asdict(self)
        spec["flow"] = self.flow.spec()
        spec["steady"] = self.steady.spec()
        return spec

    @property
    def flow_bound(self) -> float:
        """The bound on an inclined-plane run's flow time, ``t_max + max(n_samples, min_samples) * sample_every``: a
        resampling run stops at its first sample at or after it, whether or not its samples are level
        (:class:`Steady`); not part of the key."""
        return self.steady.t_max + max(self.outputs.n_samples, self.steady.min_samples) * self.outputs.sample_every

    def history_exposed_sides(self) -> list[int]:
        """The periodic sides of this run's box shorter than twice the largest contact distance its grains can have,
        where LAMMPS shares one contact history between two images (:mod:`bidiseg.contacts`).

        Returns
        -------
        list of int
            Axis indices (0 = x, 1 = y, 2 = z); empty when no contact can go through two images.
        """
        from ..contacts import exposed_sides, largest_contact

        p = self.particles
        return exposed_sides(self.flow.box(p.R), largest_contact(p.R, p.poly_l, p.poly_s, p.intruder))

    def key(self) -> str:
        """The content key: the first 16 hex digits of the sha256 of the canonical spec JSON."""
        blob = json.dumps(self.spec(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    @classmethod
    def from_spec(cls, spec: dict) -> Scene:
        """The scene a spec describes (the inverse of :meth:`spec`).

        Parameters
        ----------
        spec : dict
            As written to a run directory's ``scene.json``.

        Returns
        -------
        Scene

        Raises
        ------
        ValueError
            If the flow kind is unknown (the message names it and the known kinds) or a value is invalid.
        """
        return cls(
            name=spec["name"],
            flow=Flow.from_spec(spec["flow"]),
            particles=ParticleSet(**spec["particles"]),
            contact=Contact(**spec["contact"]),
            outputs=Outputs(**spec["outputs"]),
            steady=Steady(**spec["steady"]),
            tier=spec["tier"],
            seed=spec["seed"],
        )
