"""Your own data: reading LAMMPS dumps (bidiseg.dumps), ``bidiseg cg`` and ``bidiseg fit`` on synthetic dumps.

The dumps are written here by plain string formatting (independent of the reader).  Two kinds of packing:

* ``layered``: grains on horizontal layers, every layer holding the same numbers of small and large grains at the
  same height.  Then Phi^s(z) / Phi(z) is the same at every z (a ratio of two sums of the same Gaussians), so the
  coarse-grained phi_s and its depth average equal the volume fraction n_s V_s / (n_s V_s + n_l V_l) to rounding.
* ``graded``: the centres of each species at the quantiles of its volume density Phi0 phi(z) or Phi0 (1 - phi(z))
  on [0, h], for a given profile phi(z).  The quantile spacing (< 2.5 d^s) is small against the width c = 1.6 d^s
  of the kernel, so the coarse-grained phi_s is the Gaussian-smoothed phi(z) to ~exp(-2 pi^2 c^2 / spacing^2).

Run as a script, the module writes the README's example dumps: ``python tests/test_user_data.py DIR``.
"""

from __future__ import annotations

import gzip
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from bidiseg import cli, data, dumps, fitting, model, steady

R = 2.0  # d^l / d^s of the synthetic grains
D_S = 0.5  # the small diameter in dump units (not 1: cg must measure it and scale lengths by it)
TRUE = {"A": 0.3, "phi_n": 0.6}  # the cubic flux (5.13) the graded profiles are made from
H = 60.0  # depth of the graded flows, d^s
BASE_Z = 3.0  # top of the base in the dumps, dump units


# --- writing dumps ------------------------------------------------------------------------------------------------


def num(v):
    """A value as the dump holds it: integers plain, floats with every digit (repr of a Python float)."""
    return str(v) if isinstance(v, (int, np.integer)) else repr(float(v))


def dump_text(step, box, cols, rows, tilt=None):
    """One frame of a LAMMPS text dump: box = [(lo, hi)] * 3 (the bounding box if tilted), rows = per-atom tuples."""
    head = "ITEM: BOX BOUNDS xy xz yz pp pp ff" if tilt is not None else "ITEM: BOX BOUNDS pp pp ff"
    lines = ["ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ATOMS", str(len(rows)), head]
    for k, (lo, hi) in enumerate(box):
        lines.append(f"{num(lo)} {num(hi)}" + (f" {num(tilt[k])}" if tilt is not None else ""))
    lines.append("ITEM: ATOMS " + " ".join(cols))
    lines += [" ".join(num(v) for v in r) for r in rows]
    return "\n".join(lines) + "\n"


def write(path, frames_text):
    path = Path(path)
    text = "".join(frames_text)
    if path.suffix == ".gz":
        with gzip.open(path, "wt") as fh:
            fh.write(text)
    else:
        path.write_text(text)
    return path


def base_rows(L, rng, first_id):
    """A one-grain-thick base of type 3 (d = D_S) whose tops lie at BASE_Z: 95th percentile exactly BASE_Z."""
    n = int(L / D_S) ** 2
    x, y = rng.uniform(0, L, n), rng.uniform(0, L, n)
    return [(first_id + i, 3, D_S, float(x[i]), float(y[i]), BASE_Z - D_S / 2) for i in range(n)]


#: layer heights k + 0.5123 d^l: off the 0.1 d^s grid, so no grain sits exactly at the kernel's 3c cut-off from a
#: grid point (where rounding alone would decide whether it counts)
LAYER_SHIFT = 0.5123


def layered(n_layers=10, n_s=24, n_l=3, L=3.0, frames=3, seed=0):
    """Per frame: rows (id type diameter x y z) of layers 1 d^l apart, each with n_s small and n_l large grains
    at one height, on a base; the known volume fraction of small grains is returned too."""
    rng = np.random.default_rng(seed)
    out = []
    for f in range(frames):
        rows, i = [], 1
        for k in range(n_layers):
            z = BASE_Z + (k + LAYER_SHIFT + 0.05 * f) * R * D_S
            for t, n, d in ((1, n_s, D_S), (2, n_l, R * D_S)):
                for _ in range(n):
                    rows.append((i, t, d, float(rng.uniform(0, L)), float(rng.uniform(0, L)), z))
                    i += 1
        out.append(rows + base_rows(L, rng, i))
    phi = n_s / (n_s + n_l * R**3)
    return out, phi


