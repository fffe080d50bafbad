import math

import pytest
import torch
from tensordict import TensorDict
from torch import nn

from dyne_torchrl.modules.action_embedding import ActionDecoder, ActionEncoder, DynamicsPredictor
from dyne_torchrl.objectives.isometric import IsometricLoss


def _windows(*batch, k=4, action_dim=2):
    return TensorDict(
        {"action_sequence": torch.rand(*batch, k, action_dim) * 2 - 1}, batch_size=list(batch)
    )


def test_encoder_writes_gaussian_latents_for_any_batch_shape():
    encoder = ActionEncoder(action_dim=2, k=4)
    td = encoder(_windows(3, 5))
    for key in ("latent_mean", "latent_logvar", "latent_sample"):
        assert td[key].shape == (3, 5, 2)  # embed_dim defaults to action_dim
    assert encoder.in_keys == ["action_sequence"]
    assert encoder.out_keys == ["latent_mean", "latent_logvar", "latent_sample"]


def test_encoder_latent_is_at_most_the_sequence_it_encodes():
    # k x A = 4 x 2 = 8 numbers: a latent of 8 is an uncompressed one, 9 has more than the input.
    assert ActionEncoder(action_dim=2, k=4, embed_dim=8)(_windows(3))["latent_mean"].shape == (3, 8)
    for embed_dim in (9, 0):
        with pytest.raises(ValueError, match=rf"embed_dim={embed_dim} must be in \[1, k x action"):
            ActionEncoder(action_dim=2, k=4, embed_dim=embed_dim)


def test_encoder_architecture_follows_the_reference():
    encoder = ActionEncoder(action_dim=2, k=4, hidden=400, layers=1)
    linears = [m for m in encoder.module.trunk if isinstance(m, nn.Linear)]
    # input layer + `layers` hidden layers, each followed by SELU, then the two heads
    assert [(m.in_features, m.out_features) for m in linears] == [(8, 400), (400, 400)]
    assert sum(isinstance(m, nn.SELU) for m in encoder.module.trunk) == 2
    assert encoder.module.mean_head.out_features == encoder.module.logvar_head.out_features == 2
    assert (
        len([m for m in ActionEncoder(2, 4, layers=3).module.trunk if isinstance(m, nn.Linear)])
        == 4
    )


def test_sample_is_reparameterized_from_mean_and_logvar():
    encoder = ActionEncoder(action_dim=2, k=4)
    with torch.no_grad():
        encoder.module.logvar_head.weight.zero_()
        encoder.module.logvar_head.bias.fill_(math.log(4.0))  # sigma = 2
    td = _windows(1000)
    torch.manual_seed(0)
    encoder(td)
    torch.manual_seed(0)
    eps = torch.randn_like(td["latent_mean"])
    torch.testing.assert_close(td["latent_sample"], td["latent_mean"] + 2.0 * eps)
    # gradients reach both heads through the sample
    td["latent_sample"].sum().backward()
    assert encoder.module.mean_head.weight.grad.abs().sum() > 0
    assert encoder.module.logvar_head.bias.grad.abs().sum() > 0


def test_mean_map_is_a_flat_sequential_sharing_weights():
    encoder = ActionEncoder(action_dim=2, k=4)
    mean_map = encoder.mean_map()
    assert mean_map.in_keys == ["action_sequence"] and mean_map.out_keys == ["latent_mean"]
    net = mean_map.module
    assert type(net) is nn.Sequential
    assert isinstance(net[0], nn.Flatten) and isinstance(net[-1], nn.Linear)
    assert all(isinstance(m, (nn.Linear, nn.SELU)) for m in net[1:])
    td = _windows(7)
    expected = encoder(td.clone())["latent_mean"]
    torch.testing.assert_close(mean_map(td.clone())["latent_mean"], expected)
    with torch.no_grad():  # shared, not copied
        encoder.module.mean_head.bias.add_(1.0)
    torch.testing.assert_close(mean_map(td.clone())["latent_mean"], expected + 1.0)
    assert encoder.mean_map(out_key="mu").out_keys == ["mu"]


def test_predictor_concatenates_state_then_latent():
    predictor = DynamicsPredictor(state_dim=4, embed_dim=2, hidden=16)
    state, latent = torch.randn(5, 4), torch.randn(5, 2)
    td = predictor(TensorDict({"predictor_state": state, "latent_sample": latent}, [5]))
    assert td["predicted_delta"].shape == (5, 4)
    first = predictor.module[0]
    assert first.in_features == 6
    hidden = torch.selu(first(torch.cat([state, latent], -1)))
    expected = nn.Sequential(*list(predictor.module)[2:])(hidden)
    torch.testing.assert_close(td["predicted_delta"], expected)


def test_decoder_is_a_flat_sequential_into_the_action_box():
    decoder = ActionDecoder(action_dim=2, k=4, hidden=32, layers=1)
    net = decoder.module
    assert type(net) is nn.Sequential
    assert [type(m) for m in net] == [
        nn.Linear,
        nn.SELU,
        nn.Linear,
        nn.SELU,
        nn.Linear,
        nn.Tanh,
        nn.Unflatten,
    ]
    td = decoder(TensorDict({"latent_action": 50 * torch.randn(6, 3, 2)}, [6, 3]))
    actions = td["action_sequence"]
    assert actions.shape == (6, 3, 4, 2)
    assert actions.abs().max() <= 1.0
    other = ActionDecoder(2, 4, out_key="decoded_action_sequence")
    assert other.out_keys == ["decoded_action_sequence"]


def test_decoder_latent_stats_are_buffers_of_a_self_contained_state_dict():
    decoder = ActionDecoder(action_dim=2, k=4, hidden=32)
    assert not decoder.has_latent_stats  # NaN until set
    decoder.set_latent_stats(torch.tensor([1.0, -1.0]), torch.tensor([2.0, 0.5]), 3.5)
    assert decoder.has_latent_stats
    torch.testing.assert_close(
        decoder.whiten(torch.tensor([[3.0, 0.0]])), torch.tensor([[1.0, 2.0]])
    )
    state = decoder.state_dict()
    assert {"latent_mean", "latent_std", "max_embedding"} <= set(state)
    reloaded = ActionDecoder(action_dim=2, k=4, hidden=32)
    reloaded.load_state_dict(state)
    assert reloaded.max_embedding.item() == pytest.approx(3.5)
    td = TensorDict({"latent_action": torch.randn(5, 2)}, [5])
    torch.testing.assert_close(
        reloaded(td.clone())["action_sequence"], decoder(td)["action_sequence"]
    )


def test_mean_map_and_decoder_take_the_isometric_fast_path():
    encoder, decoder = ActionEncoder(2, 4, hidden=16), ActionDecoder(2, 4, hidden=16)
    assert IsometricLoss(encoder.mean_map()).uses_fast_path
    assert IsometricLoss(decoder).uses_fast_path
