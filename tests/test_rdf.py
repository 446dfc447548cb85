import freud
import numpy as np
import pytest

from bidiseg import rdf

L = 20.0


def brute_counts(pos, H, r_max, edges):
    """Ordered pair counts by an O(N^2) minimum-image double loop, double precision (independent reference)."""
    inv = np.linalg.inv(H)
    d = pos[:, None, :] - pos[None, :, :]
    f = d @ inv
    f -= np.round(f)
    r = np.sqrt(((f @ H) ** 2).sum(-1))
    np.fill_diagonal(r, np.inf)
    return np.histogram(r[r < r_max], edges)[0]


@pytest.mark.parametrize("xz", [0.0, 7.3, -9.9])
def test_counts_equal_brute_force_and_freud(xz):
    rng = np.random.default_rng(2)
    H = np.array([[L, 0, 0], [0, L, 0], [xz, 0, L]])
    pos = rng.random((1500, 3)) @ H
    box = {"Lx": L, "Ly": L, "Lz": L, "xz": xz}
    ours = rdf.compute(pos, box, r_max=5.0, dr=0.01, shell="exact")
    np.testing.assert_array_equal(ours.counts, brute_counts(pos, H, 5.0, ours.edges))
    fb = freud.box.Box(L, L, L, xz=xz / L)
    fr = freud.density.RDF(bins=500, r_max=5.0, normalization_mode="finite_size")
    fr.compute((fb, fb.wrap(pos)))
    # freud works in single precision: the same total, and a bin may differ only by pairs whose (double)
    # distance lies within float32 rounding of a bin edge, moved to the neighbouring bin
    assert ours.counts.sum() == fr.bin_counts.sum()
    d, w = rdf.pair_distances(pos, box, 5.0)
    near_edge = np.abs(d / 0.01 - np.round(d / 0.01)) * 0.01 < 4e-6 * np.maximum(d, 1.0)
    n_ambiguous = w[near_edge].sum()
    assert np.abs(ours.counts - fr.bin_counts).sum() <= 2 * n_ambiguous
    same = ours.counts == fr.bin_counts
    # freud's bin edges are float32 (0.00999999977...): the shell volume r2^3 - r1^3 amplifies their 1e-8
    # rounding by ~r/dr = 500, so g agrees to ~1e-5; the exact check is against the brute force above
    np.testing.assert_allclose(ours.g[same], fr.rdf[same], rtol=1e-4)


def test_g_normalisation_is_exact_for_our_formula():
    """g = counts / (N (N-1)/V shell) to rounding (1e-12), from the brute-force counts."""
    rng = np.random.default_rng(3)
    pos = rng.random((800, 3)) * L
    ours = rdf.compute(pos, {"Lx": L, "Ly": L, "Lz": L}, r_max=6.0, dr=0.05, shell="paper")
    b = brute_counts(pos, np.diag([L, L, L]), 6.0, ours.edges)
    ideal = 800 * 799 / L**3 * 4 * np.pi * ours.r**2 * 0.05
    np.testing.assert_allclose(ours.g, b / ideal, rtol=1e-12)


def test_slab_normalisation_has_no_edge_bias():
    rng = np.random.default_rng(1)
    frames = [rng.random((3000, 3)) * np.array([L, L, 10.0]) for _ in range(10)]
    s = rdf.compute(frames, {"Lx": L, "Ly": L, "Lz": 10.0}, r_max=4.0, dr=0.2, slab=(0, 10.0), shell="exact")
    assert abs(s.g[3:].mean() - 1) < 0.005  # an uncorrected slab gives ~0.8 at r = 4 (a fifth of shells cut)


def test_time_average_and_hard_spheres_exclusion():
    """A layered-like configuration: large spheres on a lattice of spacing 7 never closer than 7."""
    g = np.arange(0, 3) * 7.0
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    pos = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]) + 0.5
    box = {"Lx": 21.0, "Ly": 21.0, "Lz": 21.0}
    res = rdf.compute([pos, pos], box, r_max=10.0, dr=0.01)
    assert res.n_frames == 2
    assert np.all(res.g[res.r < 6.99] == 0) and res.g[np.argmin(np.abs(res.r - 7.005))] > 0


@pytest.mark.parametrize(
    "pos,box,msg",
    [
        (np.array([[0.0, 0.0, np.nan], [1, 1, 1]]), {"Lx": L, "Ly": L, "Lz": L}, "finite"),
        (np.array([[0.0, 0.0, 25.0], [1, 1, 1]]), {"Lx": L, "Ly": L, "Lz": L}, "outside"),
        (np.zeros((3, 2)), {"Lx": L, "Ly": L, "Lz": L}, "shape"),
    ],
)
def test_bad_input(pos, box, msg):
    with pytest.raises(ValueError, match=msg):
        rdf.compute(pos, box, r_max=5.0)


def test_contact_value_averages_the_window_at_d_l():
    r = np.arange(0.005, 12, 0.01)
    g = np.where((r > 5.9) & (r < 6.3), 2.0, 1.0)  # a step exactly over the contact window at d^l = 6
    assert rdf.contact_value(r, g, d_l=6.0) == pytest.approx(2.0)
    assert rdf.contact_value(r, g, d_l=3.0) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="bins"):
        rdf.contact_value(r, g, d_l=20.0)
