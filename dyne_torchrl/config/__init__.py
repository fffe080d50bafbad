"""The typed Hydra config: its schema, the checks of what types cannot say, the Hydra callback.

:mod:`~dyne_torchrl.config.schema` is one dataclass per group, registered in the ConfigStore
(:mod:`~dyne_torchrl.config.store`), so that OmegaConf refuses a key the schema lacks and a value
of the wrong type while it composes the config; :mod:`~dyne_torchrl.config.checks` refuses, before
any dataset, embedding or output directory is made, what the types cannot say (choices, ranges,
whole counts, rules across groups, directories that can be written);
:mod:`~dyne_torchrl.config.callback` runs those checks as a Hydra callback, for a single run and
for every job of a multirun before the first starts; :mod:`~dyne_torchrl.config.embedding_schema`
derives the embedding groups' schema from the settings dataclasses,
:mod:`~dyne_torchrl.config.places` tries the folders and the device a run needs, and
:mod:`~dyne_torchrl.config.naming` names each variant.

The names here are what the scripts and ``conf/*.yaml`` use: ``check_config``, ``ConfigError``,
``warn_ignored_settings``, ``register_configs`` and the callback
``_target_: dyne_torchrl.config.CheckConfig``.
"""

from dyne_torchrl.config.callback import CheckConfig
from dyne_torchrl.config.checks import ConfigError, check_config, warn_ignored_settings
from dyne_torchrl.config.store import register_configs

__all__ = [
    "CheckConfig",
    "ConfigError",
    "check_config",
    "register_configs",
    "warn_ignored_settings",
]
