"""The interface every kind of DEM flow implements, and the registry that finds a kind by name.

A flow effect (:class:`bidiseg.dem.flows.inclined_plane.InclinedPlane`,
:class:`bidiseg.dem.flows.simple_shear.SimpleShear`) is a frozen dataclass whose fields are the scene's ``flow``
part (and so enter its key) and whose methods are everything that depends on the kind of flow: which particle
sets it accepts, the box, the initial placement, the LAMMPS stages of the deck, how the worker runs those stages,
the simulated time a run takes and where products put their origins of z and t.  Callers call these methods and
never ask which kind a flow is.

Subclasses register themselves under their ``kind`` (the default of their ``kind`` field), as py-pde's solvers
register under their ``name``: :meth:`Flow.from_name` and :meth:`Flow.from_spec` find them.  A new kind of flow is
one new module in :mod:`bidiseg.dem.flows` (imported by that package, so it registers).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:
    import numpy as np

    from .place import Placement
    from .scene import Outputs, ParticleSet, Scene
    from .worker import Worker

__all__ = ["Flow", "without_defaults"]


def without_defaults(spec: dict, defaults: dict) -> dict:
    """``spec`` without the fields of ``defaults`` that hold their default value (fields added after runs were
    archived stay out of the scene key until set).

    Parameters
    ----------
    spec : dict
        A dataclass's fields.
    defaults : dict
        Field name -> default value.

    Returns
    -------
    dict
    """
    return {k: v for k, v in spec.items() if not (k in defaults and v == defaults[k])}


class Flow(ABC):
    """One kind of flow: a frozen dataclass of the flow's parameters plus the behaviour that depends on its kind.

    Class attributes a subclass sets
    --------------------------------
    kind : str
        Registry name, also the default of the subclass's ``kind`` dataclass field (so it is in the scene spec).
    stages : tuple of str
        The worker's stage names in order (``state.json["stage"]``), ending before ``"done"``.
    boundary : str
        LAMMPS ``boundary`` flags.
    triclinic : bool
        Whether the placement data file declares a (zero) tilt, as Lees–Edwards deformation needs.
    products : tuple of str
        The archive datasets made from runs of this kind (:mod:`bidiseg.dem.products`).
    keyless_defaults : dict
        Fields added after runs were archived: left out of the spec (and so of the key) while they hold this default.
    """

    _registry: ClassVar[dict[str, type[Flow]]] = {}

    stages: ClassVar[tuple[str, ...]] = ()
    boundary: ClassVar[str] = "p p p"
    triclinic: ClassVar[bool] = False
    products: ClassVar[tuple[str, ...]] = ()
    keyless_defaults: ClassVar[dict[str, object]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        kind = cls.__dict__.get("kind")
        if kind is None:  # an intermediate base class, not a kind of flow
            return
        if kind in Flow._registry and Flow._registry[kind].__qualname__ != cls.__qualname__:
            raise TypeError(f"flow kind {kind!r} is registered twice ({Flow._registry[kind].__name__}, {cls.__name__})")
        Flow._registry[kind] = cls

    # -- the registry --
    @classmethod
    def registered(cls) -> list[str]:
        """The known flow kinds, sorted.

        Returns
        -------
        list of str
        """
        return sorted(Flow._registry)

    @classmethod
    def from_name(cls, kind: str) -> type[Flow]:
        """The flow class registered under ``kind``.

        Parameters
        ----------
        kind : str
            A flow kind, e.g. ``"inclined_plane"``.

        Returns
        -------
        type
            The registered subclass.

        Raises
        ------
        ValueError
            Naming the unknown kind and the known ones.
        """
        if kind not in Flow._registry:
            raise ValueError(f"unknown flow kind {kind!r}; expected one of {cls.registered()}")
        return Flow._registry[kind]

    @classmethod
    def from_spec(cls, spec: dict) -> Flow:
        """The flow a scene spec's ``flow`` part describes (the inverse of :meth:`spec`).

        Parameters
        ----------
        spec : dict
            The flow's fields, with its ``kind``.

        Returns
        -------
        Flow

        Raises
        ------
        ValueError
            If the kind is unknown (see :meth:`from_name`) or a field's value is invalid.
        """
        return cls.from_name(spec.get("kind"))(**spec)

    def spec(self) -> dict:
        """The flow's fields as a dict, without the ``keyless_defaults`` that hold their default.

        Returns
        -------
        dict
        """
        return without_defaults(asdict(self), self.keyless_defaults)

    # -- what a scene of this kind is --
    @abstractmethod
    def check(self, particles: ParticleSet) -> None:
        """Raise ValueError if ``particles`` does not say how much material this flow holds."""

    @abstractmethod
    def box(self, R: float) -> tuple[float, ...]:
        """The periodic box lengths in d^s (Lx, Ly for a chute; Lx, Ly, Lz for a closed box) at size ratio R."""

    @abstractmethod
    def place(self, scene: Scene, rng: np.random.Generator) -> Placement:
        """The initial particle placement of ``scene`` (``rng`` seeded with the scene's seed)."""

    # -- the deck and the run --
    @abstractmethod
    def deck_stages(self, scene: Scene) -> list[tuple[str, list[str]]]:
        """The LAMMPS commands of each stage of a fresh run after the set-up, as (stage name, commands)."""

    @abstractmethod
    def run(self, worker: Worker, fresh: bool) -> None:
        """Run the stages from ``worker.state["stage"]`` to ``"done"``, saving a restart after every chunk.

        Parameters
        ----------
        worker : bidiseg.dem.worker.Worker
            The LAMMPS worker (commands, chunked runs, saves, dumps, progress lines).
        fresh : bool
            True for a run started from its placement, False for one resumed from its restart file.
        """

    @abstractmethod
    def expected_time(self, scene: Scene) -> float:
        """Upper bound of the simulated time of a run of ``scene`` (for the progress bar and the cost estimate)."""

    # -- products --
    def time_origin(self) -> float:
        """The simulated time products count t from (the start of the flow).  Default 0."""
        return 0.0

    @abstractmethod
    def z_origin(self, run_dir: Path, box: dict) -> float:
        """The height products measure z from, for a finished run; ``box`` is a dump's box (products._box_from_dump)."""

    @abstractmethod
    def lateral_box(self, R: float, box: dict) -> tuple[float, float]:
        """Lx, Ly (d^s) products coarse-grain over; ``box`` is a dump's box (products._box_from_dump)."""

    @abstractmethod
    def spacetime_top(self, first: dict, z0: float, c: float, box: dict) -> float:
        """Top of the z grid of a space-time product, from its first dump ``first`` (z origin z0, width c)."""

    @abstractmethod
    def spacetime_every(self, outputs: Outputs) -> float:
        """The simulated time between the dumps a space-time product is made from."""

    def product_attrs(self) -> dict[str, float]:
        """Flow parameters recorded in a product's attributes.  Default none."""
        return {}
