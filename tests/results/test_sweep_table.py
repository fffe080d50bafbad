"""The ν sweep's geometry as a table (``dyne_torchrl.results.sweep_table``): hand-made sweeps."""

import math

import pytest

from dyne_torchrl.embedding.nu_sweep import COLUMNS, write_rows
from dyne_torchrl.results.report import regenerate
from dyne_torchrl.results.sweep_table import _nu, _number, read_sweep, sweep_table
from dyne_torchrl.results.variants import ResultsError


def row(kind, nu, iso, seed=0, target="decoder", latent_error=0.01, delta=math.nan):
    figures = dict.fromkeys(COLUMNS, 1.0)
    figures.update(
        {"data/iso": iso, "latent_error": latent_error, "delta_action_mean": delta,
         "delta_action_max": 2 * delta}
    )  # fmt: skip
    return {"kind": kind, "target": target, "nu": nu, "seed": seed, **figures}


@pytest.fixture
def sweep_file(tmp_path):
    rows = [
        row("none", 0.0, 0.5),
        row("iso", 1e-4, 0.45, delta=0.01),
        row("iso", 1e-2, 0.2, delta=0.3),  # halves 0.5: the acting ν
        row("iso", 1.0, 0.01, latent_error=0.5, delta=0.4),
        # Seed 1 of the same rows: means over seeds.
        row("none", 0.0, 0.7, seed=1),
        row("iso", 1e-4, 0.65, seed=1, delta=0.03),
        row("iso", 1e-2, 0.3, seed=1, delta=0.5),
        row("iso", 1.0, 0.03, seed=1, latent_error=0.5, delta=0.6),
    ]
    path = tmp_path / "docs" / "geometry.csv"
    path.parent.mkdir()
    write_rows(rows, path)
    return path


def test_the_table_bolds_the_acting_nu_and_averages_the_seeds(sweep_file):
    table = sweep_table(read_sweep(sweep_file))
    lines = {line.split(" | ")[1]: line for line in table.splitlines() if line.startswith("| ")}
    # ν = 0: mean iso 0.6; ν = 1e-2: mean 0.25 <= half of 0.6, latent error 0.01: acting.
    assert lines["0"].startswith("| none | 0 | 0.600 |") and lines["0"].endswith("| - |")
    assert lines["**1e-2**"].startswith("| iso | **1e-2** | **0.250** |")
    assert lines["**1e-2**"].endswith("| 0.400 / 0.800 |")
    # Table 1's ν is named; ν = 1 halves it too but its latent error is too large.
    assert "1e-4 (paper)" in lines and "1" in lines and "**" not in lines["1"]
    assert table.startswith("Seeds 0, 1 (means); bold: the acting ν")


def test_an_encoder_sweep_has_the_encoder_columns(tmp_path):
    rows = [row("none", 0.0, 14.0, target="both"), row("iso", 1e-3, 4.0, target="both")]
    write_rows(rows, tmp_path / "enc.csv")
    table = sweep_table(read_sweep(tmp_path / "enc.csv"))
    assert "| kind | ν_e | encoder iso (data) |" in table and "prediction MSE (eq. 1)" in table
    assert "| iso | **1e-3 (paper)** | **4.00** |" in table
    with pytest.raises(ResultsError, match="one target"):
        sweep_table([row("none", 0.0, 1.0), row("iso", 1e-3, 0.4, target="both")])
    with pytest.raises(ResultsError, match="no nu = 0 row"):
        sweep_table([row("iso", 1e-3, 0.4)])
    uneven = [row("none", 0.0, 1.0), row("none", 0.0, 1.0, seed=1), row("iso", 1e-3, 0.4)]
    assert sweep_table(uneven).startswith("Seeds 0, 1 (means over the seeds each row has)")


def test_numbers_and_weights_are_written_as_the_paper_does():
    assert [_number(v) for v in (0.473, 13.89, 0.0043, 0.0, math.nan)] == [
        "0.473", "13.9", "0.00430", "0", "-"
    ]  # fmt: skip
    assert _number(1.7004500169, 6) == "1.70045" and _number(2.5e-6) == "2.50e-06"
    assert [_nu(v, "decoder") for v in (0.0, 1e-4, 1e-2, 0.1, 1.0, 3e-3)] == [
        "0", "1e-4 (paper)", "1e-2", "0.1", "1", "3e-3"
    ]  # fmt: skip
    assert _nu(1e-3, "encoder") == "1e-3 (paper)"


def test_a_bad_sweep_file_is_named(tmp_path):
    with pytest.raises(ResultsError, match="Cannot read the sweep file"):
        read_sweep(tmp_path / "missing.csv")
    (tmp_path / "curves.csv").write_text("env,variant,seed\nreacher_vertical,TD3,0\n")
    with pytest.raises(ResultsError, match="is not a ν sweep's CSV"):
        read_sweep(tmp_path / "curves.csv")


def test_a_marked_sweep_table_is_regenerated(sweep_file):
    text = "<!-- table:g kind=sweep source=geometry.csv -->\nstale\n<!-- /table:g -->\n"
    new = regenerate(text, sweep_file.parent)
    assert "From geometry.csv. Seeds 0, 1 (means)" in new and "stale" not in new
    assert regenerate(new, sweep_file.parent) == new
    with pytest.raises(ResultsError, match="takes source= only; not reps"):
        regenerate(text.replace("geometry.csv", "geometry.csv reps=5"), sweep_file.parent)
