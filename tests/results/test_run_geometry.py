"""The decoder geometry of runs (``dyne_torchrl.results.run_geometry``): read from the artifacts
their logs name, checked, kept as a geometry file and tabulated per variant."""

import json
import math

import pytest
from omegaconf import OmegaConf
from run_dirs import script_module, write_run

from dyne_torchrl.cache import MANIFEST, artifact_path, file_checksums
from dyne_torchrl.results.report import regenerate
from dyne_torchrl.results.run_geometry import (
    ENCODER_FIGURES,
    FIGURES,
    actor_box_figures,
    decoder_artifact,
    decoder_latent_metric,
    encoder_artifact,
    encoder_figures,
    geometry_table,
    read_geometry,
    redraw_delta,
    write_geometry,
)
from dyne_torchrl.results.runs import find_runs, write_curves
from dyne_torchrl.results.variants import ResultsError

#: The key of the encoder the fixtures' decoders are trained on (its parts need not be real).
ENCODER_KEY = {"format": 1, "seed": 0, "iso": None}


def manifest_key(kind=None, nu_d=None, decoder_seed=None, encoder=ENCODER_KEY):
    """The parts of a decoder artifact's key that say which decoder it is, and its encoder's."""
    iso = None if kind is None else {"kind": kind, "decoder_coeff": nu_d, "sampling": "data"}
    decoder = {"hidden": 400} | ({} if decoder_seed is None else {"decoder_seed": decoder_seed})
    return {"decoder": decoder, "encoder": encoder, "format": 1, "iso": iso}


def encoder(cache, key=ENCODER_KEY, iso=13.9):
    """The encoder artifact of ``key`` (where the cache would put it), its data/iso ``iso``."""
    path = artifact_path(cache, "encoder", key)
    if not path.exists():
        path.mkdir(parents=True)
        figures = {"data/iso": iso, "data/log": 3.3, "data/harmonic": 7.2, "data/cond_median": 1.2}
        (path / "geometry.json").write_text(json.dumps(figures | {"box/iso": 99.0}))
        manifest = {"kind": "encoder", "files": file_checksums(path), "key": key}
        (path / MANIFEST).write_text(json.dumps(manifest))
    return path


def artifact(cache, name, iso, key=None, settings=None):
    """A decoder artifact with a manifest (its key, checksums) and a geometry.json, and the
    encoder artifact of its key."""
    path = cache / name
    path.mkdir(parents=True)
    figures = dict.fromkeys(FIGURES, 1.0) | {"data/iso": iso}
    figures.pop("delta_action_mean")  # a ν = 0 decoder records no move
    (path / "geometry.json").write_text(json.dumps(figures))
    key = key or manifest_key()
    settings = {"iso": key["iso"]} if settings is None else settings  # the saved iso.*
    OmegaConf.save(OmegaConf.create({"k": 4} | settings), path / "config.yaml")
    manifest = {"files": file_checksums(path), "key": key}
    (path / MANIFEST).write_text(json.dumps(manifest))
    encoder(cache, manifest["key"]["encoder"])
    return path


def log_decoder(run_dir, *paths):
    lines = [f"[2026-12-17 02:09:32,851][dyne_torchrl.cache][INFO] - Building decoder {p}"
             for p in paths]  # fmt: skip
    (run_dir / "dyne_td3.log").write_text("\n".join(["[x][y][INFO] - Resumed", *lines]) + "\n")


@pytest.fixture
def geometry_sweep(tmp_path):
    """Two DynE-TD3 seeds, and iso-TD3 on seed 0 whose log names its own decoder, then the ν = 0
    one it measures |Δa| against (as a run that builds its regularized decoder logs them)."""
    cache, sweep = tmp_path / "cache", tmp_path / "sweep"
    for seed, iso in ((0, 0.4), (1, 0.6)):
        run = write_run(sweep, "reacher_vertical", "dyne_td3", seed, [-50.0, -12.0])
        log_decoder(run, artifact(cache, f"decoder-{seed}", iso))
    regularized = write_run(sweep, "reacher_vertical", "dyne_td3", 0, [-50.0, -11.0], kind="iso",
                            coeffs={"decoder_coeff": 0.01})  # fmt: skip
    reg = artifact(cache, "decoder-reg", 0.1, manifest_key("iso", 0.01))
    log_decoder(regularized, reg, cache / "decoder-0", reg)  # resumed: named again
    write_run(sweep, "reacher_vertical", "td3", 0, [-90.0, -20.0])  # no decoder: no row
    return tmp_path, find_runs([sweep])


