"""Scene keys are frozen (archived and running runs stay valid); product keys follow producer versions, not the
text of the code; archiving merges into a series and never drops a phibar; the registry is written under a lock
and an unregistered file is never read."""

import json
import multiprocessing as mp
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from bidiseg import data, graph
from bidiseg.dem import catalogue, place, products
from bidiseg.dem.scene import InclinedPlane, Scene

KEYS = Path(__file__).parent / "data" / "scene_keys.json"


def test_existing_scene_keys_are_frozen():
    """Every frozen key holds, except those re-keyed by raising t_max (tests/data/scene_rekeys.json, each checked to
    be a continuation of its frozen key in test_adopt.py)."""
    frozen = json.loads(KEYS.read_text())
    rekeys = json.loads((KEYS.parent / "scene_rekeys.json").read_text())["rekeys"]
    for tier, keys in frozen.items():
        now = {n: s.key() for n, s in catalogue.catalogue(tier).items()}
        want = {n: rekeys.get(tier, {}).get(n, {}).get("to", k) for n, k in keys.items()}
        assert {n: now.get(n) for n in keys} == want, tier


def test_a_non_default_new_field_changes_the_key_and_round_trips():
    sc = catalogue.catalogue("mini")["chute_R6_phi0.5_th25"]
    from dataclasses import replace

    lot = replace(sc, flow=replace(sc.flow, initial_condition="large_on_top"))
    assert lot.key() != sc.key() and "initial_condition" in lot.spec()["flow"]
    assert "initial_condition" not in sc.spec()["flow"]
    assert Scene.from_spec(lot.spec()) == lot and Scene.from_spec(sc.spec()) == sc
    with pytest.raises(ValueError, match="initial_condition"):
        InclinedPlane(initial_condition="sideways")
    with pytest.raises(ValueError, match="unknown flow kind"):
        Scene.from_spec(dict(sc.spec(), flow=dict(sc.spec()["flow"], kind="drum")))


def test_product_keys_ignore_code_text_and_follow_versions(monkeypatch):
    need = graph.FIGURES["fig02"][0]
    k = graph.product_key(need, "mini")
    monkeypatch.setitem(graph.PRODUCER_VERSIONS, "profiles", graph.PRODUCER_VERSIONS["profiles"] + 1)
    assert graph.product_key(need, "mini") != k


def test_a_comment_appended_to_the_producers_changes_no_product_key(tmp_path):
    import shutil
    import subprocess
    import sys

    src = Path(graph.__file__).resolve().parents[1]
    shutil.copytree(src / "bidiseg", tmp_path / "bidiseg")
    for f in ("dem/products.py", "coarse.py", "rdf.py"):
        with open(tmp_path / "bidiseg" / f, "a") as fh:
            fh.write("\n# a comment\n")
    code = ("from bidiseg import graph; print(sorted({graph.product_key(n, 'mini') for f in ('fig02', 'fig09', 'fig19')"
            " for n in graph.FIGURES[f]}))")
    keys = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env={"PYTHONPATH": str(p), "PATH": "/usr/bin:/bin"}, cwd=tmp_path).stdout
            for p in (src, tmp_path)]
    assert keys[0] == keys[1] and len(keys[0]) > 20


def test_shipped_products_are_keyed_under_the_versioned_scheme():
    present = [it for it in graph.plan(["fig02", "fig10", "fig19"], "mini") if it.present]
    assert len(present) >= 6  # profiles R3/R6, cgscan R3/R6, rdf+spacetime at Phi 0.54 and 0.63


# --- the deep tier -----------------------------------------------------------------------------------


def test_deep_tier_has_both_starts_the_paper_depth_and_enough_large_grains():
    cat = catalogue.catalogue("deep")
    for R, pb, th in [(3, 0.5, 25), (3, 0.9, 25), (6, 0.5, 25), (6, 0.7, 25)]:
        a, b = cat[f"chute_R{R}_phi{pb}_th{th}"], cat[f"chute_R{R}_phi{pb}_th{th}_largetop"]
        assert a.flow.initial_condition == "small_on_top" and b.flow.initial_condition == "large_on_top"
        assert a.particles.mass_per_area == 60 and a.flow.base == "mixed" and a.contact.steps_per_tc == 50
        pl = place.place(b)
        flow_types = pl.type[pl.n_base:]
        assert np.sum(flow_types == place.LARGE) >= 0.9 * catalogue.DEEP_MIN_LARGE
        # large on top: every flowing large grain starts above every flowing small grain
        z = pl.x[pl.n_base:, 2]
        assert z[flow_types == place.LARGE].min() > z[flow_types == place.SMALL].max()
        pa = place.place(a)
        za, ta = pa.x[pa.n_base:, 2], pa.type[pa.n_base:]
        assert za[ta == place.SMALL].min() > za[ta == place.LARGE].max()


def test_mixed_base_is_a_non_overlapping_monolayer_with_small_grains_above():
    sc = catalogue.catalogue("deep")["chute_R6_phi0.5_th25"]
    pl = place.place(sc)
    xb, db, tb = pl.x[: pl.n_base], pl.d[: pl.n_base], pl.type[: pl.n_base]
    big = tb == place.LARGE
    assert big.sum() >= 2 and np.allclose(xb[big, 2], db[big] / 2)
    L = np.array(pl.box[:2])
    for i in np.flatnonzero(big):
        for j in np.flatnonzero(big):
            if i < j:
                dx = np.abs(xb[i, :2] - xb[j, :2])
                dx = np.minimum(dx, L - dx)
                assert np.hypot(*dx) >= (db[i] + db[j]) / 2
    assert xb[~big, 2].min() > db[big].max()


# --- archiving merges -------------------------------------------------------------------------------


