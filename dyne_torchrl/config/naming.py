"""One name per variant, from its config: the results tables, the wandb group and the run directory.

:func:`variant_name` reads a run's config (the composed one, or a run's saved
``.hydra/config.yaml``) and names its variant as the seed does (TD3, DynE-TD3, iso-TD3,
iso-log-enc-TD3, ...), with a note for every setting that makes it another variant than the
default: ``iso-TD3 (ν_d=0.01)``, ``DynE-TD3 (10k windows, k=2)``. The tables group runs by it,
:func:`run_group` makes it the wandb group, and :func:`run_path` turns it into the run directory
(``conf/config.yaml``'s ``hydra.run.dir`` and ``hydra.sweep.subdir``, through the ``dyne_run``
resolver), so that two sweeps at different ν never resume or overwrite each other's runs.

What is not a variant stays out of the name: the seed, and the decoder's redraw index
(``embedding.decoder_seed``), are the run's replicate (``seed3_dseed2`` in its directory); a
redrawn decoder at ν = 0 is a null draw, ``DynE-TD3 (null)``, whatever its index.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import fields
from typing import Any

from omegaconf import DictConfig, OmegaConf

from dyne_torchrl.config.checks import ConfigError
from dyne_torchrl.config.schema import RAW_ACTION_AGENTS
from dyne_torchrl.data.behaviour import OU_SIGMA, OU_THETA
from dyne_torchrl.embedding.config import ActionEmbeddingSettings
from dyne_torchrl.objectives.iso_settings import ISO_TARGETS, IsoSettings


def _defaults(settings: type) -> dict[str, Any]:
    """A settings dataclass's field defaults, by field name."""
    return {item.name: item.default for item in fields(settings)}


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

#: TD3 from pixels through the pixel embedding's frozen state encoder (DynE paper's S-DynE-TD3).
STATE_ENCODER_TD3 = "S-DynE-TD3"

#: Every variant name without notes, in the order of legends and tables (and of their colors).
VARIANTS = (
    "TD3",
    STATE_ENCODER_TD3,
    "DynE-TD3",
    "DynE-SAC",
    *(
        f"{iso}{target}-TD3"
        for target, iso in itertools.product(TARGET_NAMES.values(), ISO_NAMES.values())
    ),
)

#: The seed's Table 1 weights (IsoSettings' defaults): a variant at other weights says which.
PAPER_COEFFS = {
    "decoder": _defaults(IsoSettings)["decoder_coeff"],
    "encoder": _defaults(IsoSettings)["encoder_coeff"],
}

#: The embedding's defaults (DynE's, ActionEmbeddingSettings'): a run away from them says so.
EMBEDDING_DEFAULTS = {
    name: _defaults(ActionEmbeddingSettings)[name] for name in ("dataset_size", "k", "eta", "norm")
}

#: The env's TD3 settings that are not the task's default (``conf/env/td3/``), by their name.
TD3_PROFILE_NOTES = {"paper_2018": "TD3 2018 settings"}


