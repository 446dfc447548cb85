"""The figure -> dataset -> scene graph, with a fake runner and analysis (no LAMMPS): what is planned,
what is (not) rebuilt, and that a corrupted product is detected."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from bidiseg import data, graph


def test_a_figure_plans_only_its_own_scenes(tmp_path):
    items = graph.plan(["fig14"], "smoke", root=tmp_path, runs=tmp_path / "runs")
    assert len(items) == 1 and not items[0].present
    names = sorted(sc.name for sc in items[0].scenes_missing)
    assert names == [f"chute_R3_phi{p:g}_th25" for p in (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)]
    assert all("shear" not in n for n in names) and items[0].seconds > 0
    f09 = graph.plan(["fig09"], "smoke", root=tmp_path, runs=tmp_path / "runs")
    assert [sc.name for sc in f09[0].scenes_missing] == ["shear_R6_Phi0.63"]
    assert graph.plan(["fig13"], "smoke", root=tmp_path) == []  # model only: nothing to run


def fake_dataset(R, theta):
    z = np.arange(0, 5.0, 0.5)
    return xr.Dataset(
        {"phi_s": (("phibar", "z"), np.zeros((1, 10))), "Phi": (("phibar", "z"), np.zeros((1, 10))),
         "u": (("phibar", "z"), np.zeros((1, 10))), "h": ("phibar", [4.0])},
        coords={"phibar": [0.5], "z": z},
        attrs={"R": R, "theta": theta, "c": 2.4, "base_offset": 4.5, "source": "regenerated", "scene": "x", "tier": "smoke",
               "lammps_version": "x", "deck_hash": "x", "seeds": "[1]", "ranks": "[1]", "threads": "[1]", "bidiseg_version": "t"},
    )


class Recorder:
    def __init__(self):
        self.ran, self.analysed = [], []

    def runner(self, sc, runs):
        self.ran.append(sc.name)

    def analysis(self, need, run_dirs, key, tier, root):
        self.analysed.append(need.label())
        rel = f"{tier}/profiles_R{need.sel['R']:g}_theta{need.sel['theta']:g}.nc"
        data.save(fake_dataset(need.sel["R"], need.sel["theta"]), "profiles", rel, dict(need.sel, tier=tier), root)
        reg = data.Registry(root)
        entries = reg.entries()
        for e in entries:
            if e["file"] == rel:
                e["key"] = key
        reg.index_path.write_text(json.dumps(entries))


def test_second_build_does_nothing_and_corruption_is_rebuilt(tmp_path):
    rec = Recorder()
    graph.build(["fig14"], "smoke", root=tmp_path, runs=tmp_path / "runs", runner=rec.runner, analysis=rec.analysis)
    assert len(rec.ran) == 9 and rec.analysed == ["profiles(R=3, theta=25)"]
    rec2 = Recorder()
    assert graph.build(["fig14"], "smoke", root=tmp_path, runs=tmp_path / "runs", runner=rec2.runner,
                       analysis=rec2.analysis) == []
    assert rec2.ran == [] and rec2.analysed == []
    # corrupt the product: detected by its hash and rebuilt (not used)
    f = tmp_path / "smoke" / "profiles_R3_theta25.nc"
    f.write_bytes(f.read_bytes()[:-10] + b"0123456789")
    rec3 = Recorder()
    graph.build(["fig14"], "smoke", root=tmp_path, runs=tmp_path / "runs", runner=rec3.runner, analysis=rec3.analysis)
    assert rec3.analysed == ["profiles(R=3, theta=25)"]


def test_changing_an_analysis_parameter_reruns_only_the_analysis(tmp_path, monkeypatch):
    from bidiseg.dem import run as run_mod

    monkeypatch.setattr(run_mod, "state", lambda sc, root: {"stage": "done"})  # every run is cached
    a = graph.Need.of("profiles", R=3, theta=25)
    b = graph.Need.of("profiles", params={"c": 1.0}, R=3, theta=25)
    assert graph.product_key(a, "smoke") != graph.product_key(b, "smoke")
    monkeypatch.setitem(graph.FIGURES, "figX", [b])
    rec = Recorder()
    graph.build(["figX"], "smoke", root=tmp_path, runs=tmp_path / "runs", runner=rec.runner, analysis=rec.analysis)
    assert rec.ran == [] and rec.analysed == ["profiles(R=3, theta=25)"]


def test_unknown_dataset_producer():
    with pytest.raises(KeyError):
        graph.scenes_for(graph.Need.of("snapshots", R=3), "smoke")


def test_a_page_missing_its_product_fails_fast_naming_the_build_line(tmp_path):
    (tmp_path / "registry.txt").write_text("")
    with pytest.raises(LookupError, match=r"bidiseg build fig14 --tier smoke"):
        graph.require("fig14", "smoke", root=tmp_path)


def test_available_splits_a_page_into_present_and_absent_datasets(tmp_path):
    # fig17 reads four (R, theta) series; store one of them and the page sees exactly that one
    (tmp_path / "registry.txt").write_text("")
    found, absent = graph.available("fig17", "smoke", root=tmp_path)
    assert found == [] and absent == graph.FIGURES["fig17"]
    data.save(fake_dataset(3, 27), "profiles", "smoke/profiles_R3_theta27.nc", {"R": 3, "theta": 27, "tier": "smoke"},
              tmp_path)
    found, absent = graph.available("fig17", "smoke", root=tmp_path)
    assert [need.sel for need, _ in found] == [{"R": 3, "theta": 27}]
    assert float(found[0][1].attrs["theta"]) == 27 and len(absent) == 3


def test_plan_total_counts_a_shared_scene_once(tmp_path):
    # figure 10 reads g(r) and the space-time profiles of the same Lees-Edwards runs
    items = graph.plan(["fig10"], "smoke", root=tmp_path, runs=tmp_path / "runs")
    assert len(items) == 8 and all(len(it.scenes_missing) == 1 for it in items)
    per_scene = {it.scenes_missing[0].name: it.seconds for it in items}
    assert len(per_scene) == 4
    assert graph.total_seconds(items) == pytest.approx(sum(per_scene.values()), rel=1e-12)
    assert graph.total_seconds(items) == pytest.approx(0.5 * sum(it.seconds for it in items), rel=1e-12)  # not doubled


def test_the_data_layer_is_a_leaf():
    """data imports nothing of the pipeline (issue 15: data once imported graph to regenerate)."""
    import subprocess
    import sys

    code = ("import sys, bidiseg.data; bad = sorted(m for m in sys.modules if m.startswith(('bidiseg.graph', "
            "'bidiseg.dem', 'bidiseg.claims', 'bidiseg.fitting'))); print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"
    import ast
    from pathlib import Path

    for f in (Path(graph.__file__).parent / "data").glob("*.py"):  # also imports inside functions
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom):
                names = [node.module or ""] + [a.name for a in node.names]
                assert not any(n.split(".")[0] in ("graph", "dem", "claims") for n in names), (f.name, names)
    with pytest.raises(ValueError, match="regenerate_dataset"):
        data.load("profiles", source="regenerate", R=3, theta=25)


def test_regeneration_enters_through_the_pipeline(tmp_path):
    rec = Recorder()
    ds = graph.regenerate_dataset("profiles", tier="smoke", root=tmp_path, runs=tmp_path / "runs", runner=rec.runner,
                                  analysis=rec.analysis, R=3, theta=25)
    assert len(rec.ran) == 9 and rec.analysed == ["profiles(R=3, theta=25)"]
    assert ds.attrs["loaded_from"] == "shipped" and float(ds.attrs["R"]) == 3
    rec2 = Recorder()  # present now: nothing runs again
    graph.regenerate_dataset("profiles", tier="smoke", root=tmp_path, runs=tmp_path / "runs", runner=rec2.runner,
                             analysis=rec2.analysis, R=3, theta=25)
    assert rec2.ran == [] and rec2.analysed == []


BOOK = Path(__file__).resolve().parents[1] / "book"
#: a page asking the graph for a page's needs: the name asked for (a literal) or anything else (a variable)
ASKS = re.compile(r"graph\.(?:require|available|plan)\(\s*\[?\s*(?:\"(\w+)\"|(\w+))|graph\.FIGURES\[\s*(?:\"(\w+)\"|(\w+))")
#: reads that bypass the page's own needs: one product by its selectors, or the data layer directly
BYPASS = re.compile(r"\b(?:require_one|load_product|read_fits|data\.load|xr\.open_dataset|xarray\.open_dataset)\(")
#: a file opened by path (the archive's files are products: a page reads them through the graph)
FILE_READ = re.compile(r"\bopen\(|\.read_text\(|\.read_bytes\(|\bjson\.load\(|\.glob\(|\bnp\.load\(|"
                       r"\bpd\.read_\w+\(")
#: what names the archive on a line that reads a file
ARCHIVE = re.compile(r"[\"']data[\"'/]|data/|archive_root|expected_path|fits_path|registry")


def code_cells(text: str) -> list[str]:
    """The code of a MyST page's ``{code-cell}`` blocks."""
    return re.findall(r"^```\{code-cell\}[^\n]*\n(.*?)^```", text, flags=re.S | re.M)


