"""The schema of the ``embedding`` groups, derived from the embedding settings dataclasses.

Each setting of :class:`~dyne_torchrl.embedding.config.StateEmbeddingSettings` and
:class:`~dyne_torchrl.embedding.config.PixelEmbeddingSettings` is declared once there; the Hydra
schema of ``conf/embedding/*.yaml`` is made from them here, with the bounds and choices that the
types cannot say (:func:`~dyne_torchrl.config.check_config` enforces them).
"""

from __future__ import annotations

import typing
from dataclasses import field, fields, make_dataclass
from typing import Any

from dyne_torchrl.config.schema import Count, number
from dyne_torchrl.data.behaviour import BEHAVIOURS


def settings_schema(name: str, config_class: type, group_option: str, renamed: dict) -> type:
    """A group's schema from an embedding config dataclass: its settings, typed as it types
    them (less the ones the config gets from elsewhere; an int is a :data:`Count`), plus the
    option's ``name`` and the ``renamed`` settings' old names (null, so that
    :func:`check_config` can point a user of one to the new name).

    Every number must be ``> 0`` if it is in ``_POSITIVE``, in (0, 1] if it is in
    ``_FRACTIONS``, else ``>= 0``.
    """
    hints = typing.get_type_hints(config_class)
    outside = {"task", "seed", "episode_steps", "iso", "image_size", "frame_stack"}
    specs = [("name", str, field(default=group_option))]
    for item in fields(config_class):
        if item.name in outside:
            continue
        kind, metadata = hints[item.name], {}
        if kind in (int, float) or kind == (int | None):
            bound = {"above": 0} if item.name in _POSITIVE else {"low": 0}
            if item.name in _FRACTIONS:
                bound = {"above": 0, "high": 1}
            integer = kind is not float
            metadata = number(**bound, integer=integer, nullable=kind == (int | None)).metadata
            kind = Count if integer else kind
        if item.name in _CHOICES:
            metadata = {"choices": _CHOICES[item.name]}
        specs.append((item.name, kind, field(default=item.default, metadata=metadata)))
    for old, new in renamed.items():
        specs.append((old, Any, field(default=None, metadata={"renamed": new})))
    return make_dataclass(name, specs)


_POSITIVE = {
    "k",
    "embed_dim",
    "dataset_size",
    "stride",
    "data_envs",
    "encoder_epochs",
    "windows_per_epoch",
    "batch_size",
    "lr",
    "hidden",
    "dec_layers",
    "decoder_epochs",
    "decoder_steps_per_epoch",
    "stats_batches",
    "state_embed_dim",
    "predicted_frames",
    "kl_period",
    "ou_sigma",
}


#: The OU behaviour's mean reversion per step: 1 is white noise, above 1 the process alternates.
_FRACTIONS = {"ou_theta"}


_CHOICES = {
    "norm": ("reference", "squared"),
    "predictor_state": ("reference", "real"),
    "behaviour": BEHAVIOURS,
}
