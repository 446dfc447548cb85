import numpy as np
import pytest

from bidiseg import model, paper

PHI = np.linspace(0, 1, 101)


def test_cubic_matches_eq_5_13():
    A, pn = 0.31, 0.597
    f = model.CubicFlux(A=A, phi_n=pn)
    np.testing.assert_allclose(f(PHI), A * PHI * (1 - PHI) * (pn - PHI), rtol=0, atol=1e-15)
    assert f.neutral == pn
    np.testing.assert_allclose(f.interior_roots, [pn])


def test_quintic_matches_eq_5_14_including_complex_roots():
    p = paper.TABLE1[(6, "quintic")]
    f = model.QuinticFlux(**p)
    B1, B2, B3, B4 = p["B1"], p["B2"], p["B3"], p["B4"]
    expect = B1 * PHI * (1 - PHI) * (B2 - PHI) * (1 + B3 * PHI + B4 * PHI**2)
    np.testing.assert_allclose(f(PHI), expect, rtol=0, atol=1e-14)
    assert np.sum(np.abs(f.roots.imag) > 0) == 2  # 1 + B3 phi + B4 phi^2 has no real root for Table 1
    np.testing.assert_allclose(f.interior_roots, [B2])


def test_quadratic_and_derivative():
    f = model.QuadraticFlux(A=0.25)
    np.testing.assert_allclose(f(PHI), 0.25 * PHI * (1 - PHI), atol=1e-16)
    g = model.CubicFlux(0.3, 0.6)
    h = 1e-6
    fd = (g(PHI + h) - g(PHI - h)) / (2 * h)
    np.testing.assert_allclose(g.derivative(PHI), fd, atol=1e-9)


def test_segregation_velocities_5_5_and_5_6_including_intruder_limits():
    q, pn = -1.0, 0.6
    # the schematic flux of figure 13(c): F^s = q phi (1 - phi)(phi_n - phi) = q phi (phi - 1)(phi - phi_n)
    Fsflux = model.Flux(K=q, roots=np.array([0.0, 1.0, pn], dtype=complex))
    np.testing.assert_allclose(Fsflux(PHI), q * PHI * (1 - PHI) * (pn - PHI), atol=1e-15)
    ws = model.w_seg_small(Fsflux, PHI)
    wl = model.w_seg_large(Fsflux, PHI)
    np.testing.assert_allclose(ws, q * (1 - PHI) * (pn - PHI), atol=1e-15)
    np.testing.assert_allclose(wl, -q * PHI * (pn - PHI), atol=1e-15)
    # limits phi -> 0+ and 1- are finite (no 0/0): small intruder sinks, large intruder sinks for phi_n < 1
    assert ws[0] == pytest.approx(q * pn) and ws[0] < 0
    assert wl[-1] == pytest.approx(-q * (pn - 1)) and wl[-1] < 0


def test_flow_dependence():
    phi = np.array([0.0, 0.5, 1.0])
    np.testing.assert_allclose(model.mean_diameter(phi, 1.0, 6.0), [6.0, 3.5, 1.0])
    np.testing.assert_allclose(model.diffusivity(phi, 2.0, 1.0, 6.0, D0=0.04), 0.04 * 2 * np.array([36, 12.25, 1]))
    p = model.hydrostatic_pressure(np.array([0.0, 50.0, 100.0]), 100.0, 25.0, Phi=0.6)
    np.testing.assert_allclose(p, 0.6 * np.cos(np.deg2rad(25)) * np.array([100, 50, 0]))
    # (5.11) with (5.12): F = gammadot dbar^2 (dp/dz)/p f ; dp/dz / p = -1/(h - z)
    f = model.CubicFlux(0.31, 0.597)
    z = np.array([10.0, 60.0])
    F = model.segregation_flux(f, np.array([0.3, 0.8]), z, 100.0, gammadot=0.5, d_s=1.0, d_l=6.0)
    dbar = model.mean_diameter(np.array([0.3, 0.8]), 1.0, 6.0)
    dpdz_over_p = np.gradient(np.log(model.hydrostatic_pressure(np.array([9.999, 10.001]), 100.0, 25.0)), 0.002)[0]
    assert F[0] == pytest.approx(0.5 * dbar[0] ** 2 * dpdz_over_p * f(np.array([0.3]))[0], rel=1e-6)
    assert F[0] < 0 < F[1]  # below phi_n small particles go down, above they go up (reverse segregation)


@pytest.mark.parametrize(
    "ctor,kwargs,name",
    [
        (model.CubicFlux, {"A": 0.0, "phi_n": 0.5}, "A"),
        (model.CubicFlux, {"A": -1.0, "phi_n": 0.5}, "A"),
        (model.CubicFlux, {"A": np.nan, "phi_n": 0.5}, "A"),
        (model.CubicFlux, {"A": 0.3, "phi_n": np.inf}, "phi_n"),
        (model.CubicFlux, {"A": 0.3, "phi_n": 0.0}, "phi_n"),
        (model.QuinticFlux, {"B1": 0.0, "B2": 0.6, "B3": 0, "B4": 0}, "B1"),
        (model.QuinticFlux, {"B1": 0.6, "B2": 0.6, "B3": np.nan, "B4": 0}, "B3"),
        (model.QuadraticFlux, {"A": -0.1}, "A"),
    ],
)
def test_bad_parameters_raise_naming_the_argument(ctor, kwargs, name):
    with pytest.raises(ValueError, match=name):
        ctor(**kwargs)


def test_table1_lookup():
    assert paper.TABLE1[(6, "cubic")] == {"A": 0.310, "phi_n": 0.597}
    assert len(paper.TABLE2) == 1 + 18 + 6 + 3 + 7 + 6 + 6
