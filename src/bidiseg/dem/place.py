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


def _monolayer(d: np.ndarray, Lx: float, Ly: float, rng: np.random.Generator, max_tries: int = 200_000) -> np.ndarray:
    """Random sequential addition of spheres of diameters ``d`` resting on z = 0 (centres at z = d/2), no two
    overlapping under x-y periodicity.  Raises if the area fraction asked for cannot be reached."""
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


#: The mixed base (§2.1): area fraction of its large-grain monolayer, and the fraction of the voids of the slab
#: 0 < z < d^l that its small grains fill (at packing 0.58): the large grains' caps stand ~0.2 d^l proud.
MIXED_BASE_AREA_FRACTION = 0.45
MIXED_BASE_FILL = 0.8


def _mixed_base(rng: np.random.Generator, R: float, poly_l: float, poly_s: float, Lx: float, Ly: float):
    """§2.1's rough base: a random monolayer of large grains on the plane, small grains poured into its gaps.

    Returns (positions, diameters, types, top of the placed base)."""
    A = Lx * Ly
    n_l = max(1, int(round(MIXED_BASE_AREA_FRACTION * A / (pi / 4 * R**2))))
    db_l = R * (1 + poly_l * (2 * rng.random(n_l) - 1)) if poly_l > 0 else np.full(n_l, R)
    xb_l = _monolayer(db_l, Lx, Ly, rng)
    voids = A * R - np.sum(pi / 6 * db_l**3)
    db_s = _draw(rng, 1.0, poly_s, 0.58 * MIXED_BASE_FILL * voids)
    xb_s, z = _lattice(db_s, Lx, Ly, 1.05 * db_l.max(), rng)  # poured from above the large grains
    x = np.vstack([xb_l, xb_s])
    d = np.concatenate([db_l, db_s])
    t = np.concatenate([np.full(len(db_l), LARGE), np.full(len(db_s), SMALL)])
    return x, d, t, z


def _layered_base(rng: np.random.Generator, R: float, poly_l: float, poly_s: float, Lx: float, Ly: float,
                  thickness: float):
    """The mini-era base: a 50/50 (by volume) mixture of ``thickness`` d^l at Phi ~ 0.6, large lattice first."""
    Vb = 0.6 * thickness * R * Lx * Ly
    db_l = _draw(rng, R, poly_l, 0.5 * Vb)
    db_s = _draw(rng, 1.0, poly_s, 0.5 * Vb)
    xb_l, z = _lattice(db_l, Lx, Ly, 0.0, rng)
    xb_s, z = _lattice(db_s, Lx, Ly, z, rng)
    x = np.vstack([xb_l, xb_s])
    d = np.concatenate([db_l, db_s])
    t = np.concatenate([np.full(len(db_l), LARGE), np.full(len(db_s), SMALL)])
    return x, d, t, z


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
        if flow.base == "mixed":
            xb, db, tb, z = _mixed_base(rng, R, p.poly_l, p.poly_s, Lx, Ly)
        else:
            xb, db, tb, z = _layered_base(rng, R, p.poly_l, p.poly_s, Lx, Ly, flow.base_thickness)
        # the flowing grains (§2.1): small on a layer of large (the paper's start), or large on small
        order = [(d_l, LARGE), (d_s, SMALL)]
        if flow.initial_condition == "large_on_top":
            order.reverse()
        xs, ds, ts = [xb], [db], [tb]
        for dv, tv in order:
            xv, z = _lattice(dv, Lx, Ly, z, rng)
            xs.append(xv)
            ds.append(dv)
            ts.append(np.full(len(dv), tv))
        x, d, t = np.vstack(xs), np.concatenate(ds), np.concatenate(ts)
        return Placement(x, d, t, (Lx, Ly, 1.5 * z + 10 * R), len(db))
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
