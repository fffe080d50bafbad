"""The isometric regularizer's settings, typed and checked once (the ``iso`` group of conf/).

:class:`IsoSettings` is what reaches :class:`~dyne_torchrl.objectives.isometric.IsometricLoss`
(:meth:`~dyne_torchrl.objectives.isometric.IsometricLoss.from_settings`) and the embedding stages:
the distortion (eq. 11-13), which maps it regularizes (``target``: the decoder, eq. 10, as in the
seed's Fig. 4; the encoder mean, eq. 8; both, iso-enc of Fig. 5), their weights ν_d and ν_e, where
the loss is evaluated, its batch reduction and the latent metric. The choices are declared here
and the Hydra schema (``dyne_torchrl.config.schema.IsoSchema``) offers the same ones.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

#: The distortions: eq. 11 (iso), 12 (iso-log), 13 (iso-harmonic), and IRVAE's relaxed one.
KINDS = ("iso", "log", "harmonic", "relaxed")

#: Where the loss is evaluated: the batch's points, mixup between them, or uniform in a box.
SAMPLINGS = ("data", "mixup", "box")

#: The loss over a batch: its mean (the paper's E[.]), or its sum (DynE's own losses').
REDUCTIONS = ("mean", "sum")

#: Which maps each value of ``iso.target`` regularizes.
ISO_TARGETS = {"decoder": ("decoder",), "encoder": ("encoder",), "both": ("encoder", "decoder")}

#: ``iso.latent_metric``: the metric of the latent space in which isometry is measured.
#: ``whitened``: the identity on the decoder's input ``w = (z - m) / s`` (the seed's code, which
#: regularizes the decoder alone); ``raw``: the identity on the encoder's output ``z``, the only
#: latent metric known while the encoder trains (its statistics come after), so the decoder then
#: uses ``G = diag(s^2)`` on ``w``, the pullback of that metric. ``auto`` picks ``whitened`` for
#: ``iso.target=decoder`` and ``raw`` when the encoder is regularized (alone or with the decoder,
#: iso-enc), so that both maps of iso-enc are isometric in one metric.
LATENT_METRICS = ("auto", "whitened", "raw")


@dataclass(frozen=True, kw_only=True)
class IsoSettings:
    """One isometric regularizer: ``iso.*`` of conf/iso, defaults the seed's (Table 1).

    Attributes:
        kind: the distortion, one of ``KINDS``.
        target: the maps regularized, a key of ``ISO_TARGETS``.
        decoder_coeff: ν_d, the weight of eq. 10 (Table 1: 1e-4).
        encoder_coeff: ν_e, the weight of eq. 8 (Table 1: 1e-3).
        sampling: one of ``SAMPLINGS`` (see ``IsometricLoss``).
        reduction: one of ``REDUCTIONS`` (see ``IsometricLoss``).
        latent_metric: one of ``LATENT_METRICS``.
    """

    kind: str
    target: str = "decoder"
    decoder_coeff: float = 1e-4
    encoder_coeff: float = 1e-3
    sampling: str = "data"
    reduction: str = "mean"
    latent_metric: str = "auto"

    def __post_init__(self) -> None:
        for name, options in (
            ("kind", KINDS),
            ("target", tuple(ISO_TARGETS)),
            ("sampling", SAMPLINGS),
            ("reduction", REDUCTIONS),
            ("latent_metric", LATENT_METRICS),
        ):
            if getattr(self, name) not in options:
                raise ValueError(
                    f"iso.{name}={getattr(self, name)!r} is not one of {list(options)}: pick one."
                )
        for name in ("decoder_coeff", "encoder_coeff"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"iso.{name}={value!r} must be a finite number >= 0.")
        if self.latent_metric == "whitened" and self.regularizes("encoder"):
            raise ValueError(
                f"iso.latent_metric=whitened cannot apply to the encoder (iso.target="
                f"{self.target}): its whitening is known only after it is trained. Use "
                "iso.latent_metric=raw (or auto)."
            )

    @classmethod
    def coerce(cls, value: IsoSettings | Mapping[str, Any] | None) -> IsoSettings | None:
        """``value`` as settings: a mapping of ``iso.*`` (a DictConfig, a dict) or settings;
        None, or a mapping whose ``kind`` is None (``iso=none``), regularizes nothing."""
        if value is None or isinstance(value, cls):
            return value
        if value.get("kind") is None:
            return None
        names = {item.name for item in fields(cls)}
        unknown = sorted(set(value) - names)
        if unknown:
            raise ValueError(f"Unknown iso settings {unknown}; the settings are {sorted(names)}.")
        return cls(**{name: value[name] for name in names if name in value})

    def regularizes(self, map_name: str) -> bool:
        """Whether the map ``map_name`` (``"encoder"`` or ``"decoder"``) is regularized."""
        return map_name in ISO_TARGETS[self.target]

    def coeff(self, map_name: str) -> float:
        """ν of the map ``map_name``: ν_d for ``"decoder"`` (eq. 10), ν_e for ``"encoder"``
        (eq. 8)."""
        if map_name == "decoder":
            return self.decoder_coeff
        if map_name == "encoder":
            return self.encoder_coeff
        raise ValueError(f"Unknown map {map_name!r}: the maps are 'encoder' and 'decoder'.")

    def resolved_latent_metric(self) -> str:
        """``"whitened"`` or ``"raw"``: ``latent_metric`` with ``auto`` resolved (see
        ``LATENT_METRICS``)."""
        if self.latent_metric != "auto":
            return self.latent_metric
        return "whitened" if self.target == "decoder" else "raw"


def latent_metric_of(iso: IsoSettings | None) -> str:
    """``"whitened"`` or ``"raw"``: the latent metric of an embedding regularized by ``iso``
    (:meth:`IsoSettings.resolved_latent_metric`; ``"whitened"`` without a regularizer)."""
    return "whitened" if iso is None else iso.resolved_latent_metric()
