"""The SA-DynE objective from pixels (SPEC §6): frame likelihood and two KL terms."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import torch
from tensordict import NestedKey, TensorDict, TensorDictBase
from torch.nn import functional as F
from torchrl.objectives import LossModule

from dyne_torchrl.modules.state_action import StateActionDynE, pixels_to_unit
from dyne_torchrl.objectives.dyne import gaussian_kl


def sawtooth_kl_schedule(epoch: int, period: int = 100, constant_after: int = 400) -> float:
    """The reference's KL annealing factor at the 1-based ``epoch``.

    A sawtooth (after Fu et al., 2019, cyclical annealing): ``((epoch - 1) mod period) / period``,
    i.e. 0 at epochs 1, 101, 201, 301 rising by ``1 / period`` an epoch to 0.99 at epochs 100,
    200, ...; 1 from epoch ``constant_after`` on. With the default 200 epochs the factor never
    reaches the constant phase.
    """
    if epoch < 1:
        raise ValueError(f"epochs are counted from 1, got {epoch}.")
    if epoch >= constant_after:
        return 1.0
    return ((epoch - 1) % period) / period


def bernoulli_nll(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy of images ``(*B, C, H, W)``, summed per sample.

    ``target`` is in [0, 1] (uint8 is scaled). Computed from logits, which is the reference's
    ``BCE(sigmoid(x), y)`` without the ``log >= -100`` clamp of ``F.binary_cross_entropy``.
    """
    return (
        F.binary_cross_entropy_with_logits(logits, pixels_to_unit(target), reduction="none")
        .flatten(-3)
        .sum(-1)
    )


class StateActionDynELoss(LossModule):
    """SA-DynE loss of DynE (eq. 1-2 with a state encoder, images as the predicted state).

    Per window:

    - reconstruction: the binary cross-entropy of the predicted last ``predicted_frames``
      frames of the stack at ``t + k``, summed over pixels and divided by the number of
      elements of the *input* stack (``3 * frame_stack * H * W``) -- the reference's normalizer,
      kept although the target has half as many elements;
    - ``kl_scale * state_kl * KL(e_s)`` and ``kl_scale * action_kl * KL(e_a)``, closed form
      against ``N(0, I)``; ``kl_scale`` is the sawtooth of :func:`sawtooth_kl_schedule`, set
      once an epoch (``loss.kl_scale = ...``).

    As in the reference all terms are summed over the batch (``reduction="sum"``).

    Args:
        model: the SA-DynE networks.
        state_kl, action_kl: KL weights (5e-7 each in DynE).
        kl_scale: the annealing factor (schedulable).
        reduction: ``"sum"`` (reference), ``"mean"`` or ``"none"`` over the batch.

    Returns (forward):
        ``loss_reconstruction``, ``loss_state_kl``, ``loss_action_kl``, and the detached
        diagnostics ``bce`` (mean per predicted pixel), ``state_kl`` and ``action_kl`` (mean KL
        per window, unweighted).
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys the loss reads.

        Attributes:
            pixels: the input stack (its size is the reconstruction's normalizer).
            target_pixels: the stack at ``t + k``; its last frames are the targets.
            predicted_frame_logits: the frame predictor's output.
            state_latent_mean, state_latent_logvar: e_s's Gaussian.
            action_latent_mean, action_latent_logvar: e_a's Gaussian.
        """

        pixels: NestedKey = "pixels"
        target_pixels: NestedKey = "target_pixels"
        predicted_frame_logits: NestedKey = "predicted_frame_logits"
        state_latent_mean: NestedKey = "state_latent_mean"
        state_latent_logvar: NestedKey = "state_latent_logvar"
        action_latent_mean: NestedKey = "latent_mean"
        action_latent_logvar: NestedKey = "latent_logvar"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys: ClassVar[list[str]] = [
        "loss_reconstruction",
        "loss_state_kl",
        "loss_action_kl",
        "bce",
        "state_kl",
        "action_kl",
    ]
    _schedulable_buffers = frozenset({"kl_scale"})

    model: StateActionDynE

    def __init__(
        self,
        model: StateActionDynE,
        *,
        state_kl: float = 5e-7,
        action_kl: float = 5e-7,
        kl_scale: float = 1.0,
        reduction: str = "sum",
    ) -> None:
        super().__init__()
        self.model = model
        self.register_coeff_buffer("state_kl", state_kl)
        self.register_coeff_buffer("action_kl", action_kl)
        self.register_coeff_buffer("kl_scale", kl_scale)
        self.reduction = reduction

    @property
    def in_keys(self) -> list[NestedKey]:
        return [*self.model.in_keys, self.tensor_keys.target_pixels]

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """Computes the SA-DynE loss on a batch of windows."""
        keys = self.tensor_keys
        # A shallow copy: the latents and predictions stay out of the caller's data.
        td = self.model(tensordict.copy())
        logits = td.get(keys.predicted_frame_logits)
        target = td.get(keys.target_pixels)[..., -logits.shape[-3] :, :, :]
        nll = bernoulli_nll(logits, target)
        reconstruction = nll / math.prod(td.get(keys.pixels).shape[-3:])
        state_kl = gaussian_kl(td.get(keys.state_latent_mean), td.get(keys.state_latent_logvar))
        action_kl = gaussian_kl(td.get(keys.action_latent_mean), td.get(keys.action_latent_logvar))
        return TensorDict(
            {
                "loss_reconstruction": self._reduce_loss(reconstruction),
                "loss_state_kl": self.kl_scale * self.state_kl * self._reduce_loss(state_kl),
                "loss_action_kl": self.kl_scale * self.action_kl * self._reduce_loss(action_kl),
                "bce": nll.detach().mean() / math.prod(logits.shape[-3:]),
                "state_kl": state_kl.detach().mean(),
                "action_kl": action_kl.detach().mean(),
            }
        )
