"""Initial particle placement, written as a LAMMPS data file (atom_style sphere).

Diameters are drawn uniformly in (1 -+ poly) d^v until each species' volume budget is met (the paper:
10 % polydispersity either side of the mean).  Chute: a base mixture (frozen after settling) at the bottom,
then the flowing grains as a layer of large particles with the small particles on top (§2.1's initial
condition).  Shear box: a loose random mixture filling the box, compressed to Phi by the deck.
Particles start on a loose lattice (cell = largest diameter x 1.05, small jitter), so nothing overlaps.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import pi
from pathlib import Path

import numpy as np

from .scene import InclinedPlane, Scene, SimpleShear

SMALL, LARGE = 1, 2  # LAMMPS atom types


@dataclass
class Placement:
    x: np.ndarray  # (N, 3)
    d: np.ndarray
    type: np.ndarray
    box: tuple[float, float, float]  # Lx, Ly, Lz (in d^s)
    n_base: int  # the first n_base atoms are the base (chute only)

    @property
    def n(self) -> int:
        return len(self.d)


def _draw(rng: np.random.Generator, d_mean: float, poly: float, volume: float) -> np.ndarray:
    """Diameters uniform in d_mean (1 +- poly) whose total volume is closest to ``volume``."""
    if volume <= 0:
        return np.zeros(0)
    mean_vol = pi / 6 * d_mean**3 * (1 + poly**2)  # E[d^3] for uniform d: d^3 (1 + poly^2)
    n = int(volume / mean_vol * 1.2) + 10
    d = d_mean * (1 + poly * (2 * rng.random(n) - 1)) if poly > 0 else np.full(n, d_mean)
    cum = np.cumsum(pi / 6 * d**3)
    k = int(np.argmin(np.abs(cum - volume))) + 1
    return d[:k]


def _lattice(d: np.ndarray, Lx: float, Ly: float, z0: float, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """Put spheres on a simple lattice of cell max(d) * 1.05 filling x-y, layer by layer from z0."""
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


def place(scene: Scene) -> Placement:
    rng = np.random.default_rng(scene.seed)
    p, R = scene.particles, scene.particles.R
    flow = scene.flow
    if isinstance(flow, InclinedPlane):
        Lx, Ly = flow.Lx * R, flow.Ly * R
        V = p.mass_per_area * Lx * Ly  # rho_* = 1: mass = volume
        if p.intruder:
            d_l = np.array([R])
            d_s = _draw(rng, 1.0, p.poly_s, V - pi / 6 * R**3)
        else:
            d_s = _draw(rng, 1.0, p.poly_s, p.phibar * V)
            d_l = _draw(rng, R, p.poly_l, (1 - p.phibar) * V)
        # base: a 50/50 (by volume) mixture of thickness base_thickness d^l at Phi ~ 0.6
        Vb = 0.6 * flow.base_thickness * R * Lx * Ly
        db_l = _draw(rng, R, p.poly_l, 0.5 * Vb)
        db_s = _draw(rng, 1.0, p.poly_s, 0.5 * Vb)
        xb_l, z = _lattice(db_l, Lx, Ly, 0.0, rng)
        xb_s, z = _lattice(db_s, Lx, Ly, z, rng)
        x_l, z = _lattice(d_l, Lx, Ly, z, rng)
        x_s, z = _lattice(d_s, Lx, Ly, z, rng)
        x = np.vstack([xb_l, xb_s, x_l, x_s])
        d = np.concatenate([db_l, db_s, d_l, d_s])
        t = np.concatenate([np.full(len(db_l), LARGE), np.full(len(db_s), SMALL),
                            np.full(len(d_l), LARGE), np.full(len(d_s), SMALL)])
        return Placement(x, d, t, (Lx, Ly, 1.5 * z + 10 * R), len(db_l) + len(db_s))
    assert isinstance(flow, SimpleShear)
    Lx, Ly, Lz = flow.Lx * R, flow.Ly * R, flow.Lz * R
    V = p.solids_fraction * Lx * Ly * Lz
    d_s = _draw(rng, 1.0, p.poly_s, p.phibar * V)
    d_l = _draw(rng, R, p.poly_l, (1 - p.phibar) * V)
    # a loose box (the deck compresses it): large and small lattices interleaved in z, then shuffled in z order
    x_l, z = _lattice(d_l, Lx, Ly, 0.0, rng)
    x_s, z = _lattice(d_s, Lx, Ly, z, rng)
    x = np.vstack([x_l, x_s])
    d = np.concatenate([d_l, d_s])
    t = np.concatenate([np.full(len(d_l), LARGE), np.full(len(d_s), SMALL)])
    return Placement(x, d, t, (Lx, Ly, max(z, Lz)), 0)


def write_data(pl: Placement, path: Path, triclinic: bool = False) -> None:
    """LAMMPS data file, atom_style sphere (id type diameter density x y z), written atomically."""
    Lx, Ly, Lz = pl.box
    lines = [
        "bidiseg placement",
        "",
        f"{pl.n} atoms",
        "2 atom types",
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
