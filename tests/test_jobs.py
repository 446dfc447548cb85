"""Cluster runs: the --launcher template (and BIDISEG_LAUNCHER), and `bidiseg build --emit-jobs`, whose scripts are
run here through a fake sbatch (one smoke scene, figure 6) with a fake launcher in front of the worker."""

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from bidiseg import cli, jobs
from bidiseg.dem import engine

FIG6_SCENE = "chute_R6_phi0.4_th25"  # figure 6 reads one run: its space-time plot


@pytest.fixture
def archive(tmp_path, monkeypatch):
    """An empty archive root: plan and archive read and write here, never in the checkout's data/."""
    root = tmp_path / "archive"
    monkeypatch.setenv("BIDISEG_ARCHIVE", str(root))
    monkeypatch.delenv("BIDISEG_LAUNCHER", raising=False)
    return root


def _script(path: Path, text: str) -> Path:
    path.write_text(text)
    path.chmod(0o755)
    return path


def test_launcher_template_replaces_mpiexec():
    line = engine.launch_line(4, ["RUN", "--threads", "2"], launcher="srun -n {ranks} -c {threads} --mpi=pmi2", threads=2)
    assert line[:5] == ["srun", "-n", "4", "-c", "2"] and line[5] == "--mpi=pmi2"
    assert line[6:] == [sys.executable, "-m", "bidiseg.dem.worker", "RUN", "--threads", "2"]
    quoted = engine.launch_line(1, ["RUN"], launcher="'/opt/my launcher/run' -np {ranks}")
    assert quoted[:3] == ["/opt/my launcher/run", "-np", "1"]  # split like a shell line, never run by one
    assert engine.launch_line(1, ["RUN"])[0] == sys.executable  # no launcher, one rank: no mpiexec


def test_launcher_flag_wins_over_the_environment(monkeypatch):
    monkeypatch.delenv("BIDISEG_LAUNCHER", raising=False)
    assert engine.resolve_launcher(None) is None
    monkeypatch.setenv("BIDISEG_LAUNCHER", "  ")
    assert engine.resolve_launcher(None) is None  # blank: unset
    monkeypatch.setenv("BIDISEG_LAUNCHER", "srun -n {ranks}")
    assert engine.resolve_launcher(None) == "srun -n {ranks}"
    assert engine.resolve_launcher("mpirun -np {ranks}") == "mpirun -np {ranks}"


@pytest.mark.parametrize("template,msg", [
    ("srun -n {rank}", "unknown placeholder {rank} (allowed: {ranks}, {threads})"),
    ("srun -n {}", "unknown placeholder {}"),
    ("srun -n {ranks:d}", "unknown placeholder {ranks:d}"),
    ("srun -n {ranks", "unbalanced brace in '{ranks'"),
    ("srun -n ranks}", "unbalanced brace in 'ranks}'"),
    ("srun 'x", "No closing quotation"),
    ("", "--launcher is empty"),
])
@pytest.mark.parametrize("cmd", ["regenerate", "build"])
def test_bad_launcher_is_a_one_line_error_naming_it(cmd, template, msg, archive, tmp_path, capsys):
    argv = (["regenerate", FIG6_SCENE, "--root", str(tmp_path / "runs")] if cmd == "regenerate"
            else ["build", "fig06", "--runs", str(tmp_path / "runs"), "--emit-jobs", str(tmp_path / "jobs")])
    assert cli.main([*argv, "--tier", "smoke", "--launcher", template]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"bidiseg {cmd}: error: --launcher") and msg in err, err
    assert not (tmp_path / "runs").exists() and not (tmp_path / "jobs").exists()  # refused before anything is made


