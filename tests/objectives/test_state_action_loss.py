import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from dyne_torchrl.modules.state_action import StateActionDynE
from dyne_torchrl.objectives.state_action import (
    StateActionDynELoss,
    bernoulli_nll,
    gaussian_kl,
    sawtooth_kl_schedule,
)


def test_sawtooth_schedule_of_the_reference():
    values = {e: sawtooth_kl_schedule(e) for e in (1, 2, 50, 100, 101, 200, 201, 399, 400, 401)}
    assert values == {
        1: 0.0,
        2: 0.01,
        50: 0.49,
        100: 0.99,
        101: 0.0,
        200: 0.99,
        201: 0.0,
        399: 0.98,
        400: 1.0,
        401: 1.0,
    }
    assert sawtooth_kl_schedule(5, period=4, constant_after=8) == 0.0
    with pytest.raises(ValueError, match="from 1"):
        sawtooth_kl_schedule(0)


class _Fixed(nn.Module):
    """Fixed outputs: p = 0.75 everywhere, state mu = 1 (logvar 0), action logvar = log 2."""

    def forward(self, pixels, actions):
        batch = pixels.shape[0]
        logits = torch.full((batch, 6, 2, 2), math.log(3.0))
        return (
            logits,
            torch.ones(batch, 3),
            torch.zeros(batch, 3),
            torch.zeros(batch, 2),
            torch.full((batch, 2), math.log(2.0)),
        )


def _stub_model():
    out = ["predicted_frame_logits", "state_latent_mean", "state_latent_logvar"]
    out += ["latent_mean", "latent_logvar"]
    return TensorDictModule(_Fixed(), in_keys=["pixels", "action_sequence"], out_keys=out)


def test_loss_by_hand():
    # Input stacks of 4 frames 2x2 (48 elements); the last 2 frames of the target stack are
    # half 255 (y = 1), half 51 (y = 0.2); the first 2 frames (128) must not be read.
    target = torch.full((2, 12, 2, 2), 128, dtype=torch.uint8)
    target[:, 6:9] = 255
    target[:, 9:] = 51
    batch = TensorDict(
        {
            "pixels": torch.zeros(2, 12, 2, 2, dtype=torch.uint8),
            "action_sequence": torch.zeros(2, 4, 2),
            "target_pixels": target,
        },
        batch_size=[2],
    )
    loss = StateActionDynELoss(_stub_model(), state_kl=0.1, action_kl=0.2, kl_scale=0.5)
    out = loss(batch)
    p = 0.75
    bce_one, bce_fifth = -math.log(p), -(0.2 * math.log(p) + 0.8 * math.log(1 - p))
    per_window = (12 * bce_one + 12 * bce_fifth) / 48  # reference: / input elements
    torch.testing.assert_close(out["loss_reconstruction"], torch.tensor(2 * per_window))
    torch.testing.assert_close(out["bce"], torch.tensor((bce_one + bce_fifth) / 2))
    state_kl = 0.5 * 3  # 0.5 * sum(sigma^2 + mu^2 - 1 - log sigma^2) with mu = 1, sigma = 1
    action_kl = 0.5 * 2 * (2 - 1 - math.log(2))
    torch.testing.assert_close(out["state_kl"], torch.tensor(state_kl))
    torch.testing.assert_close(out["action_kl"], torch.tensor(action_kl))
    torch.testing.assert_close(out["loss_state_kl"], torch.tensor(0.5 * 0.1 * 2 * state_kl))
    torch.testing.assert_close(out["loss_action_kl"], torch.tensor(0.5 * 0.2 * 2 * action_kl))
    loss.kl_scale = 0.0  # the schedule's update, in place
    assert loss(batch)["loss_state_kl"] == 0
    assert "predicted_frame_logits" not in batch.keys()


def test_pure_terms_against_torch():
    logits, target = torch.randn(3, 6, 4, 4), torch.randint(0, 256, (3, 6, 4, 4)).to(torch.uint8)
    y = target.float() / 255
    expected = nn.functional.binary_cross_entropy(logits.sigmoid(), y, reduction="none")
    torch.testing.assert_close(bernoulli_nll(logits, target), expected.sum((1, 2, 3)))
    mean, logvar = torch.randn(5, 7), torch.randn(5, 7)
    q = torch.distributions.Normal(mean, (0.5 * logvar).exp())
    p = torch.distributions.Normal(torch.zeros(7), torch.ones(7))
    torch.testing.assert_close(
        gaussian_kl(mean, logvar), torch.distributions.kl_divergence(q, p).sum(-1)
    )


def test_loss_runs_on_the_model_and_backpropagates():
    model = StateActionDynE(action_dim=2, image_size=32, state_embed_dim=8, hidden=32)
    batch = TensorDict(
        {
            "pixels": torch.randint(0, 256, (4, 12, 32, 32)).to(torch.uint8),
            "action_sequence": torch.rand(4, 4, 2),
            "target_pixels": torch.randint(0, 256, (4, 12, 32, 32)).to(torch.uint8),
        },
        batch_size=[4],
    )
    loss = StateActionDynELoss(model)
    assert set(loss.in_keys) == {"pixels", "action_sequence", "target_pixels"}
    out = loss(batch)
    sum(v for k, v in out.items() if k.startswith("loss_")).backward()
    assert all(p.grad is not None for p in model.parameters())
