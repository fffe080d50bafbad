"""The nu sweep of the geometry (``dyne_torchrl.embedding.nu_sweep``, sota_scripts/nu_sweep.py)."""

import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
from test_state import TINY

from dyne_torchrl.embedding.nu_sweep import (
    COLUMNS,
    acting_nu,
    markdown_table,
    plot_rows,
    sweep_configs,
    write_rows,
)

ROOT = Path(__file__).resolve().parents[2]
ISO = {"kind": "iso", "target": "decoder", "decoder_coeff": 1e-4, "encoder_coeff": 1e-3}


def row(kind, nu, iso, log, latent_error=0.01, delta=0.1):
    values = dict.fromkeys(COLUMNS, 1.0)
    values.update({"data/iso": iso, "data/log": log, "latent_error": latent_error})
    values["delta_action_mean"] = math.nan if kind == "none" else delta
    return {"kind": kind, "target": "decoder", "nu": nu, "seed": 0, **values}


ROWS = [
    row("none", 0.0, iso=1.0, log=2.0),
    row("iso", 1e-3, iso=0.8, log=1.9),
    row("iso", 1e-2, iso=0.4, log=1.0),  # the first to halve iso's own distortion
    row("iso", 1e-1, iso=0.1, log=0.5),
    row("log", 1e-3, iso=0.9, log=0.9, latent_error=0.5),  # halves, at too high a cost
    row("log", 1e-2, iso=0.9, log=0.8),
]


def test_acting_nu_is_the_smallest_that_halves_at_an_acceptable_cost():
    assert acting_nu(ROWS) == {"iso": 1e-2, "log": 1e-2}
    assert acting_nu(ROWS, max_latent_error=1.0)["log"] == 1e-3
    assert acting_nu(ROWS[:2]) == {"iso": None}  # no nu halves it


def test_sweep_configs_vary_the_swept_map_and_start_at_zero():
    base = replace(TINY, iso=ISO)
    configs = list(sweep_configs(base, ["iso", "log"], [1e-2, 1.0], "decoder"))
    assert [(kind, nu) for kind, nu, _ in configs] == [
        (None, 0.0),
        ("iso", 1e-2),
        ("iso", 1.0),
        ("log", 1e-2),
        ("log", 1.0),
    ]
    assert configs[0][2].iso is None and configs[-1][2].iso.decoder_coeff == 1.0
    both = list(sweep_configs(base, ["iso"], [0.5], "both"))
    # iso-enc sweeps nu_e; its nu_e = 0 row keeps the decoder's term.
    assert both[0][2].iso.target == "decoder" and both[1][2].iso.encoder_coeff == 0.5
    assert both[1][2].iso.decoder_coeff == 1e-4
    with pytest.raises(ValueError, match="nu must be finite"):
        list(sweep_configs(base, ["iso"], [-1.0], "decoder"))
    with pytest.raises(ValueError, match="needs an iso group"):
        list(sweep_configs(TINY, ["iso"], [1.0], "decoder"))


def test_table_csv_and_plot(tmp_path):
    table = markdown_table(ROWS)
    assert table.splitlines()[2].startswith("| none | decoder | 0 | 0 | 1 | 2 |")
    assert "| - |" in table.splitlines()[2]  # no nu = 0 decoder to compare the first with
    write_rows(ROWS, tmp_path / "rows.csv")
    assert (tmp_path / "rows.csv").read_text().count("\n") == len(ROWS) + 1
    plot_rows(ROWS, tmp_path / "decoder.png")
    # An encoder sweep has no |delta a| (NaN everywhere): the third panel shows its cost.
    encoder_rows = [{**r, "delta_action_mean": math.nan} for r in ROWS]
    plot_rows(encoder_rows, tmp_path / "encoder.png")
    assert (tmp_path / "decoder.png").stat().st_size > 0 < (tmp_path / "encoder.png").stat().st_size


def test_the_script_prints_the_table_and_names_the_acting_nu(tmp_path):
    tiny = [
        "embedding.dataset_size=800",
        "embedding.data_envs=8",
        "embedding.encoder_epochs=1",
        "embedding.windows_per_epoch=256",
        "embedding.decoder_epochs=1",
        "embedding.decoder_steps_per_epoch=50",
        "embedding.stats_batches=2",
    ]
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "sota_scripts" / "nu_sweep.py"),
            "kinds=[iso]",
            "coeffs=[1.0]",
            *tiny,
            f"cache_dir={tmp_path / 'cache'}",
            f"out={tmp_path / 'out'}",
            f"hydra.run.dir={tmp_path / 'run'}",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert (
        "| none | decoder | 0 | 0 |" in done.stdout and "| iso | decoder | 1 | 0 |" in done.stdout
    )
    assert "Acting nu" in done.stdout
    assert {p.name for p in (tmp_path / "out").iterdir()} == {
        "geometry.md",
        "geometry.csv",
        "geometry.png",
    }
