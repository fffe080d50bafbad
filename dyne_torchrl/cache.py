"""A content-addressed cache for datasets and trained models.

An artifact is a directory ``<cache_dir>/<kind>-<hash>``, where ``hash`` is a digest of the
``key``: a JSON-able mapping of everything that determines the artifact's content. The directory
holds a ``manifest.json`` (kind and key, written last) next to the artifact's own files.

- Builds are atomic: the content is written to a temporary sibling directory which is renamed
  into place once complete, so a crashed build never leaves a half-written artifact behind;
  the next build or load of that artifact deletes the temporary directory a killed builder left.
- Builds are exclusive: an advisory file lock serializes concurrent builders of the same
  artifact (e.g. the jobs of a Hydra multirun), and the later ones reuse the first one's result.
  A cache shared by several machines (SLURM, Ray) needs a filesystem whose ``flock`` locks hold
  across them (NFSv4 does; NFS mounted ``local_lock=flock`` or ``all``, Lustre's ``localflock``
  do not): with node-local locks two builders would not exclude each other, and one would
  delete the other's build in progress as a killed builder's leftover.
- Reuse is checked: the manifest of an existing artifact must match the expected key, and a
  failure to read it is reported as an :class:`ArtifactError` naming the directory and the fix.
- Reuse is verified: the manifest records a SHA-256 of every file, and every file is checked
  against it before the artifact is loaded, so a changed byte is an error naming the file (the
  artifact is corrupt: delete it and it is rebuilt), never data silently trained or acted on.
  An artifact that passes and still fails to load is intact: the cause is this machine (a
  device, a package, a version), and the artifact is kept.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import logging
import os
import re
import shutil
import uuid
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

from dyne_torchrl.checkpoint import file_sha256

logger = logging.getLogger(__name__)

T = TypeVar("T")

MANIFEST = "manifest.json"


class ArtifactError(RuntimeError):
    """A cached artifact is incomplete, corrupt, or was made for other settings."""


def file_checksums(path: Path) -> dict[str, str]:
    """SHA-256 of every file under ``path`` (the manifest excluded), by relative path."""
    files = sorted(p for p in path.rglob("*") if p.is_file() and p.name != MANIFEST)
    return {str(file.relative_to(path)): file_sha256(file) for file in files}


def verify_checksums(path: Path, manifest: Mapping[str, Any]) -> None:
    """Raise an :class:`ArtifactError` naming every file of ``path`` that is missing or whose
    bytes differ from the SHA-256 its manifest recorded; a file the manifest does not list is
    never read by a loader and is left alone.

    An artifact made before manifests recorded checksums cannot be verified: it is used as it
    is, with a warning.
    """
    recorded = manifest.get("files")
    if recorded is None:
        logger.warning("%s predates checksums: its files cannot be verified", path)
        return
    damaged = []
    for name, expected in sorted(recorded.items()):
        file = path / name
        if not file.is_file():
            damaged.append(f"{file} is missing")
        elif file_sha256(file) != expected:
            damaged.append(f"{file} does not match its recorded SHA-256")
    if damaged:
        raise ArtifactError(
            f"The cached artifact {path} is corrupt: {'; '.join(damaged)}. Its files changed "
            f"after it was built, so it must not be used. {_fix(path)}"
        )


def _load_failure(path: Path, manifest: dict[str, Any], err: Exception) -> ArtifactError:
    """What a failed load of a verified artifact means: the cause is not in its bytes."""
    if manifest.get("files") is None:
        return ArtifactError(
            f"{path} could not be loaded ({err!r}); it predates checksums, so whether its files "
            f"are damaged is unknown. If the error names a device, a package or a version, fix "
            f"that and keep the artifact; if it is about the files' contents: {_fix(path)}"
        )
    return ArtifactError(
        f"{path} is intact (its files match their checksums) but could not be loaded here: "
        f"{err!r}. Fix that cause (e.g. the device, an installed package or its version); do "
        "not delete the artifact."
    )


def config_hash(key: Mapping[str, Any]) -> str:
    """A short, stable digest of a JSON-able mapping (order of keys does not matter)."""
    blob = json.dumps(key, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def artifact_path(cache_dir: str | os.PathLike, kind: str, key: Mapping[str, Any]) -> Path:
    """Where the artifact of this kind and key lives (whether or not it exists yet)."""
    return Path(cache_dir) / f"{kind}-{config_hash(key)}"


@contextmanager
def file_lock(path: Path) -> Iterator[None]:
    """Holds an exclusive advisory lock on ``path`` (created if needed) for the block."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _remove_leftovers(path: Path) -> None:
    """Deletes the temporary siblings of ``path`` that killed builders left behind.

    A build's temporary directory is only ever made while its artifact's lock is held, so one
    found by the lock's holder belongs to a builder that died without its cleanup (SIGKILL,
    a power cut): it is never anyone's work in progress.
    """
    name = re.compile(rf"\.{re.escape(path.name)}\.[0-9a-f]{{32}}\.tmp")  # build_or_load's tmp
    for leftover in path.parent.glob(f".{path.name}.*.tmp"):
        if leftover.is_dir() and name.fullmatch(leftover.name):
            logger.info("Removing %s, the leftover of a killed build", leftover)
            shutil.rmtree(leftover, ignore_errors=True)


