"""The seed's names of variants and the ids of tasks, and the order of legends and tables.

A variant is read from a run's config (:func:`dyne_torchrl.runs.read_run`): its agent, its
regularizer (``iso.kind``, ``iso.target``, and the weights when they are not the paper's), and
whether its decoder alone is redrawn (``embedding.decoder_seed``, the null draws).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

from dyne_envs import TASKS
from dyne_torchrl.envs.gym_tasks import GYM_TASKS

#: The seed's names of the regularizers (eq. 11-13), and IRVAE's relaxed distortion.
ISO_NAMES = {"iso": "iso", "log": "iso-log", "harmonic": "iso-harmonic", "relaxed": "relaxed"}


#: ``iso.target`` in a variant's name: the seed's Fig. 5 calls the regularizer on decoder and
#: encoder "iso-enc" ("additionally regularizes the encoder"); on the encoder alone is ours.
TARGET_NAMES = {"decoder": "", "both": "-enc", "encoder": "-enc-only"}


#: The note a variant name carries when its decoder alone is redrawn (``embedding.decoder_seed``):
#: at ν = 0 such runs are the null draws of the variant they redraw, e.g. ``DynE-TD3 (null)``.
NULL_NOTE = "null"


#: The note of a regularized variant whose decoder is redrawn: another draw of it, not a null.
REDRAWN_NOTE = "redrawn decoder"


#: Every variant name, in the order of legends and tables (and of their colors).
VARIANTS = (
    "TD3",
    "DynE-TD3",
    "DynE-SAC",
    *(
        f"{iso}{target}-TD3"
        for target, iso in itertools.product(TARGET_NAMES.values(), ISO_NAMES.values())
    ),
)


class ResultsError(RuntimeError):
    """The runs of a sweep cannot be read or combined."""


#: The seed's Table 1 weights: a variant at other weights says which in its name.
PAPER_COEFFS = {"decoder": 1e-4, "encoder": 1e-3}


def variant_name(
    agent: str,
    iso_kind: str | None,
    iso_target: str = "decoder",
    coeffs: dict[str, float] | None = None,
    reduction: str = "mean",
    sac: dict[str, Any] | None = None,
    decoder_seed: int | None = None,
) -> str:
    """The seed's name of a variant: TD3, DynE-TD3, iso-TD3, iso-log-enc-TD3, ...

    A regularized variant away from the paper's weights (``coeffs``: ``{"decoder": nu_d,
    "encoder": nu_e}``, Table 1: 1e-4 and 1e-3) or with ``iso.reduction=sum`` carries them:
    ``iso-TD3 (ν_d=0.01)``, so that runs at the paper's and at other weights never mix. A DynE-SAC
    run away from ``conf/dyne_sac.yaml``'s ``alpha_init = 1`` or semi-MDP target (``sac``: its
    ``agent`` settings) says which too: ``DynE-SAC (α_0=0.05)``. A run whose decoder alone is
    redrawn (``decoder_seed`` set; TD3 has no decoder) is a null draw at ν = 0,
    ``DynE-TD3 (null)``, and another draw of its variant otherwise,
    ``iso-TD3 (ν_d=0.01, redrawn decoder)``.
    """
    name = _base_variant_name(agent, iso_kind, iso_target)
    notes = []
    if iso_kind is not None and agent != "td3":
        maps = {"decoder": ("decoder",), "both": ("encoder", "decoder"), "encoder": ("encoder",)}
        notes = [
            f"ν_{stage[0]}={value:g}"
            for stage, value in (coeffs or {}).items()
            if stage in maps[iso_target] and value != PAPER_COEFFS[stage]
        ]
        if reduction != "mean":
            notes.append(f"{reduction} over the batch")
    if agent == "dyne_sac" and sac:
        if float(sac.get("alpha_init", 1.0)) != 1.0:
            notes.append(f"α_0={float(sac['alpha_init']):g}")
        if sac.get("target") not in (None, "semi_mdp"):
            notes.append(f"{sac['target']} target")
    if decoder_seed is not None and agent != "td3":
        notes.append(NULL_NOTE if iso_kind is None else REDRAWN_NOTE)
    return with_notes(name, notes)


def with_notes(name: str, notes: Sequence[str]) -> str:
    """``name`` with ``notes`` added to its parenthesis: ``iso-TD3 (ν_d=0.01, redrawn decoder)``."""
    if not notes:
        return name
    base, _, inner = name.partition(" (")
    return f"{base} ({', '.join([*filter(None, [inner.rstrip(')')]), *notes])})"


def null_variant(variant: str) -> str:
    """The name of the null draws of ``variant``: ``DynE-TD3`` -> ``DynE-TD3 (null)``."""
    return with_notes(variant, [NULL_NOTE])


def variant_sort_key(variant: str) -> tuple[int, str]:
    """Table and legend order: the seed's variants in ``VARIANTS`` order, each kind's weights
    after its paper-weight run."""
    base = variant.split(" (")[0]
    return (VARIANTS.index(base) if base in VARIANTS else len(VARIANTS), variant)


def _base_variant_name(agent: str, iso_kind: str | None, iso_target: str) -> str:
    if agent == "td3":
        return "TD3"  # raw actions: the iso group does not apply
    algorithm = {"dyne_td3": "TD3", "dyne_sac": "SAC"}.get(agent)
    if algorithm is None:
        raise ResultsError(f"Unknown agent {agent!r}; expected td3, dyne_td3 or dyne_sac.")
    if iso_kind is None:
        return f"DynE-{algorithm}"
    if iso_kind not in ISO_NAMES or iso_target not in TARGET_NAMES:
        raise ResultsError(
            f"Unknown iso.kind {iso_kind!r} or iso.target {iso_target!r}; expected one of "
            f"{sorted(ISO_NAMES)} and one of {sorted(TARGET_NAMES)}."
        )
    return f"{ISO_NAMES[iso_kind]}{TARGET_NAMES[iso_target]}-{algorithm}"


def env_title(env: str) -> str:
    """The id of a task (``ReacherVertical-v2``, ``Hopper-v5``), or ``env`` itself if it is not
    ours."""
    if env in TASKS:
        return TASKS[env].gym_id
    return GYM_TASKS.get(env, env)


def env_order(env: str) -> tuple[int, str]:
    """Environments sort as ours in the registry's order (ReacherVertical first), others last."""
    return (list(TASKS).index(env) if env in TASKS else len(TASKS), env)