def variant_name(cfg: DictConfig | Mapping[str, Any]) -> str:
    """The seed's name of the variant ``cfg`` runs, with a note per non-default setting.

    Notes, in this order: ν_d / ν_e away from Table 1's (for the maps ``iso.target`` names),
    ``iso.reduction=sum``; the embedding's dataset size and plan length k away from DynE's, its
    latent size when set (``d_z=12``), OU random behaviour (``OU data``), DynE-TD3's quantile
    latent box (``quantile box q=0.99``), the decoder's norm weight η and form away from eq. 3's
    reference ones (``η=0``, ``squared norm``); DynE-SAC's ``alpha_init`` and target away from
    ``conf/dyne_sac.yaml``'s; the env's TD3 profile when not its default (``env/td3=paper_2018``);
    and ``null`` (ν = 0) or ``redrawn decoder`` when ``embedding.decoder_seed`` is set. Raises
    :class:`~dyne_torchrl.config.ConfigError` for an agent, iso kind or target it cannot name.
    """
    cfg = cfg if isinstance(cfg, DictConfig) else OmegaConf.create(dict(cfg))

    def get(key: str, default: Any = None) -> Any:
        # Only the keys named: others (e.g. cache_dir) may interpolate Hydra's runtime.
        return OmegaConf.select(cfg, key, default=default)

    agent, iso_kind, target = get("agent.name"), get("iso.kind"), get("iso.target", "decoder")
    embedded = agent not in RAW_ACTION_AGENTS
    iso_kind = iso_kind if embedded else None
    name = _base_name(agent, iso_kind, target, get("obs.name"))
    notes = []
    if iso_kind is not None:
        weights = {"decoder": get("iso.decoder_coeff"), "encoder": get("iso.encoder_coeff")}
        for stage, value in weights.items():
            if stage in ISO_TARGETS[target] and value is not None and value != PAPER_COEFFS[stage]:
                notes.append(f"ν_{stage[0]}={float(value):g}")
        if get("iso.reduction", "mean") != "mean":
            notes.append(f"{get('iso.reduction')} over the batch")
    if embedded:
        notes += _embedding_notes(get)
    if agent == "dyne_sac":
        if float(get("agent.alpha_init", 1.0)) != 1.0:
            notes.append(f"α_0={float(get('agent.alpha_init')):g}")
        if get("agent.target") not in (None, "semi_mdp"):
            notes.append(f"{get('agent.target')} target")
    profile = get("env.td3.name")
    if profile in TD3_PROFILE_NOTES:
        notes.append(TD3_PROFILE_NOTES[profile])
    if embedded and get("embedding.decoder_seed") is not None:
        notes.append(NULL_NOTE if iso_kind is None else REDRAWN_NOTE)
    return with_notes(name, notes)


def _embedding_notes(get) -> list[str]:
    notes = []
    size = get("embedding.dataset_size")
    if size is not None and int(size) != EMBEDDING_DEFAULTS["dataset_size"]:
        notes.append(f"{_count(int(size))} windows")
    k = get("embedding.k")
    if k is not None and int(k) != EMBEDDING_DEFAULTS["k"]:
        notes.append(f"k={int(k)}")
    if (embed_dim := get("embedding.embed_dim")) is not None:
        notes.append(f"d_z={int(embed_dim)}")
    if get("embedding.behaviour", "uniform") == "ou":
        theta, sigma = float(get("embedding.ou_theta")), float(get("embedding.ou_sigma"))
        defaults = (theta, sigma) == (OU_THETA, OU_SIGMA)
        notes.append("OU data" if defaults else f"OU data θ={theta:g} σ={sigma:g}")
    if get("agent.latent_box", "max") == "quantile":
        notes.append(f"quantile box q={float(get('agent.latent_quantile')):g}")
    # The decoder's norm term (eq. 3) sets how large its action sequences are: a run with
    # another weight or form acts through another decoder, so it is another variant.
    eta = get("embedding.eta")
    if eta is not None and float(eta) != EMBEDDING_DEFAULTS["eta"]:
        notes.append(f"η={float(eta):g}")
    if get("embedding.norm", EMBEDDING_DEFAULTS["norm"]) != EMBEDDING_DEFAULTS["norm"]:
        notes.append(f"{get('embedding.norm')} norm")
    return notes


def _count(n: int) -> str:
    """``10000`` -> ``10k``; counts that are not whole thousands stay as they are."""
    return f"{n // 1000}k" if n >= 1000 and n % 1000 == 0 else str(n)


def with_notes(name: str, notes: Sequence[str]) -> str:
    """``name`` with ``notes`` added to its parenthesis: ``iso-TD3 (ν_d=0.01, redrawn decoder)``."""
    if not notes:
        return name
    base, _, inner = name.partition(" (")
    return f"{base} ({', '.join([*filter(None, [inner.rstrip(')')]), *notes])})"


