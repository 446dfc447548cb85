"""The steady solver against an independent 40-digit mpmath reference (tests/_reference.py)."""

import numpy as np
import pytest
from scipy.integrate import quad

from bidiseg import model, paper, steady
from bidiseg.reference import Reference

ZETA = [0.0, 0.05, 0.2, 0.4, 0.6, 0.8, 0.95, 0.999, 1 - 1e-9, 1.0]
H = 100.0


def _check_against_reference(kind, params, phibar, tol, D0=0.04, dps=40):
    f = model.flux_from_params(kind, params)
    ref = Reference(kind, params, D0=D0, dps=dps)
    phib, log_gap, r_s, _ = ref.base_value(phibar)
    expect = np.array([float(v) for v in ref.phi_at_zeta(ZETA, phib, r_s)])
    sol = steady.solve(f, phibar, H, D0)
    got = sol.phi(H * np.array(ZETA))
    err = np.max(np.abs(got - expect))
    assert err <= tol, f"{kind} {params} phibar={phibar}: max error {err:.2e} > {tol:.0e}"
    assert got[-1] == float(r_s)  # at z = h the profile is exactly the pure phase it runs into
    return sol, float(log_gap), err


@pytest.mark.slow
@pytest.mark.parametrize("key", list(paper.TABLE1))
def test_table1_fluxes_every_phibar_to_1e_10(key):
    R, kind = key
    worst = 0.0
    for pb in paper.PHIBARS:
        _, _, err = _check_against_reference(kind, paper.TABLE1[key], pb, tol=1e-10)
        worst = max(worst, err)
    print(f"R={R} {kind}: worst |phi - exact| over phibar 0.1..0.9 = {worst:.1e}")


def test_profile_satisfies_the_ode_and_the_mean():
    """A second, method-independent check: residual of (5.15) by finite differences, and (4.11) by quad."""
    f = model.CubicFlux(**paper.TABLE1[(6, "cubic")])
    for pb in (0.3, 0.8):
        sol = steady.solve(f, pb, H)
        z = np.linspace(1.0, 95.0, 40)
        dz = 1e-4
        dphi = (sol.phi(z + dz) - sol.phi(z - dz)) / (2 * dz)
        rhs = -f(sol.phi(z)) / (0.04 * (H - z))
        np.testing.assert_allclose(dphi, rhs, rtol=1e-6, atol=1e-9)
        mean = quad(lambda zz, sol=sol: sol.phi(np.array([zz]))[0], 0, H, limit=400, epsabs=1e-13, points=[99, 99.9])[0] / H
        assert mean == pytest.approx(pb, abs=1e-10)


# --- hard cases (each must stay finite and accurate to 1e-8) ----------------------------------------

R6 = paper.TABLE1[(6, "cubic")]
R3 = paper.TABLE1[(3, "cubic")]


@pytest.mark.parametrize("delta", [1e-7, -1e-7])
def test_phibar_within_1e_7_of_phi_n(delta):
    _check_against_reference("cubic", R6, R6["phi_n"] + delta, tol=1e-8)


def test_phibar_exactly_phi_n_is_uniform():
    z = np.linspace(0, H, 11)
    np.testing.assert_array_equal(steady.profile(model.CubicFlux(**R6), R6["phi_n"], z, H), R6["phi_n"])


@pytest.mark.parametrize("phibar", [1e-6, 1 - 1e-6])
@pytest.mark.parametrize("params", [R6, R3])
def test_phibar_within_1e_6_of_the_pure_phases(phibar, params):
    _check_against_reference("cubic", params, phibar, tol=1e-8)


@pytest.mark.parametrize("phi_n", [1 + 1e-9, 1 - 1e-9])
def test_phi_n_within_1e_9_of_one(phi_n):
    _check_against_reference("cubic", {"A": 0.2, "phi_n": phi_n}, 0.5, tol=1e-8, dps=50)


