"""The raw actions runs executed (``dyne_torchrl.results.executed_actions``): read back from the
replay rows their checkpoints hold, a DynE run's decoded through its own decoder, against closed
forms (a decoder whose output is a constant sequence), checked files, kept and tabulated."""

import json
import math

import pytest
import torch
from omegaconf import OmegaConf
from run_dirs import script_module, write_run
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from dyne_torchrl.cache import MANIFEST, artifact_path, file_checksums
from dyne_torchrl.checkpoint import REPLAY, CheckpointError, read_replay_rows, save_checkpoint
from dyne_torchrl.modules.action_embedding import ActionDecoder
from dyne_torchrl.modules.latent_box import LatentBox
from dyne_torchrl.results.executed_actions import (
    CORNER_SAMPLE,
    action_figures,
    actions_table,
    box_corners,
    read_actions,
    run_actions,
    write_actions,
)
from dyne_torchrl.results.report import marked_table
from dyne_torchrl.results.runs import find_runs, read_curves, write_curves
from dyne_torchrl.results.variants import ResultsError

#: The constant action sequence of the fixture's decoder: plan step i executes SEQUENCE[i].
SEQUENCE = torch.tensor([[0.5, -0.25], [0.75, 0.0], [-0.5, 0.25], [0.125, -0.75]])
MAX_E = 1.5


def with_rows(run, chunks):
    """Checkpoints of ``run`` (one per chunk of rows, as the run loop writes them), through a
    real TorchRL buffer and :func:`save_checkpoint`."""
    replay = TensorDictReplayBuffer(storage=LazyTensorStorage(1000), batch_size=4)
    for step, rows in enumerate(chunks):
        replay.extend(TensorDict(rows, [len(next(iter(rows.values())))]))
        history = [(1000 * i, float(i)) for i in range(step + 1)]  # eval.csv: one per chunk
        save_checkpoint(run, {"eval_history": history}, replay)
    return run


def saturating_decoder(cache, name="decoder-c"):
    """A decoder artifact (latents whitened with max_e = MAX_E) whose decoder depends on its
    latent, except at plan step 3, action coordinate 0, which its bias saturates: tanh(>= 20)
    rounds to 1 in float32 whatever the latent in the box."""
    torch.manual_seed(0)
    decoder = ActionDecoder(2, 4, hidden=8)
    last = decoder.module[-3]  # Linear, Tanh, Unflatten
    with torch.no_grad():
        last.weight[6].zero_()  # output 6 = (step 3, coordinate 0) of the flat k x A
        last.bias[6] = 20.0
    decoder.set_latent_stats(torch.zeros(2), torch.ones(2), MAX_E)
    path = cache / name
    path.mkdir(parents=True)
    torch.save(decoder.state_dict(), path / "decoder.pt")
    OmegaConf.save(OmegaConf.create({"k": 4, "hidden": 8, "dec_layers": 1}), path / "config.yaml")
    (path / "metrics.json").write_text("{}")
    key = {"decoder": {"hidden": 8}, "encoder": dataset(cache), "format": 1, "iso": None}
    manifest = {"files": file_checksums(path), "info": {"action_dim": 2, "embed_dim": 2}}
    (path / MANIFEST).write_text(json.dumps(manifest | {"key": key}))
    return path, decoder


#: The raw actions of the fixture's dataset: every window's steps at (0.5, -1.0).
DATA_ACTIONS = torch.tensor([0.5, -1.0]).expand(6, 4, 2).clone()


def dataset(cache):
    """The key of an encoder whose windows artifact (where the cache puts it, its manifest
    holding its key and checksums) holds DATA_ACTIONS; the encoder artifact itself, keyed so."""
    data_key = {"format": 1, "k": 4, "size": 6, "task": "halfcheetah"}
    windows = artifact_path(cache, "windows", data_key)
    TensorDict({"windows": {"action_sequence": DATA_ACTIONS}}, []).memmap_(windows / "data")
    manifest = {"files": file_checksums(windows), "key": data_key, "kind": "windows"}
    (windows / MANIFEST).write_text(json.dumps(manifest))
    encoder_key = {"data": data_key, "format": 1, "seed": 0}
    encoder = artifact_path(cache, "encoder", encoder_key)
    encoder.mkdir(parents=True)
    (encoder / "geometry.json").write_text("{}")
    manifest = {"files": file_checksums(encoder), "key": encoder_key, "kind": "encoder"}
    (encoder / MANIFEST).write_text(json.dumps(manifest))
    return encoder_key


