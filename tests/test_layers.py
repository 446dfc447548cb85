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


def test_of_chute_profile_masks_above_the_surface_cuts_to_the_shorter_grid_and_checks_it():
    """The one §3.1 reading of a chute profile: layers below h are found, one above h is not (the null: the same
    profile with h above it finds it); grids of unequal length are cut at the shorter; a shifted grid, unequal
    shapes and a NaN surface are refused by name; a uniform profile has no layers."""
    fine = layered([10.0, 17.0, 24.0, 31.0])
    broad_z = Z[:900]
    broad = np.full(broad_z.size, 0.4)
    below = layers.of_chute_profile(Z, fine, broad_z, broad, h=28.0, d_l=DL)
    assert np.allclose(below.z, [10.0, 17.0, 24.0], atol=0.05) and np.allclose(below.phi_s, 0.4)
    assert np.allclose(layers.of_chute_profile(Z, fine, broad_z, broad, h=40.0, d_l=DL).z, [10, 17, 24, 31],
                       atol=0.05)
    assert np.allclose(layers.of_chute_profile(Z, fine, broad_z, broad, h=np.inf, d_l=DL).z, [10, 17, 24, 31],
                       atol=0.05)
    assert len(layers.of_chute_profile(Z, np.full_like(Z, 0.6), broad_z, broad, h=40.0, d_l=DL).z) == 0
    with pytest.raises(ValueError, match="one z grid"):
        layers.of_chute_profile(Z, fine, broad_z + 0.05, broad, h=40.0, d_l=DL)
    with pytest.raises(ValueError, match="equal shapes"):
        layers.of_chute_profile(Z, fine[:-1], broad_z, broad, h=40.0, d_l=DL)
    with pytest.raises(ValueError, match="h must not be NaN"):
        layers.of_chute_profile(Z, fine, broad_z, broad, h=np.nan, d_l=DL)


def test_lanes_across_a_periodic_side():
    """Lanes: joined through the periodic boundary; one grain is one lane, none none; grains spread around the
    period with no wide gap form none (no lane structure); a bad period or gap is refused by name."""
    assert layers.lanes(np.array([5.4, 5.8, 11.1, 11.3]), 12.0, 3.0) == 2
    assert layers.lanes(np.array([0.2, 11.9, 6.0]), 12.0, 3.0) == 2  # 0.2 and 11.9 are one lane through y = 0
    assert layers.lanes(np.array([1.0, 4.5, 8.0]), 12.0, 3.0) == 3
    assert layers.lanes(np.array([3.0]), 12.0, 3.0) == 1 and layers.lanes(np.array([]), 12.0, 3.0) == 0
    assert layers.lanes(np.array([0.5, 3.0, 5.5, 8.0, 10.5]), 12.0, 3.0) == 0  # spread: no lane structure
    assert layers.lanes(np.array([1.0, 20.0]), 12.0, 3.0) == 2  # 20 wraps to 8 (unwrapped it reads 1 lane)
    for Ly, gap, name in ((0.0, 1.0, "Ly"), (np.nan, 1.0, "Ly"), (12.0, 12.0, "gap"), (12.0, 0.0, "gap")):
        with pytest.raises(ValueError, match=f"^{name} must"):
            layers.lanes(np.array([1.0, 2.0]), Ly, gap)


def test_held_fraction_refuses_a_tolerance_that_is_not_a_number():
    with pytest.raises(ValueError, match="tol must be a finite number"):
        layers.held_fraction([[1.0]], [[1.0]], tol="1")
    with pytest.raises(ValueError, match="tol must be a finite number"):
        layers.held_fraction([[1.0]], [[1.0]], tol=True)
    assert layers.held_fraction([[1.0]], [[1.0]], tol=np.float32(0.5)) == 1.0
    assert layers.held_fraction([[1.0]], [[1.0]], tol=np.array(0.5)) == 1.0


def test_stack_drift_recovers_a_moving_stack_and_holds_a_held_one():
    """stack_drift: a stack moving down at 0.5 d^s per 1000 time units with 0.3 d^s of scatter per layer is fitted
    at that rate within 3 standard errors, and its standard error matches the scatter's; a held stack with the same
    scatter has a rate within 3 of its standard errors of 0 (the null), and far below the moving one; layers that
    come and go (a centre missing from some frames) are skipped there; bad input is refused by name."""
    rng = np.random.default_rng(1)
    t = np.arange(24) * 100.0
    centres = np.array([50.0, 56.3, 62.6, 68.9])
    moving = [centres - 5e-4 * tk + rng.normal(0, 0.3, 4) for tk in t]
    held = [centres + rng.normal(0, 0.3, 4) for _ in t]
    m = layers.stack_drift(moving, t, centres, reach=3.0)
    h = layers.stack_drift(held, t, centres, reach=3.0)
    assert abs(m["rate"] + 5e-4) < 3 * m["se"] and m["points"] == 96 and m["frames"] == 24
    want = 0.3 / np.sqrt(4 * np.sum((t - t.mean()) ** 2))
    assert abs(m["se_points"] - want) < 0.3 * want and abs(m["se"] - want) < 0.5 * want  # independent layers
    assert abs(h["rate"]) < 3 * h["se"] and abs(h["rate"]) < abs(m["rate"]) / 5
    assert [p["frames"] for p in m["per_centre"]] == [24] * 4
    gappy = [f[1:] if k % 3 == 0 else f for k, f in enumerate(moving)]  # the lowest layer in 2 of 3 frames
    g = layers.stack_drift(gappy, t, centres, reach=3.0)
    assert g["per_centre"][0]["frames"] == 16 and g["points"] == 88
    with pytest.raises(ValueError, match="t must hold one time per frame"):
        layers.stack_drift(moving, t[:-1], centres, reach=3.0)
    with pytest.raises(ValueError, match="reach"):
        layers.stack_drift(moving, t, centres, reach=0.0)
    with pytest.raises(ValueError, match="too few"):
        layers.stack_drift(moving[:2], t[:2], centres, reach=3.0)


def test_stack_drift_clusters_its_error_by_frame():
    """Layers of one frame that move together (a shared 0.5 d^s shift per frame, on 0.05 d^s of their own scatter):
    the clustered standard error is that of one height per frame, sigma / sqrt(sum (t - mean t)^2), within 30 %; the
    error that treats each height as independent is about 1 / sqrt(layers) of it (the fault the clustering cures);
    and a held stack's rate is within 3 clustered errors of 0 in most of 200 trials (the null)."""
    t = np.arange(24) * 100.0
    centres = np.array([50.0, 56.3, 62.6, 68.9, 75.2, 81.5])
    want = 0.5 / np.sqrt(np.sum((t - t.mean()) ** 2))
    rng = np.random.default_rng(3)
    ses, pts, inside = [], [], 0
    for _ in range(200):
        frames = [centres + rng.normal(0, 0.5) + rng.normal(0, 0.05, centres.size) for _ in t]
        r = layers.stack_drift(frames, t, centres, reach=3.0)
        ses.append(r["se"])
        pts.append(r["se_points"])
        inside += abs(r["rate"]) < 3 * r["se"]
    assert abs(np.median(ses) - want) < 0.3 * want
    assert np.median(pts) < 0.6 * np.median(ses)
    assert inside >= 190
