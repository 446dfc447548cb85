"""Initial particle placement, written as a LAMMPS data file (atom_style sphere).

Diameters are drawn uniformly in (1 -+ poly) d^v until each species' volume budget is met (the paper:
10 % polydispersity either side of the mean).  Each kind of flow composes its placement from the primitives
here (:meth:`bidiseg.dem.flow.Flow.place`): chute, a base mixture (frozen after settling) at the bottom, then the
flowing grains as a layer of large particles with the small particles on top (§2.1's initial condition); shear
box, a loose random mixture filling the box, compressed to Phi by the deck.  Particles start on a loose lattice
(cell = largest diameter x 1.05, small jitter), so nothing overlaps.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import pi
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .species import Species

if TYPE_CHECKING:
    from .scene import Scene

__all__ = ["Placement", "place", "write_data", "draw_diameters", "lattice", "monolayer", "SMALL", "LARGE"]

#: the LAMMPS atom types of the small and the large grains
SMALL, LARGE = Species.SMALL, Species.LARGE  # LAMMPS atom types


@dataclass
class Placement:
    """Particles as the data file gets them.

    Attributes
    ----------
    x : ndarray
        Positions in d^s, shape (N, 3).
    d : ndarray
        Diameters in d^s, shape (N,).
    type : ndarray
        Atom types, shape (N,) (:class:`~bidiseg.dem.species.Species`).
    box : tuple of float
        Lx, Ly, Lz in d^s.
    n_base : int
        The first ``n_base`` atoms are the base (chute only).
    """

    x: np.ndarray
    d: np.ndarray
    type: np.ndarray
    box: tuple[float, float, float]
    n_base: int

    @property
    def n(self) -> int:
        """The number of particles."""
        return len(self.d)


def draw_diameters(rng: np.random.Generator, d_mean: float, poly: float, volume: float) -> np.ndarray:
    """Diameters uniform in d_mean (1 +- poly) whose total volume is closest to ``volume``.

    Parameters
    ----------
    rng : numpy.random.Generator
    d_mean : float
        Mean diameter in d^s.
    poly : float
        Polydispersity (0 = monodisperse).
    volume : float
        The species' volume budget in d^s^3.

    Returns
    -------
    ndarray
        The diameters (none for a budget <= 0).
    """
    if volume <= 0:
        return np.zeros(0)
    mean_vol = pi / 6 * d_mean**3 * (1 + poly**2)  # E[d^3] for uniform d: d^3 (1 + poly^2)
    n = int(volume / mean_vol * 1.2) + 10
    d = d_mean * (1 + poly * (2 * rng.random(n) - 1)) if poly > 0 else np.full(n, d_mean)
    cum = np.cumsum(pi / 6 * d**3)
    k = int(np.argmin(np.abs(cum - volume))) + 1
    return d[:k]


def lattice(d: np.ndarray, Lx: float, Ly: float, z0: float, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """Put spheres on a simple lattice of cell max(d) * 1.05 filling x-y, layer by layer from z0.

    Parameters
    ----------
    d : ndarray
        Diameters.
    Lx, Ly : float
        Lateral box in d^s.
    z0 : float
        Bottom of the first layer.
    rng : numpy.random.Generator
        For a jitter of 2 % of a cell in x and y.

    Returns
    -------
    tuple
        Positions (N, 3) and the top of the last layer.
    """
    if len(d) == 0:
        return np.zeros((0, 3)), z0
    cell = d.max() * 1.05
    nx, ny = max(1, int(Lx // cell)), max(1, int(Ly // cell))
    cx, cy = Lx / nx, Ly / ny
    idx = np.arange(len(d))
    layer, rest = np.divmod(idx, nx * ny)
    iy, ix = np.divmod(rest, nx)
    jit = 0.02 * cell
    x = (ix + 0.5) * cx + jit * (2 * rng.random(len(d)) - 1)
    y = (iy + 0.5) * cy + jit * (2 * rng.random(len(d)) - 1)
    z = z0 + (layer + 0.5) * cell
    return np.column_stack([x, y, z]), z0 + (layer.max() + 1) * cell


def monolayer(d: np.ndarray, Lx: float, Ly: float, rng: np.random.Generator, max_tries: int = 200_000) -> np.ndarray:
    """Random sequential addition of spheres of diameters ``d`` resting on z = 0 (centres at z = d/2), no two
    overlapping under x-y periodicity.

    Parameters
    ----------
    d : ndarray
        Diameters in d^s, placed in this order.
    Lx, Ly : float
        Lateral box in d^s.
    rng : numpy.random.Generator
        For the trial positions (uniform in the box).
    max_tries : int
        Trial positions allowed for all spheres together.

    Returns
    -------
    ndarray, shape (N, 3)
        The positions.

    Raises
    ------
    RuntimeError
        If the area fraction asked for cannot be reached in ``max_tries`` trial positions.
    """
    xy = np.zeros((0, 2))
    placed: list[float] = []
    tries = 0
    for di in d:
        while True:
            tries += 1
            if tries > max_tries:
                raise RuntimeError(f"could not place {len(d)} base grains in a {Lx:g} x {Ly:g} box (area fraction too high)")
            p = rng.random(2) * (Lx, Ly)
            if len(placed) == 0:
                break
            dx = np.abs(xy - p)
            dx = np.minimum(dx, (Lx, Ly) - dx)
            if np.all(np.hypot(dx[:, 0], dx[:, 1]) >= 0.5 * (di + np.asarray(placed)) * 1.001):
                break
        xy = np.vstack([xy, p])
        placed.append(di)
    return np.column_stack([xy, 0.5 * d])


def place(scene: Scene) -> Placement:
    """The initial placement of ``scene``, by its flow (:meth:`bidiseg.dem.flow.Flow.place`), seeded with its seed.

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    Placement
    """
    return scene.flow.place(scene, np.random.default_rng(scene.seed))


def write_data(pl: Placement, path: Path, triclinic: bool = False) -> None:
    """LAMMPS data file, atom_style sphere (id type diameter density x y z), written atomically.

    Parameters
    ----------
    pl : Placement
    path : Path
    triclinic : bool
        Declare zero tilt factors (a box that ``fix deform xz`` will tilt).
    """
    Lx, Ly, Lz = pl.box
    lines = [
        "bidiseg placement",
        "",
        f"{pl.n} atoms",
        f"{len(Species)} atom types",
        "",
        f"0 {Lx:.10g} xlo xhi",
        f"0 {Ly:.10g} ylo yhi",
        f"0 {Lz:.10g} zlo zhi",
    ]
    if triclinic:
        lines.append("0 0 0 xy xz yz")
    lines += ["", "Atoms # sphere", ""]
    body = "\n".join(
        f"{i + 1} {t} {d:.10g} 1 {x:.10g} {y:.10g} {z:.10g}" for i, (t, d, (x, y, z)) in enumerate(zip(pl.type, pl.d, pl.x))
    )
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text("\n".join(lines) + "\n" + body + "\n")
    tmp.replace(path)
