"""The DynE embedding objective (eq. 1-2, without the state encoder e_s)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from tensordict import NestedKey, TensorDict, TensorDictBase
from torchrl.objectives import LossModule

from dyne_torchrl.modules.action_embedding import ActionEncoder, DynamicsPredictor


def gaussian_kl(mean: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """``KL(N(mu, diag sigma^2) || N(0, I))`` per sample, summed over the last dimension (eq. 2)."""
    return 0.5 * (logvar.exp() + mean.pow(2) - 1.0 - logvar).sum(-1)


class DynELoss(LossModule):
    """DynE loss of eq. 1-2 for an action encoder e_a and a dynamics predictor f.

    With a Gaussian ``P(s' | s, z)`` of mean ``f(s, z)`` and a diagonal Gaussian ``e_a``, eq. 1-2
    become, per window,

    - prediction (eq. 1): ``||f(s, z) - Delta||^2 / state_dim``, where ``z ~ e_a(a_{1:k})`` is the
      reparameterized sample and ``Delta`` the whitened state change over the window; dividing
      by ``state_dim`` (as the reference does) makes the term comparable across tasks;
    - KL (eq. 2): ``alpha * KL(N(mu, sigma^2) || N(0, I))
      = alpha / 2 * sum_i (sigma_i^2 + mu_i^2 - 1 - log sigma_i^2)``.

    As in the reference, both terms are summed over the batch (``reduction="sum"``), not
    averaged; ``reduction="mean"`` averages them instead.

    Extra regularizers (e.g. :class:`~dyne_torchrl.objectives.isometric.IsometricLoss` on
    :meth:`ActionEncoder.mean_map`, eq. 8) compose by summing their ``loss_*`` entries with these.

    Args:
        action_encoder: e_a, writing the latent mean, log-variance and sample.
        dynamics_predictor: f, reading the state and the latent sample.
        alpha: KL weight (schedulable: ``loss.alpha = 1e-3`` updates it in place).
        reduction: ``"sum"`` (reference), ``"mean"`` or ``"none"`` over the batch.

    Returns (forward):
        a TensorDict with ``loss_prediction`` and ``loss_kl`` (weighted by ``alpha``), and the
        detached diagnostics ``prediction_mse`` (per-element squared error) and ``kl`` (mean KL
        per window, unweighted).
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys the loss reads.

        Attributes:
            target_delta: the whitened state change the predictor regresses on.
            latent_mean: the encoder's mean ``mu``.
            latent_logvar: the encoder's ``log sigma^2``.
            predicted_delta: the predictor's output ``f(s, z)``.
        """

        target_delta: NestedKey = "target_delta"
        latent_mean: NestedKey = "latent_mean"
        latent_logvar: NestedKey = "latent_logvar"
        predicted_delta: NestedKey = "predicted_delta"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys: ClassVar[list[str]] = ["loss_prediction", "loss_kl", "prediction_mse", "kl"]
    _schedulable_buffers = frozenset({"alpha"})

    action_encoder: ActionEncoder
    dynamics_predictor: DynamicsPredictor

    def __init__(
        self,
        action_encoder: ActionEncoder,
        dynamics_predictor: DynamicsPredictor,
        *,
        alpha: float = 1e-4,
        reduction: str = "sum",
    ) -> None:
        super().__init__()
        self.action_encoder = action_encoder
        self.dynamics_predictor = dynamics_predictor
        self.register_coeff_buffer("alpha", alpha)
        self.reduction = reduction

    @property
    def in_keys(self) -> list[NestedKey]:
        # What the data must provide: the encoder's input, the predictor's inputs that the
        # encoder does not produce, and the regression target.
        produced = set(self.action_encoder.out_keys)
        keys = [*self.action_encoder.in_keys]
        keys += [key for key in self.dynamics_predictor.in_keys if key not in produced]
        return [*keys, self.tensor_keys.target_delta]

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """Computes eq. 1-2 on a batch of windows."""
        # A shallow copy: the latents and predictions stay out of the caller's data.
        td = self.dynamics_predictor(self.action_encoder(tensordict.copy()))
        error = td.get(self.tensor_keys.predicted_delta) - td.get(self.tensor_keys.target_delta)
        prediction = error.pow(2).mean(-1)
        mean = td.get(self.tensor_keys.latent_mean)
        logvar = td.get(self.tensor_keys.latent_logvar)
        kl = gaussian_kl(mean, logvar)
        return TensorDict(
            {
                "loss_prediction": self._reduce_loss(prediction),
                "loss_kl": self.alpha * self._reduce_loss(kl),
                "prediction_mse": prediction.detach().mean(),
                "kl": kl.detach().mean(),
            }
        )
