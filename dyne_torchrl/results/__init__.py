"""The documents a set of finished runs makes, read from their run directories and curves files.

Nothing here trains or acts; the training side never imports it (tests/test_architecture.py).
From the bottom: :mod:`~.variants` (names and their order), :mod:`~.runs` (finding runs, the
curves files), :mod:`~.anchors` (published curves), :mod:`~.scores` (what a run scores),
:mod:`~.curves` and :mod:`~.curve_table` (learning curves, their table), :mod:`~.aggregates`
(rliable's statistics), :mod:`~.decoder_null` and :mod:`~.null_plot` (effects against the
decoder-noise null), :mod:`~.verdicts` (one verdict per claim of the seed), :mod:`~.sweep_table`
and :mod:`~.run_geometry` (decoder geometry), :mod:`~.study` and :mod:`~.study_plot` (the Optuna
study of ν), and :mod:`~.report`, which puts them into the markdown tables of ``docs/``.
"""
