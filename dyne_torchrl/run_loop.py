"""The evaluate-checkpoint-resume scaffolding of a training run, shared by the scripts: a run cut
into segments at its checkpoints, so that a killed run resumes as the same run, bit for bit.

A run evaluates its policy and checkpoints every ``eval_every`` raw env steps. Each checkpoint
also ends the training episodes: the last step before it is marked ``truncated`` (a time-limit
cut: ``terminated`` stays false, so its target still bootstraps, and an open DynE plan closes
there) and the next segment starts from a reset of the train env seeded with ``seed + step``.
A resumed run starts its segment exactly like that, from the checkpoint's networks, optimizers,
RNG states, counters and replay rows: the run that was never interrupted cut its episodes at the
same steps, so the two are one run. (Continuing the episode across a checkpoint would need the
simulator's and every env transform's state in the checkpoint; a cut every ``eval_every`` steps
costs nothing on the reacher tasks, whose 100-step episodes end there anyway.)

A run that ends between two checkpoints (``total_steps`` not a multiple of ``eval_every``)
records its final evaluation beside its last checkpoint
(:func:`~dyne_torchrl.checkpoint.record_final_evaluation`): a longer ``total_steps`` later
continues from that checkpoint, as the longer run would have.

``resume=true`` is refused before any work when the checkpoint was made with other settings
(:func:`check_resume`; :data:`RESUME_FREE_KEYS` are the settings that may change) or by other
code: each checkpoint records the code revision of every part of the run
(:mod:`dyne_torchrl.provenance`), and a resume must run the revision the run last ran.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, ListConfig, OmegaConf
from tensordict import TensorDictBase

from dyne_torchrl import checkpoint, evaluation, provenance
from dyne_torchrl.cache import ArtifactError
from dyne_torchrl.config import ConfigError
from dyne_torchrl.config.schema import AgentSchema
from dyne_torchrl.data.behaviour import OU_SIGMA, OU_THETA

log = logging.getLogger(__name__)

RESUME_FREE_KEYS = ("total_steps", "resume", "device", "logger", "video", "cache_dir")
"""Top-level settings a resume may change (a key or a group): how long the run goes on, where it
runs and what it writes. ``device``: a CUDA run resumed on a CPU is the same run, not the same
digits. Every other setting changes the run, and a resume with another value is refused."""

ADDED_SETTINGS = {
    "embedding.embed_dim": None,
    "embedding.behaviour": "uniform",
    "embedding.ou_theta": OU_THETA,
    "embedding.ou_sigma": OU_SIGMA,
    "agent.latent_box": "max",
    "agent.latent_quantile": AgentSchema.latent_quantile,
    "env.td3.name": "current",
}
"""Settings added after checkpoints began recording their config, each at the value that runs
the code as it was before the setting existed: a checkpoint that lacks the key resumes when the
key has that value (any other value is a change, refused as such)."""


def configure_torch() -> None:
    """Process-wide settings the scripts run with.

    Denormal floats appear in late training (tiny gradients in Adam's moments, weights decaying
    toward zero) and are up to 100x slower on x86 CPUs: a TD3 update went from 8 ms to 80 ms, a
    decoder epoch from 4 s to 90 s. Flushing them to zero changes results by less than 1e-38.
    """
    torch.set_flush_denormal(True)
    if os.environ.get("DYNE_DETERMINISTIC") == "1":
        # For comparisons that must be repeatable on a GPU (benchmarks/gpu_check.py); cuBLAS
        # also needs CUBLAS_WORKSPACE_CONFIG=:4096:8 in the environment.
        torch.backends.cudnn.deterministic = True
        torch.backends.cudnn.benchmark = False


def recorded_config(cfg: DictConfig) -> dict[str, Any]:
    """The run's resolved settings as plain containers, as the checkpoint records them: all but
    :data:`RESUME_FREE_KEYS` (``cache_dir``'s default names Hydra's working directory, which a
    direct caller of a script's ``run`` has not set)."""
    recorded = {}
    for key in cfg:
        if key in RESUME_FREE_KEYS:
            continue
        value = cfg[key]
        container = isinstance(value, DictConfig | ListConfig)
        recorded[key] = OmegaConf.to_container(value, resolve=True) if container else value
    return recorded


def _flat(config: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat = {}
    for key, value in config.items():
        if isinstance(value, Mapping):
            flat.update(_flat(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def config_differences(recorded: Mapping[str, Any], cfg: DictConfig) -> list[str]:
    """``key: checkpoint X, now Y`` for every setting outside :data:`RESUME_FREE_KEYS` that
    differs between a checkpoint's recorded config and ``cfg`` (a key of
    :data:`ADDED_SETTINGS` that the checkpoint lacks differs only away from its value there)."""
    before, now = _flat(recorded), _flat(recorded_config(cfg))

    def free(key: str) -> bool:
        return any(key == name or key.startswith(f"{name}.") for name in RESUME_FREE_KEYS)

    missing = object()

    def shown(value: Any) -> str:
        return "(not set)" if value is missing else repr(value)

    def added(key: str) -> bool:
        return key not in before and key in ADDED_SETTINGS and now[key] == ADDED_SETTINGS[key]

    return [
        f"{key}: checkpoint {shown(before.get(key, missing))}, now {shown(now.get(key, missing))}"
        for key in sorted(before.keys() | now.keys())
        if not free(key) and not added(key) and before.get(key, missing) != now.get(key, missing)
    ]


def check_resume(cfg: DictConfig, run_dir: Path) -> bool:
    """Before any work: whether the run in ``run_dir`` resumes from a checkpoint.

    Without ``resume=true`` a directory with a checkpoint is refused
    (:func:`~dyne_torchrl.checkpoint.refuse_overwrite`). With it, a directory without one starts
    fresh (one log line: sweeps resume every job, finished or not); one with a checkpoint must
    have been made with the same settings (:func:`config_differences`, a :class:`ConfigError`
    naming each key with both values) and its files must match their checksums.
    """
    run_dir = Path(run_dir)
    try:
        checkpoint.refuse_overwrite(run_dir, cfg.resume)
    except FileExistsError as error:  # bad input like the rest: its message, exit status 2
        raise ConfigError(str(error)) from error
    if not cfg.resume:
        return False
    if checkpoint.checkpoint_dir(run_dir) is None:
        log.info("resume=true: %s holds no checkpoint, so the run starts from step 0.", run_dir)
        return False
    manifest = checkpoint.verify_checkpoint(run_dir)
    differences = config_differences(manifest["config"] or {}, cfg)
    if differences:
        raise ConfigError(
            f"resume=true, but the checkpoint in {run_dir} was made with other settings: "
            + "; ".join(differences)
            + ". Resume with the checkpoint's values, or drop resume=true and give the new "
            "settings their own run directory (hydra.run.dir=...). Only "
            + ", ".join(RESUME_FREE_KEYS)
            + " may change on a resume"
        )
    check_code(manifest, run_dir, cfg)
    return True


def last_code(manifest: Mapping[str, Any]) -> str:
    """The code revision the checkpointed run last ran ("" if unknown)."""
    code = manifest.get("code") or []
    return str(code[-1][1]) if code else ""


def check_code(manifest: Mapping[str, Any], run_dir: Path, cfg: DictConfig) -> None:
    """Refuse (a :class:`ConfigError`) to resume a run under other code than it last ran: the
    resumed run would not be the run it was. A run that has nothing left to run (finished, its
    budget not raised) resumes under any code: it only exits. Unknown code on either side is
    logged, not refused."""
    recorded, current = last_code(manifest), provenance.code_revision()
    if provenance.same_code(recorded, current):
        if not recorded or not current:
            why = (
                "its checkpoint does not record it" if not recorded else provenance.unknown_reason()
            )
            log.warning(
                "resume=true: the code revision of %s cannot be compared (%s), so whether it "
                "resumes under the code it ran is not checked.",
                run_dir,
                why,
            )
        return
    history = checkpoint.read_eval_log(run_dir)
    if history and history[-1][0] >= cfg.total_steps:
        log.info(
            "resume=true: %s is finished (step %d); made by code revision %s, this is %s.",
            run_dir,
            history[-1][0],
            recorded,
            current,
        )
        return
    if provenance.is_commit(recorded):
        fix = (
            f"Resume it from a checkout of that commit (git worktree add ../dyne-{recorded[:7]} "
            f"{recorded}; pip install -e it in its own venv), or drop"
        )
    else:  # an edited tree, which no checkout brings back
        fix = "Restore the code it ran (those edits, on that commit) to resume it, or drop"
    raise ConfigError(
        f"resume=true, but the checkpoint in {run_dir} was made by code revision {recorded} and "
        f"this is {current}: resumed, it would not be the same run. {fix} resume=true and start "
        "the run in a new directory."
    )


@contextmanager
def exit_on_bad_input() -> Iterator[None]:
    """A script's body: a :class:`ConfigError` (a setting, a resume with other settings), a
    :class:`~dyne_torchrl.checkpoint.CheckpointError` or an
    :class:`~dyne_torchrl.cache.ArtifactError` (a corrupt, missing or mismatched file) ends
    the process with its message on stderr and exit status 2, as the config checks do, instead
    of a traceback."""
    try:
        yield
    except (ConfigError, checkpoint.CheckpointError, ArtifactError) as error:
        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(2) from error


def end_episodes(batch: TensorDictBase) -> None:
    """Mark the last time step of a collector batch ``truncated`` (and ``done``), in place: the
    episodes end there, like at a time limit, before the batch is stored."""
    for key in (("next", "truncated"), ("next", "done")):
        if key in batch.keys(True):
            batch.get(key)[..., -1, :] = True


class CheckpointedRun:
    """A run's evaluation history, counters and checkpoints, cut into segments.

    ``modules``: the ``state_dict`` owners a checkpoint holds (losses, optimizers);
    ``evaluate(step)``: the policy's evaluation return at ``step``; ``counters``: the names and
    start values of the integers the loop keeps besides ``steps`` (``updates``, ...), read and
    written as :attr:`counters`.
    """

    def __init__(
        self,
        cfg: DictConfig,
        run_dir: Path,
        modules: dict[str, Any],
        replay_buffer,
        evaluate: Callable[[int], float],
        logger,
        device: torch.device,
        **counters: int,
    ):
        self.cfg, self.run_dir, self.modules = cfg, Path(run_dir), modules
        self.replay_buffer, self._evaluate, self.logger = replay_buffer, evaluate, logger
        self.device = device
        self.steps, self.counters = 0, dict(counters)
        self.history: list[tuple[int, float]] = []
        self._grid_stop = 0
        # [[from_step, revision], ...]: what each part of the run ran (dyne_torchrl.provenance).
        self.code: list[list] = []

    def start(self, resume: bool) -> None:
        """Restore the checkpoint (``resume``: :func:`check_resume` found one and verified it),
        or evaluate the untrained policy at step 0 and checkpoint it."""
        revision = provenance.code_revision()
        if not resume:
            self.code = [[0, revision]]
            self._checkpoint()
            return
        state = checkpoint.load_checkpoint(
            self.run_dir,
            self.replay_buffer,
            self.device,
            verify=False,  # check_resume did
        )
        self.history = checkpoint.restore_training_state(state, self.modules)
        self.steps = int(state["steps"])
        self.counters = {name: int(state[name]) for name in self.counters}
        final = state["final_evaluation"]
        if final is not None and final[0] >= self.cfg.total_steps:
            # Finished between two checkpoints, and the budget did not grow: nothing to run.
            self.history.append((int(final[0]), float(final[1])))
            self.steps = int(final[0])
        # A checkpoint from before the record: its part ran unknown code ("").
        self.code = [list(part) for part in state["code"] or [[0, ""]]]
        if self.code[-1][1] != revision:  # only ever from or to unknown: check_resume
            self.code.append([self.steps, revision])
        log.info("Resumed %s at step %d", self.run_dir, self.steps)

    @property
    def last_return(self) -> float:
        return self.history[-1][1]

    def segments(self) -> Iterator[int]:
        """The step each segment collects up to: the next multiple of ``eval_every`` (or
        ``total_steps``, if sooner). Between two yields the loop collects, stores and updates
        until its step count reaches the yielded stop, then calls :meth:`end_segment`."""
        every = self.cfg.eval_every
        while self.steps < self.cfg.total_steps:
            self._grid_stop = (self.steps // every + 1) * every
            yield min(self._grid_stop, self.cfg.total_steps)

    def end_segment(self, steps: int, **counters: int) -> float:
        """Evaluate at ``steps`` and checkpoint there (a multiple of ``eval_every`` was reached),
        or, for a run that ended short of one, record the final evaluation; return it."""
        self.steps = steps
        self.counters.update(counters)
        if steps >= self._grid_stop:
            return self._checkpoint()
        value = self._evaluate(steps)
        self.history.append((steps, value))
        checkpoint.record_final_evaluation(self.run_dir, self.history, self.code)
        self.logger.log_scalar("eval/return", value, step=steps)
        return value

    def _checkpoint(self) -> float:
        value = self._evaluate(self.steps)
        self.history.append((self.steps, value))
        state = checkpoint.training_state(
            self.modules, self.history, steps=self.steps, **self.counters
        )
        config = recorded_config(self.cfg)
        checkpoint.save_checkpoint(self.run_dir, state, self.replay_buffer, config, self.code)
        self.logger.log_scalar("eval/return", value, step=self.steps)
        return value

    def score(self) -> float:
        """The run's score, :func:`dyne_torchrl.evaluation.learning_score` of its history after
        ``agent.init_random_steps`` (the objective a sweeper maximizes); NaN before the first
        evaluation after learning began."""
        steps, returns = zip(*self.history, strict=True) if self.history else ((), ())
        return evaluation.learning_score(steps, returns, self.cfg.agent.init_random_steps)
