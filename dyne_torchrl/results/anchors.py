"""Published learning curves drawn and tabulated beside ours, so that a reader sees whether our
baseline is a fair one before reading the comparison it anchors.

An anchor file is a CSV with the header ``env,label,step,mean,std,seeds``: one row per published
evaluation, ``env`` our task name (``halfcheetah``), ``label`` what the legend and the table call
it (``TD3 paper (v1)``), ``mean`` and ``std`` the return over the publication's ``seeds`` at raw
env step ``step``. ``docs/anchors/td3_fujimoto2018.csv`` holds TD3's own curves (Fujimoto et al.
2018, the ``learning_curves/`` arrays of github.com/sfujim/TD3: 10 seeds, each point the mean of
10 deterministic episodes, every 5,000 steps; sample std over the seeds).
"""

from __future__ import annotations

import csv
import os
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

#: The columns an anchor file must have, in any order.
ANCHOR_COLUMNS = ("env", "label", "step", "mean", "std", "seeds")
#: The header of a per-seed anchor file: the published runs one by one.
SEED_COLUMNS = ("env", "label", "step", "seed", "return")
#: The revision a published run is tabulated under (it ran from no commit of ours).
PUBLISHED = "published"


class AnchorError(ValueError):
    """An anchor file cannot be read as published curves."""


@dataclass(frozen=True)
class Anchor:
    """One published curve: mean ± std over ``seeds`` runs at each of ``steps``."""

    env: str
    label: str
    steps: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    seeds: int

    def between(self, first: int, last: int) -> Anchor:
        """The curve from step ``first`` to ``last`` (a 1e6-step publication beside our 2e5-step
        runs)."""
        keep = (self.steps >= first) & (self.steps <= last)
        return replace(self, steps=self.steps[keep], mean=self.mean[keep], std=self.std[keep])

    def at(self, step: int) -> tuple[int, float, float] | None:
        """``(published step, mean, std)`` at the last point at or before ``step``, or None."""
        j = int(np.searchsorted(self.steps, step, side="right")) - 1
        if j < 0:
            return None
        return int(self.steps[j]), float(self.mean[j]), float(self.std[j])


def read_anchors(path: str | os.PathLike) -> list[Anchor]:
    """The curves of an anchor file, one per ``(env, label)``, sorted by step."""
    path = Path(path)
    try:
        with path.open(newline="") as file:
            reader = csv.DictReader(file)
            missing = [c for c in ANCHOR_COLUMNS if c not in (reader.fieldnames or ())]
            if missing:
                raise AnchorError(
                    f"{path} lacks the column(s) {', '.join(missing)}; an anchor file's header "
                    f"is {','.join(ANCHOR_COLUMNS)}."
                )
            rows = list(enumerate(reader, start=2))
    except OSError as err:
        raise AnchorError(f"Cannot read the anchor file {path} ({err}).") from err
    points: dict[tuple[str, str], list[tuple[int, float, float, int]]] = defaultdict(list)
    for line, row in rows:
        try:
            point = (int(row["step"]), float(row["mean"]), float(row["std"]), int(row["seeds"]))
        except (TypeError, ValueError) as err:
            raise AnchorError(
                f"{path}, line {line}: step and seeds must be integers, mean and std numbers "
                f"({err})."
            ) from err
        points[row["env"], row["label"]].append(point)
    if not points:
        raise AnchorError(f"{path} has a header but no rows.")
    anchors = []
    for (env, label), found in points.items():
        steps, mean, std, seeds = (np.array(column) for column in zip(*sorted(found), strict=True))
        if (np.diff(steps) == 0).any() or len(set(seeds.tolist())) != 1:
            raise AnchorError(
                f"{path}: {label} on {env} repeats a step or changes its number of seeds; "
                "give each published curve one row per step."
            )
        anchors.append(Anchor(env, label, steps, mean, std, int(seeds[0])))
    return anchors


def is_seed_file(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a per-seed anchor file (its header is :data:`SEED_COLUMNS`)."""
    with open(path, newline="") as handle:
        return tuple(next(csv.reader(handle), ())) == SEED_COLUMNS


def read_seed_curves(
    path: str | os.PathLike,
) -> dict[tuple[str, str, int], tuple[np.ndarray, np.ndarray]]:
    """A per-seed anchor file as ``{(env, label, seed): (steps, returns)}``, steps sorted: the
    published runs, which :func:`dyne_torchrl.results.runs.load_runs` tabulates beside ours so that
    a baseline can be tested against its anchor run by run, not only against a mean ± std."""
    path = Path(path)
    points: dict[tuple[str, str, int], list[tuple[int, float]]] = defaultdict(list)
    try:
        with path.open(newline="") as file:
            reader = csv.DictReader(file)
            if tuple(reader.fieldnames or ()) != SEED_COLUMNS:
                raise AnchorError(
                    f"{path} is not a per-seed anchor file ({','.join(SEED_COLUMNS)})."
                )
            for line, row in enumerate(reader, start=2):
                try:
                    key = (row["env"], row["label"], int(row["seed"]))
                    points[key].append((int(row["step"]), float(row["return"])))
                except (TypeError, ValueError) as err:
                    raise AnchorError(f"{path}, line {line}: not a per-seed row ({err}).") from err
    except OSError as err:
        raise AnchorError(f"Cannot read the anchor file {path} ({err}).") from err
    if not points:
        raise AnchorError(f"{path} has a header but no rows.")
    curves = {}
    for key, found in points.items():
        steps, returns = (np.array(column) for column in zip(*sorted(found), strict=True))
        if (np.diff(steps) == 0).any():
            raise AnchorError(f"{path}: {key[1]} seed {key[2]} on {key[0]} repeats a step.")
        curves[key] = steps, returns
    return curves


def anchors_for(anchors: Iterable[Anchor], envs: Iterable[str]) -> list[Anchor]:
    """The anchors of ``envs``; an error when none matches, which is a mistyped file or task."""
    anchors, envs = list(anchors), set(envs)
    kept = [anchor for anchor in anchors if anchor.env in envs]
    if anchors and not kept:
        raise AnchorError(
            f"No anchor is for the runs' environments ({', '.join(sorted(envs))}); the anchors "
            f"are for {', '.join(sorted({a.env for a in anchors}))}."
        )
    return kept
