"""The state-action DynE networks from pixels (SA-DynE, SPEC §6): e_s, e_a and frame decoders.

DynE (Whitney et al., ICLR 2020) learns, next to the action encoder e_a of eq. 2, a state encoder
e_s that maps a stack of frames to a Gaussian over a state embedding ``z_s``; a predictor turns
``(z_s, z_a)`` into the last frames of the stack ``k`` steps later (eq. 1 with images). TD3 then
runs on the frozen mean of e_s (:class:`~dyne_torchrl.envs.state_encoder.StateEncoderTransform`).

The layer shapes are the reference's for 64x64 frames; other sizes divisible by 16 change only
the kernel of the layer between the 256-channel map and the 400-d features (``size // 16``), so
that small images can be used in tests.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import torch
from tensordict import NestedKey
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn

from dyne_torchrl.modules.action_embedding import ActionEncoder

#: Channels of the convolution stack of e_s, and (reversed) of the frame decoders.
CONV_CHANNELS = (32, 64, 128, 256)


def pixels_to_unit(pixels: torch.Tensor) -> torch.Tensor:
    """uint8 pixels to float in [0, 1]; floating-point input is taken as already in [0, 1]."""
    if pixels.dtype == torch.uint8:
        return pixels.float().div_(255.0)
    return pixels


def _bottleneck_kernel(image_size: int) -> int:
    if image_size < 16 or image_size % 16:
        raise ValueError(f"image_size must be a multiple of 16, got {image_size}.")
    return image_size // 16


class ConvTrunk(nn.Sequential):
    """e_s's convolution stack: a frame stack ``(*B, C, H, W)`` to features ``(*B, hidden)``.

    uint8 input is scaled to [0, 1]. Layers (reference): BatchNorm of the input, four 4x4 stride-2
    convolutions with 32, 64, 128, 256 channels (ReLU, BatchNorm after all but the first), then a
    ``image_size // 16`` convolution to ``hidden`` features (ReLU). ``batch_norm=False`` drops the
    BatchNorm layers (for networks trained by RL losses; see
    :class:`~dyne_torchrl.modules.agents.PixelEncoder`).
    """

    def __init__(
        self, channels: int, image_size: int, hidden: int, batch_norm: bool = True
    ) -> None:
        layers: list[nn.Module] = [nn.BatchNorm2d(channels)] if batch_norm else []
        in_channels = channels
        for i, out_channels in enumerate(CONV_CHANNELS):
            layers.append(nn.Conv2d(in_channels, out_channels, 4, 2, 1))
            # The reference normalizes the input, not the first convolution's output.
            if batch_norm and i > 0:
                layers.append(nn.BatchNorm2d(out_channels))
            layers.append(nn.ReLU())
            in_channels = out_channels
        layers += [
            nn.Conv2d(in_channels, hidden, _bottleneck_kernel(image_size)),
            nn.ReLU(),
            nn.Flatten(-3),
        ]
        super().__init__(*layers)

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        batch = pixels.shape[:-3]
        images = pixels_to_unit(pixels).reshape(-1, *pixels.shape[-3:])
        return super().forward(images).reshape(*batch, -1)


class _GaussianStateNet(nn.Module):
    """A frame stack ``(*B, C, H, W)`` to ``(mu, log sigma^2, z)`` of the state embedding."""

    def __init__(self, channels: int, image_size: int, embed_dim: int, hidden: int) -> None:
        super().__init__()
        self.trunk = ConvTrunk(channels, image_size, hidden)
        self.mean_head = nn.Linear(hidden, embed_dim)
        self.logvar_head = nn.Linear(hidden, embed_dim)

    def features(self, pixels: torch.Tensor) -> torch.Tensor:
        return self.trunk(pixels)

    def forward(self, pixels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        features = self.features(pixels)
        mean = self.mean_head(features)
        logvar = self.logvar_head(features)
        sample = mean + torch.randn_like(mean) * (0.5 * logvar).exp()
        return mean, logvar, sample


class _StateMean(nn.Module):
    """The deterministic map ``mu(pixels)`` of a :class:`_GaussianStateNet` (shared weights)."""

    def __init__(self, net: _GaussianStateNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        return self.net.mean_head(self.net.features(pixels))


class StateEncoder(TensorDictModule):
    """State encoder e_s of DynE: a stack of frames ``-> N(mu, diag sigma^2)`` over ``z_s``.

    Reads ``in_key`` (default ``"pixels"``: ``(*B, 3 * frame_stack, H, W)``, uint8 scaled to
    [0, 1], or float already in [0, 1]) and writes ``out_keys`` = (mean, log-variance,
    reparameterized sample), each ``(*B, embed_dim)``.

    Layers (reference): the :class:`ConvTrunk` to ``hidden`` features, then linear heads for
    ``mu`` and ``log sigma^2``.

    Args:
        frame_stack: RGB frames per stack.
        image_size: height and width of a frame (a multiple of 16).
        embed_dim: size of the state embedding (100 in DynE).
        hidden: features before the heads.
    """

    def __init__(
        self,
        frame_stack: int = 4,
        image_size: int = 64,
        embed_dim: int = 100,
        hidden: int = 400,
        *,
        in_key: NestedKey = "pixels",
        out_keys: Sequence[NestedKey] = (
            "state_latent_mean",
            "state_latent_logvar",
            "state_latent_sample",
        ),
    ) -> None:
        super().__init__(
            _GaussianStateNet(3 * frame_stack, image_size, embed_dim, hidden),
            in_keys=[in_key],
            out_keys=list(out_keys),
        )
        self.frame_stack, self.image_size, self.embed_dim = frame_stack, image_size, embed_dim

    def mean_map(self, out_key: NestedKey | None = None) -> TensorDictModule:
        """The deterministic map ``mu(pixels)``, sharing this encoder's weights.

        Its ``module`` is a plain tensor-to-tensor ``nn.Module`` (any leading batch dims).
        """
        return TensorDictModule(
            _StateMean(self.module),
            in_keys=list(self.in_keys),
            out_keys=[self.out_keys[0] if out_key is None else out_key],
        )


class _FrameDecoder(nn.Module):
    """``(z_s, z_a) -> `` logits of one RGB frame ``(*B, 3, H, W)``.

    As in the reference, ``z_a`` is tiled ``state_dim // (2 * action_dim)`` times before the
    concatenation, so that the 2-d latent action is not drowned by the 100-d state embedding.
    """

    def __init__(self, state_dim: int, action_dim: int, image_size: int, hidden: int) -> None:
        super().__init__()
        self.action_repeat = max(1, state_dim // (2 * action_dim))
        self.lins = nn.Sequential(
            nn.Linear(state_dim + self.action_repeat * action_dim, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Unflatten(-1, (hidden, 1, 1)),
        )
        channels = CONV_CHANNELS[::-1]
        layers: list[nn.Module] = [
            nn.ConvTranspose2d(hidden, channels[0], _bottleneck_kernel(image_size)),
            nn.BatchNorm2d(channels[0]),
            nn.ReLU(),
        ]
        for in_channels, out_channels in itertools.pairwise(channels):
            layers += [
                nn.ConvTranspose2d(in_channels, out_channels, 4, 2, 1),
                nn.BatchNorm2d(out_channels),
                nn.ReLU(),
            ]
        # Logits: the sigmoid is part of the loss (binary cross-entropy with logits).
        layers.append(nn.ConvTranspose2d(channels[-1], 3, 4, 2, 1))
        self.generator = nn.Sequential(*layers)

    def forward(self, state_latent: torch.Tensor, action_latent: torch.Tensor) -> torch.Tensor:
        batch = state_latent.shape[:-1]
        repeats = [1] * (action_latent.dim() - 1) + [self.action_repeat]
        inputs = torch.cat([state_latent, action_latent.repeat(*repeats)], -1)
        frames = self.generator(self.lins(inputs.reshape(-1, inputs.shape[-1])))
        return frames.reshape(*batch, *frames.shape[-3:])


class _FramesDecoder(nn.Module):
    """One :class:`_FrameDecoder` per predicted frame, concatenated on the channel axis."""

    def __init__(
        self, frames: int, state_dim: int, action_dim: int, image_size: int, hidden: int
    ) -> None:
        super().__init__()
        self.decoders = nn.ModuleList(
            _FrameDecoder(state_dim, action_dim, image_size, hidden) for _ in range(frames)
        )

    def forward(self, state_latent: torch.Tensor, action_latent: torch.Tensor) -> torch.Tensor:
        return torch.cat([d(state_latent, action_latent) for d in self.decoders], dim=-3)


class FramePredictor(TensorDictModule):
    """The image predictor of SA-DynE: ``(z_s, z_a) ->`` the last frames of the stack at t+k.

    Reads ``in_keys`` = (state sample, action sample) and writes ``out_key`` (default
    ``"predicted_frame_logits"``, ``(*B, 3 * frames, H, W)``): Bernoulli logits of the pixel
    intensities in [0, 1] of the last ``frames`` frames, oldest first (``sigmoid`` gives the
    predicted images). Each frame has its own deconvolution decoder (two in the reference):
    two linear layers of ``hidden`` units (ReLU), a transposed convolution to a 4x4 map with
    256 channels, then four 4x4 stride-2 transposed convolutions (128, 64, 32, 3 channels;
    BatchNorm and ReLU between them).
    """

    def __init__(
        self,
        state_dim: int = 100,
        action_dim: int = 2,
        image_size: int = 64,
        frames: int = 2,
        hidden: int = 400,
        *,
        in_keys: Sequence[NestedKey] = ("state_latent_sample", "latent_sample"),
        out_key: NestedKey = "predicted_frame_logits",
    ) -> None:
        super().__init__(
            _FramesDecoder(frames, state_dim, action_dim, image_size, hidden),
            in_keys=list(in_keys),
            out_keys=[out_key],
        )
        self.frames = frames


class StateActionDynE(TensorDictSequential):
    """SA-DynE from pixels: e_s and e_a, then the frame predictor on their samples (SPEC §6).

    Reads ``"pixels"`` (the stack at t) and ``"action_sequence"`` (``a_t .. a_{t+k-1}``); writes
    the state and action latents (mean, log-variance, sample) and ``"predicted_frame_logits"``.
    The action encoder is the state-based DynE's :class:`ActionEncoder`, so its latent keys,
    :meth:`ActionEncoder.mean_map` and the action decoder stage work unchanged.

    Args:
        action_dim: size of one raw action.
        k: actions per window.
        frame_stack: RGB frames per observation stack.
        image_size: frame height and width (a multiple of 16).
        state_embed_dim: size of ``z_s`` (100 in DynE).
        action_embed_dim: size of ``z_a`` (defaults to ``action_dim``).
        hidden: width of e_a, of e_s's features and of the decoders' linear layers.
        layers: hidden layers of e_a after its input layer.
        predicted_frames: frames predicted at the end of the stack at t+k (2 in DynE).
    """

    def __init__(
        self,
        action_dim: int,
        k: int = 4,
        frame_stack: int = 4,
        image_size: int = 64,
        state_embed_dim: int = 100,
        action_embed_dim: int | None = None,
        hidden: int = 400,
        layers: int = 1,
        predicted_frames: int = 2,
    ) -> None:
        if not 1 <= predicted_frames <= frame_stack:
            raise ValueError(f"predicted_frames must lie in [1, {frame_stack}].")
        state_encoder = StateEncoder(frame_stack, image_size, state_embed_dim, hidden)
        action_encoder = ActionEncoder(action_dim, k, action_embed_dim, hidden, layers)
        predictor = FramePredictor(
            state_embed_dim,
            action_encoder.embed_dim,
            image_size,
            predicted_frames,
            hidden,
            in_keys=(state_encoder.out_keys[2], action_encoder.out_keys[2]),
        )
        super().__init__(state_encoder, action_encoder, predictor)

    @property
    def state_encoder(self) -> StateEncoder:
        return self.module[0]

    @property
    def action_encoder(self) -> ActionEncoder:
        return self.module[1]

    @property
    def frame_predictor(self) -> FramePredictor:
        return self.module[2]

    def predict_from_means(self, tensordict):
        """Encodes and predicts with ``z_s = mu_s``, ``z_a = mu_a`` (no sampling noise).

        Writes the same entries as ``forward``, the samples replaced by the means; used to
        render reconstructions.
        """
        td = self.action_encoder(self.state_encoder(tensordict))
        for encoder in (self.state_encoder, self.action_encoder):
            td.set(encoder.out_keys[2], td.get(encoder.out_keys[0]))
        return self.frame_predictor(td)
