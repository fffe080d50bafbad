import json

import pytest
import torch
from tensordict import TensorDict

from dyne_torchrl.cache import ArtifactError
from dyne_torchrl.data import windows as windows_module
from dyne_torchrl.data.windows import (
    cut_windows,
    delta_code,
    make_window_dataset,
    training_view,
    whiten_windows,
    whitening_stats,
)


def _trajectory():
    # One episode of 8 steps: states s_t = (t, t^2, 5), actions a_t = (t, -t).
    t = torch.arange(9.0)
    states = torch.stack([t, t**2, torch.full_like(t, 5.0)], -1)[None]
    actions = torch.stack([t[:8], -t[:8]], -1)[None]
    return states, actions


def test_cut_windows_makes_consecutive_windows_sharing_their_boundary_state():
    states, actions = _trajectory()
    window_states, window_actions = cut_windows(states, actions, k=4)
    assert window_states.shape == (2, 5, 3) and window_actions.shape == (2, 4, 2)
    torch.testing.assert_close(window_states[0, :, 0], torch.arange(5.0))
    torch.testing.assert_close(window_states[1, :, 0], torch.arange(4.0, 9.0))
    torch.testing.assert_close(window_actions[1, :, 0], torch.arange(4.0, 8.0))
    # a tail shorter than k is dropped
    window_states, window_actions = cut_windows(states, actions, k=3)
    assert window_states.shape == (2, 4, 3)
    torch.testing.assert_close(window_states[1, :, 0], torch.arange(3.0, 7.0))


def test_delta_coding_and_pooled_whitening_by_hand():
    states, actions = _trajectory()
    window_states, window_actions = cut_windows(states, actions, k=4)
    deltas = delta_code(window_states)
    # row j = s_{t+j} - s_t: row 0 is zero; second window, second coordinate: (4+j)^2 - 16
    assert deltas[:, 0].abs().max() == 0
    torch.testing.assert_close(deltas[1, :, 1], torch.tensor([0.0, 9.0, 20.0, 33.0, 48.0]))
    raw = TensorDict({"action_sequence": window_actions, "state": window_states}, [2])
    stats = whiten_windows(raw)
    # one mean/std per coordinate, pooled over all k + 1 rows of both windows (10 rows)
    rows = deltas.reshape(10, 3)
    torch.testing.assert_close(stats["delta_mean"], rows.mean(0))
    torch.testing.assert_close(stats["delta_std"][:2], rows.std(0)[:2])
    assert stats["delta_std"][2] == 1.0  # the constant coordinate has std 0 -> 1
    torch.testing.assert_close(raw["window"], (deltas - rows.mean(0)) / stats["delta_std"])
    torch.testing.assert_close(stats["state_mean"], torch.tensor([2.0, 8.0, 5.0]))


def test_whitening_stats_replace_a_zero_std_by_one():
    mean, std = whitening_stats(torch.tensor([[1.0, 3.0], [3.0, 3.0]]))
    torch.testing.assert_close(mean, torch.tensor([2.0, 3.0]))
    torch.testing.assert_close(std, torch.tensor([2.0**0.5, 1.0]))


def test_predictor_state_views():
    states, actions = _trajectory()
    window_states, window_actions = cut_windows(states, actions, k=4)
    raw = TensorDict({"action_sequence": window_actions, "state": window_states}, [2])
    stats = whiten_windows(raw)
    reference = training_view(raw, stats, "reference")
    # reference quirk: the predictor sees whitened row 0, the same constant for every window
    torch.testing.assert_close(
        reference["predictor_state"], -stats["delta_mean"].expand(2, 3) / stats["delta_std"]
    )
    torch.testing.assert_close(reference["target_delta"], raw["window"][:, -1])
    real = training_view(raw, stats, "real")
    torch.testing.assert_close(
        real["predictor_state"], (window_states[:, 0] - stats["state_mean"]) / stats["state_std"]
    )
    assert "predictor_state" not in raw.keys()


SMALL = {"k": 4, "size": 300, "num_envs": 5}


def test_dataset_from_the_env(tmp_path):
    data = make_window_dataset("reacher_vertical", seed=0, cache_dir=tmp_path, **SMALL)
    windows = data.windows
    assert windows.batch_size == (300,)
    assert windows["action_sequence"].shape == (300, 4, 2) and data.action_dim == 2
    assert windows["state"].shape == (300, 5, 4) and data.state_dim == 4  # qpos ++ qvel
    assert windows["action_sequence"].abs().max() <= 1.0
    # consecutive windows of one episode share their boundary state; 25 windows an episode
    torch.testing.assert_close(windows["state"][:24, -1], windows["state"][1:25, 0])
    assert not torch.allclose(windows["state"][24, -1], windows["state"][25, 0])
    assert (windows["window"][:, 0] == windows["window"][0, 0]).all()


def test_dataset_is_reproducible_from_its_seed_and_cached(tmp_path, monkeypatch):
    first = make_window_dataset("reacher_vertical", seed=3, cache_dir=tmp_path / "a", **SMALL)
    again = make_window_dataset("reacher_vertical", seed=3, cache_dir=tmp_path / "b", **SMALL)
    other = make_window_dataset("reacher_vertical", seed=4, cache_dir=tmp_path / "a", **SMALL)
    assert (first.windows == again.windows).all()
    assert not torch.allclose(first.windows["state"], other.windows["state"])
    assert not torch.allclose(first.windows["action_sequence"], other.windows["action_sequence"])

    def no_generation(*args, **kwargs):
        raise AssertionError("the cache should have been used")

    monkeypatch.setattr(windows_module, "generate_windows", no_generation)
    cached = make_window_dataset("reacher_vertical", seed=3, cache_dir=tmp_path / "a", **SMALL)
    assert cached.path == first.path
    assert (cached.windows == first.windows).all()
    real = make_window_dataset(
        "reacher_vertical", seed=3, cache_dir=tmp_path / "a", predictor_state="real", **SMALL
    )
    assert real.path == first.path  # the predictor state is a view, not part of the cache key


def test_corrupt_or_mismatched_cache_is_reported(tmp_path):
    data = make_window_dataset("reacher_vertical", seed=0, cache_dir=tmp_path, **SMALL)
    manifest_file = data.path / "manifest.json"
    manifest = json.loads(manifest_file.read_text())
    manifest["key"]["seed"] = 1
    manifest_file.write_text(json.dumps(manifest))
    with pytest.raises(ArtifactError, match="other settings") as error:
        make_window_dataset("reacher_vertical", seed=0, cache_dir=tmp_path, **SMALL)
    assert str(data.path) in str(error.value) and "rm -r" in str(error.value)
    manifest["key"]["seed"] = 0
    manifest_file.write_text(json.dumps(manifest))
    for file in (data.path / "data" / "windows").glob("state*"):
        file.unlink()
    with pytest.raises(ArtifactError, match="corrupt") as error:
        make_window_dataset("reacher_vertical", seed=0, cache_dir=tmp_path, **SMALL)
    assert str(data.path) in str(error.value)
