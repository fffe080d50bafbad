"""What verifying a cached artifact costs: its SHA-256 check beside its load, in the same run.

An artifact reused from the cache is checked against the checksums its manifest recorded before
it is loaded (:func:`dyne_torchrl.cache.verify_checksums`). For each artifact below, the
median over ``--repeats`` timings of:

- reuse: the call a run makes (``make_*_dataset`` or the decoder's ``build_or_load``), manifest,
  verification and load;
- load: the same call with the verification left out, as before it existed;
- verify: the verification alone, with the files in the page cache (warm) and after they were
  evicted from it (cold: ``posix_fadvise(DONTNEED)``, as on a run's first read);
- read: reading the same bytes without hashing them, the I/O floor of the verification.

Artifacts: (a) the state window dataset of ReacherVertical at ``--windows`` windows (generated
here); (b) a decoder artifact at the reference sizes (2 -> 400 -> 400 -> 4x2); (c) a pixel
window dataset at ``--pixel-windows`` windows of 64x64 frames, the layout and cache key of
:func:`~dyne_torchrl.data.pixel_windows.make_pixel_window_dataset`, whose frames are random bytes
written straight into the memory map (hashing and loading do not depend on their content, and
rendering 400k frames would take hours).

Run: ``python benchmarks/bench_verify.py [--windows 100000] [--pixel-windows 100000]`` (about
5 GB of disk for the pixel dataset, in a temporary folder under ``--dir``).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from unittest import mock

import torch
from tensordict import TensorDict

from dyne_torchrl import cache as artifact_cache
from dyne_torchrl.cache import MANIFEST, artifact_path, build_or_load, verify_checksums
from dyne_torchrl.data.pixel_windows import (
    make_pixel_window_dataset,
    pixel_window_dataset_key,
    windows_per_episode,
)
from dyne_torchrl.data.windows import make_window_dataset, window_dataset_key
from dyne_torchrl.embedding.artifact import load_decoder_artifact, save_stage
from dyne_torchrl.embedding.config import StateEmbeddingSettings
from dyne_torchrl.modules.action_embedding import ActionDecoder

TASK, K, EPISODE_STEPS, IMAGE_SIZE, ACTION_DIM = "reacher_vertical", 4, 100, 64, 2


def median_seconds(fn: Callable[[], object], repeats: int, before=None) -> float:
    times = []
    for _ in range(repeats):
        if before is not None:
            before()
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def artifact_files(path: Path) -> list[Path]:
    return [file for file in path.rglob("*") if file.is_file() and file.name != MANIFEST]


def evict(path: Path) -> None:
    """Drop the artifact's files from the page cache (written back first)."""
    gc.collect()  # memory maps of an earlier load hold their pages
    for file in artifact_files(path):
        fd = os.open(file, os.O_RDONLY)
        try:
            os.fsync(fd)
            os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
        finally:
            os.close(fd)


def read_files(path: Path) -> None:
    buffer = bytearray(1 << 20)
    for file in artifact_files(path):
        with open(file, "rb", buffering=0) as handle:
            while handle.readinto(buffer):
                pass


def report(name: str, path: Path, reuse: Callable[[], object], repeats: int) -> None:
    manifest = json.loads((path / MANIFEST).read_text())
    size = sum(file.stat().st_size for file in artifact_files(path))

    def unverified() -> object:
        with mock.patch.object(artifact_cache, "verify_checksums", lambda path, manifest: None):
            return reuse()

    rows = {
        "reuse": median_seconds(reuse, repeats),
        "load": median_seconds(unverified, repeats),
        "verify (warm)": median_seconds(lambda: verify_checksums(path, manifest), repeats),
        "read (warm)": median_seconds(lambda: read_files(path), repeats),
        "verify (cold)": median_seconds(
            lambda: verify_checksums(path, manifest), repeats, lambda: evict(path)
        ),
        "read (cold)": median_seconds(lambda: read_files(path), repeats, lambda: evict(path)),
    }
    gigabytes = size / 1e9
    print(f"{name}: {size / 1e6:,.1f} MB in {len(manifest['files'])} files")
    for row, seconds in rows.items():
        rate = f"{gigabytes / seconds:6.2f} GB/s" if row.startswith(("verify", "read")) else ""
        print(f"    {row:14s} {seconds * 1e3:10.1f} ms  {rate}")