def page_reads(name: str, text: str) -> list[str]:
    """What a page reads other than its own needs: another page's (``require("figMM")``), a product by its
    selectors, or a file of the archive by path."""
    bad = []
    for code in code_cells(text):
        for m in ASKS.finditer(code):
            asked = m[1] or m[3]
            if asked is None:
                bad.append(f"{name} asks for the needs of {m[2] or m[4]!r}, not a literal page name")
            elif asked != name:
                bad.append(f"{name} reads {asked}'s needs")
        bad += [f"{name} reads a product past its needs: {m[0]}" for m in BYPASS.finditer(code)]
        for line in code.splitlines():
            if FILE_READ.search(line) and ARCHIVE.search(line):
                bad.append(f"{name} opens an archive file by path: {line.strip()}")
    return bad


@pytest.mark.parametrize("text,why", [
    ('```{code-cell} ipython3\nx = graph.require("fig02", TIER)\n```\n', "fig02's needs"),
    ('```{code-cell} ipython3\nx = graph.available(fig, TIER)\n```\n', "not a literal"),
    ('```{code-cell} ipython3\nfor n in graph.FIGURES["fig15"]:\n    pass\n```\n', "fig15's needs"),
    ('```{code-cell} ipython3\nx = graph.require_one(need, TIER)\n```\n', "past its needs"),
    ('```{code-cell} ipython3\nx = data.load("profiles", R=3)\n```\n', "past its needs"),
    ('```{code-cell} ipython3\nf = json.loads(Path("..", "data", TIER, "fits.json").read_text())\n```\n', "by path"),
    ('```{code-cell} ipython3\nfor f in sorted(Path("..", "data").glob("*/fits.json")):\n    pass\n```\n', "by path"),
    ('```{code-cell} ipython3\nd = json.loads(claims.expected_path(t).read_text())\n```\n', "by path"),
])
def test_the_page_read_check_catches_cross_page_and_path_reads(text, why):
    bad = page_reads("fig04", text)
    assert bad and why in bad[0], bad
    assert page_reads("fig04", '```{code-cell} ipython3\nx = graph.require("fig04", TIER)\n```\n') == []
    assert page_reads("fig04", 'Prose may say `data/<tier>/fits.json` and graph.require("fig02").\n') == []


