"""Reading LAMMPS text dumps (``dump custom`` / ``write_dump custom``): plain or gzipped, one or many frames.

A frame is the block that starts at ``ITEM: TIMESTEP``::

    ITEM: TIMESTEP
    140000
    ITEM: NUMBER OF ATOMS
    884
    ITEM: BOX BOUNDS pp pp ff                 (or: ITEM: BOX BOUNDS xy xz yz pp pp ff, then 3 numbers a line)
    0.0 12.0
    0.0 6.0
    0.0 203.1
    ITEM: ATOMS id type diameter x y z vx vy vz
    254 2 2.98365 0.229291 3.73032 3.98327 -0.00786 -0.00107 -0.02275
    ...

(``ITEM: UNITS`` and ``ITEM: TIME``, written by ``dump_modify units/time yes``, may precede the timestep.)
:func:`read` returns the frames with their columns by name; :func:`positions` gives the Cartesian positions
whichever way they were written (``x y z``, unwrapped ``xu yu zu``, or scaled ``xs ys zs`` / ``xsu ysu zsu``,
unscaled with the box and its tilt factors), and :func:`diameters` the grain diameters (``diameter``, or twice
``radius``).

Why a reader of our own.  The ``lammps`` Python package (2025.7.22) ships readers for log files and
``fix ave/chunk`` output only (``lammps.formats``), none for dumps; ASE (``ase.io.lammpsrun``) and MDAnalysis
(``MDAnalysis.coordinates.LAMMPS.DumpReader``) are not installed here and are atomistic readers: ASE maps
``type`` to chemical elements and has no grain diameter or radius, MDAnalysis keeps only positions (plus
selected per-atom extras) in its own length units.  Granular data need ``type`` and ``diameter``/``radius``
as plain columns, so this module parses the documented text format directly (one pass, NumPy arrays) and
refuses anything it does not understand -- a truncated frame, a general-triclinic box, a non-numeric value --
with a message naming the file and line, rather than guessing.
"""

from __future__ import annotations

import gzip
import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from . import paper
from .dem.species import Species

if TYPE_CHECKING:
    from .contacts import ImageContacts

__all__ = ["Box", "Frame", "DumpError", "read", "iter_frames", "positions", "diameters", "COORDINATE_SETS",
           "coarse_grain", "check_types", "check_columns", "types_present", "base_top", "depth_average",
           "TypeSelectionError", "SURFACE_PHI", "BASE_OFFSET_DL", "BASE_PERCENTILE", "image_contacts"]

#: the coordinate column triples a dump can carry, in the order they are preferred
COORDINATE_SETS = (("x", "y", "z"), ("xu", "yu", "zu"), ("xs", "ys", "zs"), ("xsu", "ysu", "zsu"))


class DumpError(ValueError):
    """A dump file this reader cannot read faithfully; the message names the file (and the line)."""


@dataclass(frozen=True)
class Box:
    """The simulation box of one frame.

    Attributes
    ----------
    lo : ndarray, shape (3,)
        ``xlo ylo zlo`` of the (possibly tilted) box: for a triclinic box these are the box's own bounds, not the
        bounding box LAMMPS writes (that is undone here).
    hi : ndarray, shape (3,)
        ``xhi yhi zhi``, likewise.
    tilt : ndarray, shape (3,)
        Tilt factors ``xy xz yz`` (all zero for an orthogonal box).
    boundary : str
        The boundary flags as written, e.g. ``"pp pp ff"``.
    """

    lo: NDArray[np.float64]
    hi: NDArray[np.float64]
    tilt: NDArray[np.float64]
    boundary: str

    @property
    def lengths(self) -> NDArray[np.float64]:
        """``lx ly lz`` = hi - lo."""
        return self.hi - self.lo

    @property
    def triclinic(self) -> bool:
        """Whether any tilt factor is nonzero."""
        return bool(np.any(self.tilt != 0.0))

    @property
    def area_xy(self) -> float:
        """Area of the box's cross-section normal to z, lx * ly (a tilt shears it but keeps its area)."""
        return float(self.lengths[0] * self.lengths[1])