def test_a_run_acts_through_the_decoder_that_holds_its_settings(geometry_sweep, tmp_path):
    root, runs = geometry_sweep
    by_variant = {(r.variant, r.seed): r for r in runs}
    assert decoder_artifact(by_variant["DynE-TD3", 1]) == root / "cache" / "decoder-1"
    # Its own regularized decoder, not the ν = 0 reference its log names after it.
    assert decoder_artifact(by_variant["iso-TD3 (ν_d=0.01)", 0]) == root / "cache" / "decoder-reg"
    assert decoder_artifact(by_variant["TD3", 0]) is None
    # A log that names two decoders of the run's settings cannot say which it used.
    twin = artifact(root / "cache", "decoder-twin", 0.5)
    log_decoder(by_variant["DynE-TD3", 1].path, root / "cache" / "decoder-1", twin)
    with pytest.raises(ResultsError, match="2 of the decoders its log names"):
        decoder_artifact(by_variant["DynE-TD3", 1])


def test_the_geometry_file_holds_each_dyne_run_and_reads_back(geometry_sweep):
    root, runs = geometry_sweep
    path = write_geometry(runs, root / "docs" / "geo.csv", revision="aa6f8c3")
    rows = read_geometry(path)
    assert [(r["variant"], r["seed"], r["artifact"], r["data/iso"]) for r in rows] == [
        ("DynE-TD3", 0, "decoder-0", 0.4),
        ("DynE-TD3", 1, "decoder-1", 0.6),
        ("iso-TD3 (ν_d=0.01)", 0, "decoder-reg", 0.1),
    ]
    assert all(r["revision"] == "aa6f8c3" and math.isnan(r["delta_action_mean"]) for r in rows)
    table = geometry_table(rows, ["data/iso", "delta_action_mean"])
    assert "| DynE-TD3 | 2 | 0.5 [0.4, 0.6] | - |" in table
    assert "| iso-TD3 (ν_d=0.01) | 1 | 0.1 | - |" in table
    with pytest.raises(ResultsError, match="Unknown geometry figures"):
        geometry_table(rows, ["data/isometry"])
    marked = "<!-- table:g kind=geometry source=geo.csv figures=data/iso -->\n<!-- /table:g -->\n"
    new = regenerate(marked, path.parent)
    assert "From geo.csv: 3 decoders." in new and "| DynE-TD3 | 2 | 0.5 [0.4, 0.6] |" in new
    assert "encoder mean" not in new  # the encoder's caption only beside its figures


def test_each_row_holds_the_encoder_its_decoder_was_trained_on(tmp_path):
    cache, sweep = tmp_path / "cache", tmp_path / "sweep"
    enc_key = ENCODER_KEY | {"iso": {"kind": "iso", "encoder_coeff": 0.01, "sampling": "data"}}
    regularized = encoder(cache, enc_key, iso=4.1)  # an iso-enc encoder: another key
    plain = write_run(sweep, "reacher_vertical", "dyne_td3", 0, [-50.0, -12.0])
    log_decoder(plain, artifact(cache, "decoder-0", 0.4))
    both = write_run(sweep, "reacher_vertical", "dyne_td3", 0, [-50.0, -11.0], kind="iso",
                     coeffs={"decoder_coeff": 1e-4})  # fmt: skip
    key = manifest_key("iso", 1e-4, encoder=enc_key)
    iso_enc = {"iso": {"kind": "iso", "target": "both", "latent_metric": "auto"}}
    log_decoder(both, artifact(cache, "decoder-enc", 0.5, key, iso_enc))
    rows = read_geometry(write_geometry(find_runs([sweep]), tmp_path / "geo.csv", "abc"))
    by_artifact = {row["artifact"]: row for row in rows}
    assert by_artifact["decoder-0"]["encoder_artifact"] == encoder(cache).name
    assert by_artifact["decoder-enc"]["encoder_artifact"] == regularized.name
    assert by_artifact["decoder-enc"]["encoder/data/iso"] == 4.1
    assert [by_artifact[name]["latent_metric"] for name in ("decoder-0", "decoder-enc")] == [
        "whitened", "raw"
    ]  # fmt: skip
    assert by_artifact["decoder-0"]["encoder/data/iso"] == 13.9
    assert [by_artifact["decoder-0"][name] for name in ENCODER_FIGURES] == [13.9, 3.3, 7.2, 1.2]
    table = geometry_table(rows, ["encoder/data/iso", "data/iso"])
    assert "| DynE-TD3 | 1 | 13.9 | 0.4 |" in table
    assert "| iso-TD3 | 1 | 4.1 | 0.5 |" in table
    assert "encoder iso distortion, data (eq. 11)" in table and "J J^T" in table