def test_pages_read_only_their_own_needs():
    """A page asks the graph for its own name only (issue 15: fig05 and fig12 read fig15's, fig04 and fig19
    fig02's, fig04 and table1 opened fits.json by path), so `bidiseg build <page>` builds what the page reads."""
    pages = sorted(BOOK.glob("*.md"))
    assert len(pages) > 20
    bad = [b for page in pages for b in page_reads(page.stem, page.read_text())]
    assert not bad, bad
    asking = {page.stem for page in pages if any(ASKS.search(c) for c in code_cells(page.read_text()))}
    assert asking <= set(graph.FIGURES), asking - set(graph.FIGURES)  # each declares its needs under its own name


def test_the_fits_are_a_product_of_their_series(tmp_path):
    """The fits (stored in <tier>/fits.json) are the pages' need ``fits(R, theta=25)``: planned after the series
    they are fitted to, present only while fitted to the file the registry holds, read through require."""
    (tmp_path / "registry.txt").write_text("")
    items = graph.plan(["table1"], "smoke", root=tmp_path, runs=tmp_path / "runs")
    assert [it.need.label() for it in items] == ["profiles(R=3, theta=25)", "fits(R=3, theta=25)",
                                                 "profiles(R=6, theta=25)", "fits(R=6, theta=25)"]
    assert not any(it.present for it in items)
    assert {sc.name for sc in items[1].scenes_missing} == {sc.name for sc in items[0].scenes_missing}
    with pytest.raises(LookupError, match="bidiseg build table1"):
        graph.require("table1", "smoke", root=tmp_path)
    for R in (3, 6):
        data.save(fake_dataset(R, 25), "profiles", f"smoke/profiles_R{R}_theta25.nc",
                  {"R": R, "theta": 25, "tier": "smoke"}, tmp_path)
    hashes = data.Registry(tmp_path).hashes()
    stored = {f"smoke/profiles_R{R}_theta25.nc": {
        "sha256": hashes[f"smoke/profiles_R{R}_theta25.nc"], "selectors": {"R": R, "theta": 25, "tier": "smoke"},
        "excluded_phibar": [], "fits": {"cubic": {"params": {"A": 0.1 * R, "phi_n": 0.5}}}} for R in (3, 6)}
    graph.fits_path("smoke", tmp_path).write_text(json.dumps(stored))
    got = graph.require("table1", "smoke", root=tmp_path)
    assert list(got) == ["fits(R=3, theta=25)", "fits(R=6, theta=25)"]
    assert got["fits(R=6, theta=25)"]["fits"]["cubic"]["params"]["A"] == pytest.approx(0.6)
    assert got["fits(R=3, theta=25)"]["file"] == "smoke/profiles_R3_theta25.nc"
    present = {it.need.label(): it.present for it in graph.plan(["table1"], "smoke", root=tmp_path, runs=tmp_path)}
    assert present["fits(R=3, theta=25)"] and present["fits(R=6, theta=25)"]
    stored["smoke/profiles_R6_theta25.nc"]["sha256"] = "sha256:" + "0" * 64  # fitted to another version of R = 6
    graph.fits_path("smoke", tmp_path).write_text(json.dumps(stored))
    with pytest.raises(LookupError, match="another version"):
        graph.read_fits(graph.Need.of("fits", R=6, theta=25), "smoke", tmp_path)
    found, absent = graph.available("table1", "smoke", root=tmp_path)
    assert [n.label() for n, _ in found] == ["fits(R=3, theta=25)"] and [n.label() for n in absent] == [
        "fits(R=6, theta=25)"]


