"""One name per variant (``dyne_torchrl.config.naming``): tables, wandb group and run directory."""

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import dyne_torchrl  # noqa: F401  (registers the schema and the dyne_run resolver)
from dyne_torchrl.config import ConfigError
from dyne_torchrl.config.naming import (
    VARIANTS,
    null_variant,
    path_name,
    run_group,
    run_path,
    variant_name,
)
from dyne_torchrl.results.variants import variant_sort_key
from tests.test_config import ROOT


def config(agent="dyne_td3", **settings):
    """A run's config from dotted keys: ``config(**{"iso.kind": "iso"})``."""
    return OmegaConf.from_dotlist(
        [f"agent.name={agent}", *(f"{k}={v}" for k, v in settings.items())]
    )


def iso(kind, target="decoder", nu_d=1e-4, nu_e=1e-3, **settings):
    return config(
        **{
            "iso.kind": kind,
            "iso.target": target,
            "iso.decoder_coeff": nu_d,
            "iso.encoder_coeff": nu_e,
            **settings,
        }
    )


@pytest.mark.parametrize(
    ("cfg", "name"),
    [
        (config("td3"), "TD3"),
        (config("pixel_td3"), "TD3"),  # raw actions from pixels: obs tells it apart
        (config("pixel_td3", **{"obs.name": "pixels"}), "TD3"),
        # TD3 on the frozen state encoder's features: not pixel_td3, another directory.
        (config("td3", **{"obs.name": "pixels"}), "S-DynE-TD3"),
        (config("td3", **{"iso.kind": "iso", "iso.target": "both"}), "TD3"),  # iso ignored
        (config(), "DynE-TD3"),
        (iso("iso"), "iso-TD3"),
        (iso("log"), "iso-log-TD3"),
        (iso("harmonic"), "iso-harmonic-TD3"),
        (iso("relaxed"), "relaxed-TD3"),
        (iso("iso", "both"), "iso-enc-TD3"),  # the seed's Fig. 5
        (iso("log", "both"), "iso-log-enc-TD3"),
        (iso("iso", "encoder"), "iso-enc-only-TD3"),
    ],
)
def test_variants_are_named_as_in_the_seed(cfg, name):
    assert variant_name(cfg) == name
    assert name in VARIANTS


def test_unknown_variants_are_rejected_naming_the_setting():
    assert len(set(VARIANTS)) == len(VARIANTS)
    with pytest.raises(ConfigError, match=r"iso\.kind 'quadratic'"):
        variant_name(iso("quadratic"))
    with pytest.raises(ConfigError, match="agent 'ppo'"):
        variant_name(config("ppo"))


def test_variants_away_from_the_paper_weights_say_so():
    assert variant_name(iso("log", nu_d=0.01)) == "iso-log-TD3 (ν_d=0.01)"
    # nu_e regularizes nothing with target=decoder: it stays out of the name.
    assert variant_name(iso("iso", nu_e=1.0)) == "iso-TD3"
    both = variant_name(iso("iso", "both", nu_d=0.1, nu_e=0.5, **{"iso.reduction": "sum"}))
    assert both == "iso-enc-TD3 (ν_d=0.1, ν_e=0.5, sum over the batch)"
    ordered = sorted(
        ["iso-log-TD3 (ν_d=0.01)", "TD3", "iso-log-TD3", "DynE-TD3"], key=variant_sort_key
    )
    assert ordered == ["TD3", "DynE-TD3", "iso-log-TD3", "iso-log-TD3 (ν_d=0.01)"]
    assert np.isfinite(variant_sort_key("unknown")[0])


def test_a_redrawn_decoder_is_a_null_draw_at_nu_0_and_another_draw_otherwise():
    assert variant_name(config(**{"embedding.decoder_seed": 1})) == "DynE-TD3 (null)"
    assert variant_name(config("td3", **{"embedding.decoder_seed": 1})) == "TD3"  # no decoder
    redrawn = iso("iso", nu_d=0.01, **{"embedding.decoder_seed": 2})
    assert variant_name(redrawn) == "iso-TD3 (ν_d=0.01, redrawn decoder)"
    sac = config("dyne_sac", **{"agent.alpha_init": 0.05, "embedding.decoder_seed": 3})
    assert variant_name(sac) == "DynE-SAC (α_0=0.05, null)"
    assert null_variant("DynE-TD3") == "DynE-TD3 (null)"
    assert null_variant("DynE-SAC (α_0=0.05)") == variant_name(sac)


