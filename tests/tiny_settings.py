"""Overrides that make a DynE embedding train in about a second, for tests that need a real one
(``tests/`` is on ``sys.path``: its ``conftest.py`` puts it there)."""

TINY_EMBEDDING = [
    "embedding.dataset_size=500",
    "embedding.data_envs=20",
    "embedding.encoder_epochs=1",
    "embedding.windows_per_epoch=256",
    "embedding.decoder_epochs=1",
    "embedding.decoder_steps_per_epoch=5",
    "embedding.stats_batches=2",
]
