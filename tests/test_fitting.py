import numpy as np
import pytest
import xarray as xr

from bidiseg import fitting, model, paper, steady

H = 100.0
Z = np.arange(0, H + 0.25, 0.5)  # a coarse-grained profile grid, 0.5 d^s


def synthetic(R, kind, sigma=0.0, seed=0, params=None):
    f = model.flux_from_params(kind, params or paper.TABLE1[(R, kind)])
    pbs = np.array(paper.PHIBARS)
    phi = np.array(steady.Solver(f).profiles(pbs, [Z] * len(pbs), H))
    phi = phi + sigma * np.random.default_rng(seed).standard_normal(phi.shape)
    return xr.Dataset(
        {"phi_s": (("phibar", "z"), phi), "h": ("phibar", np.full(len(pbs), H))},
        coords={"phibar": pbs, "z": Z},
        attrs={"R": R},
    )


@pytest.mark.parametrize("R", [3, 6])
@pytest.mark.parametrize("kind", ["cubic", "quintic"])
def test_round_trip_recovers_table1(R, kind):
    fit = fitting.fit_profiles(synthetic(R, kind), flux=kind)
    for k, v in paper.TABLE1[(R, kind)].items():
        assert fit.params[k] == pytest.approx(v, rel=1e-4), (k, fit.params[k], v)
    assert fit.success
    # the paper's spacing: 3 d^s at R = 3, 5 d^s at R = 6
    z0 = fit.points.z[0]
    assert np.min(np.diff(z0)) == pytest.approx(paper.FIT_SPACING[R])


def test_nans_are_no_data():
    ds = synthetic(6, "cubic")
    phi = ds["phi_s"].values.copy()
    phi[:, Z > 90] = np.nan  # above the free surface
    phi[2, :10] = np.nan
    fit = fitting.fit_profiles(ds.assign(phi_s=(("phibar", "z"), phi)), flux="cubic")
    assert fit.params["A"] == pytest.approx(0.31, rel=1e-4)
    assert all(np.all(z <= 90) for z in fit.points.z)


@pytest.mark.slow
def test_standard_errors_cover_the_truth_at_the_expected_rate():
    """sigma = 0.01 noise, 40 draws: the ~95 % interval (1.96 stderr) should cover the truth ~95 % of the time.
    With 80 (draw, parameter) pairs, a binomial(80, 0.95) count below 68 has probability < 0.1 %."""
    hits, total = 0, 0
    for seed in range(40):
        fit = fitting.fit_profiles(synthetic(6, "cubic", sigma=0.01, seed=seed), flux="cubic")
        for k, v in paper.TABLE1[(6, "cubic")].items():
            hits += abs(fit.params[k] - v) <= 1.96 * fit.stderr[k]
            total += 1
    print(f"coverage {hits}/{total}")
    assert hits >= 68


def test_bootstrap_interval_contains_estimate():
    fit = fitting.fit_profiles(synthetic(6, "cubic", sigma=0.01, seed=3), flux="cubic", bootstrap=20)
    for k, (lo, hi) in fit.bootstrap.items():
        assert lo < fit.params[k] < hi


def test_extract_flux_recovers_the_flux_from_an_exact_profile():
    """(6.1)-(6.2) on an exact steady profile gives f(phi) with the O(dz^2) error of the centred difference."""
    f = model.CubicFlux(**paper.TABLE1[(6, "cubic")])
    z = np.linspace(0, H, 8001)
    for pb in (0.3, 0.8):
        phi = steady.profile(f, pb, z, H)
        inner = (z > 5) & (z < 80)
        errs = []
        for dz in (1.0, 0.5):
            got = fitting.extract_flux(z, phi, H, D0=0.04, dz=dz)
            errs.append(np.max(np.abs(got[inner] - f(phi[inner]))))
            assert np.isnan(got[0]) and np.isnan(got[-1])
        assert errs[0] < 1e-4
        assert 3.5 < errs[0] / errs[1] < 4.5  # second order


def test_bad_inputs():
    ds = synthetic(6, "cubic")
    with pytest.raises(ValueError, match="flux"):
        fitting.fit_profiles(ds, flux="septic")
    with pytest.raises(ValueError, match="spacing"):
        fitting.fit_profiles(ds.assign_attrs(R=4), flux="cubic")
    with pytest.raises(ValueError, match="h must be"):
        fitting.fit_profiles(ds.assign(h=("phibar", np.full(9, -1.0))), flux="cubic")
    with pytest.raises(ValueError, match="same length"):
        fitting.extract_flux(np.arange(3.0), np.arange(4.0), 10.0)


def test_covariance_equals_the_normal_equations_and_refuses_a_flat_direction():
    """The scaled-SVD covariance equals s^2 (J^T J)^-1 for a well-posed J; a rank-deficient J (two parameters
    entering only through their product, the quintic's B1-B3-B4 ridge in miniature) raises instead of
    returning the pseudo-inverse's falsely small errors."""
    from bidiseg.fitting import _covariance

    rng = np.random.default_rng(1)
    J = rng.normal(size=(40, 3))
    x = np.array([0.1, 2.0, -30.0])
    np.testing.assert_allclose(_covariance(J, x, 0.5, ["a", "b", "c"]), 0.5 * np.linalg.inv(J.T @ J), rtol=1e-10)
    a, b = 2.0, 3.0
    g = rng.normal(size=40)
    J_flat = np.column_stack([b * g, a * g, rng.normal(size=40)])  # d/da, d/db of (a b) g, plus a third
    with pytest.raises(RuntimeError, match="not identifiable"):
        _covariance(J_flat, np.array([a, b, 1.0]), 0.5, ["a", "b", "c"])


def test_surface_mismatch_reads_the_highest_shared_point():
    import xarray as xr

    z = np.arange(5.0)
    dem = np.array([[0.5, 0.4, 0.3, 0.1, np.nan], [0.5, 0.6, 0.7, 0.9, 1.0]])
    ds = xr.Dataset({"phi_s": (("phibar", "z"), dem)}, coords={"phibar": [0.3, 0.7], "z": z})
    model = np.array([[0.5, 0.5, 0.5, 0.5, 0.5], [0.5, 0.6, 0.7, 0.8, 0.9]])
    # run 0.3: the model's 0.5 at z = 3 (the DEM's top) against 0.1 -> missed; run 0.7: 0.9 vs 1.0 -> within 0.25
    assert fitting.surface_mismatch(model, ds) == {0.3: (0.5, 0.1)}
    assert fitting.surface_mismatch(model, ds, tol=0.05) == {0.3: (0.5, 0.1), 0.7: (0.9, 1.0)}
    with pytest.raises(ValueError, match="shape"):
        fitting.surface_mismatch(model[:1], ds)
