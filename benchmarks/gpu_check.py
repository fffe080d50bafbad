"""The checks that need a GPU, in one go (about 10 minutes on one H100): run it where CUDA is.

    python benchmarks/gpu_check.py [--steps 5000] [--out gpu_check]

1. ``bench_update.py --device cuda --compile --cudagraphs``: the eager TD3 baseline, TorchRL's
   TD3Loss, the lean TD3 / DynE-TD3 updates, ``agent.compile=true`` and ``agent.cudagraphs=true``,
   side by side in one run.
2. Two ``--steps``-step DynE-TD3 runs on CUDA from one embedding (trained first, on the GPU, with
   a reduced budget), ``agent.cudagraphs=false`` and ``true``, run with the deterministic
   settings named below; their evaluation curves must agree within noise (the graphs replay the
   same kernels on the same data, so they should agree to float rounding early on and diverge
   only as training amplifies rounding).
3. One epoch of the SA-DynE pixel embedding (``bench_pixel_embedding.py --device cuda``).

It prints one table. On a machine without CUDA it says so in one line and exits 0.
Deterministic settings of the runs: ``CUBLAS_WORKSPACE_CONFIG=:4096:8`` and
``torch.backends.cudnn.deterministic`` (set by the scripts' ``configure_torch`` when
``DYNE_DETERMINISTIC=1``), one seed, the same embedding.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
# A reduced embedding: the check is about the RL update on the GPU, not the embedding's quality.
EMBEDDING = [
    "embedding.dataset_size=20000",
    "embedding.encoder_epochs=10",
    "embedding.decoder_epochs=3",
]


def run(command: list[str], env: dict[str, str], timeout: int) -> tuple[str, float]:
    start = time.perf_counter()
    done = subprocess.run(
        command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout
    )
    seconds = time.perf_counter() - start
    if done.returncode:
        raise SystemExit(f"gpu_check: {' '.join(command)} failed:\n{done.stderr[-3000:]}")
    return done.stdout, seconds


def eval_curve(run_dir: Path) -> list[tuple[int, float]]:
    with open(run_dir / "eval.csv", newline="") as handle:
        return [(int(row["step"]), float(row["return"])) for row in csv.DictReader(handle)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="raw env steps of each run")
    parser.add_argument("--out", type=Path, default=ROOT / "gpu_check", help="run directories")
    args = parser.parse_args()
    if not torch.cuda.is_available():
        print(f"gpu_check: no CUDA device here (torch {torch.__version__}); nothing to check.")
        return
    env = {**os.environ, "CUBLAS_WORKSPACE_CONFIG": ":4096:8", "DYNE_DETERMINISTIC": "1"}
    out = args.out / time.strftime("%Y-%m-%d_%H-%M-%S")  # a fresh run directory each time
    python = sys.executable
    rows = [("GPU", torch.cuda.get_device_name(0))]

    bench, seconds = run(
        [python, "benchmarks/bench_update.py", "--device", "cuda", "--compile", "--cudagraphs"],
        env,
        timeout=300,
    )
    rows.append(("bench_update.py (s)", f"{seconds:.0f}"))
    for line in bench.splitlines():
        if line.startswith("(") or line.startswith("dyne_td3/eager"):
            name, _, value = line.rpartition(" ")
            rows.append((name.strip(), value.strip()))

    cache = args.out / "cache"  # shared by later checks: the embedding is trained once
    curves = {}
    for graphs in ("false", "true"):
        run_dir = out / f"cudagraphs-{graphs}"
        _, seconds = run(
            [
                python,
                "sota_scripts/dyne_td3.py",
                "device=cuda",
                f"agent.cudagraphs={graphs}",
                f"total_steps={args.steps}",
                f"cache_dir={cache}",
                f"hydra.run.dir={run_dir}",
                *EMBEDDING,
            ],
            env,
            timeout=300,
        )
        curves[graphs] = eval_curve(run_dir)
        rows.append(
            (
                f"{args.steps}-step DynE-TD3, cudagraphs={graphs} (s, incl. embedding)",
                f"{seconds:.0f}",
            )
        )
    gaps = [abs(a - b) for (_, a), (_, b) in zip(curves["false"], curves["true"], strict=True)]
    rows.append(
        (
            "eval returns, cudagraphs false / true",
            " ".join(
                f"{a:.1f}/{b:.1f}"
                for (_, a), (_, b) in zip(curves["false"], curves["true"], strict=True)
            ),
        )
    )
    rows.append(("max |difference| of the curves", f"{max(gaps):.2f}"))

    pixels, seconds = run(
        [python, "benchmarks/bench_pixel_embedding.py", "--device", "cuda", "--steps", "3"],
        env,
        timeout=300,
    )
    rows.append(("bench_pixel_embedding.py (s)", f"{seconds:.0f}"))
    rows += [(line, "") for line in pixels.splitlines()[-4:]]

    width = max(len(name) for name, _ in rows)
    print("| check | value |\n|---|---|")
    for name, value in rows:
        print(f"| {name:<{width}} | {value} |")


if __name__ == "__main__":
    main()
