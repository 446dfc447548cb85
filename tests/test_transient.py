import numpy as np
import pytest

from bidiseg import model, paper, steady, transient

H = 100.0


def layered(phibar):
    """Small particles on top of large, the DEM initial condition (§2.1)."""
    return lambda z: np.where(z < H * (1 - phibar), 0.0, 1.0)


@pytest.mark.parametrize("R,kind,pb", [(6, "cubic", 0.4), (6, "quintic", 0.8), (3, "cubic", 0.5)])
def test_mass_conserved_and_relaxes_to_the_steady_profile(R, kind, pb):
    f = model.flux_from_params(kind, paper.TABLE1[(R, kind)])
    sol = transient.solve(f, layered(pb), H, [0.0, 10.0, 1e3, 1e6], R=R, n_cells=200, grading=0.05)
    assert sol.relative_mass_drift() <= 1e-12
    exact = steady.profile(f, float(sol.mass[0]), sol.z, H)
    assert np.max(np.abs(sol.phi[-1] - exact)) < 1e-4
    assert np.all(np.isfinite(sol.phi))


def test_steady_state_converges_at_second_order():
    f = model.CubicFlux(**paper.TABLE1[(6, "cubic")])
    errs = []
    for n, g in [(100, 0.1), (200, 0.05), (400, 0.025)]:
        sol = transient.solve(f, layered(0.4), H, [0.0, 1e6], R=6, n_cells=n, grading=g)
        errs.append(np.max(np.abs(sol.phi[-1] - steady.profile(f, float(sol.mass[0]), sol.z, H))))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    print("errors", errs, "orders", orders)
    assert np.all(orders > 1.8)


def test_stable_where_the_segregation_velocity_diverges():
    """The top cell is 1e-7 h thick, where |F|/D ~ 1/(h - z) ~ 1e5: no explicit-CFL collapse, no overshoot."""
    f = model.CubicFlux(A=2.0, phi_n=0.597)  # strong segregation, A/D0 = 50
    sol = transient.solve(f, np.full(len(transient.graded_faces(H)) - 1, 0.3), H, [0.0, 1.0, 100.0, 1e5], R=6)
    assert np.all(sol.phi > -1e-6) and np.all(sol.phi < 1 + 1e-6)
    assert sol.phi[-1][-1] < 1e-6  # the surface runs into the pure large phase


def test_bad_input():
    f = model.CubicFlux(0.3, 0.6)
    with pytest.raises(ValueError, match="phi0"):
        transient.solve(f, np.zeros(3), H, [0.0, 1.0])
    with pytest.raises(ValueError, match="t must"):
        transient.solve(f, layered(0.5), H, [1.0, 0.5])
    with pytest.raises(ValueError, match="h must"):
        transient.solve(f, layered(0.5), -1.0, [0.0, 1.0])
    with pytest.raises(ValueError, match="phi0"):
        transient.solve(f, lambda z: np.full_like(z, 1.5), H, [0.0, 1.0])