def _series(phibars, steady, value, nz=30):
    z = np.arange(nz) * products.DZ
    n = len(phibars)
    return xr.Dataset(
        {"phi_s": (("phibar", "z"), np.full((n, nz), value)), "Phi": (("phibar", "z"), np.full((n, nz), 0.6)),
         "u": (("phibar", "z"), np.ones((n, nz))), "h": ("phibar", np.full(n, 2.0))},
        coords={"phibar": np.array(phibars, float), "z": z},
        attrs={"R": 3.0, "theta": 25.0, "c": 2.4, "base_offset": 4.5, "source": "regenerated", "tier": "smoke",
               "scene": json.dumps({f"{p:g}": f"s{p:g}" for p in phibars}), "lammps_version": "x",
               "deck_hash": json.dumps({f"{p:g}": "d" for p in phibars}), "seeds": json.dumps([1] * n),
               "ranks": json.dumps([1] * n), "threads": json.dumps([1] * n),
               "steady_detected_at": json.dumps(steady), "wall_seconds": json.dumps([1.0] * n),
               "n_atoms": json.dumps([10] * n), "bidiseg_version": "t"},
    )


def test_merge_never_drops_a_phibar_and_replaces_only_steady_runs():
    old = _series([0.3, 0.5], [100.0, 200.0], 0.4)
    new = _series([0.1, 0.5], [None, None], 0.9, nz=40)
    m, log = products.merge_series(old, new)
    assert list(m.phibar.values) == [0.1, 0.3, 0.5] and m.sizes["z"] == 40
    assert float(m.phi_s.sel(phibar=0.5)[0]) == 0.4  # not steady: the archived run stays
    assert json.loads(m.attrs["steady_detected_at"]) == [None, 100.0, 200.0]
    assert json.loads(m.attrs["scene"]) == {"0.1": "s0.1", "0.3": "s0.3", "0.5": "s0.5"}
    m2, _ = products.merge_series(old, _series([0.5], [50.0], 0.9))
    assert float(m2.phi_s.sel(phibar=0.5)[0]) == 0.9 and json.loads(m2.attrs["steady_detected_at"]) == [100.0, 50.0]
    with pytest.raises(ValueError, match="different R"):
        products.merge_series(old, new.assign_attrs(R=6.0))
    with pytest.raises(ValueError, match="entries"):
        products.merge_series(old, new.assign_attrs(seeds="[1]"))


def _saver(root, k):
    ds = _series([0.3], [1.0], 0.5)
    for j in range(10):
        data.save(ds, "profiles", f"smoke/p{k}_{j}.nc", {"R": 3, "theta": 25, "tier": "smoke", "k": k, "j": j}, root)


def test_concurrent_saves_lose_no_entries(tmp_path):
    ctx = mp.get_context("spawn")  # no inherited LAMMPS/MPI state from other tests
    procs = [ctx.Process(target=_saver, args=(tmp_path, k)) for k in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    reg = data.Registry(tmp_path)
    assert len(list(tmp_path.glob("smoke/*.nc"))) == 40
    assert len(reg.hashes()) == 40 and len(reg.entries()) == 40


def test_an_unregistered_file_is_never_read(tmp_path):
    data.save(_series([0.3], [1.0], 0.5), "profiles", "smoke/p.nc", {"R": 3, "theta": 25, "tier": "smoke"}, tmp_path)
    (tmp_path / "registry.txt").write_text("")
    with pytest.raises(data.HashMismatchError, match="cannot be verified"):
        data.load("profiles", root=tmp_path, R=3, theta=25, tier="smoke")


# --- the command line: mistakes are one-line messages with exit status 2 -------------------------------------


@pytest.mark.parametrize("argv,msg", [
    (["plan", "fig99"], "unknown figure"),
    (["regenerate", "chute_R3_phi0.5_th25", "--ranks", "0"], "must be >= 1"),
    (["regenerate", "chute_R3_phi0.5_th25", "--threads", "-2"], "must be >= 1"),
    (["plan", "fig02", "--tier", "bogus"], "invalid choice"),
    (["data", "export", "profiles", "--to", "out.txt"], "must be a FILE"),
])
def test_cli_mistakes_are_one_line_errors(argv, msg, capsys):
    from bidiseg import cli

    try:
        rc = cli.main(argv)
    except SystemExit as e:  # argparse's own errors
        rc = e.code
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and "Traceback" not in err, err


def test_tier_names_of_the_cli_are_the_catalogues():
    from bidiseg import cli

    assert set(cli.TIER_NAMES) == set(catalogue.TIERS)


def test_export_csv_is_a_table(tmp_path):
    from bidiseg import cli

    out = tmp_path / "p.csv"
    assert cli.main(["data", "export", "profiles", "--select", '{"R": 6, "theta": 25, "tier": "mini"}',
                     "--to", str(out)]) == 0
    head = out.read_text().splitlines()[0].split(",")
    assert {"phibar", "z", "phi_s", "Phi", "u"} <= set(head) and not list(tmp_path.glob(".*tmp"))


def test_a_long_box_entry_is_found_only_when_asked_for(tmp_path):
    ds = _series([0.3], [1.0], 0.5)
    data.save(ds, "profiles", "smoke/a.nc", {"R": 3, "theta": 25, "tier": "smoke"}, tmp_path)
    data.save(ds.assign_attrs(title="long"), "profiles", "smoke/b.nc", {"R": 3, "theta": 25, "tier": "smoke", "long": 1},
              tmp_path)
    reg = data.Registry(tmp_path)
    assert [e["file"] for e in reg.find("profiles", {"R": 3, "tier": "smoke"})] == ["smoke/a.nc"]
    assert [e["file"] for e in reg.find("profiles", {"R": 3, "long": 1})] == ["smoke/b.nc"]