def test_phi_n_exactly_one_is_the_double_root_limit():
    """R ~ 4: f = A phi (1 - phi)^2.  The reference cannot take a double root; compare the limit phi_n = 1 + 1e-20."""
    z = H * np.array(ZETA)
    at_one = steady.profile(model.CubicFlux(0.2, 1.0), 0.5, z, H)
    ref = Reference("cubic", {"A": 0.2, "phi_n": "1.00000000000000000001"}, dps=80)
    phib, _, r_s, _ = ref.base_value(0.5)
    expect = np.array([float(v) for v in ref.phi_at_zeta(ZETA, phib, r_s)])
    assert np.max(np.abs(at_one - expect)) <= 1e-8


def test_very_weak_segregation():
    _check_against_reference("cubic", {"A": 0.0012, "phi_n": 0.597}, 0.3, tol=1e-8)  # A/D0 = 0.03


@pytest.mark.parametrize("params,phibar", [({"A": 20.0, "phi_n": 1.28}, 0.5), ({"A": 20.0, "phi_n": 0.597}, 0.3)])
def test_very_strong_segregation_base_gap_below_1e_40(params, phibar):
    sol, log_gap_ref, _ = _check_against_reference("cubic", params, phibar, tol=1e-8, dps=60)  # A/D0 = 500
    assert sol.log_base_gap == pytest.approx(log_gap_ref, rel=1e-9)
    if params["phi_n"] > 1:
        assert sol.log_base_gap < np.log(1e-40)  # 1 - phi_b is not representable as a difference of doubles


# --- bad input -----------------------------------------------------------------------------------------

F = model.CubicFlux(**R6)
Z = np.linspace(0, H, 5)


@pytest.mark.parametrize(
    "kwargs,name",
    [
        ({"phibar": 0.0}, "phibar"),
        ({"phibar": 1.0}, "phibar"),
        ({"phibar": -0.2}, "phibar"),
        ({"phibar": np.nan}, "phibar"),
        ({"h": 0.0}, "h"),
        ({"h": np.inf}, "h"),
        ({"D0": 0.0}, "D0"),
        ({"D0": -1.0}, "D0"),
        ({"z": np.array([0.0, 101.0])}, "z"),
        ({"z": np.array([-1.0, 5.0])}, "z"),
        ({"z": np.array([np.nan])}, "z"),
    ],
)
def test_bad_input_raises_naming_the_argument(kwargs, name):
    args = {"f": F, "phibar": 0.5, "z": Z, "h": H, "D0": 0.04} | kwargs
    with pytest.raises(ValueError, match=name):
        steady.profile(**args)


def test_profile_shape_follows_z():
    z = np.linspace(0, H, 12).reshape(3, 4)
    assert steady.profile(F, 0.5, z, H).shape == (3, 4)


def test_paper_claims_r3_large_on_top_r6_flips():
    z = np.linspace(0, H, 201)
    for pb in paper.PHIBARS:
        p3 = steady.profile(model.CubicFlux(**R3), pb, z, H)
        assert np.all(np.diff(p3) <= 0) and p3[-1] == 0.0  # R = 3: large particles on top for every phibar
    # R = 6 at phibar = 0.6: cubic (phi_n = 0.597 < 0.6) puts small on top, quintic (B2 = 0.632 > 0.6) large
    assert steady.profile(model.CubicFlux(**R6), 0.6, np.array([H]), H)[0] == 1.0
    assert steady.profile(model.QuinticFlux(**paper.TABLE1[(6, "quintic")]), 0.6, np.array([H]), H)[0] == 0.0


def test_solver_cache_is_bounded_and_changes_no_result():
    import numpy as np

    from bidiseg import model, paper, steady

    z = np.linspace(0, 100, 51)
    f = model.flux_from_params("cubic", paper.TABLE1[(6, "cubic")])
    steady._SOLVERS.clear()
    cold = steady.Solver(f, 0.04).solve(0.3, 100.0).phi(z)
    assert np.array_equal(steady.profile(f, 0.3, z, 100.0), cold) and len(steady._SOLVERS) == 1
    assert np.array_equal(steady.profile(f, 0.3, z, 100.0), cold) and len(steady._SOLVERS) == 1
    for k in range(steady.SOLVER_CACHE_SIZE + 5):
        steady.profile(model.CubicFlux(A=0.3, phi_n=0.5 + k * 1e-3), 0.3, z, 100.0)
    assert len(steady._SOLVERS) == steady.SOLVER_CACHE_SIZE