def test_a_decoder_names_the_latent_metric_its_figures_are_in(tmp_path):
    cache = tmp_path / "cache"
    settings = {"auto-decoder": ("decoder", "auto"), "auto-both": ("both", "auto"),
                "raw-decoder": ("decoder", "raw"), "none": None}  # fmt: skip
    for name, iso in settings.items():
        path = cache / name
        path.mkdir(parents=True)
        target = None if iso is None else {"kind": "iso", "target": iso[0], "latent_metric": iso[1]}
        OmegaConf.save(OmegaConf.create({"k": 4, "iso": target}), path / "config.yaml")
    found = {name: decoder_latent_metric(cache / name) for name in settings}
    # auto: whitened for the decoder alone (the seed's), raw once the encoder is regularized.
    assert found == {"auto-decoder": "whitened", "auto-both": "raw", "raw-decoder": "raw",
                     "none": "whitened"}  # fmt: skip
    rows = [
        {"env": "reacher_vertical", "variant": variant, "latent_metric": metric, "data/iso": 0.5}
        | dict.fromkeys((*FIGURES[1:], *ENCODER_FIGURES), math.nan)
        for variant, metric in (("DynE-TD3", "whitened"), ("iso-enc-TD3", "raw"))
    ]
    assert "The decoder figures of iso-enc-TD3 are in raw latents" in geometry_table(rows)
    assert "raw latents (iso" not in geometry_table(rows, ["latent_error"])  # no metric's figure
    assert "raw latents (iso" not in geometry_table(rows[:1])


def test_an_encoder_of_a_pixel_model_or_made_before_geometry_is_blank(tmp_path):
    cache = tmp_path / "cache"
    pixel = cache / "decoder-pixel"
    pixel.mkdir(parents=True)
    (pixel / MANIFEST).write_text(json.dumps({"key": {"model": {}, "decoder": {}}}))
    assert encoder_artifact(pixel) is None
    assert all(math.isnan(value) for value in encoder_figures(None).values())
    old = encoder(cache)
    (old / "geometry.json").unlink()  # an encoder made before artifacts recorded geometry
    manifest = {"kind": "encoder", "files": file_checksums(old), "key": ENCODER_KEY}
    (old / MANIFEST).write_text(json.dumps(manifest))
    assert all(math.isnan(value) for value in encoder_figures(old).values())


def test_an_encoder_missing_or_changed_is_named_before_the_file_is_written(tmp_path):
    cache, sweep = tmp_path / "cache", tmp_path / "sweep"
    log_decoder(write_run(sweep, "reacher_vertical", "dyne_td3", 0, [-50.0, -12.0]),
                artifact(cache, "decoder-0", 0.4))  # fmt: skip
    runs = find_runs([sweep])
    (encoder(cache) / "geometry.json").write_text('{"data/iso": 0.0}')
    with pytest.raises(ResultsError, match=r"encoder artifact .*does not match its recorded"):
        write_geometry(runs, tmp_path / "geo.csv", "abc")
    other = {"files": file_checksums(encoder(cache)), "key": ENCODER_KEY | {"seed": 1}}
    (encoder(cache) / MANIFEST).write_text(json.dumps(other | {"kind": "encoder"}))
    with pytest.raises(ResultsError, match=r"made for other settings .*\['seed'\]"):
        write_geometry(runs, tmp_path / "geo.csv", "abc")
    for file in encoder(cache).iterdir():
        file.unlink()
    encoder(cache).rmdir()
    with pytest.raises(ResultsError, match=r"trained on the encoder encoder-\w+, which is not"):
        write_geometry(runs, tmp_path / "geo.csv", "abc")
    assert not (tmp_path / "geo.csv").exists()


def test_a_changed_artifact_or_a_run_without_its_log_is_named(geometry_sweep):
    root, runs = geometry_sweep
    (root / "cache" / "decoder-1" / "geometry.json").write_text('{"data/iso": 0.0}')
    with pytest.raises(ResultsError, match=r"decoder-1 .*does not match its recorded SHA-256"):
        write_geometry(runs, root / "geo.csv", "abc")
    for log in (root / "sweep").rglob("dyne_td3.log"):
        log.unlink()
    with pytest.raises(ResultsError, match="No decoder artifact in the log of DynE-TD3 seed 0"):
        write_geometry(runs, root / "geo.csv", "abc")
    assert not (root / "geo.csv").exists()


