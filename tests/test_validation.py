"""Issue 17, "nothing silent": bad input gets a clear error, naming the argument, in bounded time.

One block per class of bad input: coarse-graining widths (coarse), the transient solver's arguments (transient),
g(r)'s frames, boxes, slab and bins (rdf), and the offline cache (data).  Calls that could run away on a
regression are wrapped in :func:`bounded`, so such a test fails in seconds instead of hanging.
"""

import contextlib
import hashlib
import signal
import socket
import time

import numpy as np
import pooch
import pytest

from bidiseg import coarse, data, model, paper, rdf, transient
from bidiseg.data import zenodo


@contextlib.contextmanager
def bounded(seconds: float):
    """Fail with TimeoutError if the block runs longer than ``seconds`` (SIGALRM; interrupts Python-level loops)."""

    def alarm(signum, frame):
        raise TimeoutError(f"still running after {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


# --- coarse: the width c ------------------------------------------------------------------------------------


def snapshot(n=300, seed=4):
    rng = np.random.default_rng(seed)
    z_i = rng.uniform(0, 30, n)
    d_i = np.where(rng.random(n) < 0.3, 3.0, 1.0)
    return z_i, d_i, (d_i > 2).astype(float)


def direct_B1(z_i, V, z, c):
    """(B1) summed over every particle and grid point, for the particles' volumes V (area 1)."""
    r = z[:, None] - z_i[None, :]
    return np.sum(V * np.exp(-0.5 * (r / c) ** 2) * (np.abs(r) <= 3 * c), axis=1) / (np.sqrt(2 * np.pi) * c)


@pytest.mark.parametrize("c", [101.0, 150.0, np.inf, np.nan, -0.5])
def test_coarse_refuses_a_width_beyond_the_domain(c):
    """Grid and particles span 1 d^s: c > 100 (or not finite and > 0) is refused at once, naming c."""
    z_i, d_i, sp = np.array([0.2, 0.7]), np.array([1.0, 2.0]), np.array([0.0, 1.0])
    z = np.linspace(0, 1, 11)
    with bounded(5):
        t0 = time.perf_counter()
        for call in (lambda: coarse.profile_1d(z_i, d_i, sp, 1.0, 1.0, z, c),
                     lambda: coarse.velocity_1d(z_i, d_i, np.ones(2), 1.0, 1.0, z, c),
                     lambda: coarse.field_2d(z_i, z_i, d_i, sp, 1.0, 1e9, z, z, c)):
            with pytest.raises(ValueError, match=r"\bc\b"):
                call()
        assert time.perf_counter() - t0 < 1.0


def test_coarse_wide_kernel_is_exact_and_its_cost_bounded():
    """c = 500 (15 spans): the moment convolution runs over the occupied bins only, so it takes milliseconds
    (the full-kernel convolution took seconds, and c = 1e3 over 30 s) and still equals (B1)."""
    z_i, d_i, sp = snapshot()
    z = np.linspace(-2, 32, 341)
    V = np.pi / 6 * d_i**3
    for c in (7.5, 60.0, 500.0):
        with bounded(20):
            t0 = time.perf_counter()
            p = coarse.profile_1d(z_i, d_i, sp, 1.0, 1.0, z, c)
            elapsed = time.perf_counter() - t0
        assert elapsed < 0.5, f"c = {c}: {elapsed:.2f} s"
        for Phi, m in ((p.Phi_s, sp == 0), (p.Phi_l, sp == 1)):
            ref = direct_B1(z_i[m], V[m], z, c)
            np.testing.assert_allclose(Phi, ref, rtol=1e-11, atol=1e-14 * ref.max())


def test_coarse_particles_off_the_grid_are_exact():
    """A grid window inside a wider cloud (bins clipped on both sides of the grid) still gives (B1)."""
    rng = np.random.default_rng(7)
    z_i = rng.uniform(-40, 80, 500)
    z = np.linspace(10, 20, 101)
    for c in (2.0, 15.0):  # moment path: the kernel reaches past the grid on both sides
        p = coarse.profile_1d(z_i, np.ones(500), np.zeros(500), 1.0, 1.0, z, c, allow_empty=True)
        ref = direct_B1(z_i, np.full(500, np.pi / 6), z, c)
        np.testing.assert_allclose(p.Phi_s, ref, rtol=1e-11, atol=1e-14 * ref.max())


@pytest.mark.parametrize("Lx,Ly,name", [(np.inf, 1.0, "Lx"), (1.0, np.nan, "Ly"), (0.0, 1.0, "Lx"), (1.0, -2.0, "Ly")])
def test_coarse_box_lengths_are_checked_everywhere(Lx, Ly, name):
    z_i, d_i, sp = np.array([0.2, 0.7]), np.array([1.0, 2.0]), np.array([0.0, 1.0])
    z = np.linspace(0, 1, 11)
    for call in (lambda: coarse.profile_1d(z_i, d_i, sp, Lx, Ly, z, 0.05),
                 lambda: coarse.velocity_1d(z_i, d_i, np.ones(2), Lx, Ly, z, 0.05),
                 lambda: coarse.field_2d(z_i, z_i, d_i, sp, Lx, 1.0 if name == "Lx" else Ly, z, z, 0.05)):
        with pytest.raises(ValueError, match=f"{name} must be finite and > 0"):
            call()


# --- transient: every argument of solve ----------------------------------------------------------------------

H = 100.0
F = model.CubicFlux(0.3, 0.6)


def layered(z):
    return np.where(z < 0.5 * H, 0.0, 1.0)


class NanFlux:
    """A flux that is NaN everywhere (what a failed fit hands on)."""

    def __call__(self, phi):
        return np.full_like(np.asarray(phi, dtype=float), np.nan)

    derivative = __call__


@pytest.mark.parametrize(
    "kw,msg",
    [
        ({"gammadot": lambda z, h: -transient.bagnold_shear_rate(z, h)}, r"shear rate .* > 0 .* got -0\.99"),
        ({"gammadot": lambda z, h: 0.0 * z}, r"shear rate .* got 0 at z"),
        ({"gammadot": lambda z, h: np.where(z > 50, np.nan, 1.0)}, r"shear rate .* got nan"),
        ({"D0": 0.0}, "D0 must be finite and > 0"),
        ({"D0": np.inf}, "D0 must be finite and > 0"),
        ({"h": np.nan}, "h must be finite and > 0"),
        ({"R": 0.5}, "R must be finite and >= 1"),
        ({"rtol": 0.0}, "rtol must be finite and > 0"),
        ({"atol": -1.0}, "atol must be finite and > 0"),
        ({"t": [0.0]}, "t must end at a time > 0"),
        ({"t": [0.0, np.inf]}, "t must be a finite"),
        ({"t": np.linspace(0, 1, 30_000)}, "stored values"),
        ({"n_cells": 10**8}, r"n_cells must be in \[4, 20000\], got 100000000"),
        ({"n_cells": 200.5}, "n_cells must be an integer"),
        ({"grading": 1e-9}, r"grading = 1e-09 .* cells \(more than MAX_CELLS"),
        ({"grading": 1.5}, r"grading must be in \(0, 1\)"),
        ({"phi0": lambda z: 0.0 * z}, "phibar = 0"),
        ({"phi0": lambda z: 1.0 + 0.0 * z}, "phibar = 1"),
        ({"f": NanFlux()}, "not finite on"),
        ({"f": lambda phi: phi * (1 - phi)}, r"f must be a Flux \(callable with .derivative\)"),
    ],
)
def test_transient_refuses_bad_arguments_at_once(kw, msg):
    args = {"f": F, "phi0": layered, "h": H, "t": [0.0, 1.0]} | kw
    with bounded(5):
        t0 = time.perf_counter()
        with pytest.raises(ValueError, match=msg):
            transient.solve(**args)
        assert time.perf_counter() - t0 < 1.0


def test_transient_work_is_bounded(monkeypatch):
    """The integrator stops with a RuntimeError once it has used WORK_BUDGET cell evaluations."""
    monkeypatch.setattr(transient, "WORK_BUDGET", 2e5)
    f = model.flux_from_params("cubic", paper.TABLE1[(6, "cubic")])
    with bounded(20), pytest.raises(RuntimeError, match=r"gave up at t = .* < t_end = 1e\+06 after 444 "):
        transient.solve(f, layered, H, [0.0, 1e6], R=6)


def test_transient_solver_failure_raises(monkeypatch):
    class Failed:
        status, success, message = -1, False, "Required step size is less than spacing between numbers."

    monkeypatch.setattr(transient, "solve_ivp", lambda *a, **k: Failed())
    with pytest.raises(RuntimeError, match="BDF integration failed: Required step size"):
        transient.solve(F, layered, H, [0.0, 1.0])


def test_transient_a_constant_shear_rate_may_be_a_scalar():
    sol = transient.solve(F, layered, H, [0.0, 1.0], gammadot=lambda z, h: 1.0)
    assert sol.relative_mass_drift() < 1e-12


# --- rdf: frames, boxes, slab, bins --------------------------------------------------------------------------

L = 10.0
BOX = {"Lx": L, "Ly": L, "Lz": L}


def cloud(n=200, seed=0):
    return np.random.default_rng(seed).random((n, 3)) * L


@pytest.mark.parametrize(
    "call,msg",
    [
        (lambda: rdf.compute([], BOX, r_max=4.0), "frames is empty"),
        (lambda: rdf.compute(np.zeros((0, 200, 3)), BOX, r_max=4.0), "frames is empty"),
        (lambda: rdf.compute([cloud(), cloud(), cloud()], [BOX], r_max=4.0), "list of 1 boxes for 3 frames"),
        (lambda: rdf.compute([cloud()], [BOX, BOX], r_max=4.0), "list of 2 boxes for 1 frames"),
        (lambda: rdf.compute(cloud() * [-1, 1, 1], dict(BOX, Lx=-L), r_max=4.0), "box Lx must be finite and > 0, got -10"),
        (lambda: rdf.compute(cloud(), dict(BOX, Lz=np.nan), r_max=4.0), "box Lz must be finite"),
        (lambda: rdf.compute(cloud(), dict(BOX, Ly=0.0), r_max=4.0), "box Ly must be finite and > 0, got 0"),
        (lambda: rdf.compute(cloud(), {"Lx": L, "Ly": L}, r_max=4.0), "box has no 'Lz'"),
        (lambda: rdf.compute(cloud(), BOX, r_max=4.0, slab=(2.0, 8.0)), r"slab = \(2, 8\) does not hold .* frame 0"),
        (lambda: rdf.compute(cloud(), BOX, r_max=4.0, slab=(0.0, np.inf)), "slab must be"),
        (lambda: rdf.compute(cloud(), BOX, r_max=4.0, dr=1e-9), r"4e\+09 bins \(more than MAX_BINS"),
        (lambda: rdf.compute(cloud(), BOX, r_max=4.0, dr=5.0), "dr = 5 is larger than r_max = 4"),
        (lambda: rdf.compute(cloud(), BOX, r_max=np.nan), "r_max must be finite"),
        (lambda: rdf.compute(cloud(), BOX, r_max=6.0), "r_max = 6 is more than half the smallest perpendicular width 10"),
        (lambda: rdf.wrap(cloud(), dict(BOX, Lx=-L)), "box Lx must be"),
    ],
)
def test_rdf_refuses_bad_input(call, msg):
    with bounded(5), pytest.raises(ValueError, match=msg):
        call()


def test_rdf_frames_may_differ_in_size():
    """A list of frames with different particle numbers is averaged (an inhomogeneous list used to fail in numpy)."""
    a, b = cloud(200, 1), cloud(150, 2)
    both = rdf.compute([a, b], BOX, r_max=4.0, dr=0.1)
    one, two = rdf.compute(a, BOX, r_max=4.0, dr=0.1), rdf.compute(b, BOX, r_max=4.0, dr=0.1)
    np.testing.assert_array_equal(both.counts, one.counts + two.counts)
    assert both.n_frames == 2


def test_rdf_slab_fraction_in_blocks_equals_one_block(monkeypatch):
    pos = cloud(300, 3)
    whole = rdf.compute(pos, BOX, r_max=3.0, dr=0.05, slab=(0.0, L))
    monkeypatch.setattr(rdf, "_BLOCK", 500)  # ~8 particles per block
    np.testing.assert_allclose(rdf.compute(pos, BOX, r_max=3.0, dr=0.05, slab=(0.0, L)).g, whole.g, rtol=1e-13)


# --- data: the cache is read offline ------------------------------------------------------------------------

FNAME = "phi_s_R6_theta25.csv"


def csv_bytes():
    rows = ["z,0.3,0.7"] + [f"{float(i)},{0.3 + 0.01 * i},{0.7 - 0.01 * i}" for i in range(20)]
    return ("\n".join(rows) + "\n").encode()


@pytest.fixture
def offline(monkeypatch, tmp_path):
    """A cache holding the file, an empty archive, and no network: every connection attempt is recorded and refused."""
    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / FNAME).write_bytes(csv_bytes())
    (tmp_path / "archive").mkdir()
    monkeypatch.setenv("BIDISEG_DATA_DIR", str(cache))
    attempts = []

    def refuse(what):
        def no(*args, **kwargs):
            attempts.append((what, args))
            raise OSError(f"network disabled in this test ({what})")
        return no

    monkeypatch.setattr(socket.socket, "connect", refuse("connect"))
    monkeypatch.setattr(socket, "getaddrinfo", refuse("getaddrinfo"))
    monkeypatch.setattr(socket, "create_connection", refuse("create_connection"))
    monkeypatch.setattr(pooch.downloaders, "doi_to_repository", refuse("doi_to_repository"))
    return tmp_path, attempts


