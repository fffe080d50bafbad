import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from dyne_torchrl.envs import make_env
from dyne_torchrl.envs.state_encoder import StateEncoderTransform
from dyne_torchrl.modules.state_action import StateEncoder

SMALL = {"obs": "pixels", "image_size": 32, "seed": 3}


def _trained_encoder():
    # Running BatchNorm statistics that differ from the initial ones, so that eval mode matters.
    encoder = StateEncoder(image_size=32, embed_dim=100, hidden=32)
    pixels = torch.randint(0, 256, (8, 12, 32, 32)).to(torch.uint8)
    with torch.no_grad():
        encoder(TensorDict({"pixels": pixels}, batch_size=[8]))
    return encoder.eval()


def test_transform_specs_and_observation_on_a_batched_pixel_env():
    encoder = _trained_encoder()
    env = make_env("reacher_vertical", num_envs=2, **SMALL)
    env.append_transform(StateEncoderTransform(encoder))
    # The observation is the encoder mean (eval mode) of the CatFrames stack.
    plain = make_env("reacher_vertical", num_envs=2, **SMALL)
    expected = encoder.mean_map()(plain.reset())["state_latent_mean"]
    torch.testing.assert_close(env.reset()["observation"], expected)

    check_env_specs(env)
    spec = env.observation_spec
    assert spec["observation"].shape == (2, 100) and spec["observation"].dtype == torch.float32
    assert "pixels" not in spec.keys()
    env.train()  # must not switch the frozen encoder's BatchNorm to batch statistics
    assert not env.transform[-1].encoder.training
    rollout = env.rollout(3)
    observation = rollout["next", "observation"]
    assert observation.shape == (2, 3, 100) and observation.dtype == torch.float32
    assert not observation.requires_grad and "pixels" not in rollout.keys()


def test_unbatched_env_and_kept_pixels():
    env = make_env("reacher_vertical", **SMALL)
    env.append_transform(StateEncoderTransform(_trained_encoder(), del_keys=False))
    check_env_specs(env)
    td = env.rollout(2)
    assert td["observation"].shape == (2, 100)
    assert td["pixels"].shape == (2, 12, 32, 32)