@dataclass
class Frame:
    """One snapshot: its timestep, box and per-atom columns (``id`` and ``type`` as integers)."""

    timestep: int
    box: Box
    columns: dict[str, NDArray]
    source: str = ""  # the file it came from (for messages)

    def __len__(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0

    def __getitem__(self, name: str) -> NDArray:
        return self.columns[name]

    def __contains__(self, name: str) -> bool:
        return name in self.columns


def _open(path: Path):
    with open(path, "rb") as fh:
        gz = fh.read(2) == b"\x1f\x8b"
    return gzip.open(path, "rt") if gz else open(path)


def _box(head: str, rows: list[str], where: str) -> Box:
    """``ITEM: BOX BOUNDS ...`` and its three lines -> Box (the triclinic bounding box converted back)."""
    words = head.split()[3:]
    if words[:2] == ["abc", "origin"]:
        raise DumpError(f"{where}: a general-triclinic box ('BOX BOUNDS abc origin') is not supported; "
                        "write the dump with the restricted triclinic convention")
    try:
        vals = [[float(v) for v in r.split()] for r in rows]
    except ValueError as err:
        raise DumpError(f"{where}: unreadable box bounds ({err})") from None
    tilted = words[:3] == ["xy", "xz", "yz"]
    if any(len(v) != (3 if tilted else 2) for v in vals):
        raise DumpError(f"{where}: expected {3 if tilted else 2} numbers on each box line, got {rows}")
    lo = np.array([v[0] for v in vals])
    hi = np.array([v[1] for v in vals])
    tilt = np.array([vals[0][2], vals[1][2], vals[2][2]]) if tilted else np.zeros(3)
    if tilted:  # LAMMPS writes the bounding box: xlo_bound = xlo + min(0, xy, xz, xy + xz), ... (Howto triclinic)
        xy, xz, yz = tilt
        lo[0] -= min(0.0, xy, xz, xy + xz)
        hi[0] -= max(0.0, xy, xz, xy + xz)
        lo[1] -= min(0.0, yz)
        hi[1] -= max(0.0, yz)
    boundary = " ".join(words[3:] if tilted else words)
    return Box(lo, hi, tilt, boundary)


def _columns(names: list[str], lines: list[str], where: str) -> dict[str, NDArray]:
    """The atom lines of one frame -> one array per column (integers for id, type, mol; floats otherwise)."""
    n, k = len(lines), len(names)
    words = " ".join(lines).split()
    if len(words) != n * k:
        bad = next((i for i, ln in enumerate(lines) if len(ln.split()) != k), 0)
        raise DumpError(f"{where}: atom line {bad + 1} has {len(lines[bad].split())} values for {k} columns {names}")
    try:
        table = np.array(words, dtype=float).reshape(n, k)
    except ValueError:
        text = np.array(words).reshape(n, k)
        bad = [c for j, c in enumerate(names) if not _numeric(text[:, j])]
        raise DumpError(f"{where}: non-numeric values in column(s) {bad}") from None
    out = {}
    for j, c in enumerate(names):
        col = table[:, j]
        if c in ("id", "type", "mol", "proc") and np.all(col == np.round(col)):
            col = col.astype(np.int64)
        out[c] = col
    return out


def _numeric(values: NDArray) -> bool:
    try:
        values.astype(float)
    except ValueError:
        return False
    return True


class _Lines:
    """A dump file's lines with their numbers, for messages that point at the line."""

    def __init__(self, fh, name: str):
        self.fh, self.name, self.lineno = fh, name, 0

    def next(self, allow_eof: bool = False) -> str | None:
        line = self.fh.readline()
        if not line:
            if allow_eof:
                return None
            raise DumpError(f"{self.name}: the file ends inside a frame (after line {self.lineno}): truncated?")
        self.lineno += 1
        return line.rstrip("\n")

    def item(self, title: str) -> str:
        """The next line, which must be ``ITEM: <title>...``."""
        line = self.next()
        if not line.startswith(f"ITEM: {title}"):
            raise DumpError(f"{self.where}: expected 'ITEM: {title}', got {line.strip()[:60]!r}")
        return line

    def value(self, kind: type, what: str):
        line = self.next()
        try:
            return kind(line.split()[0])
        except (ValueError, IndexError):
            raise DumpError(f"{self.where}: unreadable {what} {line.strip()[:60]!r}") from None

    @property
    def where(self) -> str:
        return f"{self.name}:{self.lineno}"


def _frame(lines: _Lines) -> Frame:
    """One frame, its ``ITEM: TIMESTEP`` line already read."""
    step = lines.value(int, "timestep")
    lines.item("NUMBER OF ATOMS")
    n = lines.value(int, "number of atoms")
    head = lines.item("BOX BOUNDS")
    box = _box(head, [lines.next() for _ in range(3)], lines.where)
    names = lines.item("ATOMS").split()[2:]
    if len(set(names)) != len(names):
        raise DumpError(f"{lines.where}: repeated column names {names}")
    first = lines.lineno + 1
    rows = []
    for _ in range(n):
        row = lines.next(allow_eof=True)
        if row is None or row.startswith("ITEM:"):
            raise DumpError(f"{lines.name}: the frame of timestep {step} announces {n} atoms but line {first} on "
                            f"holds {len(rows)}: truncated?")
        rows.append(row)
    cols = _columns(names, rows, f"{lines.name}, timestep {step}") if n else {c: np.zeros(0) for c in names}
    return Frame(step, box, cols, source=lines.name)


def iter_frames(path: str | Path) -> Iterator[Frame]:
    """Yield the frames of one dump file in file order (see :func:`read`).

    Parameters
    ----------
    path : str or Path
        A LAMMPS text dump, plain or gzip-compressed.

    Yields
    ------
    Frame
        One frame at a time; ``ITEM: UNITS`` and ``ITEM: TIME`` blocks and blank lines are skipped.

    Raises
    ------
    DumpError
        As :func:`read`, when the bad frame is reached.
    """
    path = Path(path)
    try:
        with _open(path) as fh:
            lines = _Lines(fh, path.name)
            while (line := lines.next(allow_eof=True)) is not None:
                if not line.strip():
                    continue
                if line.startswith("ITEM: UNITS") or line.rstrip() == "ITEM: TIME":  # dump_modify units / time yes
                    lines.next()
                    continue
                if not line.startswith("ITEM: TIMESTEP"):
                    raise DumpError(f"{lines.where}: expected 'ITEM: TIMESTEP', got {line.strip()[:60]!r} "
                                    "(not a LAMMPS text dump?)")
                yield _frame(lines)
    except UnicodeDecodeError:
        raise DumpError(f"{path.name}: not a text file (a binary dump? LAMMPS's tools/binary2txt converts it)") from None
    except (EOFError, gzip.BadGzipFile) as err:
        raise DumpError(f"{path.name}: corrupt or truncated gzip stream ({err})") from None


def read(path: str | Path) -> list[Frame]:
    """All frames of a LAMMPS text dump (plain or gzip-compressed, recognised by its first bytes).

    Parameters
    ----------
    path : str or Path
        A file written by ``dump custom`` or ``write_dump custom`` (any columns; ``dump atom`` files read too).

    Returns
    -------
    list of Frame
        In file order.  An empty file gives an empty list.

    Raises
    ------
    DumpError
        On anything the format does not allow: a truncated frame, an unknown ITEM, a non-numeric value, a
        general-triclinic box.
    """
    return list(iter_frames(path))


def positions(frame: Frame) -> NDArray[np.float64]:
    """Cartesian positions, shape (N, 3), from the first coordinate set the frame has (:data:`COORDINATE_SETS`).

    Scaled coordinates ``s`` are unscaled with the box: ``x = xlo + xs lx + ys xy + zs xz``,
    ``y = ylo + ys ly + zs yz``, ``z = zlo + zs lz`` (LAMMPS Howto triclinic; the tilts are zero for an
    orthogonal box).

    Parameters
    ----------
    frame : Frame
        One frame of a dump.

    Returns
    -------
    ndarray, shape (N, 3)
        x, y, z of each atom in dump units.

    Raises
    ------
    DumpError
        If no complete coordinate triple is present.
    """
    for trio in COORDINATE_SETS:
        if all(c in frame for c in trio):
            r = np.column_stack([np.asarray(frame[c], float) for c in trio])
            if trio[0].startswith("xs"):
                b = frame.box
                (lx, ly, lz), (xy, xz, yz) = b.lengths, b.tilt
                s = r
                r = np.column_stack([b.lo[0] + s[:, 0] * lx + s[:, 1] * xy + s[:, 2] * xz,
                                     b.lo[1] + s[:, 1] * ly + s[:, 2] * yz,
                                     b.lo[2] + s[:, 2] * lz])
            return r
    raise DumpError(f"{frame.source}, timestep {frame.timestep}: no coordinate columns (need one of "
                    f"{', '.join(' '.join(t) for t in COORDINATE_SETS)}; the frame has {' '.join(frame.columns)})")


def diameters(frame: Frame) -> NDArray[np.float64]:
    """Grain diameters, shape (N,): the ``diameter`` column, else twice ``radius``.

    Parameters
    ----------
    frame : Frame
        One frame of a dump.

    Returns
    -------
    ndarray, shape (N,)
        Diameters in dump units.

    Raises
    ------
    DumpError
        If the frame has neither column.
    """
    if "diameter" in frame:
        return np.asarray(frame["diameter"], float)
    if "radius" in frame:
        return 2.0 * np.asarray(frame["radius"], float)
    raise DumpError(f"{frame.source}, timestep {frame.timestep}: no 'diameter' or 'radius' column "
                    f"(the frame has {' '.join(frame.columns)})")


def image_contacts(frame: Frame, frozen: NDArray[np.bool_] | None = None) -> ImageContacts | None:
    """The frame's contacts, and those through two periodic images of one grain (:mod:`bidiseg.contacts`:
    LAMMPS shares one contact history between them).

    Parameters
    ----------
    frame : Frame
        One frame of a dump with positions and diameters (or radii).
    frozen : ndarray of bool, shape (N,), optional
        The grains of a frozen base: pairs of two are left out (LAMMPS does not compute them).

    Returns
    -------
    bidiseg.contacts.ImageContacts or None
        None when it cannot be checked: a tilted (Lees-Edwards) box, or no periodic axis.  Periodic axes are
        those whose boundary flag is ``pp``.

    Raises
    ------
    ValueError
        As :func:`bidiseg.contacts.image_contacts` (a periodic side not longer than the largest contact distance).
    """
    from .contacts import image_contacts as count

    flags = frame.box.boundary.split()
    periodic = [k for k, f in enumerate(flags[:3]) if f == "pp"]
    if frame.box.triclinic or not periodic:
        return None
    order = periodic + [k for k in range(3) if k not in periodic]
    return count(positions(frame)[:, order], diameters(frame), frame.box.lengths[periodic], frozen)


# --- from dumps to a steady profile (Appendix B) --------------------------------------------------------------

#: Appendix B: the free surface is where the time-averaged solids fraction Phi falls below this
SURFACE_PHI = 0.1
#: Appendix B: profiles used for fitting start this many large diameters above the base
BASE_OFFSET_DL = 1.5
#: percentile of z_i + d_i/2 over the base grains taken as the top of the base (as bidiseg.dem.products does)
BASE_PERCENTILE = 95


class TypeSelectionError(ValueError):
    """A requested grain type is absent or the selection leaves a species empty; ``which`` is "large" or "base".

    Parameters
    ----------
    which : str
        The selection at fault, ``"large"`` or ``"base"`` (kept as the attribute ``which``).
    message : str
        The error message.
    """

    def __init__(self, which: str, message: str):
        super().__init__(message)
        self.which = which


def check_columns(frames: list[Frame]) -> None:
    """Every frame must hold what coarse-graining needs: ``type``, a coordinate triple and ``diameter``/``radius``.

    Parameters
    ----------
    frames : list of Frame
        The frames to check.

    Raises
    ------
    DumpError
        Naming the file, the timestep and the missing column.
    """
    for f in frames:
        if "type" not in f:
            raise DumpError(f"{f.source}, timestep {f.timestep}: no 'type' column (the frame has "
                            f"{' '.join(f.columns)})")
        if not any(all(c in f for c in trio) for trio in COORDINATE_SETS):
            positions(f)  # raises, naming the coordinate sets
        if "diameter" not in f and "radius" not in f:
            diameters(f)  # raises


def types_present(frames: list[Frame]) -> set[int]:
    """Every grain type found in any frame.

    Parameters
    ----------
    frames : list of Frame
        The frames (checked first by :func:`check_columns`).

    Returns
    -------
    set of int
        The distinct values of the ``type`` column over all frames.

    Raises
    ------
    DumpError
        If a frame lacks a column coarse-graining needs (:func:`check_columns`).
    """
    check_columns(frames)
    return {int(t) for f in frames for t in np.unique(f["type"])}


def check_types(frames: list[Frame], large_types: tuple[int, ...], base_types: tuple[int, ...]) -> set[int]:
    """Check the species selection against the types present; returns the small grains' types.

    Parameters
    ----------
    frames : list of Frame
        The frames to coarse-grain.
    large_types : tuple of int
        Grain types of the large species (at least one).
    base_types : tuple of int
        Grain types of the base (may be empty).

    Returns
    -------
    set of int
        The types present that are neither large nor base.

    Raises
    ------
    TypeSelectionError
        If a requested type is in no frame, a type is both large and base, or no type is left for the small
        (or the large) grains.
    """
    have = types_present(frames)
    listed = " ".join(map(str, sorted(have)))
    for which, req in (("large", large_types), ("base", base_types)):
        missing = sorted(set(req) - have)
        if missing:
            raise TypeSelectionError(which, f"type {' '.join(map(str, missing))} is in no frame (types present: {listed})")
    if not large_types:
        raise TypeSelectionError("large", "no large type given")
    both = sorted(set(large_types) & set(base_types))
    if both:
        raise TypeSelectionError("base", f"type {' '.join(map(str, both))} is also a large type")
    small = have - set(large_types) - set(base_types)
    if not small:
        raise TypeSelectionError("large", f"no type is left for the small grains (types present: {listed})")
    return small


def base_top(frame: Frame, base_types: tuple[int, ...]) -> float:
    """z = 0 of a frame, in dump units: the top of the base, the 95th percentile of z_i + d_i/2 over the grains of
    ``base_types``; without base types, the bottom of the lowest flowing grain, min(z_i - d_i/2) (a flat wall).

    Parameters
    ----------
    frame : Frame
        One frame of a dump.
    base_types : tuple of int
        Grain types of the base; empty for a flat wall.

    Returns
    -------
    float
        The height of z = 0 in the dump's z coordinate (dump units).

    Raises
    ------
    TypeSelectionError
        If base types are given but the frame has no grain of them.
    """
    z, d, t = positions(frame)[:, 2], diameters(frame), frame["type"]
    if base_types:
        b = np.isin(t, base_types)
        if not b.any():
            raise TypeSelectionError("base", f"{frame.source}, timestep {frame.timestep}: no base grain in this frame")
        return float(np.percentile(z[b] + d[b] / 2, BASE_PERCENTILE))
    return float(np.min(z - d / 2))


def _flowing(frame: Frame, large_types, base_types) -> tuple[NDArray, NDArray, NDArray, float]:
    """Heights, diameters and species (0 small, 1 large) of the flowing grains, with z from the top of the base."""
    z, d, t = positions(frame)[:, 2], diameters(frame), frame["type"]
    keep = ~np.isin(t, base_types)
    z0 = base_top(frame, base_types)
    return z[keep] - z0, d[keep], np.isin(t[keep], large_types).astype(float), z0


def depth_average(z: NDArray, phi: NDArray, h: float) -> float:
    """(4.11): phibar = (1/h) int_0^h phi dz, by the trapezium rule on the grid ``z`` (which starts at 0),
    the last interval ending at h by linear interpolation.

    Parameters
    ----------
    z : ndarray
        Grid, increasing from 0 (d^s).
    phi : ndarray
        phi^s on the grid.
    h : float
        Flow depth (d^s).

    Returns
    -------
    float
        The depth-averaged small-particle fraction phibar.

    Raises
    ------
    ValueError
        If phi is not finite somewhere in 0 <= z <= h.
    """
    inside = z <= h
    zz = np.append(z[inside], h)
    pp = np.append(phi[inside], np.interp(h, z, phi))
    if not np.all(np.isfinite(pp)):
        bad = zz[~np.isfinite(pp)]
        raise ValueError(f"phi_s is undefined (no grain within 3c) at z = {bad[0]:.3g} d^s inside the flow")
    return float(np.sum((pp[1:] + pp[:-1]) * np.diff(zz)) / 2 / h)


def coarse_grain(frames: list[Frame], large_types: tuple[int, ...] = (int(Species.LARGE),), base_types: tuple[int, ...] = (),
                 c: float | None = None, dz: float = 0.1) -> xr.Dataset:
    """Time-averaged steady profile of a set of frames, as Appendix B builds it, in the ``profiles`` schema.

    Lengths are made dimensionless with the small grains' mean diameter d^s (measured from the frames, as is the
    large grains' d^l, so R = d^l / d^s); z is measured from the top of the base (:func:`base_top`).  Each
    frame gives Phi^s(z), Phi^l(z) by (B1) with a Gaussian of width ``c`` cut at 3c
    (:func:`bidiseg.coarse.profile_1d`); these are averaged over frames and phi^s = Phi^s / Phi (B2).  The free
    surface h is where the averaged Phi falls below 0.1; phi_s is NaN below 1.5 d^l and above h (the data the fit
    may use); phibar is the depth average (4.11) of the averaged phi^s over 0 <= z <= h.

    Parameters
    ----------
    frames : list of Frame
        Snapshots of the steady flow, each with ``type``, a z coordinate and ``diameter`` or ``radius``.
    large_types, base_types : tuple of int
        Grain types of the large species (default: bidiseg's own, :attr:`bidiseg.dem.species.Species.LARGE`), and of
        the base (excluded from the profile; it defines z = 0).  Every other type is small.
    c : float, optional
        Coarse-graining width in d^s; default 0.8 d^l (Appendix B).
    dz : float
        Grid spacing of the profile in d^s.

    Returns
    -------
    xarray.Dataset
        ``phi_s``, ``Phi``, ``u`` (NaN: not computed), ``h`` on one ``phibar``, the per-frame ``phi_s_samples``,
        the large grains' centre of mass ``z_com`` per frame, ``n_large`` and ``bulk_Phi``; attrs ``R``, ``c``,
        ``base_offset``, ``d_s``, ``d_l`` (dump units), ``phibar_volume`` (small volume / total volume) and
        ``timesteps``.  Provenance (source, inputs) is the caller's.
    """
    from . import coarse

    grains, d_s, d_l = _grains(frames, tuple(large_types), tuple(base_types))
    R = d_l / d_s
    c = paper.c_broad(R) if c is None else float(c)
    if not (np.isfinite(dz) and 0 < dz < c):
        raise ValueError(f"dz must be > 0 and smaller than c = {c:g} d^s, got {dz!r}")
    z_top = max(float(np.max(g[0])) for g in grains)
    z = np.arange(0.0, z_top + 3 * c + 2 * R, dz)
    profs = [coarse.profile_1d(zi, di, sp, f.box.area_xy / d_s**2, 1.0, z, c) for f, (zi, di, sp, _) in zip(frames, grains)]
    avg = coarse.time_average(profs)
    if np.max(avg.Phi) < SURFACE_PHI:
        raise ValueError(f"the solids fraction Phi peaks at {np.max(avg.Phi):.3g} < {SURFACE_PHI}: no dense flow "
                         "(or the box's x-y area does not match the grains)")
    h = coarse.free_surface(z, avg.Phi, SURFACE_PHI)
    base_offset = BASE_OFFSET_DL * R
    if h <= base_offset:
        raise ValueError(f"the flow is {h:.3g} d^s deep, no deeper than the base offset 1.5 d^l = {base_offset:.3g} d^s")
    valid = (z >= base_offset) & (z <= h)
    samples = np.array([np.where(valid, p.phi_s, np.nan) for p in profs])
    mid = (z > h / 4) & (z < 3 * h / 4)
    one = ("phibar",)
    return xr.Dataset(
        {"phi_s": (("phibar", "z"), np.where(valid, avg.phi_s, np.nan)[None]), "Phi": (("phibar", "z"), avg.Phi[None]),
         "u": (("phibar", "z"), np.full((1, len(z)), np.nan)), "h": (one, [h]),
         "phi_s_samples": (("phibar", "sample", "z"), samples[None]),
         "z_com": (("phibar", "sample"), [[_centre_of_large(g) for g in grains]]),
         "n_large": (one, [float(np.mean([np.sum(g[2] == 1) for g in grains]))]),
         "bulk_Phi": (one, [float(np.median(avg.Phi[mid]))])},
        coords={"phibar": [depth_average(z, avg.phi_s, h)], "z": z},
        attrs={"R": R, "theta": float("nan"), "c": c, "base_offset": base_offset, "d_s": d_s, "d_l": d_l,
               "phibar_volume": _small_volume_fraction(grains), "n_frames": len(frames),
               "timesteps": json.dumps([int(f.timestep) for f in frames]),
               "base_top": json.dumps([g[3] for g in grains])},
    )


def _grains(frames: list[Frame], large_types: tuple[int, ...], base_types: tuple[int, ...]):
    """Per frame (z_i, d_i, species, base top) of the flowing grains in units of d^s, and d^s, d^l in dump units."""
    if not frames:
        raise ValueError("no frames")
    check_types(frames, large_types, base_types)
    raw = [_flowing(f, large_types, base_types) for f in frames]
    for f, (_, d, sp, _) in zip(frames, raw):
        if not (np.all(np.isfinite(d)) and np.all(d > 0)):
            raise ValueError(f"{f.source}, timestep {f.timestep}: grain diameters must be finite and > 0")
        for name, code in (("small", 0), ("large", 1)):
            if not np.any(sp == code):
                raise ValueError(f"{f.source}, timestep {f.timestep}: no {name} grain in this frame (large types: "
                                 f"{' '.join(map(str, large_types))}; base types: {' '.join(map(str, base_types)) or 'none'})")
    d_all = np.concatenate([g[1] for g in raw])
    sp_all = np.concatenate([g[2] for g in raw])
    d_s, d_l = float(np.mean(d_all[sp_all == 0])), float(np.mean(d_all[sp_all == 1]))
    return [(z / d_s, d / d_s, sp, z0) for z, d, sp, z0 in raw], d_s, d_l


def _centre_of_large(grain) -> float:
    """Volume-weighted mean height of the large grains of one frame."""
    z, d, sp, _ = grain
    w = d[sp == 1] ** 3
    return float(np.sum(w * z[sp == 1]) / np.sum(w))


def _small_volume_fraction(grains) -> float:
    """Volume of the small grains over the volume of all flowing grains, all frames together."""
    small = sum(float(np.sum(d[sp == 0] ** 3)) for _, d, sp, _ in grains)
    return small / sum(float(np.sum(d**3)) for _, d, _, _ in grains)
