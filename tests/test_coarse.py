import numpy as np
import pytest

from bidiseg import coarse


def direct_B1(z_i, d_i, sp, Lx, Ly, z, c, species):
    """(B1) as written: a double loop over particles and grid points."""
    out = np.zeros(len(z))
    for zi, di, si in zip(z_i, d_i, sp):
        if si != species:
            continue
        V = np.pi / 6 * di**3
        for j, zj in enumerate(z):
            if abs(zj - zi) <= 3 * c:
                out[j] += V * np.exp(-((zj - zi) ** 2) / (2 * c**2)) / (np.sqrt(2 * np.pi) * c)
    return out / (Lx * Ly)


def test_profile_equals_the_direct_double_loop():
    rng = np.random.default_rng(4)
    n = 300
    z_i = rng.uniform(0, 30, n)
    d_i = np.where(rng.random(n) < 0.3, 3.0, 1.0) * rng.uniform(0.9, 1.1, n)
    sp = (d_i > 2).astype(int)
    z = np.linspace(-2, 32, 341)
    for c in (0.2, 2.4, 4.8):
        p = coarse.profile_1d(z_i, d_i, sp, 10.0, 8.0, z, c)
        np.testing.assert_allclose(p.Phi_s, direct_B1(z_i, d_i, sp, 10.0, 8.0, z, c, 0), rtol=0, atol=1e-12)
        np.testing.assert_allclose(p.Phi_l, direct_B1(z_i, d_i, sp, 10.0, 8.0, z, c, 1), rtol=0, atol=1e-12)


def test_lattice_gives_the_known_solids_fraction():
    """Spheres of diameter 1 on a simple cubic lattice of spacing a: away from the ends Phi is the volume
    density (pi/6)/a^3 times the mass the H(3c - |z|) cut keeps, erf(3/sqrt 2) = 0.9973; the cut's edges leave
    a ripple of relative size ~ a g(3c) = 0.2 %."""
    a = 1.25
    g = np.arange(0, 40) * a
    X, Y, Z = np.meshgrid(np.arange(8) * a, np.arange(8) * a, g, indexing="ij")
    z_i = Z.ravel()
    p = coarse.profile_1d(z_i, np.ones_like(z_i), np.zeros_like(z_i), 8 * a, 8 * a, np.linspace(10, 40, 61), c=2.0,
                          allow_empty=True)
    from math import erf, sqrt

    np.testing.assert_allclose(p.Phi, erf(3 / sqrt(2)) * (np.pi / 6) / a**3, rtol=2e-3)
    assert np.all(p.phi_s == 1.0)


def test_phi_is_nan_without_material_and_velocity_is_weighted():
    z = np.linspace(0, 20, 201)
    p = coarse.profile_1d(np.array([5.0]), np.array([1.0]), np.array([0]), 1.0, 1.0, z, 0.5, allow_empty=True)
    assert np.isnan(p.phi_s[-1]) and p.phi_s[50] == 1.0
    u = coarse.velocity_1d(np.array([5.0, 5.0]), np.array([1.0, 2.0]), np.array([1.0, 10.0]), 1, 1, z, 0.5)
    assert u[50] == pytest.approx((1 * 1 + 8 * 10) / 9)  # volume-weighted (B5)
    assert np.isnan(u[-1])


def test_field_2d_is_periodic_in_y_and_normalised():
    """A particle at y = 0.1 contributes near y = Ly too; integrating (B3) over y and z gives V / Lx times the
    mass of the 2-D Gaussian inside the 3c disc, 1 - exp(-9/2)."""
    Ly, Lx = 10.0, 4.0
    y = np.arange(0, Ly, 0.05)
    z = np.arange(-3, 3.0001, 0.05)
    Ps, Pl = coarse.field_2d([0.1], [0.0], [1.0], [0], Lx, Ly, y, z, c=0.4, allow_empty=True)
    assert Ps[-1, len(z) // 2] > 0.1 * Ps.max()  # the image across y = 0
    assert np.sum(Ps) * 0.05 * 0.05 == pytest.approx(np.pi / 6 / Lx * (1 - np.exp(-4.5)), rel=2e-3)
    assert np.all(Pl == 0)


def test_free_surface():
    z = np.linspace(0, 10, 101)
    Phi = np.where(z < 6, 0.6, 0.0) + 0.0
    assert 5.9 < coarse.free_surface(z, Phi, 0.1) <= 6.0
    with pytest.raises(ValueError, match="never falls"):
        coarse.free_surface(z, np.full_like(z, 0.6))


@pytest.mark.parametrize(
    "kw,msg",
    [
        ({"c": 0.0}, "c must"),
        ({"c": -1.0}, "c must"),
        ({"z_i": np.array([np.nan, 1.0])}, "finite"),
        ({"species": np.array([0, 2])}, "species"),
        ({"z": np.array([0.0, 1.0, 3.0])}, "uniform"),
        ({"species": np.array([0, 0])}, "large species is empty"),
    ],
)
def test_bad_input(kw, msg):
    args = {"z_i": np.array([1.0, 2.0]), "d_i": np.array([1.0, 1.0]), "species": np.array([0, 1]), "Lx": 1.0, "Ly": 1.0,
            "z": np.linspace(0, 5, 11), "c": 0.5} | kw
    with pytest.raises(ValueError, match=msg):
        coarse.profile_1d(**args)


def test_plateau_deviation():
    from bidiseg.coarse import plateau_deviation

    c = np.geomspace(0.1, 10, 41)
    flat_then_ramp = np.where(c < 2, 0.4, 0.4 + 0.1 * np.log(c / 2))
    dev = plateau_deviation(c, [flat_then_ramp, 0.5 + 0 * c], c_star=1.0)
    assert dev[1] == 0.0 and dev[0] == 0.0  # inside [1/1.5, 1.5] both are flat
    w = c[(c >= 4.0 / 1.5) & (c <= 4.0 * 1.5)]  # on the ramp phi = 0.4 + 0.1 ln(c / 2): exact in log c
    assert plateau_deviation(c, flat_then_ramp, c_star=4.0)[0] == pytest.approx(np.max(0.1 * np.abs(np.log(w / 4.0))), rel=1e-12)
