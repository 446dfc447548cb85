"""Surface phase (§2.3) on analytic columns and on the exact steady model profiles (Table 1)."""

import numpy as np
import pytest

from bidiseg import model, paper, phase, steady


def test_analytic_columns():
    z = np.linspace(0, 1, 50)
    assert phase.surface_phase(0.8 - 0.5 * z) == "large"
    assert phase.surface_phase(0.3 + 0.5 * z) == "small"
    assert phase.surface_phase(0.5 + 0.02 * np.sin(9 * z)) == "neither"
    assert phase.surface_phase(np.r_[0.5, 0.5, 0.0]) == "large"  # already pure at the top
    assert phase.surface_phase(np.r_[np.nan, 0.9, 0.95, 1.0, np.nan]) == "small"  # NaN outside the flow ignored


def test_largest_rise():
    assert phase.largest_rise([0.9, 0.8, 0.5, 0.1]) == 0.0
    assert phase.largest_rise([0.9, 0.5, 0.7, 0.2]) == pytest.approx(0.2)


def test_bad_columns_raise():
    with pytest.raises(ValueError, match="two finite"):
        phase.surface_phase([np.nan, 0.3])
    with pytest.raises(ValueError, match="1-D"):
        phase.surface_phase(np.zeros((2, 2)))


def test_model_profiles_flip_across_phi_n_at_R6():
    """The exact steady solution (5.15) with the Table 1 cubic flux: large surface below phi_n, small above."""
    f = model.flux_from_params("cubic", paper.TABLE1[(6, "cubic")])
    z = np.linspace(0, 100.0, 201)  # a flow 100 d^s deep, as the paper's
    assert phase.surface_phase(steady.profile(f, 0.3, z, h=100.0, D0=paper.D0)) == "large"
    assert phase.surface_phase(steady.profile(f, 0.9, z, h=100.0, D0=paper.D0)) == "small"


def test_snapshot_column_of_a_stratified_packing():
    """Large grains on a lattice above small ones: a large-particle surface; swapped: a small one."""
    import xarray as xr

    def stack(large_on_top: bool):
        x, y, z, d, s = [], [], [], [], []
        h = 0.0
        for block in ((False, True) if large_on_top else (True, False)):
            a = 3.0 if block else 1.0
            for _ in range(int(15 / a)):
                for i in np.arange(a / 2, 12, a):
                    for j in np.arange(a / 2, 6, a):
                        for arr, v in zip((x, y, z, d, s), (i, j, h + a / 2, a, int(block))):
                            arr.append(v)
                h += a
        v = {k: (("frame", "particle"), np.array([arr])) for k, arr in zip("xyzd", (x, y, z, d))}
        v["species"] = (("frame", "particle"), np.array([s]))
        return xr.Dataset(v, attrs={"R": 3.0, "Lx": 12.0, "Ly": 6.0})

    assert phase.surface_phase(phase.snapshot_column(stack(True))) == "large"
    assert phase.surface_phase(phase.snapshot_column(stack(False))) == "small"


def test_the_large_surface_layer_of_analytic_columns():
    """A column mixed (phi^s 0.6) up to z = 88 and pure large above: 12 d^s to h = 100, read on any grid to its
    spacing; a small-particle surface has none; a column pure large throughout is the whole depth above its base."""
    for dz in (0.5, 0.1):
        z = np.arange(4.5, 100.0 + dz / 2, dz)
        col = np.where(z <= 88.0, 0.6, 0.0)
        assert phase.large_surface_layer(z, col, 100.0) == pytest.approx(12.0, abs=dz)
        assert phase.large_surface_layer(z, np.where(z <= 88.0, 0.4, 1.0), 100.0) == pytest.approx(0.0, abs=dz)
        assert phase.large_surface_layer(z, np.zeros_like(z), 100.0) == pytest.approx(95.5)
        assert np.isnan(phase.large_surface_layer(z, np.full_like(z, np.nan), 100.0))
    with pytest.raises(ValueError, match="h must be finite"):
        phase.large_surface_layer(z, col, float("nan"))