def test_a_file_that_is_not_a_geometry_file_is_named(tmp_path):
    (tmp_path / "curves.csv").write_text("env,variant,seed\n")
    with pytest.raises(ResultsError, match="is not a geometry file"):
        read_geometry(tmp_path / "curves.csv")
    with pytest.raises(ResultsError, match="Cannot read the geometry file"):
        read_geometry(tmp_path / "missing.csv")


def decoder_artifact_with_weights(cache, name, seed):
    """A decoder artifact as the cache holds one: settings, state dict, geometry, manifest."""
    import torch
    from omegaconf import OmegaConf

    from dyne_torchrl.modules.action_embedding import ActionDecoder

    torch.manual_seed(seed)
    decoder = ActionDecoder(2, 4, hidden=16)
    decoder.set_latent_stats(torch.zeros(2), torch.ones(2), 1.5)
    path = cache / name
    path.mkdir(parents=True)
    torch.save(decoder.state_dict(), path / "decoder.pt")
    OmegaConf.save(OmegaConf.create({"k": 4, "hidden": 16, "dec_layers": 1}), path / "config.yaml")
    (path / "geometry.json").write_text(json.dumps(dict.fromkeys(FIGURES[:-2], 1.0)))
    (path / "metrics.json").write_text("{}")  # every artifact holds its training figures
    manifest = {
        "files": file_checksums(path),
        "info": {"action_dim": 2, "embed_dim": 2},
        "key": manifest_key(decoder_seed=seed or None),
    }
    (path / MANIFEST).write_text(json.dumps(manifest))
    encoder(cache)
    return path, decoder


def test_a_null_draw_is_measured_against_its_seed_own_decoder(tmp_path):
    import torch

    from dyne_torchrl.embedding.diagnostics import box_sample

    cache, sweep = tmp_path / "cache", tmp_path / "sweep"
    own, own_decoder = decoder_artifact_with_weights(cache, "decoder-own", 0)
    drawn, drawn_decoder = decoder_artifact_with_weights(cache, "decoder-drawn", 1)
    log_decoder(write_run(sweep, "reacher_vertical", "dyne_td3", 0, [-50.0, -12.0]), own)
    null_run = write_run(sweep, "reacher_vertical", "dyne_td3", 0, [-50.0, -12.5], decoder_seed=1)
    log_decoder(null_run, drawn)
    rows = read_geometry(write_geometry(find_runs([sweep]), tmp_path / "geo.csv", "abc"))
    with torch.no_grad():
        box = box_sample(2, torch.tensor(1.5), torch.device("cpu"))
        delta = (drawn_decoder.module(box) - own_decoder.module(box)).abs()
    by_draw = {row["decoder_seed"]: row for row in rows}
    assert math.isnan(by_draw[""]["delta_action_mean"])  # the reference itself
    assert by_draw["1"]["delta_action_mean"] == pytest.approx(float(delta.mean()))
    assert by_draw["1"]["delta_action_max"] == pytest.approx(float(delta.max()))
    assert by_draw["1"]["delta_action_mean"] > 0
    assert redraw_delta(own, own) == (0.0, 0.0)  # a decoder against itself moves nothing