def graded(phi_of_z, L=4.0, Phi0=0.6, frames=3, seed=0):
    """Per frame: rows of a flow of depth H (in d^s) whose small-grain concentration is phi_of_z(z): each species at
    the quantiles of its volume density, shifted by a different fraction of a grain each frame."""
    z = np.linspace(0, H, 20001)
    phi = phi_of_z(z)
    rng = np.random.default_rng(seed)
    out = []
    for f in range(frames):
        rows, i = [], 1
        for t, d, dens in ((1, 1.0, phi), (2, R, 1 - phi)):
            V = np.pi / 6 * d**3
            cum = np.concatenate([[0.0], np.cumsum((dens[1:] + dens[:-1]) / 2 * np.diff(z))]) * Phi0 * L * L / V
            n = int(round(cum[-1]))
            zi = np.interp((np.arange(n) + (f + 0.5) / frames) * cum[-1] / n, cum, z)
            for zz in zi:
                rows.append((i, t, d * D_S, float(rng.uniform(0, L * D_S)), float(rng.uniform(0, L * D_S)),
                             float(BASE_Z + zz * D_S)))
                i += 1
        out.append(rows + base_rows(L * D_S, rng, i))
    return out


def cubic_profile(phibar):
    f = model.CubicFlux(**TRUE)
    return lambda z: steady.profile(f, phibar, np.clip(z, 0, H), H)


def write_graded(path, phibar, L=4.0, frames=3, seed=0):
    box = [(0.0, L * D_S), (0.0, L * D_S), (0.0, BASE_Z + 1.5 * H * D_S)]
    fr = graded(cubic_profile(phibar), L=L, frames=frames, seed=seed)
    return write(path, [dump_text(1000 * (k + 1), box, ["id", "type", "diameter", "x", "y", "z"], rows)
                        for k, rows in enumerate(fr)])


def run(*args):
    """``bidiseg ARGS`` in this process: (exit status, stdout, stderr)."""
    import contextlib
    import io

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


def one_line_error(code, err, cmd):
    """A refused command line: exit 2 and exactly one line on stderr, naming the command."""
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith(f"bidiseg {cmd}: error: "), repr(err)
    return err


LAYERED_COLS = ["id", "type", "diameter", "x", "y", "z"]
BOX = [(0.0, 3.0), (0.0, 3.0), (0.0, 20.0)]


@pytest.fixture
def layered_dump(tmp_path):
    frames, phi = layered()
    path = write(tmp_path / "layers.dump", [dump_text(100 * (k + 1), BOX, LAYERED_COLS, r) for k, r in enumerate(frames)])
    return path, frames, phi


# --- the reader ---------------------------------------------------------------------------------------------------


def test_reader_returns_every_frame_as_written(layered_dump):
    path, frames, _ = layered_dump
    got = dumps.read(path)
    assert [f.timestep for f in got] == [100, 200, 300]
    for f, rows in zip(got, frames):
        table = np.array(rows, dtype=float)
        assert list(f.columns) == LAYERED_COLS and len(f) == len(rows)
        assert f["id"].dtype == np.int64 and f["type"].dtype == np.int64
        np.testing.assert_array_equal(f["type"], table[:, 1])
        np.testing.assert_array_equal(dumps.positions(f), table[:, 3:6])  # repr round-trips floats exactly
        np.testing.assert_array_equal(dumps.diameters(f), table[:, 2])
        np.testing.assert_array_equal(f.box.lo, [0, 0, 0])
        np.testing.assert_array_equal(f.box.hi, [3, 3, 20])
        assert f.box.boundary == "pp pp ff" and not f.box.triclinic and f.box.area_xy == 9.0


def test_gzipped_dump_reads_the_same(layered_dump, tmp_path):
    path, _, _ = layered_dump
    gz = tmp_path / "layers.dump.gz"
    gz.write_bytes(gzip.compress(path.read_bytes()))
    for a, b in zip(dumps.read(path), dumps.read(gz), strict=True):
        assert a.timestep == b.timestep
        for c in a.columns:
            np.testing.assert_array_equal(a[c], b[c])


