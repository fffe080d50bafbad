"""IsoSettings: the typed ``iso`` group that reaches IsometricLoss and the embedding stages."""

from dataclasses import replace

import pytest
import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

import dyne_torchrl  # noqa: F401  (registers the schema)
from dyne_torchrl.config.schema import IsoSchema, choices
from dyne_torchrl.objectives.iso_settings import (
    ISO_TARGETS,
    KINDS,
    LATENT_METRICS,
    REDUCTIONS,
    SAMPLINGS,
    IsoSettings,
)
from dyne_torchrl.objectives.isometric import IsometricLoss
from tests.test_config import ROOT


def test_the_schema_offers_the_choices_the_settings_accept():
    for name, options in (
        ("target", tuple(ISO_TARGETS)),
        ("sampling", SAMPLINGS),
        ("reduction", REDUCTIONS),
        ("latent_metric", LATENT_METRICS),
    ):
        assert set(choices(IsoSchema, name)) == set(options)
    assert set(choices(IsoSchema, "kind")) == {None, *KINDS}


def test_the_iso_group_becomes_settings_once_and_none_regularizes_nothing():
    with initialize_config_dir(str(ROOT / "conf"), version_base=None):
        harmonic = compose("config", overrides=["iso=harmonic", "iso.target=both"]).iso
        none = compose("config").iso
    settings = IsoSettings.coerce(harmonic)
    assert settings == IsoSettings(
        kind="harmonic", target="both", decoder_coeff=harmonic.decoder_coeff
    )
    assert IsoSettings.coerce(none) is None and IsoSettings.coerce(None) is None
    assert IsoSettings.coerce(settings) is settings
    with pytest.raises(ValueError, match=r"Unknown iso settings \['weight'\]"):
        IsoSettings.coerce({"kind": "iso", "weight": 1.0})


def test_each_map_reads_its_own_weight():
    both = IsoSettings(kind="iso", target="both", decoder_coeff=0.1, encoder_coeff=0.5)
    assert (both.coeff("decoder"), both.coeff("encoder")) == (0.1, 0.5)  # ν_d (eq. 10), ν_e (eq. 8)
    assert both.regularizes("encoder") and both.regularizes("decoder")
    decoder_only = replace(both, target="decoder")
    assert not decoder_only.regularizes("encoder")
    assert decoder_only.resolved_latent_metric() == "whitened"
    assert both.resolved_latent_metric() == "raw"  # both maps in the encoder's raw z
    with pytest.raises(ValueError, match="Unknown map 'critic'"):
        both.coeff("critic")


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"kind": "quadratic"}, "iso.kind='quadratic' is not one of"),
        ({"kind": "iso", "target": "critic"}, "iso.target='critic' is not one of"),
        ({"kind": "iso", "sampling": "grid"}, "iso.sampling='grid'"),
        ({"kind": "iso", "reduction": "max"}, "iso.reduction='max'"),
        ({"kind": "iso", "decoder_coeff": -1.0}, r"iso.decoder_coeff=-1.0 must be a finite"),
        ({"kind": "iso", "encoder_coeff": float("nan")}, "iso.encoder_coeff=nan"),
        (
            {"kind": "iso", "target": "encoder", "latent_metric": "whitened"},
            "latent_metric=whitened cannot apply to the encoder",
        ),
    ],
)
def test_bad_settings_are_refused_naming_the_setting(settings, message):
    with pytest.raises(ValueError, match=message):
        IsoSettings(**settings)


def test_the_loss_from_settings_is_the_loss_from_its_arguments():
    torch.manual_seed(0)
    net = nn.Sequential(nn.Linear(2, 16), nn.SELU(), nn.Linear(16, 8), nn.Unflatten(-1, (4, 2)))
    decoder = TensorDictModule(net, in_keys=["latent"], out_keys=["action_sequence"])
    settings = IsoSettings(kind="log", target="both", decoder_coeff=0.01, reduction="sum")
    typed = IsometricLoss.from_settings(decoder, settings, "decoder")
    direct = IsometricLoss(decoder, kind="log", coeff=0.01, reduction="sum")
    batch = TensorDict({"latent": torch.randn(32, 2)}, [32])
    assert torch.equal(typed(batch.clone())["loss_iso"], direct(batch.clone())["loss_iso"])
    assert float(typed.coeff) == pytest.approx(0.01)
    with pytest.raises(ValueError, match="does not regularize the encoder"):
        IsometricLoss.from_settings(decoder, replace(settings, target="decoder"), "encoder")
