"""``ActionSequenceDecode``: one latent step is the k raw steps of its decoded sequence, checked
against the raw env stepped by hand; early ends, partial resets, pixels, a cached artifact, TD
targets and errors."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs
from torchrl.objectives.value import TD0Estimator

from dyne_torchrl.embedding import StateEmbeddingSettings, train_or_load_embedding
from dyne_torchrl.envs import ActionSequenceDecode, StateEncoderTransform, make_env
from dyne_torchrl.modules.action_embedding import ActionDecoder
from dyne_torchrl.modules.state_action import StateEncoder

GAMMA = 0.9


def _decoder(k: int = 4) -> ActionDecoder:
    torch.manual_seed(0)
    decoder = ActionDecoder(2, k, 2, hidden=32)
    decoder.set_latent_stats(torch.zeros(2), torch.ones(2), 2.5)
    return decoder


def _latent_env(num_envs=None, seed=0, decoder=None, **kwargs):
    env = make_env("reacher_vertical", num_envs=num_envs, seed=seed, **kwargs)
    env.append_transform(ActionSequenceDecode(decoder or _decoder(), gamma=GAMMA))
    return env


def _latents(n: int, shape=()) -> torch.Tensor:
    return torch.rand(n, *shape, 2, generator=torch.Generator().manual_seed(1)) * 5 - 2.5


@pytest.mark.parametrize("num_envs", [None, 3])
def test_specs_and_25_latent_steps_are_one_100_step_episode(num_envs):
    env = _latent_env(num_envs)
    check_env_specs(env)
    shape = () if num_envs is None else (num_envs,)
    spec = env.action_spec
    assert spec.shape == (*shape, 2)
    torch.testing.assert_close(spec.space.high, torch.full((*shape, 2), 2.5))
    rollout = env.rollout(25, break_when_any_done=False)
    done = rollout["next", "done"].squeeze(-1)
    assert done[..., -1].all() and not done[..., :-1].any()  # ends at the 25th latent step
    assert (rollout["next", "step_count"][..., -1, :] == 100).all()
    assert (rollout["next", "raw_steps"] == 4).all()
    episode = rollout["next", "episode_reward"][..., -1, :]
    torch.testing.assert_close(rollout["next", "reward"].sum(-2), episode, rtol=1e-5, atol=1e-4)


def test_a_latent_step_is_its_decoded_raw_steps():
    decoder = _decoder()
    env, raw = _latent_env(decoder=decoder), make_env("reacher_vertical", seed=0)
    td, raw_td = env.reset(), raw.reset()
    for latent in _latents(3):
        actions = decoder.module(latent)
        rewards = []
        for action in actions:
            raw_td = raw.step(raw_td.set("action", action))
            rewards.append(raw_td["next", "reward"])
            raw_td = raw.step_mdp(raw_td)
        td = env.step(td.set("action", latent))
        out = td["next"]
        torch.testing.assert_close(out["observation"], raw_td["observation"])
        torch.testing.assert_close(out["reward"], sum(rewards))
        discounted = sum(GAMMA**j * r for j, r in enumerate(rewards))
        torch.testing.assert_close(out["discounted_reward"], discounted)
        assert out["raw_steps"].item() == 4 and out["step_count"].item() == raw_td["step_count"]
        torch.testing.assert_close(td["action"], latent)  # the root keeps the latent action
        td = env.step_mdp(td)


def test_an_episode_ending_mid_sequence_stops_there():
    decoder = _decoder()
    env = _latent_env(decoder=decoder, max_episode_steps=10)
    raw = make_env("reacher_vertical", seed=0, max_episode_steps=10)
    rollout = env.rollout(10, policy=None)  # random latents until the episode ends
    assert rollout["next", "raw_steps"].flatten().tolist() == [4, 4, 2]
    assert rollout["next", "step_count"].flatten().tolist() == [4, 8, 10]
    assert rollout["next", "done"].flatten().tolist() == [False, False, True]
    actions = torch.cat([decoder.module(latent) for latent in rollout["action"]])[:10]
    raw_td, rewards = raw.reset(), []
    for action in actions:  # the ten raw steps the episode has
        raw_td = raw.step(raw_td.set("action", action))
        rewards.append(raw_td["next", "reward"])
        raw_td = raw.step_mdp(raw_td)
    final = rollout[-1]["next"]
    torch.testing.assert_close(final["observation"], raw_td["observation"])
    expected = torch.stack([sum(rewards[:4]), sum(rewards[4:8]), sum(rewards[8:])])
    torch.testing.assert_close(rollout["next", "reward"], expected)
    discounted = rewards[8] + GAMMA * rewards[9]
    torch.testing.assert_close(final["discounted_reward"], discounted)


def test_batched_envs_out_of_phase_each_stop_at_their_own_end():
    """Env 0 is reset after one latent step, so envs 1-2 end two raw steps into latent step 3
    while env 0 runs on; a twin env stepping every simulation raw gives the expected values."""
    decoder = _decoder()
    env = _latent_env(3, decoder=decoder, max_episode_steps=10)
    twin = make_env("reacher_vertical", num_envs=3, seed=0, max_episode_steps=10)
    latents = _latents(3, (3,))
    td, twin_td = env.reset(), twin.reset()
    history = []  # the twin's (observation, reward) after each raw step
    for step, latent in enumerate(latents):
        if step == 1:  # partial reset of env 0 only
            mask = torch.tensor([[True], [False], [False]])
            td = env.reset(td.set("_reset", mask))
            twin_td = twin.reset(twin_td.set("_reset", mask.clone()))
        td = env.step(td.set("action", latent))
        for action in decoder.module(latent).unbind(-2):
            twin_td = twin.step(twin_td.set("action", action))
            history.append((twin_td["next", "observation"], twin_td["next", "reward"]))
            twin_td = twin.step_mdp(twin_td)
        if step < 2:
            td = env.step_mdp(td)
    out = td["next"]
    assert out["raw_steps"].flatten().tolist() == [4, 2, 2]
    assert out["step_count"].flatten().tolist() == [8, 10, 10]
    assert out["done"].flatten().tolist() == [False, True, True]
    last = len(history) - 1
    torch.testing.assert_close(out["observation"][0], history[last][0][0])
    torch.testing.assert_close(out["observation"][1:], history[last - 2][0][1:])
    reward_0 = sum(history[last - j][1][0] for j in range(4))
    reward_12 = history[last - 3][1][1:] + history[last - 2][1][1:]
    torch.testing.assert_close(out["reward"][0], reward_0)
    torch.testing.assert_close(out["reward"][1:], reward_12)
    discounted_12 = history[last - 3][1][1:] + GAMMA * history[last - 2][1][1:]
    torch.testing.assert_close(out["discounted_reward"][1:], discounted_12)


def test_seeding_reproduces_and_seeds_differ():
    latents = _latents(5)

    def observations(seed):
        env = _latent_env(seed=seed)
        td, out = env.reset(), []
        for latent in latents:
            td = env.step_mdp(env.step(td.set("action", latent)))
            out.append(td["observation"])
        return torch.stack(out)

    torch.testing.assert_close(observations(4), observations(4))
    assert not torch.allclose(observations(4), observations(5))


def test_td0_target_is_the_exact_k_step_target_with_the_semi_mdp_keys():
    """reward = sum_j g^j r_j and g^n bootstrap: the target eq. 5 uses for a k-step plan."""
    env = _latent_env(max_episode_steps=6)
    rollout = env.rollout(2)  # raw steps 4 then 2 (the episode ends)
    estimator = TD0Estimator(gamma=GAMMA, value_network=None)
    estimator.set_keys(reward="discounted_reward", steps_to_next_obs=("next", "raw_steps"))
    next_value = torch.tensor([[3.0], [5.0]])
    target = estimator.value_estimate(rollout, next_value=next_value)
    discounted = rollout["next", "discounted_reward"]
    # The time limit truncates (never terminates): the target bootstraps at the end too.
    assert rollout["next", "truncated"].flatten().tolist() == [False, True]
    assert not rollout["next", "terminated"].any()
    expected = discounted + GAMMA ** torch.tensor([[4.0], [2.0]]) * next_value
    torch.testing.assert_close(target, expected)


def test_from_pixels_through_the_frozen_state_encoder():
    encoder = StateEncoder(image_size=32, embed_dim=100, hidden=32).eval()
    env = make_env("reacher_vertical", obs="pixels", num_envs=2, image_size=32, seed=1)
    env.append_transform(StateEncoderTransform(encoder))
    env.append_transform(ActionSequenceDecode(_decoder(), gamma=GAMMA))
    check_env_specs(env)
    rollout = env.rollout(3)
    assert rollout["next", "observation"].shape == (2, 3, 100)
    assert (rollout["next", "step_count"][:, -1] == 12).all()


def test_a_cached_decoder_artifact_plugs_in(tmp_path):
    config = StateEmbeddingSettings(
        task="reacher_vertical",
        dataset_size=800,
        data_envs=8,
        encoder_epochs=1,
        windows_per_epoch=256,
        decoder_epochs=1,
        decoder_steps_per_epoch=5,
        stats_batches=2,
    )
    decoder = train_or_load_embedding(config, tmp_path).decoder
    env = make_env("reacher_vertical", num_envs=2, seed=0)
    env.append_transform(ActionSequenceDecode(decoder))
    check_env_specs(env)
    high = env.action_spec.space.high
    torch.testing.assert_close(high, torch.full_like(high, float(decoder.max_embedding)))
    assert "discounted_reward" not in env.observation_spec.keys()  # no gamma, no such key


def test_bad_input_is_refused_clearly():
    untrained = ActionDecoder(2, 4, 2, hidden=8)
    with pytest.raises(ValueError, match="no latent statistics"):
        ActionSequenceDecode(untrained)
    with pytest.raises(TypeError, match="needs an ActionDecoder"):
        ActionSequenceDecode(torch.nn.Linear(2, 8))
    with pytest.raises(ValueError, match="gamma must be in"):
        ActionSequenceDecode(_decoder(), gamma=1.5)
    env = _latent_env()
    td = env.reset()
    with pytest.raises(ValueError, match="NaN"):
        env.step(td.set("action", torch.tensor([float("nan"), 0.0])))
    with pytest.raises(ValueError, match=r"expected \(\*batch, 2\)"):
        env.transform[-1].decode(torch.zeros(3))


def test_reacher_env_honours_partial_steps():
    env = make_env("reacher_vertical", num_envs=2, seed=0)
    td = env.reset()
    before = td["observation"].clone()
    td.set("action", torch.ones(2, 2))
    td.set("_step", torch.tensor([True, False]))
    out = env.step(td)["next"]
    assert not torch.allclose(out["observation"][0], before[0])
    torch.testing.assert_close(out["observation"][1], before[1])
    assert out["step_count"].flatten().tolist() == [1, 0]
    assert out["reward"][1].item() == 0.0


def test_stepping_the_transform_without_its_inverse_is_refused():
    transform = _latent_env().transform[-1]
    with pytest.raises(RuntimeError, match="without its inverse"):
        transform._step(TensorDict(), TensorDict())
