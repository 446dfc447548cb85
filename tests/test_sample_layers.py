"""bidiseg.dem.products.sample_layers: the §3.1 layers of each sample of a run and the large grains in them, and
the readers it shares with the scripts (checkpoint.unpack, sampled_profiles from a chosen sample)."""

import io
import json
import tarfile

import numpy as np
import pytest
from test_scripts import _layered
from test_two_sided import N_SAMPLES, _fake_run

from bidiseg import layers
from bidiseg.dem import checkpoint, products

PLANES = [20.0, 24.0, 28.0, 32.0]  # 4 d^s apart: within d^l to 1.5 d^l at R = 3


def _in_lanes(d, ys):
    """Put the large grains of every sample at the cross-slope positions ``ys`` in turn (4 grains per plane in
    :func:`test_scripts._layered`: the k-th on a plane takes ys[k % len(ys)])."""
    for f in sorted((d / "dumps").glob("sample_*.txt")):
        head, rows = f.read_text().split("vx vy vz\n")
        out, k = [], 0
        for row in rows.splitlines():
            v = row.split()
            if v[1] == "2":
                v[4] = f"{ys[(k // len(PLANES)) % len(ys)]:.5f}"
                k += 1
            out.append(" ".join(v))
        f.write_text(head + "vx vy vz\n" + "\n".join(out) + "\n")


def test_sample_layers_finds_each_samples_planes_and_their_lanes(tmp_path):
    """Large grains on four planes, in two lanes across the 6 d^s box: every sample has its layers at the planes
    (base top at z = 1), each with its large grains counted and in 2 lanes.  The nulls: the same run unlayered has
    no layer stack at the planes; the layered run with its grains spread across the slope has no 2-lane layer."""
    lot = _fake_run(tmp_path / "lot", "large_on_top", seed=2)
    _layered(lot, PLANES)
    _in_lanes(lot, [1.0, 4.0])
    rows = products.sample_layers(lot)
    assert [r["sample"] for r in rows] == list(range(N_SAMPLES)) and all(r["Ly"] == 6.0 for r in rows)
    assert all(isinstance(r["layers"], layers.Layers) for r in rows)
    for r in rows:
        assert np.allclose(r["layers"].z, np.array(PLANES) - 1.0, atol=0.3), r["layers"].z
        assert r["large"] == [len(range(k, 26, 4)) for k in range(4)]  # 26 large grains on 4 planes in turn
        assert r["lanes"] == [2, 2, 2, 2]
    plain = _fake_run(tmp_path / "plain", "large_on_top", seed=2)
    for r in products.sample_layers(plain):
        z = r["layers"].z
        assert not any(np.allclose(z[k:k + 4], np.array(PLANES) - 1.0, atol=0.3) for k in range(len(z) - 3))
    spread = _fake_run(tmp_path / "spread", "large_on_top", seed=2)
    _layered(spread, PLANES)
    _in_lanes(spread, [0.5, 1.7, 2.9, 4.1, 5.3])
    assert all(n != 2 for r in products.sample_layers(spread) for n in r["lanes"])


def test_sample_layers_reads_a_resampled_runs_window_and_names_its_samples(tmp_path):
    """A resampled run's window (samples 4-9 of 10): six rows, numbered 4-9, the same as the full run's last six."""
    d = _fake_run(tmp_path / "lot", "large_on_top", seed=2)
    _layered(d, PLANES)
    full = products.sample_layers(d)
    st = json.loads((d / "state.json").read_text())
    (d / "state.json").write_text(json.dumps(st | {"samples": N_SAMPLES, "sample_window": {"first": 4}}))
    win = products.sample_layers(d)
    assert [r["sample"] for r in win] == list(range(4, N_SAMPLES))
    assert all(np.array_equal(a["layers"].z, b["layers"].z) for a, b in zip(win, full[4:]))
    assert [r["t"] for r in win] == [r["t"] for r in full[4:]]


def test_sampled_profiles_from_a_chosen_sample_on(tmp_path):
    """``first`` reads every sample from it on, set-aside samples of a resampled run included; out of range is
    refused by name."""
    d = _fake_run(tmp_path / "a", "small_on_top", seed=1)
    st = json.loads((d / "state.json").read_text())
    (d / "state.json").write_text(json.dumps(st | {"samples": N_SAMPLES, "sample_window": {"first": 6}}))
    assert len(products.sampled_profiles(d)["t"]) == N_SAMPLES - 6
    got = products.sampled_profiles(d, first=2)
    assert len(got["t"]) == N_SAMPLES - 2
    assert np.array_equal(got["t"][4:], products.sampled_profiles(d)["t"])
    for bad in (-1, N_SAMPLES, 2.7, True):
        with pytest.raises(ValueError, match=f"first must be a sample number between 0 and {N_SAMPLES - 1}"):
            products.sampled_profiles(d, first=bad)


def test_sample_layers_numbers_samples_by_their_dumps(tmp_path):
    """A run whose dumps start at sample 3 (earlier ones removed, no window): rows 3-9, as the files are named
    (a count from 0 would call them 0-6); layout.dump_number reads a dump's number and refuses other names."""
    from bidiseg.dem.layout import dump_number

    d = _fake_run(tmp_path / "lot", "large_on_top", seed=2)
    for k in range(3):
        (d / "dumps" / f"sample_{k:03d}.txt").unlink()
    assert [r["sample"] for r in products.sample_layers(d)] == list(range(3, N_SAMPLES))
    assert dump_number(d / "dumps" / "sample_1000.txt") == 1000
    for bad in ("base.txt", "sample_1a.txt", "sample_001.nc"):
        with pytest.raises(ValueError, match="numbered dump"):
            dump_number(d / "dumps" / bad)


def test_unpack_extracts_a_pack_by_its_run_name_and_refuses_to_overwrite(tmp_path):
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:xz") as tar:
        data = b'{"stage": "sample"}'
        info = tarfile.TarInfo("state.json")
        info.size = len(data)
        tar.addfile(info, io.BytesIO(data))
    pack = tmp_path / "chute_R6_phi0.5_th25-deep-aaaa.tar.xz"
    pack.write_bytes(buf.getvalue())
    d = checkpoint.unpack(pack, tmp_path / "out")
    assert d == tmp_path / "out" / "chute_R6_phi0.5_th25-deep-aaaa"
    assert json.loads((d / "state.json").read_text()) == {"stage": "sample"}
    with pytest.raises(FileExistsError, match="exists"):
        checkpoint.unpack(pack, tmp_path / "out")
    with pytest.raises(ValueError, match="pack must be"):
        checkpoint.unpack(tmp_path / "x.zip", tmp_path / "out2")
