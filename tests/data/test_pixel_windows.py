import pytest
import torch
from torchrl.envs.utils import step_mdp

from dyne_torchrl.data import pixel_windows as pixel_windows_module
from dyne_torchrl.data.pixel_windows import (
    make_pixel_window_dataset,
    pixel_dataset_bytes,
    stack_frame_indices,
    windows_per_episode,
)
from dyne_torchrl.envs import make_env

# Two envs, episodes of 12 steps, 32x32 frames: a dataset in a fraction of a second.
TINY = {"num_envs": 2, "episode_steps": 12, "image_size": 32}


def test_stack_frame_indices_repeat_the_first_frame_before_it():
    t = torch.tensor([0, 2, 5])
    assert stack_frame_indices(t, 4, 0).tolist() == [[0, 0, 0, 0], [0, 0, 1, 2], [2, 3, 4, 5]]
    # three warm-up frames: the stack at t = 0 holds real frames
    assert stack_frame_indices(t[:1], 4, 3).tolist() == [[0, 1, 2, 3]]
    assert windows_per_episode(100, 4, 4) == 25 and windows_per_episode(100, 4, 1) == 97


@pytest.mark.parametrize(("warmup_steps", "stride"), [(0, None), (3, 1)])
def test_stacks_equal_catframes_stacks_of_the_same_rollout(warmup_steps, stride):
    per_episode = windows_per_episode(12, 4, stride or 4)
    size = 2 * per_episode  # both episodes of the first round
    data = make_pixel_window_dataset(
        "reacher_vertical", k=4, size=size, stride=stride, seed=5, warmup_steps=warmup_steps, **TINY
    )
    steps = warmup_steps + 12
    # The slow way: the same seeded env, stacked by TorchRL's CatFrames, stepped with the
    # stored actions; its stack after every step.
    env = make_env(
        "reacher_vertical",
        obs="pixels",
        num_envs=2,
        seed=5,
        frame_stack=4,
        image_size=32,
        max_episode_steps=steps,
    )
    td = env.reset()
    stacks = [td["pixels"]]
    for step in range(steps):
        td = env.step(td.set("action", data.episodes["action"][:, step]))
        stacks.append(td["next", "pixels"])
        td = step_mdp(td)
    stacks = torch.stack(stacks, 1)  # (2, steps + 1, 12, 32, 32)

    index = torch.arange(size)
    batch = data[index]
    episode, t = data.locate(index)
    assert episode.tolist() == [0] * per_episode + [1] * per_episode
    assert t[:per_episode].tolist() == list(range(0, 12 - 4 + 1, stride or 4))
    assert torch.equal(batch["pixels"], stacks[episode, warmup_steps + t])
    assert torch.equal(batch["target_pixels"], stacks[episode, warmup_steps + t + 4])
    actions = data.episodes["action"][episode[:, None], warmup_steps + t[:, None] + torch.arange(4)]
    assert torch.equal(batch["action_sequence"], actions)
    assert torch.equal(data.action_windows()["action_sequence"], actions)
    assert batch["pixels"].dtype == torch.uint8 and batch["pixels"].shape == (size, 12, 32, 32)
    if warmup_steps == 0:  # CatFrames' reset padding: copies of the first frame
        first = batch["pixels"][0].unflatten(0, (4, 3))
        assert (first == first[-1]).all()


def test_frames_are_stored_once(tmp_path):
    data = make_pixel_window_dataset("reacher_vertical", size=6, seed=0, cache_dir=tmp_path, **TINY)
    frames = data.episodes["frames"]
    # 2 episodes x 13 frames, not 6 windows x 2 stacks x 4 frames
    assert frames.shape == (2, 13, 3, 32, 32) and frames.dtype == torch.uint8
    file = data.path / "data" / "frames.memmap"
    assert file.stat().st_size == frames.numel() == 2 * 13 * 3 * 32 * 32
    size = pixel_dataset_bytes(6, episode_steps=12, image_size=32)
    assert size["episodes"] == 2 and size["frames"] == frames.numel()
    assert size["actions"] == data.episodes["action"].numel() * 4
    assert size["reference_float32"] == 6 * 5 * 12 * 32 * 32 * 4


def test_cache_is_reused_for_any_frame_stack(tmp_path, monkeypatch):
    first = make_pixel_window_dataset(
        "reacher_vertical", size=6, seed=1, cache_dir=tmp_path, **TINY
    )

    def no_generation(*args, **kwargs):
        raise AssertionError("the cache should have been used")

    monkeypatch.setattr(pixel_windows_module, "generate_episodes", no_generation)
    again = make_pixel_window_dataset(
        "reacher_vertical", size=6, seed=1, cache_dir=tmp_path, frame_stack=2, **TINY
    )
    assert again.path == first.path
    assert (again.episodes == first.episodes).all()
    index = torch.arange(6)
    assert torch.equal(again[index]["pixels"], first[index]["pixels"][:, 6:])
    with pytest.raises(AssertionError, match="cache"):
        make_pixel_window_dataset("reacher_vertical", size=6, seed=2, cache_dir=tmp_path, **TINY)


def test_every_episode_is_filled_when_envs_do_not_divide_them():
    # 3 episodes from 2 batched envs: a second round uses one of its two episodes.
    data = make_pixel_window_dataset("reacher_vertical", size=9, seed=4, **TINY)
    frames = data.episodes["frames"]
    assert frames.shape[0] == 3 and len(data) == 9
    assert all((frames[e] > 0).any() for e in range(3))
    assert not torch.equal(frames[2, 0], frames[0, 0])
    assert data.episodes["action"].abs().amax(dim=(1, 2)).gt(0).all()
    again = make_pixel_window_dataset("reacher_vertical", size=9, seed=4, **TINY)
    assert (again.episodes == data.episodes).all()  # the seed determines the data
