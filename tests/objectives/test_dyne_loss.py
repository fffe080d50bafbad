import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import distributions as D

from dyne_torchrl.modules.action_embedding import ActionEncoder, DynamicsPredictor
from dyne_torchrl.objectives.dyne import DynELoss


class _Fixed(torch.nn.Module):
    """Returns fixed tensors whatever the input: lets a test pick mu, log sigma^2 and f(s, z)."""

    def __init__(self, *values):
        super().__init__()
        self.values = values

    def forward(self, *inputs):
        return self.values if len(self.values) > 1 else self.values[0]


def _fixed_loss(mean, logvar, prediction, **kwargs):
    encoder = TensorDictModule(
        _Fixed(mean, logvar, mean),
        in_keys=["action_sequence"],
        out_keys=["latent_mean", "latent_logvar", "latent_sample"],
    )
    predictor = TensorDictModule(
        _Fixed(prediction),
        in_keys=["predictor_state", "latent_sample"],
        out_keys=["predicted_delta"],
    )
    return DynELoss(encoder, predictor, **kwargs)


def _batch(target):
    batch = target.shape[0]
    return TensorDict(
        {
            "action_sequence": torch.zeros(batch, 4, 2),
            "predictor_state": torch.zeros(batch, target.shape[1]),
            "target_delta": target,
        },
        [batch],
    )


def test_hand_computed_values():
    prediction = torch.tensor([[1.0, 2.0], [0.0, 0.0]])
    target = torch.tensor([[0.0, 0.0], [1.0, 1.0]])
    mean = torch.tensor([[0.0, 0.0], [1.0, 0.0]])
    logvar = torch.tensor([[0.0, 0.0], [math.log(2.0), 0.0]])
    loss = _fixed_loss(mean, logvar, prediction, alpha=0.1)
    out = loss(_batch(target))
    # squared error / state_dim per window: (1 + 4) / 2 and (1 + 1) / 2, summed over the batch
    assert out["loss_prediction"].item() == pytest.approx(3.5)
    # KL per window: 0 and 1/2 (2 + 1 - 1 - log 2), summed, times alpha
    kl = 0.5 * (2.0 - math.log(2.0))
    assert out["loss_kl"].item() == pytest.approx(0.1 * kl)
    assert out["prediction_mse"].item() == pytest.approx(3.5 / 2)
    assert out["kl"].item() == pytest.approx(kl / 2)
    mean_out = _fixed_loss(mean, logvar, prediction, alpha=0.1, reduction="mean")(_batch(target))
    assert mean_out["loss_prediction"].item() == pytest.approx(3.5 / 2)


def test_kl_matches_the_closed_form_of_torch_distributions():
    torch.manual_seed(0)
    mean, logvar = torch.randn(64, 3), torch.randn(64, 3)
    loss = _fixed_loss(mean, logvar, torch.zeros(64, 5), alpha=1.0)
    expected = D.kl_divergence(D.Normal(mean, (0.5 * logvar).exp()), D.Normal(0.0, 1.0)).sum()
    assert loss(_batch(torch.zeros(64, 5)))["loss_kl"].item() == pytest.approx(
        expected.item(), rel=1e-5
    )


def test_alpha_is_schedulable_and_defaults_to_the_reference():
    loss = _fixed_loss(torch.ones(2, 2), torch.zeros(2, 2), torch.zeros(2, 2))
    assert loss.alpha.item() == pytest.approx(1e-4)
    loss.alpha = 0.5
    assert loss(_batch(torch.zeros(2, 2)))["loss_kl"].item() == pytest.approx(0.5 * 2 * 1.0)


def test_real_modules_get_gradients_and_the_input_is_left_alone():
    encoder = ActionEncoder(action_dim=2, k=4, hidden=32)
    predictor = DynamicsPredictor(state_dim=3, embed_dim=2, hidden=32)
    loss = DynELoss(encoder, predictor)
    assert set(loss.in_keys) == {"action_sequence", "predictor_state", "target_delta"}
    batch = TensorDict(
        {
            "action_sequence": torch.rand(16, 4, 2),
            "predictor_state": torch.randn(16, 3),
            "target_delta": torch.randn(16, 3),
        },
        [16],
    )
    out = loss(batch)
    assert set(out.keys()) == set(loss.out_keys)
    assert set(batch.keys()) == {"action_sequence", "predictor_state", "target_delta"}
    sum(v for k, v in out.items() if k.startswith("loss_")).backward()
    for module in (encoder, predictor):
        assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in module.parameters())
    assert not out["kl"].requires_grad and not out["prediction_mse"].requires_grad


def test_target_key_is_configurable():
    loss = _fixed_loss(torch.zeros(1, 2), torch.zeros(1, 2), torch.ones(1, 2))
    loss.set_keys(target_delta="delta")
    batch = _batch(torch.zeros(1, 2)).rename_key_("target_delta", "delta")
    assert "delta" in loss.in_keys
    assert loss(batch)["loss_prediction"].item() == pytest.approx(1.0)
