"""What the schema's types cannot say, checked before a run makes anything: check_config.

Each field's metadata (:mod:`dyne_torchrl.config.schema`) gives the allowed values of a choice,
the range of a number (every number must also be finite: ``nan`` and ``inf`` are refused), and
whether a count is a whole number (``total_steps=1e6`` is read as 1000000, ``2.5`` is refused).
:func:`check_config` checks them and the rules across groups (which envs render pixels, which
embedding each agent needs from pixels, ``iso.latent_metric`` against ``iso.target``, DynE-TD3's
latent box, a latent no larger than k x A, a cache and run directory that can be made and
written). The scripts run it before any dataset, embedding or output directory is made.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import fields, is_dataclass
from typing import Any

from omegaconf import DictConfig, ListConfig, OmegaConf, read_write

from dyne_envs import TASKS as PIXEL_TASKS  # the dm_control tasks, the only ones that render
from dyne_torchrl.config.places import (
    device_problems,
    directory_problems,
    directory_setting_problems,
)
from dyne_torchrl.config.schema import (
    EMBEDDINGS,
    OBSERVATIONS,
    RAW_ACTION_AGENTS,
    ConfigSchema,
    NuSweepJobSchema,
    SacConfigSchema,
)
from dyne_torchrl.envs import action_size
from dyne_torchrl.objectives.iso_settings import IsoSettings

# The logger the warnings have always named (the schema and checks were one module).
log = logging.getLogger("dyne_torchrl.config")


class ConfigError(ValueError):
    """A setting has a value it cannot take."""


def _schema_fields(node: Any, root: bool = False) -> dict[str, Any]:
    schema = OmegaConf.get_type(node)
    if is_dataclass(schema):
        return {item.name: item for item in fields(schema)}
    if not root:
        return {}
    # A root merged with Hydra's own node loses its type: its keys are those of the jobs.
    return {
        item.name: item
        for job in (NuSweepJobSchema, SacConfigSchema, ConfigSchema)
        for item in fields(job)
    }


def check_config(cfg: DictConfig, run_dir: str | os.PathLike | None = None) -> None:
    """Refuse a config with any of the :func:`config_problems`, or a ``run_dir`` that cannot be
    made and written, naming every problem at once.

    Makes each count written as an integer-valued float an int, in place (``total_steps=1e6``).
    """
    problems = config_problems(cfg)
    if run_dir is not None:
        problems += directory_problems("hydra.run.dir", run_dir)
    if problems:
        raise ConfigError("Invalid config: " + "; ".join(problems) + ".")


def config_problems(cfg: DictConfig) -> list[str]:
    """What is wrong with ``cfg``, each naming the key, its value and the fix: a setting out of
    its choices or range or not finite, a count that is not a whole number (the schema's
    metadata), a rule across groups broken, a ``cache_dir`` that cannot be made and written, a
    device this torch does not have. Makes integer-valued float counts ints, in place."""
    found = _check_node(cfg, "", root=True)
    refused = {key for key, _ in found}
    problems = [problem for _, problem in found] + _cross_group_problems(cfg, refused)
    device = cfg.get("device")
    if device is not None:
        problems += device_problems(str(device))
    return problems


def _check_node(node: DictConfig, prefix: str, root: bool = False) -> list[tuple[str, str]]:
    """``(key, problem)`` for each setting of ``node`` (and of its groups) its metadata refuses."""
    found = []
    for name, spec in _schema_fields(node, root).items():
        if name == "hydra" or name not in node or OmegaConf.is_missing(node, name):
            continue
        meta = spec.metadata
        # Nothing to check, and no interpolation to resolve (e.g. Hydra's paths):
        plain = OmegaConf.is_interpolation(node, name) or not isinstance(node[name], DictConfig)
        if not meta and plain:
            continue
        key, value = f"{prefix}{name}", node[name]
        if isinstance(value, DictConfig):
            found += _check_node(value, f"{key}.")
        elif isinstance(value, ListConfig):
            for index, item in enumerate(value):
                found += [(key, problem) for problem in _problems(f"{key}[{index}]", item, meta)]
        elif problems := _problems(key, value, meta):
            found += [(key, problem) for problem in problems]
        elif meta.get("integer") and value is not None and not isinstance(value, int):
            with read_write(node):
                node[name] = _whole(value)
    return found


def _problems(key: str, value: Any, meta: dict) -> list[str]:
    """What ``meta`` (a field's metadata) refuses in ``value``."""
    if "renamed" in meta:
        new = key.rsplit(".", 1)[0] + "." + meta["renamed"]
        return [] if value is None else [f"{key}={value} was renamed: use {new}={value}"]
    if "choices" in meta:
        if value in meta["choices"]:
            return []
        shown = ", ".join("null" if item is None else str(item) for item in meta["choices"])
        return [f"{key}={value} is not one of the valid values: {shown}"]
    if value is None and meta.get("nullable", True):
        return []
    bounds = _bounds(meta)
    if meta.get("integer"):
        if _whole(value) is None:
            return [f"{key}={value} must be a whole number {bounds}, a count such as 1000 or 1e3"]
        value = _whole(value)
    elif isinstance(value, bool) or not isinstance(value, int | float):
        return []
    elif not math.isfinite(value):
        return [f"{key}={value} must be a finite number {bounds}".rstrip()]
    shown = f"{key}={value}"
    if meta.get("low") is not None and value < meta["low"]:
        return [f"{shown} must be >= {meta['low']}"]
    if meta.get("above") is not None and value <= meta["above"]:
        return [f"{shown} must be > {meta['above']}"]
    if meta.get("high") is not None and value > meta["high"]:
        return [f"{shown} must be <= {meta['high']}"]
    return []


def _bounds(meta: dict) -> str:
    """``meta``'s range in words: ``> 0 and <= 1``."""
    parts = [
        f"{sign} {meta[name]}"
        for name, sign in (("low", ">="), ("above", ">"), ("high", "<="))
        if meta.get(name) is not None
    ]
    return " and ".join(parts)


def _whole(value: Any) -> int | None:
    """``value`` as an int if it is a whole number (``1e6``, ``"1000"``), else None."""
    if isinstance(value, str):
        try:
            return int(value)
        except ValueError:
            try:
                value = float(value)
            except ValueError:
                return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    if isinstance(value, float):
        return int(value) if value.is_integer() else None  # nan, inf: not integers
    return value


#: ``(key, limit, why)``: the setting ``key`` must be at most the setting ``limit``.
_AT_MOST = (
    ("embedding.k", "env.max_episode_steps", "a window of k actions lies in one episode"),
    (
        "embedding.batch_size",
        "embedding.windows_per_epoch",
        "an encoder epoch takes windows_per_epoch // batch_size steps",
    ),
    ("embedding.predicted_frames", "obs.frame_stack", "the last frames of the stack are predicted"),
    ("agent.batch_size", "agent.buffer_size", "a batch is drawn from the replay buffer"),
)


def _cross_group_problems(cfg: DictConfig, refused: set[str]) -> list[str]:
    """The rules across groups, each checked where the settings it reads passed on their own."""

    def setting(key: str) -> Any:
        return None if key in refused else OmegaConf.select(cfg, key, default=None)

    names = ("env.name", "obs.name", "embedding.name", "agent.name")
    agent = setting("agent.name")
    problems = [] if refused.intersection(names) else observation_problems(cfg, agent)
    kind, target, metric = (setting(f"iso.{name}") for name in ("kind", "target", "latent_metric"))
    if None not in (kind, target, metric) and agent not in RAW_ACTION_AGENTS:
        try:  # the regularizer's own rule across its settings (IsoSettings.__post_init__)
            IsoSettings(kind=kind, target=target, latent_metric=metric)
        except ValueError as error:
            problems.append(str(error).rstrip("."))
    for key, limit, why in _AT_MOST:
        value, bound = setting(key), setting(limit)
        if None not in (value, bound) and value > bound:
            problems.append(f"{key}={value} must be <= {limit}={bound}: {why}")
    problems += update_problems(
        agent, *(setting(f"agent.{key}") for key in ("update", "compile", "cudagraphs")),
        setting("device"),
    )  # fmt: skip
    env = setting("env.name")
    if setting("video") is True and env is not None and env not in PIXEL_TASKS:
        problems.append(
            f"video=true with env={env}: the final video renders the dm_control tasks only "
            f"({', '.join(PIXEL_TASKS)}); gymnasium's MuJoCo tasks have no renderer here: "
            "drop video=true"
        )
    problems += latent_size_problems(setting("embedding.embed_dim"), setting("embedding.k"), env)
    box, quantile = setting("agent.latent_box"), setting("agent.latent_quantile")
    problems += latent_box_problems(box, quantile, agent)
    image_size = setting("obs.image_size")
    if setting("obs.name") == "pixels" and image_size is not None and image_size % 16:
        problems.append(
            f"obs.image_size={image_size} must be a multiple of 16 (the conv stacks halve it 4 "
            "times): use 64, as the reference"
        )
    if "kinds" in cfg and setting("iso.kind") is None and "iso.kind" not in refused:
        problems.append(
            "iso.kind=null (iso=none): nu_sweep.py gives each row a kind of `kinds` and takes "
            "the other iso settings from the iso group: pass iso=iso"
        )
    for key in ("cache_dir", "out"):
        problems += directory_setting_problems(cfg, key)
    return problems


def latent_size_problems(embed_dim: int | None, k: int | None, env: str | None) -> list[str]:
    """What keeps ``embedding.embed_dim`` from being a latent of the env's k-step action
    sequences: at most k x A numbers, A the size of one action (the env is built to read it, only
    when a latent size is set). Beyond that the encoder would not compress the sequence but
    spread it over more numbers than it has; None: a setting refused on its own, or absent."""
    if None in (embed_dim, k, env):
        return []
    size = action_size(env)
    if embed_dim <= k * size:
        return []
    return [
        f"embedding.embed_dim={embed_dim} must be <= k x A = {k} x {size} = {k * size} on "
        f"env={env} (a latent of a {k}-step sequence of {size}-d actions needs no more): use "
        f"at most {k * size}, or null for DynE's A = {size}"
    ]


def update_problems(
    agent: str | None,
    update: str | None,
    compile_: bool | None,
    cudagraphs: bool | None,
    device: str | None,
) -> list[str]:
    """What keeps ``agent.update``, ``agent.compile`` and ``agent.cudagraphs`` from going with
    the agent and the device (None: a setting refused on its own, or absent): the rules that
    :func:`dyne_torchrl.agents.td3.make_update_step` would otherwise meet only after the
    embedding has trained. The lean update takes MLP agents alone (``pixel_td3``'s conv encoders
    take TorchRL's, which its ``auto`` falls back to); compile and CUDA graphs apply to the lean
    update only; CUDA graphs need a CUDA device."""
    problems = []
    if agent == "pixel_td3" and update == "lean":
        problems.append(
            "agent.update=lean with agent=pixel_td3: the lean update takes MLP actors and "
            "critics only, not its conv encoders: use agent.update=torchrl (its default) or auto"
        )
    on = [f"agent.{name}=true" for name, flag in [("compile", compile_), ("cudagraphs", cudagraphs)]
          if flag]  # fmt: skip
    if on and (update == "torchrl" or (agent == "pixel_td3" and update != "lean")):
        path = "agent=pixel_td3" if agent == "pixel_td3" else "agent.update=torchrl"
        problems.append(
            f"{' and '.join(on)} with {path}: these flags apply to the lean update only "
            "(agent.update=lean or auto, MLP agents): set them to false"
        )
    if cudagraphs and device is not None and not _is_cuda(device):
        where = "resolves to cpu here" if device == "auto" else "is not one"
        problems.append(
            f"agent.cudagraphs=true needs a CUDA device and device={device} {where}: set "
            "agent.cudagraphs=false, or run with device=cuda on a GPU machine"
        )
    return problems


def _is_cuda(device: str) -> bool:
    if device == "auto":
        import torch

        return torch.cuda.is_available()
    return device.split(":")[0] == "cuda"


def latent_box_problems(box: str | None, quantile: float | None, agent: str | None) -> list[str]:
    """What is wrong with ``agent.latent_box`` and ``agent.latent_quantile`` (None: a setting
    refused on its own, or absent). The quantile box bounds DynE-TD3's latents alone, and reads
    its levels from the decoder's table (:mod:`dyne_torchrl.modules.latent_box`)."""
    problems = []
    if box == "quantile" and agent is not None and agent != "dyne_td3":
        problems.append(
            f"agent.latent_box=quantile bounds DynE-TD3's latent actions, and agent={agent} has "
            "none: drop agent.latent_box, or use agent=dyne_td3"
        )
    if box == "quantile" and quantile is not None:
        from dyne_torchrl.modules.latent_box import quantile_rows

        try:
            quantile_rows(quantile)
        except ValueError as error:
            problems.append(str(error))
    return problems


def observation_problems(cfg: DictConfig, agent: str | None = None) -> list[str]:
    """What keeps ``env``, ``obs`` and ``embedding`` (and ``agent``, if given) from going
    together. Pixels come from the dm_control tasks alone; from pixels, every embedding user
    needs the pixel embedding, and only ``pixel_td3`` (which has no embedding) may run with
    another. A job without ``obs`` (nu_sweep.py) measures the state embedding."""
    env = OmegaConf.select(cfg, "env.name")
    obs = OmegaConf.select(cfg, "obs.name", default="state")
    embedding = OmegaConf.select(cfg, "embedding.name")
    if obs not in OBSERVATIONS:
        return [f"Unknown obs {obs!r}. Valid values: {', '.join(OBSERVATIONS)}"]
    if embedding not in EMBEDDINGS:
        return [f"embedding.name={embedding} is unknown. Valid values: {', '.join(EMBEDDINGS)}"]
    problems = []
    if obs == "pixels" and env not in PIXEL_TASKS:
        problems.append(
            f"env={env} with obs=pixels: {env} runs from states only (gymnasium's MuJoCo tasks "
            f"render no pixels here): use obs=state, or a task with pixels "
            f"({', '.join(PIXEL_TASKS)})"
        )
    if embedding == "pixels" and "obs" not in cfg:
        problems.append("embedding=pixels: this job measures the state embedding: drop it")
    elif obs == "state" and embedding == "pixels":
        problems.append(
            "embedding=pixels is the SA-DynE embedding learnt from pixels: add obs=pixels, or "
            "drop embedding=pixels (embedding=state) to stay with obs=state"
        )
    if obs == "pixels" and embedding != "pixels" and agent != "pixel_td3":
        user = f"agent={agent}" if agent is not None else "the embedding"
        problems.append(
            f"obs=pixels with {user} needs the SA-DynE embedding from pixels: drop "
            f"embedding={embedding} (obs=pixels selects it) or add embedding=pixels (or "
            "agent=pixel_td3 for TD3 on raw pixels)"
        )
    if agent == "pixel_td3" and obs != "pixels":
        problems.append("agent=pixel_td3 is TD3 on raw pixels: add obs=pixels")
    return problems


def raise_problems(problems: list[str]) -> None:
    """Raise :class:`ConfigError` naming ``problems``, if there are any."""
    if problems:
        raise ConfigError("; ".join(problems) + ".")


def warn_ignored_settings(cfg: DictConfig, overrides: list[str]) -> list[str]:
    """Log one warning per override of an ``iso`` setting that the chosen variant ignores
    (``agent=td3``/``pixel_td3``, or ``iso=none``); return the ignored keys."""
    agent = OmegaConf.select(cfg, "agent.name")
    kind = OmegaConf.select(cfg, "iso.kind")
    if agent not in RAW_ACTION_AGENTS and kind is not None:
        return []
    reason = f"agent={agent} acts on raw actions" if agent in RAW_ACTION_AGENTS else "iso=none"
    ignored = []
    for override in overrides:
        key = override.split("=", 1)[0].lstrip("+~")
        if key.startswith("iso."):
            ignored.append(key)
            log.warning("%s is ignored: %s, so no isometric loss is used.", override, reason)
    return ignored