def state_dataset(cache: Path, windows: int, repeats: int) -> None:
    settings = {"k": K, "size": windows, "seed": 0, "num_envs": 100}
    start = time.perf_counter()
    make_window_dataset(TASK, episode_steps=EPISODE_STEPS, cache_dir=cache, **settings)
    print(f"(a) generated {windows} state windows in {time.perf_counter() - start:.1f} s")
    path = artifact_path(
        cache, "windows", window_dataset_key(TASK, episode_steps=EPISODE_STEPS, **settings)
    )

    def reuse():
        return make_window_dataset(TASK, episode_steps=EPISODE_STEPS, cache_dir=cache, **settings)

    report(f"(a) state windows, {windows}", path, reuse, repeats)


def decoder_artifact(cache: Path, repeats: int) -> None:
    config = StateEmbeddingSettings(task=TASK)
    decoder = ActionDecoder(ACTION_DIM, config.k, hidden=config.hidden, layers=config.dec_layers)
    decoder.set_latent_stats(torch.zeros(ACTION_DIM), torch.ones(ACTION_DIM), 3.0)
    key = {"benchmark": "decoder"}

    def build(path: Path) -> dict[str, int]:
        save_stage(path, config, {}, decoder=decoder)
        return {"action_dim": ACTION_DIM, "embed_dim": ACTION_DIM}

    def load(path: Path, manifest: dict):
        return load_decoder_artifact(path, manifest, config, torch.device("cpu"))

    def reuse():
        return build_or_load(cache, "decoder", key, build, load)

    reuse()
    report("(b) decoder", artifact_path(cache, "decoder", key), reuse, repeats)


def pixel_dataset(cache: Path, windows: int, repeats: int) -> None:
    settings = {
        "k": K,
        "size": windows,
        "stride": K,
        "seed": 0,
        "num_envs": 100,
        "episode_steps": EPISODE_STEPS,
        "warmup_steps": 0,
        "image_size": IMAGE_SIZE,
    }
    key = pixel_window_dataset_key(TASK, **settings)
    episodes = math.ceil(windows / windows_per_episode(EPISODE_STEPS, K, K))
    frames = (episodes, EPISODE_STEPS + 1, 3, IMAGE_SIZE, IMAGE_SIZE)
    template = TensorDict(
        {
            "frames": torch.zeros((), dtype=torch.uint8).expand(frames),
            "action": torch.zeros(()).expand(episodes, EPISODE_STEPS, ACTION_DIM),
        },
        batch_size=[episodes],
    )

    def build(path: Path) -> dict[str, int]:
        out = template.memmap_like(path / "data", copy_existing=False)
        generator = torch.Generator().manual_seed(0)
        for first in range(0, episodes, 100):
            rows = out["frames"][first : first + 100]
            rows.copy_(torch.randint(0, 256, rows.shape, dtype=torch.uint8, generator=generator))
        out["action"].uniform_(-1, 1)
        return {"action_dim": ACTION_DIM, "episodes": episodes}

    start = time.perf_counter()
    build_or_load(cache, "pixel_windows", key, build, lambda path, manifest: None)
    print(f"(c) wrote {episodes} episodes of random frames in {time.perf_counter() - start:.1f} s")

    def reuse():
        return make_pixel_window_dataset(TASK, **settings, cache_dir=cache)

    path = artifact_path(cache, "pixel_windows", key)
    report(f"(c) pixel windows, {windows}", path, reuse, repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--windows", type=int, default=100_000, help="state windows")
    parser.add_argument("--pixel-windows", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=3, help="timings per row (median)")
    parser.add_argument("--dir", default=None, help="where the temporary cache goes")
    args = parser.parse_args()
    print(f"torch threads: {torch.get_num_threads()}")
    with tempfile.TemporaryDirectory(dir=args.dir) as cache:
        state_dataset(Path(cache), args.windows, args.repeats)
        decoder_artifact(Path(cache), args.repeats)
        pixel_dataset(Path(cache), args.pixel_windows, args.repeats)


if __name__ == "__main__":
    main()
