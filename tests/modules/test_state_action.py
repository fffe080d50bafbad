import pytest
import torch
from tensordict import TensorDict

from dyne_torchrl.modules.state_action import StateActionDynE, StateEncoder, pixels_to_unit


def _windows(batch, image_size, frame_stack=4, k=4):
    return TensorDict(
        {
            "pixels": torch.randint(0, 256, (*batch, 3 * frame_stack, image_size, image_size)).to(
                torch.uint8
            ),
            "action_sequence": torch.rand(*batch, k, 2) * 2 - 1,
        },
        batch_size=batch,
    )


def test_reference_sizes_at_64x64():
    model = StateActionDynE(action_dim=2)
    out = model(_windows([3], 64))
    assert out["state_latent_mean"].shape == (3, 100)
    assert out["state_latent_logvar"].shape == out["state_latent_sample"].shape == (3, 100)
    assert out["latent_mean"].shape == out["latent_sample"].shape == (3, 2)
    assert out["predicted_frame_logits"].shape == (3, 6, 64, 64)
    assert model.frame_predictor.module.decoders[0].action_repeat == 25  # 100 // (2 * 2)
    convs = [m for m in model.state_encoder.module.trunk if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [32, 64, 128, 256, 400]
    assert [c.kernel_size for c in convs] == [(4, 4)] * 5
    assert [c.stride for c in convs] == [(2, 2)] * 4 + [(1, 1)]
    assert isinstance(model.state_encoder.module.trunk[0], torch.nn.BatchNorm2d)


def test_any_leading_batch_shape_and_small_images():
    model = StateActionDynE(action_dim=2, image_size=32, state_embed_dim=8, hidden=32)
    out = model(_windows([2, 3], 32))
    assert out["state_latent_mean"].shape == (2, 3, 8)
    assert out["predicted_frame_logits"].shape == (2, 3, 6, 32, 32)
    with pytest.raises(ValueError, match="multiple of 16"):
        StateEncoder(image_size=40)


def test_mean_map_is_the_encoder_mean_and_scales_uint8():
    encoder = StateEncoder(image_size=32, embed_dim=8, hidden=32).eval()
    td = _windows([5], 32)
    mean = encoder.mean_map(out_key="observation")(td.copy())["observation"]
    torch.testing.assert_close(mean, encoder(td.copy())["state_latent_mean"])
    # uint8 in [0, 255] and float in [0, 1] give the same embedding
    as_float = td.copy().set("pixels", pixels_to_unit(td["pixels"]))
    torch.testing.assert_close(encoder.mean_map()(as_float)["state_latent_mean"], mean)


def test_predict_from_means_uses_no_sampling_noise():
    model = StateActionDynE(action_dim=2, image_size=32, state_embed_dim=8, hidden=32).eval()
    td = _windows([4], 32)
    first = model.predict_from_means(td.copy())
    second = model.predict_from_means(td.copy())
    torch.testing.assert_close(first["predicted_frame_logits"], second["predicted_frame_logits"])
    torch.testing.assert_close(first["state_latent_sample"], first["state_latent_mean"])
