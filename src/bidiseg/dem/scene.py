"""Declarative DEM scenes, composed of effects (§2.1, §3.2, Appendix A).

A :class:`Scene` is one flow effect (:class:`InclinedPlane` or :class:`SimpleShear`), one
:class:`ParticleSet`, one :class:`Contact` law and the :class:`Outputs` it asks for.  The LAMMPS deck
(:mod:`.deck`) is assembled from these and nothing else: a scene that asks for no velocity dumps none; a
simple-shear scene has no gravity and no base.  Units: d^s = 1, rho_* = 1, g = 1 (time in (d^s/g)^1/2);
simple shear uses gammadot = 1 (time in 1/gammadot).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from math import log, pi

BASES = ("layered", "mixed")
INITIAL_CONDITIONS = ("small_on_top", "large_on_top")

#: Fields added after runs were archived: left out of the spec (and so of the key) while they hold their default,
#: so every existing scene keeps its key (tests/data/scene_keys.json freezes them).
_KEYLESS_DEFAULTS: dict[str, dict[str, object]] = {
    "flow": {"base": "layered", "initial_condition": "small_on_top", "settle_damping": 0.0},
}


@dataclass(frozen=True)
class InclinedPlane:
    """Gravity at angle theta to the slope normal; periodic in x (down-slope) and y; a rough frozen base."""

    theta: float = 25.0  # degrees
    Lx: float = 12.0  # in d^l
    Ly: float = 8.0  # in d^l
    base_thickness: float = 2.0  # frozen settled mixture, in d^l (a thin base lets the flow accelerate)
    settle_time: float = 30.0
    # 0 = start at rest (the paper).  > 0: seed a Bagnold profile u = u0 (1 - (1 - z/h)^(3/2)) when the slope
    # tilts, to shorten the spin-up (the steady state does not depend on the initial condition, §2.1)
    initial_surface_velocity: float = 0.0
    kind: str = "inclined_plane"
    # "layered" (the mini-era base: a large-grain lattice with small grains settled on it, base_thickness d^l) or
    # "mixed" (§2.1: one frozen monolayer of large grains with its gaps filled by frozen small grains, so the base
    # is rough at both scales and small grains of the flow cannot enter it)
    base: str = "layered"
    # §2.1: "small_on_top" (a layer of small grains on a layer of large ones, the paper's) or "large_on_top" (the
    # paper's check that the steady state does not depend on the start)
    initial_condition: str = "small_on_top"
    # viscous drag rate (1/time, force = -rate * m * v) while settling, so a paper-depth column lands at its terminal
    # speed g/rate instead of ~(2 g H)^1/2: a 250 d^s fall at t_c = 0.04 pushed base grains through the wall
    settle_damping: float = 0.0

    def __post_init__(self) -> None:
        if self.base not in BASES:
            raise ValueError(f"base must be one of {BASES}, got {self.base!r}")
        if self.initial_condition not in INITIAL_CONDITIONS:
            raise ValueError(f"initial_condition must be one of {INITIAL_CONDITIONS}, got {self.initial_condition!r}")


@dataclass(frozen=True)
class SimpleShear:
    """Lees–Edwards simple shear u = (gammadot z, 0, 0): fix deform xz erate, fully periodic, no gravity, no walls."""

    gammadot: float = 1.0
    Lx: float = 48.0  # in d^l
    Ly: float = 10.0
    Lz: float = 12.0
    compress_time: float = 5.0  # in 1/gammadot: shrink the loose placement to Phi before shearing
    kind: str = "simple_shear"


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
    dt = t_c / 50; ``synchronized_verlet`` (arXiv 2410.14798) for large size ratios."""

    t_c: float = 0.005
    e: float = 0.8
    mu: float = 0.5
    kt_over_kn: float = 2.0 / 7.0
    gt_over_gn: float = 0.5
    steps_per_tc: int = 50
    synchronized_verlet: bool = True

    @property
    def dt(self) -> float:
        return self.t_c / self.steps_per_tc

    @property
    def eta_n0(self) -> float:
        """Normal damping rate for LAMMPS ``damping mass_velocity``: eta_n = eta_n0 m_eff, eta_n0 = -2 ln(e)/t_c."""
        return -2.0 * log(self.e) / self.t_c

    def k_n(self, m_eff: float) -> float:
        """Normal stiffness giving collision time t_c at reduced mass m_eff: m_eff (pi^2 + ln^2 e) / t_c^2."""
        return m_eff * (pi**2 + log(self.e) ** 2) / self.t_c**2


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
    large-particle centre of mass change by less than these between two consecutive windows."""

    window: float = 100.0
    rel_velocity: float = 0.03
    com: float = 0.1  # in d^l
    t_min: float = 200.0
    t_max: float = 3000.0


@dataclass(frozen=True)
class Scene:
    name: str
    flow: InclinedPlane | SimpleShear
    particles: ParticleSet
    contact: Contact = field(default_factory=Contact)
    outputs: Outputs = field(default_factory=Outputs)
    steady: Steady = field(default_factory=Steady)
    tier: str = "paper"
    seed: int = 1

    def __post_init__(self) -> None:
        if isinstance(self.flow, SimpleShear) and self.particles.solids_fraction is None:
            raise ValueError("a simple-shear scene needs particles.solids_fraction")
        if isinstance(self.flow, InclinedPlane) and self.particles.mass_per_area is None:
            raise ValueError("an inclined-plane scene needs particles.mass_per_area")

    def spec(self) -> dict:
        """The canonical, JSON-serialisable description (what the content hash is taken of).

        Fields in ``_KEYLESS_DEFAULTS`` are omitted while they hold their default value."""
        spec = asdict(self)
        for part, defaults in _KEYLESS_DEFAULTS.items():
            for k, v in defaults.items():
                if spec[part].get(k, v) == v:
                    spec[part].pop(k, None)
        return spec

    def key(self) -> str:
        blob = json.dumps(self.spec(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    @classmethod
    def from_spec(cls, spec: dict) -> Scene:
        kinds = {"inclined_plane": InclinedPlane, "simple_shear": SimpleShear}
        if spec["flow"].get("kind") not in kinds:
            raise ValueError(f"unknown flow kind {spec['flow'].get('kind')!r}; expected one of {sorted(kinds)}")
        flow_cls = kinds[spec["flow"]["kind"]]
        return cls(
            name=spec["name"],
            flow=flow_cls(**spec["flow"]),
            particles=ParticleSet(**spec["particles"]),
            contact=Contact(**spec["contact"]),
            outputs=Outputs(**spec["outputs"]),
            steady=Steady(**spec["steady"]),
            tier=spec["tier"],
            seed=spec["seed"],
        )
