import numpy as np
import pytest

from bidiseg import layers

DL = 6.0
Z = np.arange(0, 60, 0.05)


def layered(centres, depth=0.8, width=0.6, base=0.9):
    phi = np.full_like(Z, base)
    for c in centres:
        phi -= depth * np.exp(-0.5 * ((Z - c) / width) ** 2)
    return phi


def test_known_layers_are_found_with_spacing_and_broad_phi():
    centres = [10.0, 17.0, 24.0, 31.0]  # 7 d^s apart = d^l + d^s
    res = layers.classify(Z, layered(centres), np.full_like(Z, 0.5), DL)
    np.testing.assert_allclose(res.z, centres, atol=0.05)
    np.testing.assert_allclose(res.spacing[:-1], 7.0, atol=0.1)
    assert np.all(res.phi_s == 0.5)


def test_spacing_outside_dl_to_1p5dl_is_rejected():
    res = layers.classify(Z, layered([10.0, 20.0]), np.full_like(Z, 0.5), DL)  # 10 > 1.5 d^l = 9
    assert len(res.z) == 0 and len(res.candidates) == 2
    res = layers.classify(Z, layered([10.0, 14.0]), np.full_like(Z, 0.5), DL)  # 4 < d^l
    assert len(res.z) == 0


def test_noise_below_the_amplitude_threshold_is_ignored():
    rng = np.random.default_rng(0)
    phi = layered([10.0, 17.0, 24.0]) + 0.05 * np.sin(2 * np.pi * Z / 0.7) + 0.01 * rng.standard_normal(len(Z))
    res = layers.classify(Z, phi, np.full_like(Z, 0.5), DL)
    np.testing.assert_allclose(res.z, [10.0, 17.0, 24.0], atol=0.4)


def test_shallow_minima_are_not_layers():
    res = layers.classify(Z, layered([10.0, 17.0, 24.0], depth=0.25), np.full_like(Z, 0.5), DL)
    assert len(res.z) == 0


def test_minimum_at_the_domain_edge_and_a_single_layer():
    phi = layered([0.0, 7.0, 14.0])  # the first minimum sits on the edge: it has no maximum below it
    res = layers.classify(Z, phi, np.full_like(Z, 0.5), DL)
    np.testing.assert_allclose(res.z, [7.0, 14.0], atol=0.05)
    single = layers.classify(Z, layered([20.0]), np.full_like(Z, 0.5), DL)
    assert len(single.candidates) == 1 and len(single.z) == 0  # criterion (ii) needs successive minima


def test_plateau_minimum_counts_once():
    phi = layered([10.0, 17.0, 24.0])
    phi[(Z > 16.8) & (Z < 17.4)] = phi.min()  # flat-bottomed layer
    res = layers.classify(Z, phi, np.full_like(Z, 0.5), DL)
    assert len(res.z) == 3 and abs(res.z[1] - 17.1) < 0.2


def test_layering_range():
    a = layers.classify(Z, layered([10.0, 17.0]), np.linspace(0.2, 0.9, len(Z)), DL)
    lo, hi = layers.layering_range([a])
    assert lo == pytest.approx(np.interp(10.0, Z, np.linspace(0.2, 0.9, len(Z))), abs=1e-3) and hi > lo
    with pytest.raises(ValueError):
        layers.layering_range([layers.classify(Z, np.full_like(Z, 0.5), np.full_like(Z, 0.5), DL)])


def test_stripes_hold_a_layered_packing_and_not_a_random_one():
    """Grains centred in bands of width w lie wholly inside them; uniformly placed ones do with
    probability (w - d) / w (the random control of the stripe method)."""
    from bidiseg.layers import stripes, wholly_within

    w, d = 7.6, 6.0
    edges = stripes(top=80.0, width=w, n=8)
    assert edges[0] == 80.0 and np.allclose(np.diff(edges), -w) and len(edges) == 9
    centres = edges[:-1] - w / 2
    assert wholly_within(centres, np.full(8, d), edges).all()
    z = np.random.default_rng(3).uniform(edges[-1], edges[0], 200_000)
    frac = wholly_within(z, np.full(z.size, d), edges).mean()
    assert abs(frac - (w - d) / w) < 0.005, frac
    with pytest.raises(ValueError):
        stripes(10.0, 0.0)