def log_decoder(run, path):
    line = f"[2026-12-18 12:00:00,000][dyne_torchrl.cache][INFO] - Building decoder {path}\n"
    (run / "dyne_td3.log").write_text(line)


def td3_run(sweep, seed=0):
    """TD3 rows 0-9 of the warm-up at |a| = 1 (left out), then rows 10-19 at (0.5, -1)."""
    run = write_run(sweep, "halfcheetah", "td3", seed, [0.0, 1.0], init_random_steps=10)
    warm = torch.ones(10, 2)
    acting = torch.tensor([[0.5, -1.0]]).expand(10, 2).clone()
    with_rows(run, [{"action": warm}, {"action": acting[:4]}, {"action": acting[4:]}])
    return run


#: The latents of the fixture's DynE run, one per plan: a warm-up plan, then 4 acting plans, the
#: second coordinate of plan 1 on the box's bound (-MAX_E), every other inside it.
LATENTS = torch.tensor([[0.0, 0.0], [0.1, -0.2], [0.2, -MAX_E], [-1.0, 1.4], [0.7, 0.3]])
#: The plan steps of its rows: every plan whole (steps 0-3) but the last, cut after step 1 (an
#: episode's or a checkpoint's end): 4 warm-up rows, then 14.
STEPS = [0, 1, 2, 3] * 4 + [0, 1]


