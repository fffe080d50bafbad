import json

import pytest
import torch
from tensordict import TensorDict

from dyne_torchrl.cache import ArtifactError
from dyne_torchrl.data import windows as windows_module
from dyne_torchrl.data.behaviour import OrnsteinUhlenbeckBehaviour, ou_stationary_std
from dyne_torchrl.data.windows import (
    cut_windows,
    delta_code,
    generate_windows,
    make_window_dataset,
    training_view,
    whiten_windows,
    whitening_stats,
    window_dataset_key,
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


def _lag1(x: torch.Tensor, dim: int) -> float:
    """The lag-1 autocorrelation of ``x`` along ``dim`` (zero mean assumed)."""
    head, tail = x.narrow(dim, 0, x.shape[dim] - 1), x.narrow(dim, 1, x.shape[dim] - 1)
    return ((head * tail).mean() / x.square().mean()).item()


@pytest.mark.parametrize(("theta", "sigma"), [(0.25, 1.0), (0.6, 0.3)])
def test_the_ou_process_has_its_closed_form_statistics(theta, sigma):
    envs, dims, steps = 2000, 2, 200
    unclipped = torch.full((envs, dims), float("inf"))
    behaviour = OrnsteinUhlenbeckBehaviour(-unclipped, unclipped, theta, sigma, seed=0)
    xs = []
    for step in range(steps):
        td = TensorDict({"step_count": torch.full((envs, 1), step)}, [envs])
        xs.append(behaviour(td)["action"])
    x = torch.stack(xs, 1)  # (envs, steps, dims), stationary from the first step
    # x_{t+1} = x_t - theta x_t + sigma N(0, 1): lag-1 autocorrelation 1 - theta, and
    # Var = (1 - theta)^2 Var + sigma^2, the std sigma / sqrt(2 theta - theta^2).
    assert _lag1(x, 1) == pytest.approx(1 - theta, abs=0.01)
    expected = sigma / (2 * theta - theta**2) ** 0.5
    assert ou_stationary_std(theta, sigma) == pytest.approx(expected)
    assert x.std().item() == pytest.approx(expected, rel=0.02)
    assert x[:, 0].std().item() == pytest.approx(expected, rel=0.05)  # no warm-up from 0
    # An episode start draws x afresh: nothing of the previous episode carries over.
    restart = TensorDict({"step_count": torch.zeros(envs, 1, dtype=torch.long)}, [envs])
    fresh = behaviour(restart)["action"]
    assert (fresh * x[:, -1]).mean().item() == pytest.approx(0, abs=0.05 * expected**2)


def test_ou_actions_are_clipped_to_the_box_and_bad_parameters_refused():
    low, high = -torch.ones(50, 3), torch.ones(50, 3)
    behaviour = OrnsteinUhlenbeckBehaviour(low, high, 0.25, 1.0, seed=0)
    td = TensorDict({"step_count": torch.zeros(50, 1, dtype=torch.long)}, [50])
    actions = torch.stack([behaviour(td.clone())["action"] for _ in range(20)])
    assert actions.abs().max() == 1.0 and (actions.abs() == 1).any()  # clipped, often
    assert behaviour.x.abs().max() > 1  # the process itself is not
    for theta, sigma in ((0.0, 1.0), (1.5, 1.0), (0.2, 0.0)):
        with pytest.raises(ValueError, match="ou_theta" if sigma else "ou_sigma"):
            OrnsteinUhlenbeckBehaviour(low, high, theta, sigma, seed=0)


def test_ou_windows_are_seeded_and_more_autocorrelated_than_uniform_ones():
    ou = {"behaviour": "ou", "ou_theta": 0.25, "ou_sigma": 1.0, **SMALL}
    first = make_window_dataset("reacher_vertical", seed=3, **ou).windows
    again = make_window_dataset("reacher_vertical", seed=3, **ou).windows
    other = make_window_dataset("reacher_vertical", seed=4, **ou).windows
    uniform = make_window_dataset("reacher_vertical", seed=3, **SMALL).windows
    assert (first == again).all()
    assert not torch.allclose(first["action_sequence"], other["action_sequence"])
    assert first["action_sequence"].abs().max() <= 1.0
    # Within a window: the clipped OU process stays close to 1 - theta, uniform draws near 0.
    assert _lag1(first["action_sequence"], 1) > 0.6
    assert abs(_lag1(uniform["action_sequence"], 1)) < 0.1
    with pytest.raises(ValueError, match="behaviour must be one of uniform, ou"):
        make_window_dataset("reacher_vertical", seed=3, **{**ou, "behaviour": "brownian"})


def test_the_behaviour_enters_the_dataset_key_only_away_from_uniform(tmp_path):
    settings = {"k": 4, "size": 100_000, "seed": 0, "num_envs": 100, "episode_steps": 100}
    default = window_dataset_key("reacher_vertical", **settings)
    # The key of the datasets made before the behaviour was a setting, field for field.
    assert json.dumps(default) == (
        '{"format": 1, "task": "reacher_vertical", "k": 4, "size": 100000, "seed": 0, '
        '"num_envs": 100, "episode_steps": 100, "obs": "physics_state", "policy": "uniform"}'
    )
    unused = {"ou_theta": 0.5, "ou_sigma": 0.1}  # OU parameters of a uniform dataset
    assert window_dataset_key("reacher_vertical", **settings, **unused) == default
    ou = window_dataset_key("reacher_vertical", **settings, behaviour="ou", **unused)
    assert ou == {**default, "policy": "ou", **unused}
    paths = [
        make_window_dataset("reacher_vertical", cache_dir=tmp_path, **SMALL, **extra).path
        for extra in ({}, {"behaviour": "ou"}, {"behaviour": "ou", "ou_sigma": 0.5})
    ]
    assert len(set(paths)) == 3


def test_ou_windows_of_halfcheetah():
    """The gymnasium tasks take the same behaviour (their action spec, their step_count)."""
    ou = {"k": 4, "size": 20, "num_envs": 2, "episode_steps": 40, "behaviour": "ou"}
    first = generate_windows("halfcheetah", seed=0, **ou)
    assert first["action_sequence"].shape == (20, 4, 6) and first["state"].shape == (20, 5, 17)
    assert (first == generate_windows("halfcheetah", seed=0, **ou)).all()
    assert _lag1(first["action_sequence"], 1) > 0.5