def test_a_quantile_box_run_is_measured_on_the_box_its_actor_acts_in(tmp_path):
    import torch
    from omegaconf import OmegaConf

    from dyne_torchrl.embedding.artifact import LATENT_QUANTILES
    from dyne_torchrl.embedding.diagnostics import box_sample, map_figures
    from dyne_torchrl.modules.latent_box import QUANTILE_RESOLUTION, quantile_rows

    cache, sweep = tmp_path / "cache", tmp_path / "sweep"
    path, decoder = decoder_artifact_with_weights(cache, "decoder-q", 0)
    # A table whose q = 0.99 rows bound the box at [-1.5, 1.5] (the max box) in dimension 0 and
    # at [0, 0.5] in dimension 1.
    table = torch.zeros(QUANTILE_RESOLUTION + 1, 2)
    table[:, 0] = torch.linspace(-1.6, 1.6, QUANTILE_RESOLUTION + 1)
    low, high = quantile_rows(0.99)
    table[low, 0], table[high, 0] = -1.5, 1.5
    table[low, 1], table[high, 1] = 0.0, 0.5
    torch.save(table, path / LATENT_QUANTILES)
    manifest = json.loads((path / MANIFEST).read_text())
    manifest["files"] = file_checksums(path)
    (path / MANIFEST).write_text(json.dumps(manifest))
    runs = {}
    for box in ("max", "quantile"):
        run = write_run(sweep / box, "reacher_vertical", "dyne_td3", 0, [-50.0, -12.0])
        config = OmegaConf.load(run / ".hydra" / "config.yaml")
        OmegaConf.update(config, "agent.latent_box", box)
        OmegaConf.update(config, "agent.latent_quantile", 0.99)
        OmegaConf.save(config, run / ".hydra" / "config.yaml")
        log_decoder(run, path)
        runs[box] = find_runs([sweep / box])[0]
    recorded = {"box/iso": 1.0, "box/cond_median": 1.0}  # the fixture's geometry.json
    assert actor_box_figures(runs["max"], path, recorded) == {
        "actor_box/iso": 1.0, "actor_box/cond_median": 1.0
    }  # fmt: skip
    found = actor_box_figures(runs["quantile"], path, recorded)
    # The unit sample scaled to [-1.5, 1.5] x [0, 0.5]: half widths (1.5, 0.25), centre (0, 0.25).
    with torch.no_grad():
        unit = box_sample(2, 1.0, torch.device("cpu"))
        points = unit * torch.tensor([1.5, 0.25]) + torch.tensor([0.0, 0.25])
    expected = map_figures(decoder, {"actor_box": points})
    assert found["actor_box/iso"] == pytest.approx(expected["actor_box/iso"])
    assert found["actor_box/cond_median"] == pytest.approx(expected["actor_box/cond_median"])
    full = map_figures(decoder, {"box": box_sample(2, torch.tensor(1.5), torch.device("cpu"))})
    assert found["actor_box/iso"] != pytest.approx(full["box/iso"])  # another box, other figures


def test_a_merged_geometry_file_keeps_the_rows_of_runs_gone_and_refuses_another_decoder(
    geometry_sweep,
):
    root, runs = geometry_sweep
    path = write_geometry(runs, root / "geo.csv", revision="aa6f8c3")
    before = path.read_text()
    # On another machine only DynE-TD3 seed 1 is here: the other two rows stay, in file order.
    seed1 = [r for r in runs if (r.variant, r.seed) == ("DynE-TD3", 1)]
    write_geometry(seed1, path, "aa6f8c3", merge=True)
    assert path.read_text() == before
    # A run the file lacks joins it in file order (between seed 0 and iso-TD3).
    others = [r for r in runs if r not in seed1]
    partial = write_geometry(others, root / "partial.csv", "aa6f8c3")
    assert partial.read_text() != before
    write_geometry(seed1, partial, "aa6f8c3", merge=True)
    assert partial.read_text() == before
    # Without merge the file holds the runs given only.
    write_geometry(seed1, root / "only.csv", "aa6f8c3")
    assert [r["seed"] for r in read_geometry(root / "only.csv")] == [1]
    # The same run through another decoder is refused, the file left as it was.
    other = artifact(root / "cache", "decoder-other", 0.9)
    log_decoder(seed1[0].path, other)
    with pytest.raises(ResultsError, match=r"decoder-other, but .* records decoder-1"):
        write_geometry(find_runs([seed1[0].path.parent]), path, "aa6f8c3", merge=True)
    assert path.read_text() == before


def test_the_plot_script_measures_runs_of_directories_only_when_merging(geometry_sweep, capsys):
    root, runs = geometry_sweep
    dyne = write_curves([r for r in runs if r.variant == "DynE-TD3"], root / "dyne.csv", "abc")
    iso_dir = next(r.path for r in runs if r.variant.startswith("iso-TD3"))
    geometry = root / "geo.csv"
    argv = [str(dyne), str(iso_dir), "--out", str(root / "out"), "--reps", "50"]
    argv += ["--geometry", str(geometry), "--revision", "abc"]
    # Without --merge a file written anew would lack their rows: refused, nothing written.
    with pytest.raises(SystemExit, match="No decoder artifact in the log of DynE-TD3 seed 0"):
        script_module("plot").main(argv)
    assert not geometry.exists()
    script_module("plot").main([*argv, "--merge"])
    assert "geometry: 2 runs from curves files left out" in capsys.readouterr().out
    assert [row["variant"] for row in read_geometry(geometry)] == ["iso-TD3 (ν_d=0.01)"]
