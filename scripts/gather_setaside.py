"""Gather a deep run's sample dumps from everywhere they survive and pack them into data/setaside/<run>.tar.xz.

    python scripts/gather_setaside.py RUN [EARLIER_KEY ...] [--runs /work/runs]

RUN is the run's full name (``<scene>-<tier>-<key>``); EARLIER_KEY are the keys it ran under before it was
re-keyed (tests/data/scene_rekeys.json, or an intermediate key in the git history of data/inflight).  A resampled
run's dataset keeps only its last samples, and a checkpoint leaves out the samples before its window, so the
earlier ones survive only in the run directory and, piecemeal, in old checkpoints.  This collects every
``dumps/*.txt`` from the run directory (if present) and from every committed version of each key's checkpoint,
skips a dump cut short (a checkpoint copies live dumps), and refuses to go on -- writing nothing -- if two copies
of one sample differ, two copies of the base hold different grains, an earlier key has no checkpoint or is of
another run (scene name, grain count), or the samples' timesteps do not rise with their numbers.  It packs them
with the newest scene, state, provenance and base dump.
"""

import argparse
import hashlib
import io
import json
import subprocess
import sys
import tarfile
from pathlib import Path

from bidiseg.dem.layout import DUMPS, SAMPLE, dump_name

REPO = Path(__file__).resolve().parents[1]
META = ("scene.json", "state.json", "provenance.json")


def _versions(name: str):
    """Every committed version of data/inflight/<name>.tar.xz, newest first, as bytes."""
    path = f"data/inflight/{name}.tar.xz"
    commits = subprocess.run(["git", "-C", str(REPO), "log", "--format=%H", "--", path],
                             capture_output=True, text=True, check=True).stdout.split()
    for c in commits:
        out = subprocess.run(["git", "-C", str(REPO), "show", f"{c}:{path}"], capture_output=True)
        if out.returncode == 0:
            yield c[:7], out.stdout


def _complete(data: bytes) -> bool:
    """A whole text dump: it ends in a newline and its line count is the header's 9 plus its NUMBER OF ATOMS (a
    checkpoint copies live dumps, so one caught half-written is a prefix: short by whole lines, or cut inside its
    last line and so without the final newline)."""
    lines = data[:-1].split(b"\n") if data.endswith(b"\n") else []
    return (len(lines) >= 9 and lines[2].startswith(b"ITEM: NUMBER OF ATOMS") and lines[3].strip().isdigit()
            and len(lines) == 9 + int(lines[3]))


def _body(data: bytes) -> bytes:
    """A dump without its timestep (a base re-dumped later must hold the same frozen grains)."""
    lines = data.split(b"\n", 2)
    return lines[2] if len(lines) > 2 else data


def gather(run: str, earlier: list[str], runs: Path) -> tuple[dict, dict]:
    """(meta files, dumps) by name; each sample complete and identical across its copies, each other dump's
    copies holding the same grains (the newest kept), every earlier key found and of the same run (scene name
    and grain count)."""
    scene, tier, key_now = run.rsplit("-", 2)
    meta, dumps, seen = {}, {}, {}

    def add(name, data, where):
        if not _complete(data):
            print(f"{name} in {where}: incomplete, skipped")
            return
        if name in dumps:
            same = dumps[name] == data if name.startswith(f"{SAMPLE}_") else _body(dumps[name]) == _body(data)
            if not same:
                sys.exit(f"{name}: {where} differs from {seen[name]}; not packing")
            return
        dumps[name], seen[name] = data, where  # the first met is the newest: run directory, then newest commit

    d = runs / run
    if d.is_dir():
        meta = {m: (d / m).read_bytes() for m in META}
        for p in sorted((d / DUMPS).glob("*.txt")):
            add(p.name, p.read_bytes(), str(d))
    n_atoms = None
    for key in [key_now, *earlier]:
        found = False
        for commit, blob in _versions(f"{scene}-{tier}-{key}"):
            found = True
            with tarfile.open(fileobj=io.BytesIO(blob), mode="r:xz") as tar:
                files = {m.name: tar.extractfile(m).read() for m in tar.getmembers() if m.isfile()}
            if key == key_now:
                for m in META:
                    meta.setdefault(m, files.get(m))
            st = json.loads(files["state.json"])
            n_atoms = n_atoms or json.loads(meta["state.json"])["n_atoms"]
            if json.loads(files["scene.json"])["name"] != scene or st["n_atoms"] != n_atoms:
                sys.exit(f"{commit}:{key}: another run (scene {json.loads(files['scene.json'])['name']}, "
                         f"{st['n_atoms']} grains against {n_atoms}); not packing")
            for name, data in files.items():
                if name.startswith(f"{DUMPS}/") and name.endswith(".txt"):
                    add(name[len(DUMPS) + 1:], data, f"{commit}:{key}")
        if not found and not (key == key_now and d.is_dir()):
            sys.exit(f"no committed checkpoint data/inflight/{scene}-{tier}-{key}.tar.xz; not packing")
    return meta, dumps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("earlier", nargs="*")
    ap.add_argument("--runs", type=Path, default=Path("/work/runs"))
    a = ap.parse_args()
    meta, dumps = gather(a.run, a.earlier, a.runs)
    if set(meta) != set(META):
        sys.exit(f"{a.run}: no scene, state and provenance found (run directory or checkpoint)")
    samples = sorted(int(Path(n).stem[len(SAMPLE) + 1:]) for n in dumps if n.startswith(f"{SAMPLE}_"))
    if not samples:
        sys.exit(f"{a.run}: no sample dumps found")
    steps = [int(dumps[f"{dump_name(SAMPLE, i)}.txt"].split(b"\n", 2)[1]) for i in samples]
    if steps != sorted(set(steps)):
        sys.exit(f"{a.run}: the samples' timesteps do not rise with their numbers: not one run")
    out = REPO / "data" / "setaside" / f"{a.run}.tar.xz"
    out.parent.mkdir(exist_ok=True)
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:xz") as tar:
        for name, data in [*sorted(meta.items()), *((f"{DUMPS}/{n}", b) for n, b in sorted(dumps.items()))]:
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    tmp = out.with_suffix(".tmp")
    tmp.write_bytes(buf.getvalue())
    tmp.replace(out)
    print(f"{out.relative_to(REPO)}: {len(samples)} samples ({samples[0]}-{samples[-1]}, missing "
          f"{sorted(set(range(samples[-1] + 1)) - set(samples)) or 'none'}), sha256 "
          f"{hashlib.sha256(buf.getvalue()).hexdigest()}, {len(buf.getvalue()) / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