def null_variant(variant: str) -> str:
    """The name of the null draws of ``variant``: ``DynE-TD3`` -> ``DynE-TD3 (null)``."""
    return with_notes(variant, [NULL_NOTE])


def _base_name(agent: str | None, iso_kind: str | None, iso_target: str, obs: str | None) -> str:
    if agent == "td3" and obs == "pixels":
        # Raw actions on the frozen SA-DynE state encoder's features: not pixel_td3's TD3 on
        # its own conv encoders, which would otherwise share its name and run directory.
        return STATE_ENCODER_TD3
    if agent in RAW_ACTION_AGENTS:
        return "TD3"  # raw actions, from states or through pixel_td3's conv encoder (obs says)
    algorithm = {"dyne_td3": "TD3", "dyne_sac": "SAC"}.get(agent)
    if algorithm is None:
        raise ConfigError(
            f"Unknown agent {agent!r}; expected td3, pixel_td3, dyne_td3 or dyne_sac."
        )
    if iso_kind is None:
        return f"DynE-{algorithm}"
    if iso_kind not in ISO_NAMES or iso_target not in TARGET_NAMES:
        raise ConfigError(
            f"Unknown iso.kind {iso_kind!r} or iso.target {iso_target!r}; expected one of "
            f"{sorted(ISO_NAMES)} and one of {sorted(TARGET_NAMES)}."
        )
    return f"{ISO_NAMES[iso_kind]}{TARGET_NAMES[iso_target]}-{algorithm}"


def run_group(cfg: DictConfig) -> str:
    """The wandb group of a run, the same for all its seeds: ``env/obs/variant name``; for an
    embedding job (``train_embedding.py``, no agent), ``env/obs/embedding/<name>`` with the name
    of the DynE-TD3 variant that acts through that embedding (its iso settings in it)."""
    if OmegaConf.select(cfg, "agent.name") is None:
        settings = OmegaConf.to_container(cfg, resolve=False)
        acting = variant_name({**settings, "agent": {"name": "dyne_td3"}})
        return f"{cfg.env.name}/{cfg.obs.name}/embedding/{acting}"
    return f"{cfg.env.name}/{cfg.obs.name}/{variant_name(cfg)}"


def path_name(variant: str) -> str:
    """A variant name as one directory name: ``iso-TD3 (ν_d=0.01, sum over the batch)`` ->
    ``iso-TD3_nu_d=0.01_sum-over-the-batch`` (no spaces, parentheses, commas or Greek)."""
    base, _, notes = variant.partition(" (")
    parts = [base, *filter(None, notes.rstrip(")").split(", "))]
    text = "_".join(part.replace(" ", "-") for part in parts)
    for greek, latin in (
        ("ν", "nu"),
        ("α", "alpha"),
        ("θ", "theta"),
        ("σ", "sigma"),
        ("η", "eta"),
    ):
        text = text.replace(greek, latin)
    return text


def run_path(cfg: DictConfig) -> str:
    """A run's directory below its env and obs: ``<variant>/seed<seed>``, plus ``_dseed<n>`` for
    a redrawn decoder (the replicates of one variant and seed)."""
    replicate = f"seed{cfg.seed}"
    decoder_seed = OmegaConf.select(cfg, "embedding.decoder_seed")
    if decoder_seed is not None and OmegaConf.select(cfg, "agent.name") not in RAW_ACTION_AGENTS:
        replicate += f"_dseed{decoder_seed}"
    return f"{path_name(variant_name(cfg))}/{replicate}"


def register_resolver() -> None:
    """``${dyne_run:}``: :func:`run_path` of the config it is resolved in (idempotent)."""
    if not OmegaConf.has_resolver("dyne_run"):
        OmegaConf.register_new_resolver("dyne_run", lambda *, _root_: run_path(_root_))