def test_bad_launcher_from_the_environment_names_both(archive, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("BIDISEG_LAUNCHER", "mpirun -np {nranks}")
    assert cli.main(["regenerate", FIG6_SCENE, "--tier", "smoke", "--root", str(tmp_path / "runs")]) == 2
    assert "error: BIDISEG_LAUNCHER (--launcher) 'mpirun -np {nranks}': unknown placeholder" in capsys.readouterr().err
    monkeypatch.setenv("BIDISEG_LAUNCHER", str(tmp_path / "no-such-launcher") + " -n {ranks}")
    assert cli.main(["regenerate", FIG6_SCENE, "--tier", "smoke", "--root", str(tmp_path / "runs")]) == 2
    assert "is not an executable on PATH" in capsys.readouterr().err and not (tmp_path / "runs").exists()


def test_build_passes_ranks_threads_and_launcher_to_each_run(archive, tmp_path, monkeypatch, capsys):
    from bidiseg import graph
    from bidiseg.dem import run

    calls = []
    monkeypatch.setattr(run, "regenerate", lambda sc, runs, **kw: calls.append((sc, runs, kw)))
    monkeypatch.setattr(graph, "build", lambda figs, tier, runs, runner: [str(runner("SCENE", runs))])
    assert cli.main(["build", "fig06", "--tier", "smoke", "--runs", str(tmp_path), "--ranks", "3", "--threads", "2",
                     "--launcher", "srun -n {ranks}"]) == 0
    assert calls == [("SCENE", tmp_path, {"ranks": 3, "threads": 2, "launcher": "srun -n {ranks}"})]
    assert cli.main(["build", "fig06", "--tier", "smoke", "--launcher", "srun -n {rank}"]) == 2  # before any run
    assert len(calls) == 1 and "error: --launcher" in capsys.readouterr().err


def test_time_limit_has_margin_and_start_up():
    assert jobs.time_limit(0.0) == jobs.STARTUP_SECONDS
    assert jobs.time_limit(3600.0) == 2 * 3600 + 600  # one core: 2 x the estimate + 10 min
    assert jobs.time_limit(3600.0 * 64, ranks=32, threads=2) == 4 * 3600 + 600  # 64 cores at half efficiency
    assert jobs.format_time(54 * 3600 + 29 * 60) == "54:29:00" and jobs.format_time(59.5) == "00:01:00"


def test_emitted_slurm_scripts_run_each_missing_scene_once(archive, tmp_path, capsys):
    out, runs = tmp_path / "jobs", tmp_path / "runs"
    argv = ["build", "fig06", "fig02", "--tier", "smoke", "--runs", str(runs), "--emit-jobs", str(out),
            "--ranks", "4", "--threads", "2", "--launcher", "srun -n {ranks} -c {threads}"]
    assert cli.main(argv) == 0
    listing = capsys.readouterr().out
    scenes = sorted(p.name for p in out.glob("chute_*.sh"))
    assert len(scenes) == 18 and f"{FIG6_SCENE}.sh" in scenes  # fig06's run is also in fig02's R = 6 series
    assert "18 scene job(s)" in listing and "submit.sh" in listing
    for p in out.iterdir():
        assert p.stat().st_mode & stat.S_IXUSR, p
        assert subprocess.run(["bash", "-n", str(p)]).returncode == 0, p  # valid shell
    assert not list(out.glob(".*"))  # no temporary file left behind
    text = (out / f"{FIG6_SCENE}.sh").read_text()
    for line in (f"#SBATCH --job-name={FIG6_SCENE}-smoke", "#SBATCH --ntasks=4", "#SBATCH --cpus-per-task=2",
                 f"cd {jobs.workdir()}", f"export BIDISEG_ARCHIVE={archive}",
                 f"regenerate {FIG6_SCENE} --tier smoke --root {runs} --ranks 4 --threads 2 --quiet "
                 "--launcher 'srun -n {ranks} -c {threads}'"):
        assert line in text, (line, text)
    assert "#SBATCH --time=00:" in text
    assert f"archive --tier smoke --runs {runs}" in (out / "archive.sh").read_text()
    submit = (out / "submit.sh").read_text()
    assert submit.count("sbatch --parsable") == 19 and "--dependency=afterok:$j1:$j2:" in submit and ":$j18 archive.sh" in submit


def test_emitted_pbs_and_sh_scripts(archive, tmp_path):
    runs = tmp_path / "runs"
    jobs.emit(["fig06"], "smoke", tmp_path / "pbs", runs=runs, ranks=2, threads=3, scheduler="pbs")
    text = (tmp_path / "pbs" / f"{FIG6_SCENE}.sh").read_text()
    assert f"#PBS -N {FIG6_SCENE}-smoke" in text and "#PBS -l select=1:ncpus=6:mpiprocs=2:ompthreads=3" in text
    assert "#PBS -l walltime=" in text
    assert "qsub -W depend=afterok:$j1 archive.sh" in (tmp_path / "pbs" / "submit.sh").read_text()
    jobs.emit(["fig06"], "smoke", tmp_path / "sh", runs=runs, scheduler="sh")
    assert "#SBATCH" not in (tmp_path / "sh" / f"{FIG6_SCENE}.sh").read_text()
    assert (tmp_path / "sh" / "submit.sh").read_text().endswith(f"./{FIG6_SCENE}.sh\n./archive.sh\n")


def test_emission_refusals(archive, tmp_path, capsys):
    out = tmp_path / "jobs"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    base = ["build", "fig06", "--tier", "smoke", "--runs", str(tmp_path / "runs")]
    assert cli.main([*base, "--emit-jobs", str(out)]) == 2
    assert "--emit-jobs" in capsys.readouterr().err and not (out / "submit.sh").exists()
    assert cli.main([*base, "--emit-jobs", str(out), "--force"]) == 0 and (out / "submit.sh").exists()
    assert (out / "notes.txt").read_text() == "mine"
    assert cli.main(["build", "fig11", "--tier", "smoke", "--emit-jobs", str(tmp_path / "j2")]) == 2
    assert "nothing to build: fig11 read(s) no dataset" in capsys.readouterr().err
    assert cli.main([*base, "--scheduler", "pbs"]) == 2
    assert "--scheduler needs --emit-jobs DIR" in capsys.readouterr().err


FAKE_SBATCH = """#!/bin/bash
# a fake sbatch: runs the job script now, to the end, and prints "id;cluster" (--parsable); the jobs run in the order
# they are submitted, so a --dependency=afterok on earlier jobs holds by construction
set -e
echo "$*" >> "$FAKE_SCHED/sbatch.log"
id=$((100 + $(wc -l < "$FAKE_SCHED/sbatch.log")))
bash "${@: -1}" > "$FAKE_SCHED/job$id.out" 2>&1 || { echo "fake sbatch: job $id (${@: -1}) failed" >&2; exit 1; }
echo "$id;fake"
"""

FAKE_LAUNCHER = """#!/bin/bash
# a fake launcher: records its arguments, drops its own four (-n R -c T) and runs the rest
printf '%s\\n' "$@" > "$FAKE_SCHED/launcher.argv"
shift 4
exec "$@"
"""


@pytest.mark.dem
def test_emitted_jobs_run_through_a_fake_scheduler_and_launcher(archive, tmp_path, capsys):
    """fig06 at smoke: submit.sh -> fake sbatch -> regenerate under the fake launcher -> archive into tmp."""
    sched, bin_dir, out, runs = tmp_path / "sched", tmp_path / "bin", tmp_path / "jobs", tmp_path / "runs"
    sched.mkdir(), bin_dir.mkdir()
    _script(bin_dir / "sbatch", FAKE_SBATCH)
    launcher = _script(bin_dir / "fake-launch", FAKE_LAUNCHER)
    template = f"{launcher} -n {{ranks}} -c {{threads}}"
    assert cli.main(["build", "fig06", "--tier", "smoke", "--runs", str(runs), "--emit-jobs", str(out),
                     "--launcher", template]) == 0
    print(capsys.readouterr().out, (out / f"{FIG6_SCENE}.sh").read_text(), sep="\n")
    env = dict(os.environ, PATH=f"{bin_dir}{os.pathsep}{os.environ['PATH']}", FAKE_SCHED=str(sched))
    res = subprocess.run(["bash", str(out / "submit.sh")], env=env, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr + "".join(p.read_text()[-3000:] for p in sched.glob("job*.out"))
    assert res.stdout.splitlines() == [f"{FIG6_SCENE}: job 101", "archive: job 102 (after 101)"]
    assert (sched / "sbatch.log").read_text().splitlines() == [
        f"--parsable {FIG6_SCENE}.sh", "--parsable --dependency=afterok:101 archive.sh"]
    # the scene ran to the end, under the launcher
    (d,) = runs.glob(f"{FIG6_SCENE}-smoke-*")
    assert json.loads((d / "state.json").read_text())["stage"] == "done"
    argv = (sched / "launcher.argv").read_text().splitlines()
    assert argv[:4] == ["-n", "1", "-c", "1"] and argv[4:] == [sys.executable, "-m", "bidiseg.dem.worker", str(d),
                                                               "--threads", "1"]
    launch = json.loads((d / "provenance.json").read_text())["launches"][-1]
    assert launch["launch_line"].startswith(f"{launcher} -n 1 -c 1 {sys.executable} -m bidiseg.dem.worker")
    assert launch["launcher"] == template
    # the archive step stored figure 6's data set in the temporary archive, and the plan now finds it
    log = (sched / "job102.out").read_text()
    assert "smoke/spacetime_R6_phibar0.4_theta25.nc: complete" in log and "present  spacetime(R=6" in log, log
    assert any(e["dataset"] == "spacetime" for e in json.loads((archive / "index.json").read_text()))
    # nothing left to build; with the run done but another, empty archive only the archive step is written
    assert cli.main(["build", "fig06", "--tier", "smoke", "--runs", str(runs), "--emit-jobs", str(tmp_path / "j2")]) == 2
    assert "nothing to build: every dataset of fig06 at tier smoke is in the archive" in capsys.readouterr().err
    paths = jobs.emit(["fig06"], "smoke", tmp_path / "j3", runs=runs, root=tmp_path / "other")
    assert [p.name for p in paths] == ["archive.sh", "submit.sh"]
    assert "sbatch --parsable archive.sh" in (tmp_path / "j3" / "submit.sh").read_text()