# --- coincident roots (issue 17): a double root of the quintic outside, at or beside the profile's interval ---
DOUBLE_ROOT_CASES = [
    # (name, B1, B2, B3, B4, phibar): 1 + B3 phi + B4 phi^2 = (1 - 2 phi)(1 - 3 phi) puts a root on B2 = 0.5
    ("double root 0.5 outside (0, 1/3)", 0.6, 0.5, -5.0, 6.0, 0.1),
    ("double root 0.5 at the surface", 0.6, 0.5, -5.0, 6.0, 0.4),
    ("double root 0.5 at the base", 0.6, 0.5, -5.0, 6.0, 0.7),
    ("double root at 1 outside (0, 0.3)", 0.6, 0.3, -3.0, 2.0, 0.2),
    ("double root at 1 at the surface", 0.6, 0.3, -3.0, 2.0, 0.7),
    ("exact double quadratic root 0.7 inside (0.2, 1)", 0.6, 0.2, -2 / 0.7, 1 / 0.49, 0.5),
    ("near-double: B2 = 0.5 + 1e-9", 0.6, 0.5 + 1e-9, -5.0, 6.0, 0.1),
]


@pytest.mark.parametrize("name,B1,B2,B3,B4,phibar", DOUBLE_ROOT_CASES, ids=[c[0] for c in DOUBLE_ROOT_CASES])
def test_quintic_double_roots_match_an_ode_integration(name, B1, B2, B3, B4, phibar):
    """Independent reference: integrate d phi / ds = -f / D0 (s = -ln(1 - z/h)) from the solver's base value with
    DOP853 at rtol 1e-13, and the depth-mean as int phi e^{-s} ds.  Before the fix the first case was
    non-monotone with its mean off by 2.4e-3, and the double root at 1 raised on NaN."""
    from scipy.integrate import quad, solve_ivp

    F, D0 = model.QuinticFlux(B1, B2, B3, B4), 0.04
    sol = steady.solve(F, phibar, 1.0, D0)
    ode = solve_ivp(lambda s, y: -F(y) / D0, (0, 60), [sol.base_value], method="DOP853", rtol=1e-13, atol=1e-15,
                    dense_output=True)
    assert ode.success
    mean = quad(lambda s: ode.sol(s)[0] * np.exp(-s), 0, 60, limit=500, epsabs=1e-14, epsrel=1e-13)[0]
    assert abs(mean - phibar) < 1e-10
    s = np.linspace(0, 12, 50)
    phi = steady.profile(F, phibar, 1 - np.exp(-s), 1.0, D0)
    assert np.max(np.abs(phi - ode.sol(s)[0])) < 1e-10
    assert np.all(np.diff(phi) <= 0) or np.all(np.diff(phi) >= 0)


def test_a_triple_root_is_refused_with_a_message():
    F = model.QuinticFlux(0.6, 0.3, -2.0, 1.0)  # (1 - phi)^3 (0.3 - phi) phi
    with pytest.raises(ValueError, match="multiplicity >= 3 at phi = 1"):
        steady.profile(F, 0.7, np.linspace(0, 1, 5), 1.0)


def test_an_exact_double_quadratic_root_stays_real():
    """np.roots splits (1 - phi / 0.7)^2 into a complex pair ~1e-8 apart, which a profile would cross."""
    r = model.QuinticFlux(0.6, 0.2, -2 / 0.7, 1 / 0.49).roots
    assert np.all(r.imag == 0) and np.sum(np.isclose(r.real, 0.7, atol=1e-12)) == 2
