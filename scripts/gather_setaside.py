"""Gather a deep run's sample dumps from everywhere they survive and pack them into data/setaside/<run>.tar.xz.

    python scripts/gather_setaside.py RUN [EARLIER_KEY ...] [--runs /work/runs]

RUN is the run's full name (``<scene>-<tier>-<key>``); EARLIER_KEY are the keys it ran under before it was
re-keyed (tests/data/scene_rekeys.json, or an intermediate key in the git history of data/inflight).  A resampled
run's dataset keeps only its last samples, and a checkpoint leaves out the samples before its window, so the
earlier ones survive only in the run directory and, piecemeal, in old checkpoints.  This collects every
``dumps/*.txt`` from the run directory (if present) and from every committed version of each key's checkpoint,
refuses to go on if two copies of one sample differ or the samples' timesteps do not rise with their numbers, and
packs them with the newest scene, state, provenance and base dump.
"""

import argparse
import hashlib
import io
import subprocess
import sys
import tarfile
from pathlib import Path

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


def gather(run: str, earlier: list[str], runs: Path) -> tuple[dict, dict]:
    """(meta files, dumps) by name; dumps as bytes, each checked identical across its copies."""
    scene, tier, _ = run.rsplit("-", 2)
    meta, dumps, seen = {}, {}, {}

    def add(name, data, where):
        # a sample is written once; the base is re-dumped (same frozen grains, a later timestep) when sampling
        # restarts, so only the newest base (the run directory's, else the newest checkpoint's) is kept
        if name.startswith("sample_") and name in dumps and dumps[name] != data:
            sys.exit(f"{name}: {where} differs from {seen[name]}; not packing")
        dumps.setdefault(name, data)
        seen.setdefault(name, where)

    d = runs / run
    if d.is_dir():
        meta = {m: (d / m).read_bytes() for m in META}
        for p in sorted((d / "dumps").glob("*.txt")):
            add(p.name, p.read_bytes(), str(d))
    for key in [run.rsplit("-", 1)[1], *earlier]:
        for commit, blob in _versions(f"{scene}-{tier}-{key}"):
            with tarfile.open(fileobj=io.BytesIO(blob), mode="r:xz") as tar:
                for m in tar.getmembers():
                    data = tar.extractfile(m).read() if m.isfile() else None
                    if data is None:
                        continue
                    if m.name.startswith("dumps/") and m.name.endswith(".txt"):
                        add(m.name[len("dumps/"):], data, f"{commit}:{key}")
                    elif m.name in META and key == run.rsplit("-", 1)[1]:
                        meta.setdefault(m.name, data)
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
    out = REPO / "data" / "setaside" / f"{a.run}.tar.xz"
    out.parent.mkdir(exist_ok=True)
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:xz") as tar:
        for name, data in [*sorted(meta.items()), *((f"dumps/{n}", b) for n, b in sorted(dumps.items()))]:
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    tmp = out.with_suffix(".tmp")
    tmp.write_bytes(buf.getvalue())
    tmp.replace(out)
    samples = sorted(int(n[len("sample_"):-len(".txt")]) for n in dumps if n.startswith("sample_"))
    steps = [int(dumps[f"sample_{i:03d}.txt"].split(b"\n", 2)[1]) for i in samples]
    if steps != sorted(set(steps)):
        sys.exit(f"{a.run}: the samples' timesteps do not rise with their numbers: not one run")
    print(f"{out.relative_to(REPO)}: {len(samples)} samples ({samples[0]}-{samples[-1]}, missing "
          f"{sorted(set(range(samples[-1] + 1)) - set(samples)) or 'none'}), sha256 "
          f"{hashlib.sha256(buf.getvalue()).hexdigest()}, {len(buf.getvalue()) / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