def test_simulated_time_is_expected_time_stopped_at_the_steady_state():
    from bidiseg.dem import catalogue
    from bidiseg.dem.run import expected_time

    sc = catalogue.chute(3, 0.5, 25, "mini")
    assert graph.simulated_time(sc) == expected_time(sc)
    # steady_detected_at is on the run's clock, which includes the settling: counted once
    assert graph.simulated_time(sc, 300.0) == pytest.approx(300.0 + sc.outputs.n_samples * sc.outputs.sample_every)


def test_archived_throughput_is_grains_times_steps_over_the_recorded_wall_time():
    from bidiseg.dem import catalogue

    rows = {r["run"].rsplit("-", 1)[0]: r for r in graph.archived_throughput("deep")}
    # the R = 6 small-on-top start resampled to flow t 4880 (+ 80 of settling: `bidiseg status` says t = 4960)
    r6 = rows["chute_R6_phi0.5_th25"]
    assert r6["rate"] == pytest.approx(13155 * 4960 / 0.0008 / 69549.1, rel=1e-6)
    mini = {r["run"].rsplit("-", 1)[0]: r for r in graph.archived_throughput("mini")}
    sc = catalogue.chute(6, 0.1, 25, "mini")  # detected steady at 360 on the run's clock, then sampled
    t = 360.0 + sc.outputs.n_samples * sc.outputs.sample_every
    assert mini["chute_R6_phi0.1_th25"]["rate"] == pytest.approx(2334 * t / sc.contact.dt / 258.2, rel=1e-6)
    assert len(mini) >= 28 and all(r["rate"] > 0 for r in mini.values())