@pytest.mark.parametrize("source", ["cache", "auto"])
def test_cached_file_is_loaded_without_network(offline, source):
    root, attempts = offline
    ds = data.load("profiles", source=source, root=root / "archive", R=6, theta=25)
    assert attempts == []
    assert ds.attrs["loaded_from"] == "cache" and ds.attrs["zenodo_file"] == FNAME
    np.testing.assert_allclose(ds["phi_s"].sel(phibar=0.3).values[:3], [0.3, 0.31, 0.32])


def test_cached_file_is_checked_against_its_known_hash_offline(offline, monkeypatch):
    root, attempts = offline
    monkeypatch.setattr(zenodo, "KNOWN_HASHES", {FNAME: "md5:" + hashlib.md5(csv_bytes()).hexdigest()})
    assert data.load("profiles", source="cache", root=root / "archive", R=6, theta=25).attrs["loaded_from"] == "cache"
    monkeypatch.setattr(zenodo, "KNOWN_HASHES", {FNAME: "md5:" + hashlib.md5(b"other bytes").hexdigest()})
    for source in ("cache", "auto"):
        with pytest.raises(data.HashMismatchError, match=f"{FNAME}: md5 .* does not match the known hash"):
            data.load("profiles", source=source, root=root / "archive", R=6, theta=25)
    assert attempts == []


def test_a_file_missing_from_the_cache_is_named_without_network(offline):
    root, attempts = offline
    with pytest.raises(LookupError, match="phi_s_R3_theta25.csv is not in the cache"):
        data.load("profiles", source="cache", root=root / "archive", R=3, theta=25)
    assert attempts == []
