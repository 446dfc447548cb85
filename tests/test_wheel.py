"""The wheel carries the shipped archive: installed away from the checkout, data.load and verify work.  The sdist
carries the source, tests, book and archive, but not the repository's working state (data/inflight, data/setaside)."""

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _registered() -> list[str]:
    """The files data/registry.txt lists."""
    return [line.split()[0] for line in (ROOT / "data" / "registry.txt").read_text().splitlines() if line.strip()]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    pytest.importorskip("hatchling")
    out = tmp_path_factory.mktemp("dist")
    from hatchling.builders.wheel import WheelBuilder

    return Path(next(WheelBuilder(str(ROOT)).build(directory=str(out), versions=["standard"])))


@pytest.fixture(scope="module")
def sdist(tmp_path_factory):
    pytest.importorskip("hatchling")
    out = tmp_path_factory.mktemp("sdist")
    from hatchling.builders.sdist import SdistBuilder

    return Path(next(SdistBuilder(str(ROOT)).build(directory=str(out), versions=["standard"])))


def test_sdist_holds_source_tests_book_and_archive_but_no_working_state(sdist):
    import tarfile

    with tarfile.open(sdist) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    registered = _registered()
    assert registered and all(f"data/{f}" in names for f in registered)
    for need in ("src/bidiseg/__init__.py", "tests/test_wheel.py", "book/_toc.yml", "noxfile.py", "environment.lock",
                 "data/README.md"):
        assert need in names, need
    assert not any(n.startswith(("data/inflight", "data/setaside")) for n in names)


def test_wheel_holds_every_registered_file_and_no_checkpoints(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    registered = _registered()
    assert registered and all(f"bidiseg/_archive/{f}" in names for f in registered)
    assert not any("inflight" in n for n in names)
    meta = next(n for n in names if n.endswith("METADATA"))
    text = zipfile.ZipFile(wheel).read(meta).decode()
    assert "License-Expression: MIT" in text and "Topic :: Scientific/Engineering :: Physics" in text


def test_installed_wheel_loads_the_archive_away_from_the_checkout(wheel, tmp_path):
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    work = tmp_path / "elsewhere"
    work.mkdir()
    code = ("import json, bidiseg; from bidiseg import data; "
            "ds = data.load('profiles', R=6, theta=25, tier='mini'); "
            "print(json.dumps({'file': bidiseg.__file__, 'root': str(data.archive_root()), "
            "'from': ds.attrs['loaded_from'], 'n': int(ds.sizes['phibar']), 'ok': all(ok for _, ok in data.verify())}))")
    env = {"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    res = subprocess.run([sys.executable, "-c", code], cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    got = json.loads(res.stdout.strip().splitlines()[-1])
    assert got["file"].startswith(str(site)) and got["root"] == str(site / "bidiseg" / "_archive")
    assert got["from"] == "shipped" and got["n"] >= 9 and got["ok"]


def test_a_wheel_built_from_the_sdist_is_the_repositorys(sdist, wheel, tmp_path):
    import tarfile

    from hatchling.builders.wheel import WheelBuilder

    with tarfile.open(sdist) as tar:  # the "data" filter where this Python has it (3.11.4+)
        tar.extractall(tmp_path, **({"filter": "data"} if hasattr(tarfile, "data_filter") else {}))
    (src,) = tmp_path.iterdir()
    again = Path(next(WheelBuilder(str(src)).build(directory=str(tmp_path / "dist"), versions=["standard"])))
    a, b = zipfile.ZipFile(again), zipfile.ZipFile(wheel)
    assert sorted(a.namelist()) == sorted(b.namelist())
    assert all(a.read(n) == b.read(n) for n in a.namelist())  # the same files, byte for byte