def test_scaled_coordinates_and_radius(tmp_path):
    """xs ys zs in a tilted box are unscaled with the box matrix; the expected positions here come from solving
    r = lo + Hmat s with numpy (not from the reader's formula), and the bounding box LAMMPS writes is undone."""
    rng = np.random.default_rng(4)
    lo, L = np.array([-1.0, 2.0, 0.5]), np.array([6.0, 4.0, 10.0])
    xy, xz, yz = 1.5, -0.75, 0.5
    Hmat = np.array([[L[0], xy, xz], [0, L[1], yz], [0, 0, L[2]]])
    r = lo + rng.uniform(0, 1, (50, 3)) @ Hmat.T
    s = np.linalg.solve(Hmat, (r - lo).T).T
    bound = [(lo[0] + min(0, xy, xz, xy + xz), lo[0] + L[0] + max(0, xy, xz, xy + xz)),
             (lo[1] + min(0, yz), lo[1] + L[1] + max(0, yz)), (lo[2], lo[2] + L[2])]
    rad = rng.uniform(0.2, 0.6, 50)
    rows = [(i + 1, 1 + i % 2, float(rad[i]), *map(float, s[i])) for i in range(50)]
    path = write(tmp_path / "scaled.dump", [dump_text(7, bound, ["id", "type", "radius", "xs", "ys", "zs"], rows,
                                                      tilt=(xy, xz, yz))])
    (f,) = dumps.read(path)
    np.testing.assert_allclose(f.box.lo, lo, atol=1e-12)
    np.testing.assert_allclose(f.box.hi, lo + L, atol=1e-12)
    np.testing.assert_array_equal(f.box.tilt, [xy, xz, yz])
    np.testing.assert_allclose(dumps.positions(f), r, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(dumps.diameters(f), 2 * rad)
    # the same frame without the tilt would put the grains elsewhere: the check above can fail
    flat = dumps.Frame(f.timestep, dumps.Box(f.box.lo, f.box.hi, np.zeros(3), ""), f.columns)
    assert np.max(np.abs(dumps.positions(flat) - r)) > 0.1


def test_unwrapped_coordinates_units_and_time_items(tmp_path):
    text = dump_text(5, BOX, ["id", "type", "diameter", "xu", "yu", "zu"], [(1, 1, 1.0, 0.5, 0.5, 4.0)])
    path = write(tmp_path / "u.dump", ["ITEM: UNITS\nlj\nITEM: TIME\n0.25\n" + text])
    (f,) = dumps.read(path)
    assert f.timestep == 5
    np.testing.assert_array_equal(dumps.positions(f), [[0.5, 0.5, 4.0]])


@pytest.mark.parametrize("text,msg", [
    ("ITEM: TIMESTEP\n1\nITEM: NUMBER OF ATOMS\n3\nITEM: BOX BOUNDS pp pp ff\n0 1\n0 1\n0 1\n"
     "ITEM: ATOMS id type x y z\n1 1 0 0 0\n", "announces 3 atoms but"),
    ("ITEM: TIMESTEP\n1\nITEM: NUMBER OF ATOMS\n1\nITEM: BOX BOUNDS abc origin pp pp pp\n1 0 0 0\n0 1 0 0\n"
     "0 0 1 0\nITEM: ATOMS id type x y z\n1 1 0 0 0\n", "general-triclinic"),
    ("ITEM: TIMESTEP\n1\nITEM: NUMBER OF ATOMS\n1\nITEM: BOX BOUNDS pp pp ff\n0 1\n0 1\n0 1\n"
     "ITEM: ATOMS id element x y z\n1 Si 0 0 0\n", "non-numeric values in column.*element"),
    ("LAMMPS data file\n\n3 atoms\n", "expected 'ITEM: TIMESTEP'"),
    ("ITEM: TIMESTEP\n1\nITEM: NUMBER OF ATOMS\n1\nITEM: BOX BOUNDS pp pp ff\n0 1\n", "ends inside a frame"),
])
def test_reader_refuses_what_it_cannot_read(tmp_path, text, msg):
    path = write(tmp_path / "bad.dump", [text])
    with pytest.raises(dumps.DumpError, match=msg):
        dumps.read(path)


# --- bidiseg cg -----------------------------------------------------------------------------------------------------


def test_cg_measures_the_known_fraction_and_writes_the_schema(layered_dump, tmp_path):
    """Layered grains: phi_s is the layers' volume fraction 24 / (24 + 3 * 8) = 0.5 at every height, to rounding
    (tolerance 1e-12); the number fraction 24 / 27 (a count-weighted bug) is rejected."""
    path, frames, phi = layered_dump
    out = tmp_path / "layers.nc"
    code, text, err = run("cg", path, "--out", out, "--base-types", "3", "--theta", "25")
    assert code == 0, err
    ds = data.read_dataset(out, "profiles")  # validates the schema
    assert phi == 0.5
    assert float(ds.phibar[0]) == pytest.approx(phi, abs=1e-12)
    assert ds.attrs["phibar_volume"] == pytest.approx(phi, abs=1e-12)
    assert abs(float(ds.phibar[0]) - 24 / 27) > 0.3  # what counting grains instead of volumes would give
    finite = np.isfinite(ds.phi_s.values)
    assert finite.sum() > 100 and np.allclose(ds.phi_s.values[finite], phi, atol=1e-12)
    # lengths in d^s = 0.5 dump units; z from the top of the base: the large grains' centre of mass is at
    # (mean layer index 4.5 + LAYER_SHIFT + 0.05 frame) d^l
    assert ds.attrs["d_s"] == pytest.approx(D_S) and ds.attrs["R"] == pytest.approx(R)
    np.testing.assert_allclose(ds.z_com.values[0], (4.5 + LAYER_SHIFT + 0.05 * np.arange(3)) * R, atol=1e-9)
    assert ds.attrs["c"] == pytest.approx(0.8 * R) and ds.attrs["base_offset"] == pytest.approx(1.5 * R)
    assert ds.attrs["source"] == "user" and ds.attrs["theta"] == 25
    import hashlib

    (entry,) = json.loads(ds.attrs["inputs"])
    assert entry == {"file": str(path), "sha256": hashlib.sha256(path.read_bytes()).hexdigest(), "frames": 3}
    assert "phibar = 0.5000" in text and f"wrote {out}" in text


def test_cg_is_the_same_from_scaled_coordinates_and_radius(layered_dump, tmp_path):
    """The same frames written as xs ys zs + radius (one file) and gzipped x y z (another) give the same profile."""
    path, frames, _ = layered_dump
    lo, hi = np.array([b[0] for b in BOX]), np.array([b[1] for b in BOX])
    scaled = []
    for k, rows in enumerate(frames):
        t = np.array(rows, dtype=float)
        s = (t[:, 3:6] - lo) / (hi - lo)
        srows = [(int(a[0]), int(a[1]), a[2] / 2, *map(float, b)) for a, b in zip(t, s)]
        scaled.append(dump_text(100 * (k + 1), BOX, ["id", "type", "radius", "xs", "ys", "zs"], srows))
    spath = write(tmp_path / "scaled.dump", scaled)
    gz = tmp_path / "layers.dump.gz"
    gz.write_bytes(gzip.compress(path.read_bytes()))
    outs = []
    for src in (path, spath, gz):
        out = tmp_path / f"{src.name}.nc"
        code, _, err = run("cg", src, "--out", out, "--base-types", "3")
        assert code == 0, err
        outs.append(data.read_dataset(out, "profiles"))
    for ds in outs[1:]:
        assert ds.sizes["z"] == outs[0].sizes["z"]
        np.testing.assert_allclose(ds.Phi.values, outs[0].Phi.values, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ds.phi_s.values, outs[0].phi_s.values, rtol=0, atol=1e-12)
        assert float(ds.h[0]) == pytest.approx(float(outs[0].h[0]), abs=1e-9)


def test_cg_then_fit_recovers_a_known_cubic(tmp_path):
    """Grains graded to the cubic's steady profiles (A = 0.3, phi_n = 0.6, D0 = 0.04, h = 60 d^s) at phibar 0.3 and
    0.8, R = 2, three frames each (one file gzipped).  Stated tolerances: the measured phibar within 0.01 of the
    true one (the Phi < 0.1 free surface lies ~1.5 d^s above the true h at c = 1.6 d^s, diluting the depth average
    by ~2.5 %); A within 10 % and phi_n within 0.01 (that shift of h biases A by ~6 %: with the true h and phibar
the same profiles give A = 0.2998).
    The same data fitted with a D0 twice too large give A twice too large (the profiles fix A / D0): rejected."""
    files = []
    for pb, name in ((0.3, "a.dump"), (0.8, "b.dump.gz")):
        src = write_graded(tmp_path / name, pb)
        out = tmp_path / f"{name}.nc"
        code, _, err = run("cg", src, "--out", out, "--base-types", "3")
        assert code == 0, err
        ds = data.read_dataset(out, "profiles")
        assert float(ds.phibar[0]) == pytest.approx(pb, abs=0.01)
        files.append(out)
    code, text, err = run("fit", *files, "--flux", "cubic", "--json")
    assert code == 0, err
    res = json.loads(text)
    assert set(res) >= {"params", "stderr", "rms", "n_points", "spacing", "success"}
    assert res["success"] and res["spacing"] == 2.0  # c = 1.6 d^s: the smallest whole d^s above it
    assert res["params"]["A"] == pytest.approx(TRUE["A"], rel=0.10)
    assert res["params"]["phi_n"] == pytest.approx(TRUE["phi_n"], abs=0.01)
    assert res["rms"] < 0.005
    # the coarse-grained profiles themselves are faithful: given the true h and phibar, the bias is gone (1 %, 0.002)
    sets = [data.read_dataset(f, "profiles") for f in files]
    true = xr.concat([d[["phi_s", "h"]] for d in sets], "phibar").assign_coords(phibar=[0.3, 0.8])
    true = true.assign(h=("phibar", [H, H]), phi_s=true.phi_s.where(true.z <= H)).assign_attrs(c=1.6)
    exact = fitting.fit_profiles(true, flux="cubic")
    assert exact.params["A"] == pytest.approx(TRUE["A"], rel=0.01)
    assert exact.params["phi_n"] == pytest.approx(TRUE["phi_n"], abs=0.002)
    code, text, err = run("fit", *files, "--flux", "cubic", "--json", "--D0", "0.08")
    wrong = json.loads(text)["params"]
    assert wrong["A"] != pytest.approx(TRUE["A"], rel=0.10)
    assert wrong["A"] == pytest.approx(2 * res["params"]["A"], rel=0.01)
    code, text, err = run("fit", *files, "--flux", "cubic")  # the human-readable form prints the same numbers
    assert code == 0, err
    for k, v in res["params"].items():
        assert f"{k:6s} = {v:.4g} +- {res['stderr'][k]:.2g}" in text
    assert f"rms {res['rms']:.3g}" in text


# --- the fit refuses what it cannot determine ----------------------------------------------------------------------


def test_fit_refuses_a_flat_profile(layered_dump, tmp_path):
    path, _, _ = layered_dump
    out = tmp_path / "flat.nc"
    assert run("cg", path, "--out", out, "--base-types", "3")[0] == 0
    ds = data.read_dataset(out, "profiles")
    res = fitting.fit_profiles(ds, flux="cubic")
    assert not res.success and "flat" in res.message and "phi_n" in res.message
    assert np.isnan(res.params["phi_n"])
    code, text, err = run("fit", out, "--flux", "cubic")
    assert code == 1 and err.count("\n") == 1 and "flat" in err


def test_fit_refuses_noisy_flat_profiles_as_unresolved():
    """Flat profiles with 0.01 noise pass the flatness test; the fit then finds A within two standard errors of 0
    and reports phi_n undetermined instead of success (before, it returned success with phi_n ~ 2e-8)."""
    z = np.arange(0, 40, 0.5)
    phi = np.array([np.full_like(z, p) for p in (0.3, 0.6)])
    phi = phi + 0.01 * np.random.default_rng(0).standard_normal(phi.shape)
    ds = xr.Dataset({"phi_s": (("phibar", "z"), phi), "h": ("phibar", [40.0, 40.0])},
                    coords={"phibar": [0.3, 0.6], "z": z}, attrs={"R": 2, "c": 1.6})
    res = fitting.fit_profiles(ds, flux="cubic")
    assert not res.success and "undetermined" in res.message


def test_fit_refuses_phi_outside_0_1(tmp_path):
    z = np.arange(0, 40, 0.5)
    phi = (0.5 + 0.03 * (z - 20))[None]  # runs from -0.1 to 1.67
    ds = xr.Dataset({"phi_s": (("phibar", "z"), phi), "Phi": (("phibar", "z"), np.full_like(phi, 0.6)),
                     "u": (("phibar", "z"), np.full_like(phi, np.nan)), "h": ("phibar", [40.0])},
                    coords={"phibar": [0.5], "z": z},
                    attrs={"R": 2.0, "theta": 25.0, "c": 1.6, "base_offset": 3.0, "source": "user", "inputs": "[]",
                           "bidiseg_version": "test"})
    res = fitting.fit_profiles(ds, flux="cubic")
    assert not res.success and "outside [0, 1]" in res.message
    out = data.write_dataset(ds, "profiles", tmp_path / "bad.nc")
    code, _, err = run("fit", out, "--flux", "quintic")
    assert code == 1 and err.count("\n") == 1 and "outside [0, 1]" in err


def test_default_spacing_follows_the_paper_rule():
    ds = xr.Dataset(attrs={"R": 6, "c": 4.8})
    assert fitting.default_spacing(ds) == 5.0  # Table 1's R = 6 spacing
    assert fitting.default_spacing(ds.assign_attrs(R=3, c=2.4)) == 3.0  # and R = 3's
    assert fitting.default_spacing(ds.assign_attrs(R=4, c=3.2)) == 4.0
    assert fitting.default_spacing(ds.assign_attrs(c=3.0)) == 4.0  # more than one width apart
    with pytest.raises(ValueError, match="spacing"):
        fitting.default_spacing(xr.Dataset(attrs={"R": 4}))


def test_extract_flux_rejects_unsorted_z_data_above_h_and_bad_D0():
    z = np.arange(0.0, 10.0)
    phi = np.linspace(0.2, 0.8, 10)
    with pytest.raises(ValueError, match="z must be .*increasing"):
        fitting.extract_flux(z[::-1], phi, 10.0)
    with pytest.raises(ValueError, match="z must not exceed h"):
        fitting.extract_flux(z, phi, 5.0)
    for bad in (0.0, -0.04, np.nan):
        with pytest.raises(ValueError, match="D0"):
            fitting.extract_flux(z, phi, 10.0, D0=bad)
    above = np.where(z > 5, np.nan, phi)  # no data above h (the archive's grids) is fine
    assert np.isfinite(fitting.extract_flux(z, above, 5.0)[1:4]).all()


# --- bad input: exit 2 and one line ---------------------------------------------------------------------------------


def test_cg_bad_inputs_exit_2_with_one_line(layered_dump, tmp_path):
    path, frames, _ = layered_dump
    out = tmp_path / "o.nc"
    empty = write(tmp_path / "empty.dump", [""])
    nodiam = write(tmp_path / "nodiam.dump", [dump_text(1, BOX, ["id", "type", "x", "y", "z"], [(1, 1, 0.1, 0.1, 1.0)])])
    notype = write(tmp_path / "notype.dump", [dump_text(1, BOX, ["id", "diameter", "x", "y", "z"], [(1, 1.0, 0.1, 0.1, 1.0)])])
    nopos = write(tmp_path / "nopos.dump", [dump_text(1, BOX, ["id", "type", "diameter", "x", "y"], [(1, 1, 1.0, 0.1, 0.1)])])
    onlysmall = write(tmp_path / "onlysmall.dump", [dump_text(1, BOX, LAYERED_COLS, frames[0]),
                                                     dump_text(2, BOX, LAYERED_COLS, [r for r in frames[1] if r[1] != 2])])
    cut = tmp_path / "cut.dump"
    cut.write_text(path.read_text()[: len(path.read_text()) // 2])
    (tmp_path / "adir.nc").mkdir()
    cases = [
        ((tmp_path / "missing.dump", "--out", out), "no such file"),
        ((empty, "--out", out), "no frames"),
        ((nodiam, "--out", out), "no 'diameter' or 'radius' column"),
        ((notype, "--out", out), "no 'type' column"),
        ((nopos, "--out", out), "no coordinate columns"),
        ((cut, "--out", out), "truncated"),
        ((path, path, "--out", out), "timestep 100 is also in"),
        ((onlysmall, "--out", out, "--base-types", "3"), "timestep 2: no large grain in this frame"),
        ((path, "--out", out, "--large-types", "7"), "--large-types: type 7 is in no frame"),
        ((path, "--out", out, "--base-types", "9"), "--base-types: type 9 is in no frame"),
        ((path, "--out", out, "--base-types", "2"), "--base-types: type 2 is also a large type"),
        ((path, "--out", out, "--large-types", "1", "2", "3"), "--large-types: no type is left for the small"),
        ((path, "--out", out, "--c", "0"), "--c must be"),
        ((path, "--out", out, "--c", "-1"), "--c must be"),
        ((path, "--out", out, "--c", "nan"), "--c must be"),
        ((path, "--out", out, "--dz", "0"), "--dz must be"),
        ((path, "--out", out, "--c", "0.5", "--dz", "1"), "--dz 1 must be smaller than --c 0.5"),
        ((path, "--out", tmp_path / "adir.nc"), "is a directory"),
        ((path, "--out", tmp_path / "o.txt"), "--out must be a FILE ending in .nc"),
        ((path, "--out", tmp_path / "nowhere" / "o.nc"), "does not exist"),
        ((path, "--out", out, "--steps-from", "400"), "--steps-from 400: no frame"),
    ]
    for args, msg in cases:
        err = one_line_error(*run("cg", *args)[::2], "cg")
        assert msg in err, (args, err)
    assert not out.exists()


def test_fit_bad_inputs_exit_2_with_one_line(layered_dump, tmp_path):
    path, _, _ = layered_dump
    good = tmp_path / "g.nc"
    assert run("cg", path, "--out", good, "--base-types", "3")[0] == 0
    other = tmp_path / "r4.nc"
    ds = data.read_dataset(good, "profiles")
    data.write_dataset(ds.assign_attrs(R=4.0), "profiles", other)
    cases = [
        ((tmp_path / "missing.nc", "--flux", "cubic"), "no such file"),
        ((path, "--flux", "cubic"), "not a readable netCDF file"),
        ((good, "--flux", "cubic", "--D0", "0"), "--D0 must be"),
        ((good, "--flux", "cubic", "--spacing", "-1"), "--spacing must be"),
        ((good, other, "--flux", "cubic"), "fit one size ratio at a time"),
    ]
    for args, msg in cases:
        err = one_line_error(*run("fit", *args)[::2], "fit")
        assert msg in err, (args, err)


def test_a_failed_write_leaves_no_partial_file(layered_dump, tmp_path, monkeypatch):
    """The output is written to a temporary file and renamed: a write that dies half-way leaves the old file as it
    was and no temporary behind."""
    path, _, _ = layered_dump
    out = tmp_path / "o.nc"
    out.write_text("the previous result")

    def broken(self, target, *a, **k):
        Path(target).write_text("half a file")
        raise OSError("disk full")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", broken)
    err = one_line_error(*run("cg", path, "--out", out, "--base-types", "3")[::2], "cg")
    assert "cannot write" in err and "disk full" in err
    assert out.read_text() == "the previous result"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_the_console_script_refuses_with_status_2(tmp_path):
    p = subprocess.run([sys.executable, "-m", "bidiseg.cli", "cg", str(tmp_path / "none.dump"), "--out",
                        str(tmp_path / "o.nc")], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "DUMP" in p.stderr and "no such file" in p.stderr


if __name__ == "__main__":  # the README's example: python tests/test_user_data.py DIR
    where = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
    where.mkdir(parents=True, exist_ok=True)
    for name, pb in (("mixture_0.3.dump", 0.3), ("mixture_0.8.dump.gz", 0.8)):
        print(write_graded(where / name, pb))
