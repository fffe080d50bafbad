"""finished_runs.py lists the runs that reached their total_steps and keeps what a list held;
lanes.sh skips the jobs of listed runs whose directories are gone (a driver restarted on a new
machine)."""

import os
import subprocess
import sys
from pathlib import Path

from run_dirs import script_module, write_run

from dyne_torchrl.results.runs import find_runs, write_curves

EXPERIMENTS = Path(__file__).resolve().parents[2] / "docs" / "experiments"


def test_the_list_holds_finished_runs_that_are_committed_and_keeps_what_it_held(tmp_path, capsys):
    runs = tmp_path / "runs"
    done = write_run(runs / "a", "reacher_vertical", "td3", 0, [-60.0, -20.0], total_steps=1000)
    write_run(runs / "a", "reacher_vertical", "td3", 1, [-60.0], total_steps=1000)  # running
    write_run(runs / "b", "reacher_vertical", "td3", 2, [-60.0, -9.0], total_steps=1000)
    finished = [run for run in find_runs([runs / "a"]) if run.finished]
    curves = write_curves(finished, tmp_path / "c.csv", "abc")  # b's seed 2 not exported yet
    # Another file with the same key at another length (TD3 seed 0 to 2k) does not hide it.
    write_run(tmp_path / "longer", "reacher_vertical", "td3", 0, [-60.0, -20.0, -5.0])
    longer = write_curves(find_runs([tmp_path / "longer"]), tmp_path / "d.csv", "abc")
    script = script_module("finished_runs")
    base = [str(runs), "--root", str(runs), "--curves", str(curves), str(longer)]
    assert script.main(base) == 0
    assert capsys.readouterr().out.split() == [str(done.relative_to(runs))]
    listed = tmp_path / "finished.txt"
    listed.write_text("# from an earlier machine\ngym28/hopper/seed3\n")
    assert script.main([*base, "--into", str(listed)]) == 0
    assert script.read_list(listed) == sorted(["gym28/hopper/seed3", str(done.relative_to(runs))])
    assert "2 runs (1 new)" in capsys.readouterr().out
    # A run whose committed curve differs (it is not the run the file holds) is not listed.
    write_run(runs / "c", "reacher_vertical", "td3", 0, [-60.0, -21.0], total_steps=1000)
    assert script.main([str(runs / "c"), "--root", str(runs), "--curves", str(curves)]) == 0
    assert capsys.readouterr().out.split() == []
    # A run outside the root, or a folder that is not there: status 2, the list unchanged.
    before = listed.read_text()
    outside = [str(runs / "a"), "--root", str(runs / "c"), "--curves", str(curves)]
    assert script.main([*outside, "--into", str(listed)]) == 2
    gone = [str(runs / "gone"), "--root", str(runs), "--curves", str(curves)]
    assert script.main([*gone, "--into", str(listed)]) == 2
    assert listed.read_text() == before


def test_lanes_skip_the_listed_runs_whose_directories_are_gone(tmp_path):
    scripts = tmp_path / "code" / "sota_scripts"
    scripts.mkdir(parents=True)
    (scripts / "echo.py").write_text("import sys\nprint(' '.join(sys.argv[1:]))\n")
    runs = tmp_path / "runs"
    (runs / "x" / "here").mkdir(parents=True)  # listed, but here: resumed (it exits at once)
    jobs = tmp_path / "jobs"
    jobs.write_text("".join(f"echo {runs}/x/{name}\n" for name in ("gone", "here", "new")))
    finished = tmp_path / "finished.txt"
    finished.write_text("x/gone\nx/here\n")
    log = tmp_path / "driver.log"
    env = {
        **os.environ,
        "LOG": str(log),
        "FINISHED": str(finished),
        "RUNS": str(runs),
        "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}",
    }
    lanes = ["bash", str(EXPERIMENTS / "lanes.sh"), str(jobs)]
    assert subprocess.run(lanes, cwd=scripts.parent, env=env).returncode == 0
    assert not (runs / "x" / "gone.log").exists()
    assert (runs / "x" / "here.log").exists() and (runs / "x" / "new.log").exists()
    assert f"skip {runs}/x/gone: finished on an earlier machine" in log.read_text()
    # A list that is not there is refused before any job runs.
    env["FINISHED"] = str(tmp_path / "missing.txt")
    done = subprocess.run(lanes, cwd=scripts.parent, env=env, capture_output=True, text=True)
    assert done.returncode == 2 and "no such file" in done.stderr
