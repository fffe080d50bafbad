"""Cost of the isometric regularizer (eq. 10) in a decoder training step (eq. 3), side by side.

The decoder ``d_a`` is a 2 -> 400 -> 400 -> 8 SELU MLP with a tanh, reshaped to (k=4, 2); the
frozen encoder mean ``mu`` an 8 -> 400 -> 400 -> 2 SELU MLP (the shapes of SPEC §2-3). One step
decodes a batch of 128 whitened latents, re-encodes them, adds the norm term and, except for
the plain step, ``IsometricLoss`` on the decoder, then runs Adam. Variants are interleaved in
rounds so that load from other processes spreads evenly over them; the table reports the median
step time. ``write_output`` lets the reconstruction reuse the decoder output of the Jacobian
pass. A second table times the encoder-side loss (eq. 8, a wide map: reverse mode) alone.

Run: ``python benchmarks/bench_iso.py`` (about 20 s on 2 idle CPU cores).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import MLP

from dyne_torchrl.objectives.isometric import IsometricLoss

BATCH, K, ACTION_DIM, LATENT_DIM, HIDDEN = 128, 4, 2, 2, 400


def make_decoder() -> TensorDictModule:
    net = nn.Sequential(
        MLP(
            in_features=LATENT_DIM,
            out_features=K * ACTION_DIM,
            num_cells=[HIDDEN, HIDDEN],
            activation_class=nn.SELU,
        ),
        nn.Tanh(),
        nn.Unflatten(-1, (K, ACTION_DIM)),
    )
    return TensorDictModule(net, in_keys=["latent_action"], out_keys=["action_sequence"])


def make_encoder_mean() -> TensorDictModule:
    net = nn.Sequential(
        nn.Flatten(-2),
        MLP(
            in_features=K * ACTION_DIM,
            out_features=LATENT_DIM,
            num_cells=[HIDDEN, HIDDEN],
            activation_class=nn.SELU,
        ),
    )
    return TensorDictModule(net, in_keys=["action_sequence"], out_keys=["latent_mean"])


def decoder_step(
    decoder: TensorDictModule,
    encoder_mean: TensorDictModule,
    iso: IsometricLoss | None,
) -> Callable[[TensorDict], None]:
    """Eq. 3 (plus eq. 10 when ``iso`` is given); with ``iso.write_output`` the reconstruction
    reuses the decoded actions of the Jacobian pass instead of decoding again."""
    optimizer = torch.optim.Adam(decoder.parameters(), lr=1e-4)
    shared = iso is not None and iso.write_output

    def step(batch: TensorDict) -> None:
        w = batch["latent_action"]
        loss = 0.0
        if iso is not None:
            loss = iso(batch)["loss_iso"]
        actions = batch["action_sequence"] if shared else decoder.module(w)
        reconstruction = (encoder_mean.module(actions) - w).square().mean()
        loss = loss + reconstruction + 1e-4 * actions.norm(dim=-1).sum()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    return step


def encoder_iso_step(iso: IsometricLoss) -> Callable[[TensorDict], None]:
    def step(batch: TensorDict) -> None:
        iso(batch)["loss_iso"].backward()

    return step


def median_ms(
    steps: dict[str, Callable[[TensorDict], None]],
    batch: TensorDict,
    rounds: int,
    per_round: int,
    warmup: int,
) -> dict[str, float]:
    times: dict[str, list[float]] = {name: [] for name in steps}
    for step in steps.values():
        for _ in range(warmup):
            step(batch)
    for _ in range(rounds):
        for name, step in steps.items():
            for _ in range(per_round):
                start = time.perf_counter()
                step(batch)
                times[name].append(time.perf_counter() - start)
    return {name: 1e3 * statistics.median(values) for name, values in times.items()}


def print_table(title: str, results: dict[str, float], baseline: str) -> None:
    print(f"\n{title} (ratio vs {baseline!r})")
    print(f"{'variant':<28}{'ms/step':>10}{'ratio':>8}")
    for name, ms in results.items():
        print(f"{name:<28}{ms:>10.2f}{ms / results[baseline]:>8.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--per-round", type=int, default=40)
    parser.add_argument("--warmup", type=int, default=10)
    args = parser.parse_args()
    torch.manual_seed(0)
    timing = {"rounds": args.rounds, "per_round": args.per_round, "warmup": args.warmup}
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, batch {BATCH}")

    decoder, encoder_mean = make_decoder(), make_encoder_mean().requires_grad_(False)
    latents = TensorDict({"latent_action": torch.randn(BATCH, LATENT_DIM)}, [BATCH])
    steps = {"plain (eq. 3)": decoder_step(decoder, encoder_mean, None)}
    for kind in ("iso", "log", "harmonic", "relaxed"):
        iso = IsometricLoss(decoder, kind=kind, coeff=1e-4)
        assert iso.uses_fast_path
        steps[f"+ {kind}"] = decoder_step(decoder, encoder_mean, iso)
    shared = IsometricLoss(decoder, kind="iso", coeff=1e-4, write_output=True)
    steps["+ iso, write_output"] = decoder_step(decoder, encoder_mean, shared)
    generic = IsometricLoss(decoder, kind="iso", coeff=1e-4, fast_path=False)
    steps["+ iso, torch.func jacfwd"] = decoder_step(decoder, encoder_mean, generic)
    print_table("decoder training step", median_ms(steps, latents, **timing), "plain (eq. 3)")

    encoder_mean.requires_grad_(True)
    steps = {
        "iso, hand reverse mode": encoder_iso_step(IsometricLoss(encoder_mean, coeff=1e-3)),
        "iso, torch.func jacrev": encoder_iso_step(
            IsometricLoss(encoder_mean, coeff=1e-3, fast_path=False)
        ),
    }
    windows = TensorDict({"action_sequence": 2 * torch.rand(BATCH, K, ACTION_DIM) - 1}, [BATCH])
    print_table(
        "encoder-mean loss alone (forward + backward)",
        median_ms(steps, windows, **timing),
        "iso, torch.func jacrev",
    )


if __name__ == "__main__":
    main()
