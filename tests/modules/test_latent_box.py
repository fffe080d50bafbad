"""DynE-TD3's latent box: the reference's ``[-max_e, max_e]^d`` and the per-dimension box of the
data latents' quantiles (``agent.latent_box=quantile``), and what acts inside it."""

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from dyne_torchrl.modules.action_embedding import ActionDecoder
from dyne_torchrl.modules.agents import Actor, make_actor
from dyne_torchrl.modules.latent_box import (
    LatentBox,
    latent_quantiles,
    quantile_levels,
    quantile_rows,
)
from dyne_torchrl.modules.plan import PlanExecutor
from dyne_torchrl.modules.warmup import UniformActor

K = 4


def _latents() -> torch.Tensor:
    """A hand-built sample: a skewed dimension, a shifted and widely spread one, and one with a
    single far outlier (which alone sets max |w|)."""
    g = torch.Generator().manual_seed(0)
    skewed = torch.rand(4001, generator=g) ** 3 * 4 - 0.5
    spread = torch.randn(4001, generator=g) * 2 + 1
    outlier = torch.randn(4001, generator=g) * 0.5
    outlier[17] = -9.0
    return torch.stack([skewed, spread, outlier], -1)


def _decoder_with(latents: torch.Tensor) -> ActionDecoder:
    decoder = ActionDecoder(2, K, embed_dim=latents.shape[-1])
    d = latents.shape[-1]
    decoder.set_latent_stats(
        torch.zeros(d), torch.ones(d), latents.abs().max(), latent_quantiles(latents)
    )
    return decoder


def test_the_quantile_table_and_box_are_numpys_quantiles():
    latents = _latents()
    table = latent_quantiles(latents)
    levels = quantile_levels(torch.float64).numpy()
    expected = np.quantile(latents.numpy().astype(np.float64), levels, axis=0)
    np.testing.assert_allclose(table.numpy(), expected, rtol=0, atol=1e-6)
    decoder = _decoder_with(latents)
    for q in (0.99, 0.9, 0.5, 1.0):
        box = LatentBox.from_decoder(decoder, "quantile", q)
        low, high = np.quantile(latents.numpy(), [(1 - q) / 2, (1 + q) / 2], axis=0)
        np.testing.assert_allclose(box.low.numpy(), low, rtol=0, atol=1e-5)
        np.testing.assert_allclose(box.high.numpy(), high, rtol=0, atol=1e-5)
    # q = 1 spans each dimension's minimum and maximum, whose largest |.| is max_e.
    full = LatentBox.from_decoder(decoder, "quantile", 1.0)
    torch.testing.assert_close(full.low, latents.min(0).values)
    torch.testing.assert_close(full.high, latents.max(0).values)
    assert torch.maximum(-full.low, full.high).max() == decoder.max_embedding
    # One outlier sets max_e's box for every dimension; the 0.99 box of its own ignores it.
    tight = LatentBox.from_decoder(decoder, "quantile", 0.99)
    assert tight.high[2] - tight.low[2] < 2 * decoder.max_embedding / 5


def test_the_max_box_is_the_references():
    decoder = _decoder_with(_latents())
    box = LatentBox.from_decoder(decoder, "max")
    assert box == LatentBox(9.0) and box.center is None
    assert (box.low, box.high) == (-9.0, 9.0) and LatentBox.of(9.0) == box
    assert LatentBox.of(box) is box


def test_bad_quantiles_and_a_decoder_without_them_are_refused():
    assert quantile_rows(0.99) == (10, 1990) and quantile_rows(1.0) == (0, 2000)
    for q in (0.0, 1.5, 0.9995):
        with pytest.raises(ValueError, match=r"must be in \(0, 1\] and a multiple of 0\.001"):
            quantile_rows(q)
    bare = ActionDecoder(2, K)
    bare.set_latent_stats(torch.zeros(2), torch.ones(2), 3.0)  # no quantile table
    assert bare.has_latent_stats and not bare.has_latent_quantiles
    with pytest.raises(ValueError, match="needs the quantiles of the data's latents"):
        LatentBox.from_decoder(bare, "quantile", 0.99)
    with pytest.raises(ValueError, match=r"agent\.latent_box must be one of max, quantile"):
        LatentBox.from_decoder(bare, "median")
    # The table is no part of the state dict: the decoders saved before it load as they did.
    assert "latent_quantiles" not in bare.state_dict()
    ActionDecoder(2, K).load_state_dict(bare.state_dict())


def test_what_acts_in_a_quantile_box_stays_inside_it():
    box = LatentBox.from_decoder(_decoder_with(_latents()), "quantile", 0.9)
    actor = Actor(5, 3, box.half_width, hidden=(16,), center=box.center)
    with torch.no_grad():
        action = actor(torch.randn(4000, 5) * 100)  # saturated: the box's faces are reached
    assert ((action >= box.low) & (action <= box.high)).all()
    torch.testing.assert_close(action.min(0).values, box.low, rtol=0, atol=1e-3)
    torch.testing.assert_close(action.max(0).values, box.high, rtol=0, atol=1e-3)
    torch.manual_seed(0)
    uniform = UniformActor(3, box, "observation", "latent_action")
    drawn = uniform(TensorDict({"observation": torch.zeros(4000, 5)}, [4000]))["latent_action"]
    assert ((drawn >= box.low) & (drawn <= box.high)).all()
    assert (drawn.max(0).values - drawn.min(0).values > 0.99 * 2 * box.half_width).all()
    # The plan executor's noise (0.1 of each half-width, here 10) is clamped into the box too.
    decoder = ActionDecoder(2, K, embed_dim=3)
    executor = PlanExecutor(
        make_actor(5, 3, box.half_width, action_key="latent_action", center=box.center),
        decoder,
        noise_std=10 * box.half_width,
        max_latent=box,
    )
    td = TensorDict(
        {
            "observation": torch.randn(500, 5),
            "plan_clock": torch.zeros(500, 1, dtype=torch.long),
            "plan_latent": torch.zeros(500, 3),
            "plan_actions": torch.zeros(500, K, 2),
        },
        [500],
    )
    with set_exploration_type(ExplorationType.RANDOM):
        latent = executor(td)["latent_action"]
    assert ((latent >= box.low) & (latent <= box.high)).all()
    assert (latent == box.low).any() and (latent == box.high).any()


def test_the_default_actor_is_unchanged():
    """Centred on 0, the actor computes max_action * tanh(MLP(s)) and keeps its state dict."""
    torch.manual_seed(0)
    actor = Actor(5, 2, 2.5, hidden=(8,))
    assert set(actor.state_dict()) == {
        "max_action",
        "net.0.weight",
        "net.0.bias",
        "net.2.weight",
        "net.2.bias",
    }
    s = torch.randn(10, 5)
    assert torch.equal(actor(s), 2.5 * torch.tanh(actor.net(s)))