def test_archived_throughput_reads_this_archive_and_skips_what_a_series_does_not_hold(tmp_path, monkeypatch):
    """A start a two-sided series does not hold (null), a series without wall times: left out, not a crash; the
    archive's own files are read even when BIDISEG_SOURCE points the data layer at the paper's record."""
    from bidiseg import data

    ds = data.load("profiles", source="shipped", tier="deep", R=6, theta=25)
    key = json.loads(ds.attrs["scene"])["0.5"]["small_on_top"]
    ds.attrs["scene"] = json.dumps({"0.5": {"small_on_top": key, "large_on_top": None}})
    ds.attrs["wall_seconds"] = json.dumps([{"small_on_top": 69549.1, "large_on_top": None}])
    data.save(ds, "profiles", "deep/profiles_R6_theta25.nc", {"R": 6, "theta": 25, "tier": "deep"}, tmp_path)
    bare = ds.copy()
    del bare.attrs["wall_seconds"]
    data.save(bare, "profiles", "deep/profiles_R6_theta27.nc", {"R": 6, "theta": 27, "tier": "deep"}, tmp_path)
    monkeypatch.setenv("BIDISEG_SOURCE", "cache")
    rows = graph.archived_throughput("deep", tmp_path)
    assert [r["run"] for r in rows] == [key]
    assert rows[0]["rate"] == pytest.approx(13155 * 4960 / 0.0008 / 69549.1, rel=1e-6)
    assert graph.archived_throughput("deep", tmp_path / "none") == []  # no archive: nothing measured


def test_archived_throughput_leaves_out_a_run_whose_scene_changed(monkeypatch):
    from dataclasses import replace

    from bidiseg.dem import catalogue

    real = catalogue.catalogue
    monkeypatch.setattr(catalogue, "catalogue", lambda tier: {
        k: (replace(v, seed=99) if k == "chute_R6_phi0.1_th25" else v) for k, v in real(tier).items()})
    names = [r["run"].rsplit("-", 1)[0] for r in graph.archived_throughput("mini")]
    assert len(names) == 27 and "chute_R6_phi0.1_th25" not in names


def test_a_plan_states_its_chutes_at_the_rate_the_archived_ones_ran(tmp_path):
    items = graph.plan(["fig14"], "mini", root=tmp_path, runs=tmp_path / "runs")  # an empty archive: all missing
    assert "archived chutes" not in graph.format_plan(items, "mini", root=tmp_path)  # none ran here
    text = graph.format_plan(items, "mini")
    line = next(x for x in text.splitlines() if "archived chutes" in x)
    rate = np.median([r["rate"] for r in graph.archived_throughput("mini")])
    hours = graph.total_seconds(items) * graph.THROUGHPUT["inclined_plane"] / rate / 3600
    assert f"~{hours:.1f} core-hours" in line and f"{rate / 1e6:.1f} M atom-steps per wall second" in line


def test_every_dataset_has_one_producer_one_version_and_one_schema():
    """One extension point per dataset: a producer (or a derived product), a producer version, and a schema for
    those stored as netCDF; no stray entries in any of them."""
    from bidiseg import graph
    from bidiseg.data import SCHEMAS

    made = set(graph.PRODUCERS) | set(graph.DERIVED)
    assert made == set(graph.PRODUCER_VERSIONS)
    assert set(graph.PRODUCERS) == set(SCHEMAS)
    declared = {n.dataset for needs in graph.FIGURES.values() for n in needs}
    assert declared <= made


def test_a_run_sampled_on_keeps_its_archived_steps_and_only_that():
    from dataclasses import replace

    from bidiseg.dem import catalogue

    sc = catalogue.chute(6, 0.5, 25, "deep")
    before = replace(sc, steady=replace(sc.steady, min_samples=0))
    assert sc.key() != before.key()
    assert graph._samples_on(sc, before.key()) and graph._samples_on(sc, sc.key())
    assert not graph._samples_on(before, sc.key())  # a later round is not this scene's run so far
    assert not graph._samples_on(sc, replace(before, seed=2).key())  # another trajectory
