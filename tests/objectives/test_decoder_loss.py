import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from dyne_torchrl.modules.action_embedding import ActionDecoder, ActionEncoder
from dyne_torchrl.objectives.decoder import DecoderLoss

# The decoder below outputs this sequence (k = 2 steps of 2-d actions) for every latent:
# step norms 1.0 and 0.5, squared norm 0.36 + 0.64 + 0 + 0.25 = 1.25.
SEQUENCE = torch.tensor([[0.6, 0.8], [0.0, 0.5]])


def _constant_decoder():
    decoder = ActionDecoder(action_dim=2, k=2, hidden=8)
    with torch.no_grad():
        last = decoder.module[-3]
        last.weight.zero_()
        last.bias.copy_(torch.atanh(SEQUENCE.flatten()))
    decoder.set_latent_stats(torch.tensor([0.1, 0.3]), torch.tensor([0.5, 2.0]), 2.0)
    return decoder


def _sum_encoder():
    # mu(a) = a_1 + a_2 (per action coordinate): mu(SEQUENCE) = (0.6, 1.3)
    linear = nn.Linear(4, 2, bias=False)
    with torch.no_grad():
        linear.weight.copy_(torch.tensor([[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0]]))
    return TensorDictModule(
        nn.Sequential(nn.Flatten(-2), linear), in_keys=["action_sequence"], out_keys=["latent_mean"]
    )


def _latents():
    return TensorDict({"latent_action": torch.tensor([[1.0, 0.5], [0.0, 0.0]])}, [2])


@pytest.mark.parametrize(("norm", "expected_norm"), [("reference", 2 * 1.5), ("squared", 1.25)])
def test_hand_computed_values(norm, expected_norm):
    loss = DecoderLoss(_constant_decoder(), _sum_encoder(), eta=0.1, norm=norm)
    out = loss(_latents())
    # whiten(mu(d(w))) = ((0.6, 1.3) - (0.1, 0.3)) / (0.5, 2) = (1, 0.5) for both latents
    assert out["loss_reconstruction"].item() == pytest.approx((1.0 + 0.25) / 4, abs=1e-6)
    assert out["loss_norm"].item() == pytest.approx(0.1 * expected_norm, rel=1e-5)
    assert out["latent_error"].item() == pytest.approx(1.5 / 4, abs=1e-6)
    assert out["action_norm"].item() == pytest.approx(0.75, rel=1e-5)


def test_only_the_decoder_learns_and_the_input_is_left_alone():
    encoder = ActionEncoder(action_dim=2, k=4, hidden=16)
    decoder = ActionDecoder(action_dim=2, k=4, hidden=16)
    decoder.set_latent_stats(torch.zeros(2), torch.ones(2), 3.0)
    loss = DecoderLoss(decoder, encoder.mean_map())
    assert loss.in_keys == ["latent_action"]
    assert loss.eta.item() == pytest.approx(1e-4)
    batch = TensorDict({"latent_action": torch.randn(8, 2)}, [8])
    out = loss(batch)
    assert list(batch.keys()) == ["latent_action"]
    sum(v for k, v in out.items() if k.startswith("loss_")).backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in decoder.parameters())
    assert all(not p.requires_grad and p.grad is None for p in loss.encoder_mean.parameters())


def test_eta_is_schedulable():
    loss = DecoderLoss(_constant_decoder(), _sum_encoder(), eta=0.1)
    loss.eta = 1.0
    assert loss(_latents())["loss_norm"].item() == pytest.approx(3.0, rel=1e-5)


def test_invalid_settings_are_refused():
    with pytest.raises(ValueError, match="latent statistics"):
        DecoderLoss(ActionDecoder(2, 2, hidden=8), _sum_encoder())
    with pytest.raises(ValueError, match="norm"):
        DecoderLoss(_constant_decoder(), _sum_encoder(), norm="l1")
    two_outputs = ActionEncoder(2, 2, hidden=8)
    with pytest.raises(ValueError, match="one out_key"):
        DecoderLoss(_constant_decoder(), two_outputs)
    assert math.isnan(ActionDecoder(2, 2).max_embedding.item())


def test_reusing_the_isometric_pass_output_changes_nothing():
    """IsometricLoss(write_output=True) then DecoderLoss(reuse_decoded=True): same losses and
    gradients as decoding twice, with one decoder pass fewer."""
    from dyne_torchrl.objectives.isometric import IsometricLoss

    torch.manual_seed(0)
    encoder = ActionEncoder(2, 4, hidden=16)
    decoder = ActionDecoder(2, 4, hidden=16)
    decoder.set_latent_stats(torch.zeros(2), torch.ones(2), 2.0)
    latents = torch.randn(32, 2)
    results = []
    for reuse in (False, True):
        iso = IsometricLoss(decoder, kind="iso", coeff=0.1, write_output=reuse)
        recon = DecoderLoss(decoder, encoder.mean_map(), reuse_decoded=reuse)
        batch = TensorDict({"latent_action": latents}, [32])
        losses = iso(batch).update(recon(batch))
        decoder.zero_grad()
        sum(v for k, v in losses.items() if k.startswith("loss_")).backward()
        results.append((losses.detach(), [p.grad.clone() for p in decoder.parameters()]))
    (plain, plain_grads), (reused, reused_grads) = results
    for key in ("loss_iso", "loss_reconstruction", "loss_norm"):
        torch.testing.assert_close(plain[key], reused[key])
    for a, b in zip(plain_grads, reused_grads, strict=True):
        torch.testing.assert_close(a, b)
