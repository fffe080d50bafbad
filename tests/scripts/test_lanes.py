"""The experiment drivers of docs/experiments: lanes.sh runs a job file on two lanes and says which
jobs failed; every driver parses."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXPERIMENTS = Path(__file__).resolve().parents[2] / "docs" / "experiments"


@pytest.mark.parametrize("script", sorted(p.name for p in EXPERIMENTS.glob("*.sh")))
def test_every_driver_parses(script):
    subprocess.run(["bash", "-n", str(EXPERIMENTS / script)], check=True)


def test_lanes_run_each_job_once_with_its_overrides_and_report_failures(tmp_path):
    scripts = tmp_path / "code" / "sota_scripts"
    scripts.mkdir(parents=True)
    (scripts / "echo.py").write_text("import sys\nprint(' '.join(sys.argv[1:]))\n")
    (scripts / "fail.py").write_text("import sys\nsys.exit(3)\n")
    out = tmp_path / "out"
    jobs = tmp_path / "jobs"
    jobs.write_text(
        "# a comment, then a blank line\n\n"
        f"echo {out}/a/seed0 env=hopper seed=0 'hydra.sweep.subdir=${{seed}}'\n"
        f"fail {out}/b/seed1\n"
        f"echo {out}/a/seed2 seed=2\n"
    )
    log = tmp_path / "driver.log"
    env = {
        **os.environ,
        "LOG": str(log),
        "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}",
    }
    done = subprocess.run(
        ["bash", str(EXPERIMENTS / "lanes.sh"), str(jobs)], cwd=scripts.parent, env=env
    )
    assert done.returncode != 0  # a job failed
    # Each job's output, its overrides passed as written (no expansion, no quote removal).
    written = f"hydra.run.dir={out}/a/seed0 env=hopper seed=0 'hydra.sweep.subdir=${{seed}}'"
    assert (out / "a" / "seed0.log").read_text() == f"resume=true {written}\n"
    assert (out / "a" / "seed2.log").read_text().endswith("seed=2\n")
    ends = sorted(line.split(" ", 1)[1] for line in log.read_text().splitlines() if " end " in line)
    assert ends == [f"end {out}/a/seed0 rc=0", f"end {out}/a/seed2 rc=0", f"end {out}/b/seed1 rc=3"]
