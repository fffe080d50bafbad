"""The DynE action-embedding networks: action encoder e_a, dynamics predictor f, action decoder d_a.

DynE (Whitney et al., ICLR 2020) embeds a sequence of k raw actions ``a_{1:k}`` into a latent
action ``z`` whose neighbourhoods have similar effects on the state (eq. 1-2), then learns a
decoder back to raw actions (eq. 3). The seed paper removes the state encoder e_s, so the
predictor sees the (whitened) physical state directly.

Every network is a :class:`~tensordict.nn.TensorDictModule` with declared keys. The maps the
isometric loss differentiates (eq. 6-13) -- the encoder's deterministic mean and the decoder --
are plain :class:`torch.nn.Sequential` stacks of ``Linear`` layers and elementwise activations
(with a leading ``Flatten`` / trailing ``Unflatten``), which lets that loss propagate tangents
layer by layer instead of going through ``torch.func``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import NestedKey
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import MLP

from dyne_torchrl.modules.latent_box import QUANTILE_RESOLUTION


def _selu_layers(
    in_features: int, out_features: int, hidden: int, n_hidden: int, activate_last: bool
) -> list[nn.Module]:
    # The layers of TorchRL's MLP, unpacked so that callers can splice them into one flat
    # nn.Sequential (the isometric loss's fast path does not look into nested containers).
    return list(
        MLP(
            in_features=in_features,
            out_features=out_features,
            num_cells=[hidden] * n_hidden,
            activation_class=nn.SELU,
            activate_last_layer=activate_last,
        )
    )


class _GaussianActionNet(nn.Module):
    """``a_{1:k} -> (mu, log sigma^2, z)`` with ``z = mu + sigma * eps`` (reparameterized)."""

    def __init__(self, action_dim: int, k: int, embed_dim: int, hidden: int, layers: int) -> None:
        super().__init__()
        # The reference applies SELU after the input layer and after each of the `layers`
        # hidden layers, then reads both heads off the same features.
        self.trunk = nn.Sequential(
            nn.Flatten(-2), *_selu_layers(k * action_dim, hidden, hidden, layers, True)
        )
        self.mean_head = nn.Linear(hidden, embed_dim)
        self.logvar_head = nn.Linear(hidden, embed_dim)

    def forward(
        self, action_sequence: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        features = self.trunk(action_sequence)
        mean = self.mean_head(features)
        logvar = self.logvar_head(features)
        sample = mean + torch.randn_like(mean) * (0.5 * logvar).exp()
        return mean, logvar, sample


class ActionEncoder(TensorDictModule):
    """Action encoder e_a of DynE (eq. 2): ``a_{1:k} -> N(mu, diag sigma^2)`` over latent actions.

    Reads ``in_key`` (default ``"action_sequence"``, shape ``(*B, k, action_dim)``) and writes
    ``out_keys`` = (mean ``mu``, log-variance ``log sigma^2``, reparameterized sample ``z``),
    each of shape ``(*B, embed_dim)``. The sample is always drawn, whatever the exploration
    type: the DynE loss needs it, and the deterministic map is :meth:`mean_map`.

    Args:
        action_dim: size of one raw action.
        k: number of actions per sequence (the reference's ``traj_len``).
        embed_dim: latent size; defaults to ``action_dim`` as in DynE; at most ``k * action_dim``
            (no compression).
        hidden: width of every hidden layer.
        layers: hidden layers after the input layer (the reference's ``--layers``).
    """

    def __init__(
        self,
        action_dim: int,
        k: int,
        embed_dim: int | None = None,
        hidden: int = 400,
        layers: int = 1,
        *,
        in_key: NestedKey = "action_sequence",
        out_keys: Sequence[NestedKey] = ("latent_mean", "latent_logvar", "latent_sample"),
    ) -> None:
        embed_dim = action_dim if embed_dim is None else embed_dim
        if not 1 <= embed_dim <= k * action_dim:
            raise ValueError(
                f"embed_dim={embed_dim} must be in [1, k x action_dim = {k * action_dim}]: a "
                f"latent of {k} actions of size {action_dim} needs no more numbers than they have"
            )
        super().__init__(
            _GaussianActionNet(action_dim, k, embed_dim, hidden, layers),
            in_keys=[in_key],
            out_keys=list(out_keys),
        )
        self.action_dim, self.k, self.embed_dim = action_dim, k, embed_dim

    def mean_map(self, out_key: NestedKey | None = None) -> TensorDictModule:
        """The deterministic map ``mu(a_{1:k})``, sharing this encoder's weights.

        Differentiating ``mu`` rather than the sample keeps the encoder-side isometric loss
        (eq. 8) free of reparameterization noise. The module is a flat ``nn.Sequential``
        ``Flatten(-2), Linear, SELU, ..., Linear`` with one in_key and one out_key (default: the
        encoder's mean key).
        """
        net = self.module
        return TensorDictModule(
            nn.Sequential(*net.trunk, net.mean_head),
            in_keys=list(self.in_keys),
            out_keys=[self.out_keys[0] if out_key is None else out_key],
        )


class DynamicsPredictor(TensorDictModule):
    """Dynamics predictor f(s, z) of DynE (eq. 1): the mean of ``P(s' | s, z)``.

    Reads ``in_keys`` = (state, latent action), concatenated in that order as in the reference,
    and writes the predicted whitened state change to ``out_key`` (default
    ``"predicted_delta"``, shape ``(*B, state_dim)``).

    Args:
        state_dim: size of the predictor's state (``qpos ++ qvel``).
        embed_dim: latent action size.
        hidden: width of every hidden layer.
        layers: hidden layers after the input layer.
    """

    def __init__(
        self,
        state_dim: int,
        embed_dim: int,
        hidden: int = 400,
        layers: int = 1,
        *,
        in_keys: Sequence[NestedKey] = ("predictor_state", "latent_sample"),
        out_key: NestedKey = "predicted_delta",
    ) -> None:
        # TorchRL's MLP concatenates several inputs along the last dimension.
        net = MLP(
            in_features=state_dim + embed_dim,
            out_features=state_dim,
            num_cells=[hidden] * (layers + 1),
            activation_class=nn.SELU,
        )
        super().__init__(net, in_keys=list(in_keys), out_keys=[out_key])
        self.state_dim, self.embed_dim = state_dim, embed_dim


class ActionDecoder(TensorDictModule):
    """Action decoder d_a of DynE (eq. 3): whitened latent ``w -> a_{1:k}`` in ``[-1, 1]``.

    Reads ``in_key`` (default ``"latent_action"``, shape ``(*B, embed_dim)``) and writes
    ``out_key`` (default ``"action_sequence"``, shape ``(*B, k, action_dim)``). The net is a flat
    ``nn.Sequential(Linear, SELU, ..., Linear, Tanh, Unflatten)``.

    The decoder works in the whitened latent space ``w = (z - mean) / std`` of the encoder's
    marginal, and ``max_embedding = max |w|`` bounds the high-level action box of the policy.
    These statistics are registered buffers, so a saved ``state_dict`` is self-contained. They
    are NaN until :meth:`set_latent_stats` (or ``load_state_dict``) fills them, so that a decoder
    used without them fails loudly instead of silently assuming a standard normal latent.
    ``latent_quantiles``, each dimension's quantiles of ``w`` for the per-dimension box
    (:mod:`dyne_torchrl.modules.latent_box`), is a buffer too but not part of the state dict, so
    that the state dicts of the decoders saved before it existed still load: the decoder
    artifact stores it apart (``embedding.artifact``).

    Args:
        action_dim: size of one raw action.
        k: number of actions per sequence.
        embed_dim: latent size; defaults to ``action_dim``.
        hidden: width of every hidden layer.
        layers: hidden layers after the input layer (the reference's ``--dec-layers``).
    """

    def __init__(
        self,
        action_dim: int,
        k: int,
        embed_dim: int | None = None,
        hidden: int = 400,
        layers: int = 1,
        *,
        in_key: NestedKey = "latent_action",
        out_key: NestedKey = "action_sequence",
    ) -> None:
        embed_dim = action_dim if embed_dim is None else embed_dim
        net = nn.Sequential(
            *_selu_layers(embed_dim, k * action_dim, hidden, layers + 1, False),
            nn.Tanh(),
            nn.Unflatten(-1, (k, action_dim)),
        )
        super().__init__(net, in_keys=[in_key], out_keys=[out_key])
        self.action_dim, self.k, self.embed_dim = action_dim, k, embed_dim
        self.register_buffer("latent_mean", torch.full((embed_dim,), float("nan")))
        self.register_buffer("latent_std", torch.full((embed_dim,), float("nan")))
        self.register_buffer("max_embedding", torch.tensor(float("nan")))
        quantiles = torch.full((QUANTILE_RESOLUTION + 1, embed_dim), float("nan"))
        self.register_buffer("latent_quantiles", quantiles, persistent=False)

    @property
    def has_latent_stats(self) -> bool:
        """Whether the latent statistics have been set."""
        return not bool(self.latent_std.isnan().any() or self.max_embedding.isnan())

    @property
    def has_latent_quantiles(self) -> bool:
        """Whether the quantiles of ``w`` have been set."""
        return not bool(self.latent_quantiles.isnan().any())

    def set_latent_stats(
        self,
        mean: torch.Tensor,
        std: torch.Tensor,
        max_embedding: torch.Tensor | float,
        quantiles: torch.Tensor | None = None,
    ) -> None:
        """Store the encoder's latent statistics (per-dimension mean and std, ``max |w|``) and,
        if given, the quantile table of ``w``
        (:func:`~dyne_torchrl.modules.latent_box.latent_quantiles`)."""
        self.latent_mean.copy_(mean)
        self.latent_std.copy_(std)
        self.max_embedding.copy_(torch.as_tensor(max_embedding))
        if quantiles is not None:
            self.latent_quantiles.copy_(quantiles)

    def whiten(self, latent: torch.Tensor) -> torch.Tensor:
        """Map an encoder latent ``z`` to the decoder's input space ``w = (z - mean) / std``."""
        return (latent - self.latent_mean) / self.latent_std