def test_chain_alignment_of_a_chain_and_of_isotropic_neighbours():
    from bidiseg.layers import chain_alignment

    x = np.arange(0, 48, 6.0)  # two chains along x, 12 apart in y
    frac, n = chain_alignment(np.r_[x, x], np.r_[np.zeros(8), np.full(8, 12.0)], 48.0, 24.0, cutoff=7.8)
    assert frac == 1.0 and n == 16
    rng = np.random.default_rng(0)
    frac, n = chain_alignment(rng.uniform(0, 200, 3000), rng.uniform(0, 200, 3000), 200.0, 200.0, cutoff=6.0)
    assert abs(frac - 1 / 3) < 0.02 and n > 1000


def test_count_over_time_sees_layers_form():
    # phi_s = 0.5 + 0.4 cos(2 pi z / 7) on 0..42 has six interior minima 7 apart (d^l <= 7 <= 1.5 d^l at R = 6);
    # a flat profile has none; a frame of NaN (no material) cannot be classified (-1)
    z = np.linspace(0.0, 42.0, 421)
    flat = np.full_like(z, 0.5)
    layered = 0.5 + 0.4 * np.cos(2 * np.pi * z / 7.0)  # minima at 3.5, 10.5, ..., 38.5
    field = np.array([flat] * 4 + [layered] * 6 + [np.full_like(z, np.nan)])
    counts = layers.count_over_time(z, field, None, d_l=6.0)
    assert counts.tolist() == [0] * 4 + [6] * 6 + [-1]
    # a 3-frame window: the frame next to the empty one and the first frame have incomplete windows
    smoothed = layers.count_over_time(z, field, np.full_like(z, 0.5), d_l=6.0, window=3)
    assert smoothed[0] == -1 and smoothed[-2] == -1 and smoothed[-1] == -1
    assert smoothed[1] == 0 and smoothed[5:9].tolist() == [6] * 4


def test_count_over_time_rejects_bad_shapes():
    with pytest.raises(ValueError, match="shape"):
        layers.count_over_time(np.arange(5.0), np.zeros((3, 4)), None, d_l=6.0)
    with pytest.raises(ValueError, match="window"):
        layers.count_over_time(np.arange(5.0), np.zeros((3, 5)), None, d_l=6.0, window=4)


def test_of_steady_run_trims_to_the_shorter_profile_and_checks_the_grid():
    import xarray as xr

    fine = layered([10.0, 17.0, 24.0])
    scan = xr.Dataset({"phi_s_fine": (("phibar", "z"), fine[None, :])}, coords={"phibar": [0.5], "z": Z},
                      attrs={"R": DL})
    zb = Z[:800]  # the broad profile stops lower (another free surface estimate): trimmed, not misaligned
    prof = xr.Dataset({"phi_s": (("phibar", "z"), np.full((1, len(zb)), 0.4))}, coords={"phibar": [0.5], "z": zb})
    res = layers.of_steady_run(scan, prof, 0.5)
    assert np.allclose(res.z, [10.0, 17.0, 24.0], atol=0.05) and np.allclose(res.phi_s, 0.4)
    shifted = prof.assign_coords(z=zb + 0.05)
    with pytest.raises(ValueError, match="z grid"):
        layers.of_steady_run(scan, shifted, 0.5)


def test_held_fraction_of_held_shifted_unrelated_and_drifting_stacks():
    """held_fraction: one stack against itself 1; shifted by half its spacing 0; unrelated random stacks about
    2 tol / spacing (the null); a stack that drifts by a spacing over its frames, first half against second, well
    below a held one; one frame with no layers against one with some counts 0; none at all NaN; bad input refused."""
    from bidiseg.layers import held_fraction

    stack = np.arange(5.0, 50.0, 6.5)
    assert held_fraction([stack] * 5, [stack + 0.3] * 5, tol=1.0) == 1.0
    assert held_fraction([stack], [stack + 3.25], tol=1.0) == 0.0
    rng = np.random.default_rng(0)
    random = [np.sort(rng.uniform(0, 95, 7)) for _ in range(200)]
    null = held_fraction(random[:100], random[100:], tol=1.0)
    assert 0.1 < null < 0.2  # 2 x 7 layers x 1 / 95 ~ 0.15, less edge effects
    drift = [stack + 6.5 * k / 9 for k in range(10)]
    assert held_fraction(drift[:5], drift[5:], tol=1.0) < 0.35 < held_fraction([stack] * 5, [stack] * 5, tol=1.0)
    assert held_fraction([[]], [stack], tol=1.0) == 0.0
    assert np.isnan(held_fraction([[]], [[]], tol=1.0))
    with pytest.raises(ValueError, match="tol"):
        held_fraction([stack], [stack], tol=0.0)
    with pytest.raises(ValueError, match="at least one frame"):
        held_fraction([], [stack], tol=1.0)
