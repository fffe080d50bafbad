"""Where a run works: the folders it must make and write, and the device it asks for.

Tried on this machine before any work, so that a run that could not write its outputs or reach
its device says so at once (:func:`~dyne_torchrl.config.check_config`, the sweep callback).
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig
from omegaconf.errors import OmegaConfBaseException

#: The device names ``device=`` takes.
DEVICE = re.compile(r"^(auto|cpu|cuda(:\d+)?|mps)$")


def directory_setting_problems(cfg: DictConfig, key: str) -> list[str]:
    """:func:`directory_problems` of the folder setting ``key`` of ``cfg``, if it has one."""
    if key not in cfg:
        return []
    try:
        path = cfg[key]
    except OmegaConfBaseException as error:
        # Outside a Hydra run ${hydra:...} has nothing to resolve from: the caller's business.
        return [f"{key} cannot be resolved: {error}"] if HydraConfig.initialized() else []
    return [] if path is None else directory_problems(key, path)


def directory_problems(key: str, path: str | os.PathLike) -> list[str]:
    """What keeps a folder at ``path`` from being made and written (nothing: an empty list).

    Tried for real in the nearest folder that exists, with a folder made there and removed at
    once, so that permissions, read-only mounts and pseudo-filesystems (/proc, /sys) all give
    the answer the run would get.
    """
    target = Path(path).expanduser().absolute()
    existing = target
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        where = "is a file" if existing == target else f"is under {existing}, a file"
        return [f"{key}={path} {where}, not a folder: choose another {key}"]
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".dyne-write-check-", dir=existing))
    except OSError as error:
        return [
            f"{key}={path}: no folder can be made in {existing} ({error.strerror}): choose "
            f"another {key}, in a folder you can write"
        ]
    return []


def device_problems(device: str) -> list[str]:
    """What is wrong with ``device`` on this machine (nothing: an empty list)."""
    import torch

    if not DEVICE.match(device):
        return [f"device={device} is not one of auto, cpu, cuda, cuda:N, mps"]
    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            return [f"device={device} but this torch has no CUDA; use device=cpu or device=auto"]
        index = int(device.split(":")[1]) if ":" in device else 0
        if index >= torch.cuda.device_count():
            count = torch.cuda.device_count()
            return [f"device={device} but this machine has {count} CUDA device(s)"]
    if device == "mps" and not torch.backends.mps.is_available():
        return ["device=mps but MPS is not available here; use device=cpu or device=auto"]
    return []
