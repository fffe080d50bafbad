"""The Hydra callback that checks a run's config, or every job's of a multirun, before any starts.

:class:`CheckConfig` runs :func:`~dyne_torchrl.config.checks.check_config` on a single run before
it makes its output directory, and on every job of a multirun (:func:`check_sweep`) before the
first starts; each job checks its own config again.
"""

from __future__ import annotations

import itertools
import sys
from typing import Any

from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from dyne_torchrl.config.checks import ConfigError, check_config, config_problems
from dyne_torchrl.config.places import directory_problems


def sweep_jobs(config: DictConfig) -> list[list[str]]:
    """The overrides of each job of the multirun ``config``, in launch order: every combination
    of the values of the sweeper's ``params`` and the command line's overrides, as Hydra's
    basic sweeper launches them.

    A sweeper that searches (Optuna) draws its trials from the same space: its choices and
    ranges are expanded alike and an interval gives its two ends, so every fixed setting and
    every choice is checked, but not the inside of an interval (each trial checks its own).
    """
    params = OmegaConf.select(config, "hydra.sweeper.params") or {}
    arguments = [f"{key}={value}" for key, value in params.items()]
    arguments += list(config.hydra.overrides.task)
    parser = OverridesParser.create(config_loader=GlobalHydra.instance().config_loader())
    values: dict[str, list[str]] = {}
    for override in parser.parse_overrides(arguments):
        key = override.get_key_element()
        if override.is_discrete_sweep():
            values[key] = list(override.sweep_string_iterator())
        elif override.is_interval_sweep():
            interval = override.value()
            values[key] = [str(interval.start), str(interval.end)]
        else:
            values[key] = [override.get_value_element_as_str()]
    return [
        [f"{key}={value}" for key, value in zip(values, combination, strict=True)]
        for combination in itertools.product(*values.values())
    ]


def check_sweep(config: DictConfig) -> None:
    """:func:`check_config` for every job of the multirun ``config`` (:func:`sweep_jobs`), each
    composed as its launcher will compose it, and the sweep directory; every problem is named
    once, with the jobs that have it."""
    loader = GlobalHydra.instance().config_loader()
    problems = directory_problems("hydra.sweep.dir", config.hydra.sweep.dir)
    jobs = sweep_jobs(config)
    found: dict[str, list[int]] = {}
    try:
        for number, overrides in enumerate(jobs):
            try:
                job = loader.load_sweep_config(config, overrides)
                HydraConfig.instance().set_config(job)  # its ${hydra:...}, as in the job
                job_problems = config_problems(job)
            except (HydraException, OmegaConfBaseException) as error:
                cause = f": {str(error.__cause__).splitlines()[0]}" if error.__cause__ else ""
                job_problems = [f"{error}{cause}"]
            for problem in job_problems:
                found.setdefault(problem, []).append(number)
    finally:
        HydraConfig.instance().set_config(config)
    problems += [f"{problem} ({_job_names(numbers, jobs)})" for problem, numbers in found.items()]
    if problems:
        raise ConfigError("Invalid multirun, no job started: " + "; ".join(problems) + ".")


def _job_names(numbers: list[int], jobs: list[list[str]]) -> str:
    """``job 1: seed=-1, job 3: seed=-3`` (by the overrides that differ between jobs), or
    ``every job``."""
    if len(numbers) == len(jobs) > 1:
        return "every job"
    varying = [index for index in range(len(jobs[0])) if len({job[index] for job in jobs}) > 1]
    names = [
        f"job {number}" + (": " + " ".join(jobs[number][i] for i in varying) if varying else "")
        for number in numbers[:3]
    ]
    more = f" and {len(numbers) - 3} more" if len(numbers) > 3 else ""
    return ", ".join(names) + more


class CheckConfig(Callback):
    """Hydra callback: :func:`check_config` before a single run makes its output directory, and
    :func:`check_sweep` before a multirun makes its sweep directory and starts job 0.

    Hydra turns an exception raised in a callback into a warning and goes on, so a bad config
    ends the process here, with the message on stderr and exit status 2 (as argparse does).
    """

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        HydraConfig.instance().set_config(config)  # ${hydra:...} resolves, as in the job
        _exit_if_invalid(lambda: check_config(config, config.hydra.run.dir))

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        HydraConfig.instance().set_config(config)
        _exit_if_invalid(lambda: check_sweep(config))


def _exit_if_invalid(check) -> None:
    try:
        check()
    except ConfigError as error:
        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(2) from error