def dyne_run(sweep, cache, seed=0):
    """DynE-TD3 rows: the warm-up's plan (4 rows), then plans of LATENTS at STEPS."""
    run = write_run(sweep, "halfcheetah", "dyne_td3", seed, [0.0, 1.0], init_random_steps=4)
    plans = torch.tensor([index // 4 for index in range(len(STEPS))])
    rows = {"latent_action": LATENTS[plans], "plan_step": torch.tensor(STEPS)[:, None]}
    with_rows(run, [{key: value[:8] for key, value in rows.items()}, {
        key: value[8:] for key, value in rows.items()
    }])  # fmt: skip
    path, decoder = saturating_decoder(cache)
    log_decoder(run, path)
    return run, decoder


def test_replay_rows_are_read_back_from_a_step_on_and_checked(tmp_path):
    run = td3_run(tmp_path / "sweep")
    rows = read_replay_rows(run, since=7)
    assert rows.batch_size == torch.Size([13])  # 3 warm-up rows and the 10 acting ones
    assert torch.equal(rows["action"][:3], torch.ones(3, 2))
    assert torch.equal(rows["action"][3:], torch.tensor([[0.5, -1.0]]).expand(10, 2))
    with pytest.raises(CheckpointError, match=r"does not hold the replay rows \[20, 20\)"):
        read_replay_rows(run, since=20)
    chunk = sorted((run / REPLAY).glob("rows-*.pt"))[1]
    chunk.write_bytes(chunk.read_bytes()[:-1] + b"x")
    with pytest.raises(CheckpointError, match=f"{chunk.name} is corrupt"):
        read_replay_rows(run, since=0)


@pytest.mark.parametrize("dropped", [1, 2], ids=["a gap", "the last chunk"])
def test_replay_rows_a_manifest_does_not_cover_are_refused(tmp_path, dropped):
    run = td3_run(tmp_path / "sweep")
    manifest_file = run / "checkpoint" / MANIFEST
    manifest = json.loads(manifest_file.read_text())
    del manifest["replay"][sorted(manifest["replay"])[dropped]]  # chunks [10, 14), [14, 20)
    manifest_file.write_text(json.dumps(manifest))
    with pytest.raises(CheckpointError, match=r"does not hold the replay rows \[0, 20\)"):
        read_replay_rows(run, since=0)


def test_replay_rows_a_wrapped_buffer_overwrote_are_refused(tmp_path):
    run = tmp_path / "run"
    replay = TensorDictReplayBuffer(storage=LazyTensorStorage(8), batch_size=4)
    for step in range(4):  # 4 chunks of 5 rows in a buffer of 8: the first ones dropped
        replay.extend(TensorDict({"action": torch.full((5, 1), float(step))}, [5]))
        save_checkpoint(run, {"eval_history": [(step, 0.0)]}, replay)
    assert torch.equal(read_replay_rows(run, since=15)["action"], torch.full((5, 1), 3.0))
    with pytest.raises(CheckpointError, match="overwrote them"):
        read_replay_rows(run, since=0)


def test_td3_actions_from_the_warm_up_end_on_against_their_closed_form(tmp_path):
    [run] = find_runs([td3_run(tmp_path / "sweep").parent])
    count, figures, artifact = run_actions(run)
    assert (count, artifact) == (10, None)  # the warm-up's 10 rows left out
    assert figures["executed/mean_abs"] == pytest.approx(0.75)  # (0.5 + 1) / 2
    assert figures["executed/at_bound"] == pytest.approx(0.5)  # the -1 coordinate
    assert all(math.isnan(figures[name]) for name in ("latent/at_box", "reach/mean_abs"))


def test_dyne_actions_are_decoded_at_their_plan_step(tmp_path):
    run_dir, decoder = dyne_run(tmp_path / "sweep", tmp_path / "cache")
    [run] = find_runs([run_dir.parent])
    count, figures, artifact = run_actions(run)
    assert (count, artifact.name) == (14, "decoder-c")  # the warm-up's 4 rows left out
    # Row by row, what the executor did: the plan's latent decoded, its step's action taken.
    with torch.no_grad():
        executed = torch.stack([
            decoder.module(LATENTS[index // 4])[step]
            for index, step in enumerate(STEPS) if index >= 4
        ])  # fmt: skip
    assert figures["executed/mean_abs"] == pytest.approx(float(executed.abs().mean()))
    # On the bound: step 3's coordinate 0 alone, in the 3 whole acting plans, of 14 x 2 (another
    # step index, e.g. reversed, would count the cut plan's step 0 too: 4 / 28).
    assert figures["executed/at_bound"] == pytest.approx(3 / 28)
    # Of the 28 acting latent coordinates, the 4 rows of plan 1's -MAX_E: 4 / 28.
    assert figures["latent/at_box"] == pytest.approx(4 / 28)
    corners = torch.tensor([[-MAX_E, -MAX_E], [-MAX_E, MAX_E], [MAX_E, -MAX_E], [MAX_E, MAX_E]])
    with torch.no_grad():
        at_corners = decoder.module(corners)
    assert figures["reach/mean_abs"] == pytest.approx(float(at_corners.abs().mean()))
    assert figures["reach/at_bound"] == pytest.approx(1 / 8)  # 1 of each corner's 8 coordinates
    # The dataset's actions: mean |a| (0.5 + 1) / 2, per-step norm sqrt(0.25 + 1).
    assert figures["data/mean_abs"] == pytest.approx(0.75)
    assert figures["data/action_norm"] == pytest.approx(math.sqrt(1.25))


def test_a_changed_dataset_is_named(tmp_path):
    run_dir, _ = dyne_run(tmp_path / "sweep", tmp_path / "cache")
    [run] = find_runs([run_dir.parent])
    [memmap] = (tmp_path / "cache").glob("windows-*/data/windows/action_sequence.memmap")
    memmap.write_bytes(bytes(len(memmap.read_bytes())))
    with pytest.raises(ResultsError, match=r"The dataset of the encoder encoder-.* is corrupt"):
        run_actions(run)


def test_runs_of_other_agents_are_refused_before_reading(tmp_path):
    run_dir = write_run(tmp_path / "sweep", "reacher_vertical", "td3", 0, [0.0, 1.0])
    config = OmegaConf.load(run_dir / ".hydra" / "config.yaml")
    OmegaConf.update(config, "obs.name", "pixels")
    OmegaConf.save(config, run_dir / ".hydra" / "config.yaml")
    [run] = find_runs([run_dir.parent])
    with pytest.raises(ResultsError, match="agent=td3 obs=pixels: --actions reads the runs of"):
        run_actions(run)


def test_a_changed_decoder_or_an_action_off_the_box_is_named(tmp_path):
    [run] = find_runs([dyne_run(tmp_path / "sweep", tmp_path / "cache")[0].parent])
    (tmp_path / "cache" / "decoder-c" / "decoder.pt").write_bytes(b"not the decoder")
    with pytest.raises(ResultsError, match=r"Cannot read the decoder artifact .*decoder-c"):
        run_actions(run)
    with pytest.raises(ResultsError, match=r"\|a\| = 2: .*actions in \[-1, 1\]"):
        action_figures(torch.tensor([[0.5, 2.0]]))
    with pytest.raises(ResultsError, match=r"\|a\| = nan"):
        action_figures(torch.tensor([[math.nan]]))


def test_box_corners_are_every_corner_or_a_sample_of_them():
    corners = box_corners(LatentBox(1.5), 2)
    assert sorted(map(tuple, corners.tolist())) == [(-1.5, -1.5), (-1.5, 1.5), (1.5, -1.5),
                                                    (1.5, 1.5)]  # fmt: skip
    shifted = box_corners(LatentBox(torch.tensor([1.0, 0.5]), torch.tensor([0.0, 2.0])), 2)
    assert set(shifted[:, 1].tolist()) == {1.5, 2.5} and set(shifted[:, 0].tolist()) == {-1, 1}
    sample = box_corners(LatentBox(2.0), 13)
    assert sample.shape == (CORNER_SAMPLE, 13) and bool((sample.abs() == 2.0).all())
    assert torch.equal(sample, box_corners(LatentBox(2.0), 13))  # seeded


def test_an_actions_file_reads_back_merges_and_makes_its_table(tmp_path):
    sweep, cache = tmp_path / "sweep", tmp_path / "cache"
    td3_run(sweep), dyne_run(sweep, cache)
    runs = find_runs([sweep])
    path = write_actions(runs, tmp_path / "actions.csv", "abc")
    rows = {row["variant"]: row for row in read_actions(path)}
    assert rows["TD3"]["executed/mean_abs"] == pytest.approx(0.75) and rows["TD3"]["rows"] == 10
    assert rows["DynE-TD3"]["artifact"] == "decoder-c" and rows["TD3"]["artifact"] == ""
    # A merge keeps the row of a run not given (its directory gone) ...
    merged = read_actions(write_actions(runs[:1], path, "abc", merge=True))
    assert sorted(row["variant"] for row in merged) == ["DynE-TD3", "TD3"]
    table = actions_table(merged)
    assert "| TD3 | 1 | 0.75 | 0.5 | - | - | - |" in table
    assert "### HalfCheetah-v5" in table
    text = marked_table({"kind": "actions", "source": "actions.csv"}, tmp_path)
    assert text.startswith("From actions.csv: 2 runs.") and "| DynE-TD3 | 1 |" in text
    # ... and runs from a curves file have no replay rows to read.
    write_curves(runs, tmp_path / "curves.csv", "abc")
    with pytest.raises(ResultsError, match="come from a curves file"):
        write_actions(read_curves(tmp_path / "curves.csv"), tmp_path / "other.csv", "abc")


def test_the_plot_script_writes_the_actions_file(tmp_path, capsys):
    sweep, cache = tmp_path / "sweep", tmp_path / "cache"
    td3_run(sweep), dyne_run(sweep, cache)
    out = tmp_path / "docs"
    script_module("plot").main([str(sweep), "--out", str(out), "--steps", "1", "--revision",
                                "abc", "--actions", str(out / "a.csv")])  # fmt: skip
    assert f"Wrote {out / 'a.csv'}" in capsys.readouterr().out
    assert {row["variant"] for row in read_actions(out / "a.csv")} == {"TD3", "DynE-TD3"}
