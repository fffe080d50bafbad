import json
import re
import subprocess
import sys
import time

import pytest

from dyne_torchrl.cache import ArtifactError, artifact_path, build_or_load, config_hash


def _build(path):
    (path / "value.txt").write_text("42")
    return {"note": "built"}


def _load(path, manifest):
    return int((path / "value.txt").read_text()), manifest["info"]


def test_hash_ignores_key_order_and_tells_settings_apart():
    assert config_hash({"a": 1, "b": 2.0}) == config_hash({"b": 2.0, "a": 1})
    assert config_hash({"a": 1}) != config_hash({"a": 2})


def test_built_once_then_reused(tmp_path):
    calls = []

    def build(path):
        calls.append(path)
        return _build(path)

    key = {"x": 1}
    assert build_or_load(tmp_path, "thing", key, build, _load) == (42, {"note": "built"})
    assert build_or_load(tmp_path, "thing", key, build, _load) == (42, {"note": "built"})
    assert len(calls) == 1
    assert calls[0] != artifact_path(tmp_path, "thing", key)  # built aside, then renamed
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith(".lock")) == [
        artifact_path(tmp_path, "thing", key).name
    ]


def test_a_failed_build_leaves_nothing_behind(tmp_path):
    def failing(path):
        (path / "partial").write_text("")
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        build_or_load(tmp_path, "thing", {"x": 1}, failing, _load)
    assert [p.name for p in tmp_path.iterdir() if not p.name.endswith(".lock")] == []


_KILLED_BUILDER = """
import sys, time
from pathlib import Path
from dyne_torchrl.cache import build_or_load

def build(path):
    (path / "partial").write_text("half")
    Path(sys.argv[2]).write_text("building")
    time.sleep(600)

build_or_load(sys.argv[1], "thing", {"x": 1}, build, lambda path, manifest: None)
"""


def test_a_killed_builders_leftover_is_removed_by_the_next_build_or_load(tmp_path):
    cache, started = tmp_path / "cache", tmp_path / "started"
    builder = subprocess.Popen([sys.executable, "-c", _KILLED_BUILDER, str(cache), str(started)])
    try:
        deadline = time.monotonic() + 60
        while not started.exists():
            assert builder.poll() is None and time.monotonic() < deadline, "builder never ran"
            time.sleep(0.05)
    finally:
        builder.kill()  # SIGKILL: its cleanup never runs
        builder.wait()
    path = artifact_path(cache, "thing", {"x": 1})
    assert len(list(cache.glob(f".{path.name}.*.tmp"))) == 1  # what the kill left
    other = cache / f".{artifact_path(cache, 'thing', {'x': 2}).name}.{'0' * 32}.tmp"
    other.mkdir()  # another key's: not this build's to judge

    assert build_or_load(cache, "thing", {"x": 1}, _build, _load) == (42, {"note": "built"})
    assert sorted(p.name for p in cache.iterdir() if not p.name.endswith(".lock")) == sorted(
        [path.name, other.name]
    )
    # A leftover beside an artifact that exists (its build was redone by a later process) goes
    # at the next load: no build of that key will ever run again to see it.
    late = cache / f".{path.name}.{'1' * 32}.tmp"
    late.mkdir()
    progress = cache / f".{path.name}.progress.pt.tmp"  # another writer's temporary file
    progress.write_text("")
    assert build_or_load(cache, "thing", {"x": 1}, _build, _load) == (42, {"note": "built"})
    assert not late.exists() and other.exists() and progress.exists()


def test_mismatched_incomplete_or_corrupt_artifacts_raise(tmp_path):
    key = {"x": 1}
    build_or_load(tmp_path, "thing", key, _build, _load)
    path = artifact_path(tmp_path, "thing", key)
    manifest = json.loads((path / "manifest.json").read_text())
    (path / "manifest.json").write_text(json.dumps({**manifest, "key": {"x": 2}}))
    with pytest.raises(ArtifactError, match=r"other settings.*\['x'\]"):
        build_or_load(tmp_path, "thing", key, _build, _load)
    (path / "manifest.json").unlink()
    with pytest.raises(ArtifactError, match="incomplete"):
        build_or_load(tmp_path, "thing", key, _build, _load)
    (path / "manifest.json").write_text(json.dumps(manifest))
    (path / "value.txt").write_text("not a number")
    with pytest.raises(ArtifactError, match="corrupt") as error:
        build_or_load(tmp_path, "thing", key, _build, _load)
    assert f"rm -r '{path}'" in str(error.value)


def test_an_intact_artifact_that_fails_to_load_is_not_called_corrupt(tmp_path):
    """A load that fails for a reason outside the artifact's bytes (here, as with device=cuda on
    a CPU-only torch, an error of the loader) names it and never advises deleting the cache."""
    key = {"x": 1}
    build_or_load(tmp_path, "thing", key, _build, _load)
    path = artifact_path(tmp_path, "thing", key)

    def needs_cuda(path, manifest):
        raise AssertionError("Torch not compiled with CUDA enabled")

    with pytest.raises(ArtifactError, match="intact") as error:
        build_or_load(tmp_path, "thing", key, _build, needs_cuda)
    assert "corrupt" not in str(error.value) and "rm -r" not in str(error.value)
    assert "Torch not compiled with CUDA enabled" in str(error.value)
    assert build_or_load(tmp_path, "thing", key, _build, _load) == (42, {"note": "built"})  # kept
    # An artifact from before checksums: the cause is unknown, both remedies are named.
    manifest = json.loads((path / "manifest.json").read_text())
    manifest.pop("files")
    (path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ArtifactError, match="predates checksums"):
        build_or_load(tmp_path, "thing", key, _build, needs_cuda)


def test_a_changed_byte_is_refused_before_the_load(tmp_path):
    """A file whose content still loads (here "43" for "42") is refused by its checksum before
    the loader runs, naming the file and the fix; a file the manifest does not list is left
    alone, and a missing one is named too."""
    key = {"x": 1}
    build_or_load(tmp_path, "thing", key, _build, _load)
    path = artifact_path(tmp_path, "thing", key)
    loads = []

    def load(path, manifest):
        loads.append(path)
        return _load(path, manifest)

    (path / "notes.txt").write_text("a user's file")
    assert build_or_load(tmp_path, "thing", key, _build, load) == (42, {"note": "built"})
    (path / "value.txt").write_text("43")
    with pytest.raises(ArtifactError, match="corrupt") as error:
        build_or_load(tmp_path, "thing", key, _build, load)
    message = str(error.value)
    assert f"{path / 'value.txt'} does not match its recorded SHA-256" in message
    assert f"rm -r '{path}'" in message and "rebuilt on the next run" in message
    assert len(loads) == 1  # the changed artifact was never loaded
    (path / "value.txt").unlink()
    with pytest.raises(ArtifactError, match=re.escape(f"{path / 'value.txt'} is missing")):
        build_or_load(tmp_path, "thing", key, _build, load)
