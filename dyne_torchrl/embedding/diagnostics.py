"""The geometry of a trained action encoder or decoder: does isometric regularization act?

Every encoder and decoder artifact records these figures (``geometry.json``), and the scripts log
them under ``embedding/``. They are what a returns curve cannot show: how far each map is from an
isometry (eq. 11-13, :func:`~dyne_torchrl.objectives.distortion.geometry_summary`), where the
regularizer is evaluated in training (``data``: the encoder's latents of data windows) and where
the TD3 actor queries it (``box``: uniform in the latent box ``[-max_e, max_e]^d``), what the
regularizer cost (latent error of eq. 3, action norm) and how far the regularized decoder moved
from the one trained with ``nu = 0`` on the same encoder (``delta_action_*``).

The samples are fixed (the first windows of the dataset, a seeded box sample), so two maps of the
same task are measured at the same points.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import Tensor

from dyne_torchrl.modules.action_embedding import ActionDecoder
from dyne_torchrl.objectives.distortion import (
    geometry_summary,
)
from dyne_torchrl.objectives.jacobian import jacobian, linear_stack, linear_stack_jacobian

#: Points of each sample (data windows, box points).
SAMPLE_SIZE = 4096
#: Seed of the box sample, the same for every map.
BOX_SEED = 0


def map_jacobian(map_module: TensorDictModule, points: Tensor) -> tuple[Tensor, Tensor]:
    """``(f(x), J)`` of a one-in, one-out TensorDictModule at flat points ``(N, dim X)``.

    The point shape is the module's own (``(k, action_dim)`` for the encoder mean, flattened by
    its leading ``Flatten``): plain Linear stacks are propagated by hand, anything else goes
    through ``torch.func``.
    """
    layers = linear_stack(map_module.module)
    if layers is not None:
        n_out = [layer for layer in layers if isinstance(layer, torch.nn.Linear)][-1].out_features
        return linear_stack_jacobian(layers, points, reverse=n_out < points.shape[-1])
    return jacobian(lambda point: map_module.module(point.unsqueeze(0)).reshape(-1), points)


def box_sample(
    dim: int, bound: float | Tensor, device: torch.device, center: Tensor | None = None
) -> Tensor:
    """The fixed sample of ``[-bound, bound]^dim`` (``SAMPLE_SIZE`` points, seed ``BOX_SEED``),
    shifted by ``center`` when given (a :class:`~dyne_torchrl.modules.latent_box.LatentBox`'s
    ``half_width`` and ``center``: the same unit points in every box)."""
    generator = torch.Generator().manual_seed(BOX_SEED)
    unit = 2 * torch.rand(SAMPLE_SIZE, dim, generator=generator) - 1
    points = unit * torch.as_tensor(bound, dtype=unit.dtype)
    return (points if center is None else points + center.to(unit.dtype)).to(device)


def map_figures(map_module: TensorDictModule, samples: dict[str, Tensor], **metrics) -> dict:
    """``<where>/<figure>``: :func:`geometry_summary` of the map at each named sample."""
    figures = {}
    for where, points in samples.items():
        _, J = map_jacobian(map_module, points)
        summary = geometry_summary(J, **metrics)
        figures.update({f"{where}/{name}": value for name, value in summary.items()})
    return figures


@torch.no_grad()
def encoder_geometry(
    encoder_mean: TensorDictModule, action_sequences: Tensor, bound: float = 1.0
) -> dict[str, float]:
    """Geometry of the encoder mean ``mu`` (eq. 8's map, in raw latent ``z``).

    Args:
        encoder_mean: ``mu`` of e_a (:meth:`ActionEncoder.mean_map`).
        action_sequences: data windows' actions ``(N, k, action_dim)``; the first
            ``SAMPLE_SIZE`` are used.
        bound: half-width of the action box (1 for the reachers).
    """
    data = action_sequences[:SAMPLE_SIZE].flatten(1)
    samples = {"data": data, "box": box_sample(data.shape[-1], bound, data.device)}
    # The Jacobian of a Flatten-led stack is taken on flat points; torch.func sees the shape.
    return map_figures(encoder_mean, samples)


@torch.no_grad()
def decoder_geometry(
    decoder: ActionDecoder,
    encoder_mean: TensorDictModule,
    action_sequences: Tensor,
    reference: ActionDecoder | None = None,
    metric_in: Tensor | None = None,
) -> dict[str, float]:
    """Geometry of the decoder ``d_a`` (eq. 10's map), on data latents and on the actor's box.

    Args:
        decoder: d_a with its latent statistics.
        encoder_mean: the encoder mean it was trained against.
        action_sequences: data windows' actions ``(N, k, action_dim)``; the first
            ``SAMPLE_SIZE`` are encoded and whitened into the data latents.
        reference: the decoder trained with ``nu_d = 0`` on the same encoder; adds
            ``delta_action_mean`` / ``delta_action_max``, the mean and max of ``|d(w) - d_0(w)|``
            over the box sample and every action component.
        metric_in: ``G`` on the decoder's input ``w`` (None: identity, the whitened metric).

    Returns:
        ``data/*`` and ``box/*`` of :func:`geometry_summary`, ``latent_error`` (mean
        ``|whiten(mu(d(w))) - w|`` on the data latents), ``action_norm`` (mean per-step L2 norm
        of the decoded data latents) and, with ``reference``, the two ``delta_action`` figures.
    """
    actions = action_sequences[:SAMPLE_SIZE]
    windows = TensorDict({encoder_mean.in_keys[0]: actions}, batch_size=actions.shape[:1])
    latents = decoder.whiten(encoder_mean(windows).get(encoder_mean.out_keys[0]))
    box = box_sample(decoder.embed_dim, decoder.max_embedding, latents.device)
    figures = map_figures(decoder, {"data": latents, "box": box}, metric_in=metric_in)
    decoded = decoder.module(latents)
    reencoded = TensorDict({encoder_mean.in_keys[0]: decoded}, batch_size=[len(decoded)])
    reencoded = decoder.whiten(encoder_mean(reencoded).get(encoder_mean.out_keys[0]))
    figures["latent_error"] = float((reencoded - latents).abs().mean())
    figures["action_norm"] = float(decoded.norm(dim=-1).mean())
    if reference is not None:
        delta = (decoder.module(box) - reference.module(box)).abs()
        figures["delta_action_mean"] = float(delta.mean())
        figures["delta_action_max"] = float(delta.max())
    return figures


def embedding_figures(geometry: Mapping[str, Mapping[str, float]]) -> dict[str, float]:
    """An embedding's ``geometry`` (per stage) as flat logger metrics
    ``embedding/<stage>/<name>``."""
    return {
        f"embedding/{stage}/{name}": value
        for stage, figures in geometry.items()
        for name, value in figures.items()
    }