def _fix(path: Path) -> str:
    return f"Delete that artifact directory; it is rebuilt on the next run: rm -r '{path}'"


def read_manifest(path: Path, kind: str, key: Mapping[str, Any]) -> dict[str, Any]:
    """Reads ``path``'s manifest and checks it was made for ``kind`` and ``key``."""
    manifest_file = path / MANIFEST
    try:
        manifest = json.loads(manifest_file.read_text())
    except FileNotFoundError as err:
        raise ArtifactError(f"{path} has no {MANIFEST}: it is incomplete. {_fix(path)}") from err
    except (OSError, ValueError) as err:
        raise ArtifactError(f"{manifest_file} is unreadable ({err}). {_fix(path)}") from err
    expected = json.loads(json.dumps(dict(key)))
    if manifest.get("kind") != kind or manifest.get("key") != expected:
        found = manifest.get("key")
        diff = sorted(
            name
            for name in set(expected) | set(found or {})
            if not isinstance(found, dict) or found.get(name) != expected.get(name)
        )
        raise ArtifactError(
            f"{path} was made for other settings than the ones requested "
            f"(kind {manifest.get('kind')!r} vs {kind!r}; differing entries: {diff}). "
            f"It must not be reused. {_fix(path)}"
        )
    return manifest


def build_or_load(
    cache_dir: str | os.PathLike,
    kind: str,
    key: Mapping[str, Any],
    build: Callable[[Path], Mapping[str, Any] | None],
    load: Callable[[Path, dict[str, Any]], T],
) -> T:
    """Returns ``load(path, manifest)`` for the artifact of ``key``, building it first if absent.

    Args:
        cache_dir: the cache's root directory.
        kind: a name for the artifact's type, prefix of its directory name.
        key: everything that determines the artifact (JSON-able), stored in its manifest.
        build: writes the artifact's files into the directory it is given; may return a
            JSON-able mapping of extra information to keep in the manifest under ``"info"``.
        load: reads the artifact back, once its files matched their recorded checksums; any
            exception it raises becomes an ArtifactError.
    """
    path = artifact_path(cache_dir, kind, key)
    with file_lock(path.with_name(path.name + ".lock")):
        _remove_leftovers(path)  # also beside a built artifact: no later build would see them
        reused = path.exists()
        if reused:
            logger.info("Reusing %s %s", kind, path)
        else:
            logger.info("Building %s %s", kind, path)
            # A hidden sibling on the same filesystem, so that the final rename is atomic.
            tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
            tmp.mkdir()
            try:
                info = build(tmp)
                manifest = {
                    "kind": kind,
                    "key": dict(key),
                    "info": dict(info or {}),
                    "files": file_checksums(tmp),
                }
                (tmp / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True))
                os.replace(tmp, path)
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
    manifest = read_manifest(path, kind, key)
    if reused:  # a build just summed these very files
        verify_checksums(path, manifest)
    try:
        return load(path, manifest)
    except ArtifactError:
        raise
    except Exception as err:
        raise _load_failure(path, manifest, err) from err
