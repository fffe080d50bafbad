"""The DynE action-decoder objective (eq. 3)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal

from tensordict import NestedKey, TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from torch.nn import functional as F
from torchrl.objectives import LossModule

from dyne_torchrl.modules.action_embedding import ActionDecoder


class DecoderLoss(LossModule):
    """Decoder loss of eq. 3: ``MSE(whiten(mu(d_a(w))), w) + eta * norm(d_a(w))``.

    ``w`` is a whitened latent action read from the input (the reference samples it from the
    encoder's marginal, i.e. whitened encoder means of data windows, not from N(0, I) as eq. 3
    writes). ``mu`` is the frozen encoder mean (:meth:`ActionEncoder.mean_map`) and ``whiten``
    uses the decoder's own latent statistics. The reconstruction is the mean squared error over
    batch and latent dimensions, as in the reference.

    The minimum-norm term picks one action sequence among those with the same effect:

    - ``norm="reference"`` (default): the sum over batch and time of the per-step L2 norm
      ``||a_t||`` (not squared, not averaged), as the reference computes it;
    - ``norm="squared"``: eq. 3 literally, ``E_w ||d_a(w)||^2`` (batch mean of the squared norm
      of the whole sequence).

    Extra regularizers (e.g. :class:`~dyne_torchrl.objectives.isometric.IsometricLoss` on the
    decoder, eq. 10) compose by summing their ``loss_*`` entries with these.

    Args:
        action_decoder: d_a, with its latent statistics set.
        encoder_mean: the encoder mean map, one in_key (action sequence) and one out_key. It is
            frozen in place (``requires_grad_(False)``): eq. 3 trains the decoder only.
        eta: weight of the norm term (schedulable buffer).
        norm: ``"reference"`` or ``"squared"``.
        reuse_decoded: read ``d_a(w)`` from the input at the decoder's out_key when it is there
            (written with its graph by a loss computed first on the same batch, e.g.
            ``IsometricLoss(decoder, write_output=True)``) instead of decoding again.

    Returns (forward):
        a TensorDict with ``loss_reconstruction`` and ``loss_norm`` (weighted by ``eta``), and
        the detached diagnostics ``latent_error`` (mean ``|whiten(mu(d_a(w))) - w|``) and
        ``action_norm`` (mean per-step L2 norm of the decoded actions).
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys the loss reads.

        Attributes:
            latent_action: the whitened latent ``w``, input of the decoder and target of the
                reconstruction.
        """

        latent_action: NestedKey = "latent_action"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys: ClassVar[list[str]] = [
        "loss_reconstruction",
        "loss_norm",
        "latent_error",
        "action_norm",
    ]
    _schedulable_buffers = frozenset({"eta"})

    action_decoder: ActionDecoder
    encoder_mean: TensorDictModule

    def __init__(
        self,
        action_decoder: ActionDecoder,
        encoder_mean: TensorDictModule,
        *,
        eta: float = 1e-4,
        norm: Literal["reference", "squared"] = "reference",
        reuse_decoded: bool = False,
    ) -> None:
        if norm not in ("reference", "squared"):
            raise ValueError(f"norm must be 'reference' or 'squared', got {norm!r}.")
        if not action_decoder.has_latent_stats:
            raise ValueError(
                "The decoder has no latent statistics: call action_decoder.set_latent_stats(...) "
                "with the encoder's marginal mean, std and max |w| first."
            )
        if len(encoder_mean.in_keys) != 1 or len(encoder_mean.out_keys) != 1:
            raise ValueError(
                "encoder_mean must map one in_key to one out_key (see ActionEncoder.mean_map), "
                f"got in_keys={encoder_mean.in_keys}, out_keys={encoder_mean.out_keys}."
            )
        super().__init__()
        self.action_decoder = action_decoder
        self.encoder_mean = encoder_mean.requires_grad_(False)
        self.register_coeff_buffer("eta", eta)
        self.norm = norm
        self.reuse_decoded = reuse_decoded

    @property
    def in_keys(self) -> list[NestedKey]:
        return list(dict.fromkeys([self.tensor_keys.latent_action, *self.action_decoder.in_keys]))

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """Computes eq. 3 on a batch of whitened latents."""
        latent = tensordict.get(self.tensor_keys.latent_action)
        # Decode and re-encode in a tensordict of our own, so the caller's data is untouched
        # whatever keys the decoder writes.
        decoded_key = self.action_decoder.out_keys[0]
        decoded = tensordict.get(decoded_key, None) if self.reuse_decoded else None
        td = tensordict.select(*self.action_decoder.in_keys)
        if decoded is None:
            decoded = self.action_decoder(td).get(decoded_key)
        td.set(self.encoder_mean.in_keys[0], decoded)
        reencoded = self.action_decoder.whiten(
            self.encoder_mean(td).get(self.encoder_mean.out_keys[0])
        )
        step_norm = decoded.norm(dim=-1)
        if self.norm == "reference":
            norm = step_norm.sum()
        else:
            norm = decoded.pow(2).flatten(-2).sum(-1).mean()
        return TensorDict(
            {
                "loss_reconstruction": F.mse_loss(reencoded, latent),
                "loss_norm": self.eta * norm,
                "latent_error": (reencoded - latent).detach().abs().mean(),
                "action_norm": step_norm.detach().mean(),
            }
        )
