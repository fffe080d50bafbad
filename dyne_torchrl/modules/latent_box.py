"""The high-level action box of DynE-TD3: where the actor's whitened latent ``w`` may lie (SPEC §5).

``agent.latent_box=max`` is the reference's box ``[-max_e, max_e]^d``, ``max_e = max |w|`` over
the whitened latents of the data, one scalar for every dimension: one outlying latent sets the
bound of all of them, so most of the box (its corners above all) lies where the data has no
latents and the decoder extrapolates. ``agent.latent_box=quantile`` bounds each dimension ``j`` by
the data latents' own quantiles, ``[lo_j, hi_j]`` at the levels ``(1 - q) / 2`` and ``(1 + q) / 2``
(``q = agent.latent_quantile``): a box, asymmetric where the data is, that holds a fraction ``q``
of the data's latents in each dimension.

A :class:`LatentBox` is ``[c - h, c + h]`` per dimension (centre ``c``, half-width ``h``), and what
bounds or scales a latent action reads it: the actor's squashing ``c + h tanh(.)``
(:class:`~dyne_torchrl.modules.agents.Actor`), the exploration noise and the target policy noise
(std times ``h`` per dimension, as the reference's times ``max_e``), eq. 4's clamp of the target
action, the plan executor's clamp and the uniform warm-up. ``max`` is the box with ``c = 0`` and
``h = max_e`` a float, computed exactly as before the setting existed.

Where the quantiles come from: the decoder stage computes them with ``max_e``, on the same sample
of whitened data latents (``embedding.stages.latent_statistics``), as a table of each dimension's
quantiles at the levels ``i / QUANTILE_RESOLUTION`` (:func:`latent_quantiles`), so that any ``q``
on that grid is read from it without the data. The decoder holds the table as a buffer left out
of its state dict, so ``decoder.pt`` keeps the layout of the artifacts made before, which still
load; the decoder artifact stores the table in a file of its own
(``embedding.artifact.LATENT_QUANTILES``), computed again from the stored encoder and the cached
windows when an older artifact lacks it.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

#: ``agent.latent_box``: the box of the reference (``max``) or of the data's quantiles.
LATENT_BOXES = ("max", "quantile")

#: The decoder records its latents' quantiles at the levels ``i / R``, ``i = 0 .. R`` (``R`` this
#: resolution): the box of ``q`` reads rows ``(1 - q) R / 2`` and ``(1 + q) R / 2``, whole numbers
#: for ``q`` a multiple of :data:`QUANTILE_STEP`. The first and last rows are the minimum and the
#: maximum (``q = 1``).
QUANTILE_RESOLUTION = 2000

#: ``agent.latent_quantile`` is a multiple of this (0.001): its levels are rows of the table.
QUANTILE_STEP = 2 / QUANTILE_RESOLUTION


def quantile_levels(dtype: torch.dtype = torch.float32, device=None) -> torch.Tensor:
    """The levels ``i / R`` of the quantile table, ``i = 0 .. R = QUANTILE_RESOLUTION``."""
    levels = torch.arange(QUANTILE_RESOLUTION + 1, dtype=torch.float64) / QUANTILE_RESOLUTION
    return levels.to(dtype=dtype, device=device)


def latent_quantiles(latents: torch.Tensor) -> torch.Tensor:
    """The quantile table of a latent sample ``(N, d)``: ``(QUANTILE_RESOLUTION + 1, d)``, each
    column a dimension's quantiles at :func:`quantile_levels` (linear interpolation between order
    statistics, numpy's default), computed in float64 so that the levels are exact (on the CPU:
    MPS has no float64)."""
    table = torch.quantile(latents.detach().cpu().double(), quantile_levels(torch.float64), dim=0)
    return table.to(latents.device, latents.dtype)


def quantile_rows(quantile: float) -> tuple[int, int]:
    """The rows of the quantile table at the levels ``(1 - q) / 2`` and ``(1 + q) / 2``."""
    low = (1 - quantile) * QUANTILE_RESOLUTION / 2
    if not 0 < quantile <= 1 or abs(low - round(low)) > 1e-6:
        raise ValueError(
            f"agent.latent_quantile={quantile} must be in (0, 1] and a multiple of "
            f"{QUANTILE_STEP:g} (the decoder records its latents' quantiles at the levels "
            f"i / {QUANTILE_RESOLUTION}): use e.g. 0.99"
        )
    return round(low), QUANTILE_RESOLUTION - round(low)


@dataclass(frozen=True)
class LatentBox:
    """The box ``[center - half_width, center + half_width]`` of the latent actions.

    Attributes:
        half_width: ``h``, a float (the same for every dimension: ``max_e``) or one per dimension.
        center: ``c``, one per dimension, or None for the box centred on 0.
    """

    half_width: float | torch.Tensor
    center: torch.Tensor | None = None

    @classmethod
    def of(cls, bound: float | LatentBox) -> LatentBox:
        """``bound`` itself, or for a float ``b`` the box ``[-b, b]^d``."""
        return bound if isinstance(bound, LatentBox) else cls(float(bound))

    @classmethod
    def from_bounds(cls, low: torch.Tensor, high: torch.Tensor) -> LatentBox:
        return cls((high - low) / 2, (high + low) / 2)

    @classmethod
    def from_decoder(cls, decoder, kind: str = "max", quantile: float = 0.99) -> LatentBox:
        """The box of ``agent.latent_box=kind`` for the latents of ``decoder``
        (:class:`~dyne_torchrl.modules.action_embedding.ActionDecoder`)."""
        if kind == "max":
            return cls(float(decoder.max_embedding))
        if kind != "quantile":
            raise ValueError(f"agent.latent_box must be one of {', '.join(LATENT_BOXES)}: {kind}")
        if not decoder.has_latent_quantiles:
            raise ValueError(
                "agent.latent_box=quantile needs the quantiles of the data's latents, and this "
                "decoder has none: use a decoder of embedding.stages (trained or read from the "
                "cache), or agent.latent_box=max"
            )
        low, high = quantile_rows(quantile)
        table = decoder.latent_quantiles
        return cls.from_bounds(table[low], table[high])

    @property
    def low(self) -> float | torch.Tensor:
        return -self.half_width if self.center is None else self.center - self.half_width

    @property
    def high(self) -> float | torch.Tensor:
        return self.half_width if self.center is None else self.center + self.half_width

    def clamp(self, latent: torch.Tensor) -> torch.Tensor:
        return latent.clamp(self.low, self.high)

    def uniform(self, shape: tuple[int, ...], device=None) -> torch.Tensor:
        """Latents drawn uniformly from the box, ``shape`` ending in its dimension."""
        latent = (torch.rand(shape, device=device) * 2 - 1) * self.half_width
        return latent if self.center is None else latent + self.center
