"""The typed config's schemas stored in Hydra's ConfigStore, where ``conf/*.yaml`` finds them.

The one module that imports every schema: :mod:`~dyne_torchrl.config.schema`'s groups and jobs,
and the embedding groups that :mod:`~dyne_torchrl.config.embedding_schema` derives from the
settings dataclasses. The second builds on the first, so storing them belongs to neither (inside
``schema`` it was an import cycle).
"""

from __future__ import annotations

from hydra.core.config_store import ConfigStore

from dyne_torchrl.config.embedding_schema import settings_schema
from dyne_torchrl.config.schema import (
    AgentSchema,
    ConfigSchema,
    EmbeddingJobSchema,
    EnvSchema,
    IsoSchema,
    LoggerSchema,
    NuSweepJobSchema,
    ObsSchema,
    SacConfigSchema,
)
from dyne_torchrl.embedding.config import (
    RENAMED_SETTINGS,
    PixelEmbeddingSettings,
    StateEmbeddingSettings,
)


def register_configs() -> None:
    """Store every schema in Hydra's ConfigStore (idempotent)."""
    store = ConfigStore.instance()
    store.store(name="base_config", node=ConfigSchema)
    store.store(name="base_embedding_job", node=EmbeddingJobSchema)
    store.store(name="base_nu_sweep_job", node=NuSweepJobSchema)
    store.store(name="base_sac_config", node=SacConfigSchema)
    for group, schema in (
        ("env", EnvSchema),
        ("obs", ObsSchema),
        ("agent", AgentSchema),
        ("iso", IsoSchema),
        ("logger", LoggerSchema),
    ):
        store.store(group=group, name=f"base_{group}", node=schema)
    for option, config_class, schema in (
        ("state", StateEmbeddingSettings, "state"),
        ("pixels", PixelEmbeddingSettings, "pixel"),
    ):
        node = settings_schema(
            f"{schema.title()}EmbeddingSchema", config_class, option, RENAMED_SETTINGS
        )
        store.store(group="embedding", name=f"base_{schema}_embedding", node=node)