def test_embedding_and_td3_settings_that_make_another_variant_are_named():
    ablation = config(
        **{"embedding.dataset_size": 10000, "embedding.k": 2, "embedding.embed_dim": 12}
    )
    assert variant_name(ablation) == "DynE-TD3 (10k windows, k=2, d_z=12)"
    defaults = config(**{"embedding.dataset_size": 100000, "embedding.k": 4})
    assert variant_name(defaults) == "DynE-TD3"
    ou = {"embedding.behaviour": "ou", "embedding.ou_theta": 0.25, "embedding.ou_sigma": 1.0}
    assert variant_name(config(**ou)) == "DynE-TD3 (OU data)"
    assert variant_name(config(**{**ou, "embedding.ou_sigma": 0.5})) == (
        "DynE-TD3 (OU data θ=0.25 σ=0.5)"
    )
    box = {"agent.latent_box": "quantile", "agent.latent_quantile": 0.99}
    assert variant_name(config(**box)) == "DynE-TD3 (quantile box q=0.99)"
    assert variant_name(config(**{"agent.latent_box": "max"})) == "DynE-TD3"
    # The decoder's norm term (eq. 3): another weight or form is another decoder.
    assert variant_name(config(**{"embedding.eta": 0.0})) == "DynE-TD3 (η=0)"
    assert variant_name(config(**{"embedding.eta": 1e-4, "embedding.norm": "reference"})) == (
        "DynE-TD3"
    )
    assert variant_name(config(**{"embedding.norm": "squared"})) == "DynE-TD3 (squared norm)"
    assert path_name("DynE-TD3 (η=0.001, squared norm)") == "DynE-TD3_eta=0.001_squared-norm"
    # TD3 has no embedding: its dataset settings are not its variant; the TD3 profile is.
    paper = config("td3", **{"embedding.dataset_size": 10000, "env.td3.name": "paper_2018"})
    assert variant_name(paper) == "TD3 (TD3 2018 settings)"
    assert variant_name(config("td3", **{"env.td3.name": "current"})) == "TD3"


def test_the_path_name_is_one_directory_name_that_keeps_variants_apart():
    assert (
        path_name("iso-TD3 (ν_d=0.01, sum over the batch)")
        == "iso-TD3_nu_d=0.01_sum-over-the-batch"
    )
    assert path_name("DynE-SAC (α_0=0.05, null)") == "DynE-SAC_alpha_0=0.05_null"
    assert path_name("DynE-TD3 (OU data θ=0.25 σ=0.5)") == "DynE-TD3_OU-data-theta=0.25-sigma=0.5"
    names = [
        variant_name(iso(kind, nu_d=nu)) for kind in ("iso", "log") for nu in (1e-4, 0.01, 0.1)
    ]
    paths = [path_name(name) for name in names]
    assert len(set(paths)) == len(paths) and not any(c in "".join(paths) for c in " (),/")
    assert all(path.isascii() for path in paths)


def _compose(*overrides):
    with initialize_config_dir(str(ROOT / "conf"), version_base=None):
        return compose("config", overrides=list(overrides), return_hydra_config=True)


def test_the_run_directory_wandb_group_and_tables_share_the_name():
    cfg = _compose("iso=iso", "iso.decoder_coeff=0.01", "seed=3")
    name = variant_name(cfg)
    assert name == "iso-TD3 (ν_d=0.01)"
    assert cfg.hydra.run.dir == "outputs/reacher_vertical/state/iso-TD3_nu_d=0.01/seed3"
    assert cfg.hydra.sweep.subdir == "reacher_vertical/state/iso-TD3_nu_d=0.01/seed3"
    assert run_group(cfg) == f"reacher_vertical/state/{name}"
    # Two sweeps at another nu, or the paper's, land in other directories.
    assert _compose("iso=iso", "seed=3").hydra.run.dir.endswith("/iso-TD3/seed3")
    null = _compose("embedding.decoder_seed=2", "seed=1")
    assert null.hydra.run.dir == "outputs/reacher_vertical/state/DynE-TD3_null/seed1_dseed2"
    assert run_path(_compose("agent=td3", "embedding.decoder_seed=2")) == "TD3/seed0"
    pixels = {agent: _compose("obs=pixels", f"agent={agent}").hydra.run.dir
              for agent in ("td3", "pixel_td3")}  # fmt: skip
    assert pixels == {
        "td3": "outputs/reacher_vertical/pixels/S-DynE-TD3/seed0",
        "pixel_td3": "outputs/reacher_vertical/pixels/TD3/seed0",
    }
    # An embedding job has no agent: its group names the DynE-TD3 variant that acts through it.
    with initialize_config_dir(str(ROOT / "conf"), version_base=None):
        embedding = compose("train_embedding", overrides=["iso=iso", "iso.decoder_coeff=0.01"])
    assert run_group(embedding) == "reacher_vertical/state/embedding/iso-TD3 (ν_d=0.01)"
    halfcheetah = _compose("env=halfcheetah", "agent=td3", "env/td3=paper_2018")
    assert halfcheetah.hydra.run.dir == "outputs/halfcheetah/state/TD3_TD3-2018-settings/seed0"
