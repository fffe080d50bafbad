"""The documents a set of finished runs makes, read from their run directories and curves files
(and from published curves, the ν sweep's CSV, decoder artifacts and the Optuna study).

Nothing here trains or acts; the training side never imports it (tests/test_architecture.py).
From the bottom: :mod:`~.variants` (the order of variants, task ids), :mod:`~.anchors`
(published curves), :mod:`~.runs` (finding runs, the curves files), :mod:`~.scores` (what a run
scores), :mod:`~.curves` and :mod:`~.curve_table` (learning curves, their table),
:mod:`~.aggregates` (rliable's statistics, performance profiles), :mod:`~.decoder_null` and
:mod:`~.null_plot` (effects against the decoder-noise null), :mod:`~.study` and
:mod:`~.study_plot` (the Optuna study of ν), :mod:`~.verdicts` (one verdict per claim of the
seed), :mod:`~.sweep_table` (the ν sweep's geometry), :mod:`~.run_geometry` (the geometry of
the decoder each run acted through) and :mod:`~.executed_actions` (the raw actions each run
executed, read back from its replay rows), and :mod:`~.report`, which puts them together: what
``plot.py`` and ``reproduce.py`` write, and the marked tables of ``docs/``; beside them
:mod:`~.doc_links`, the files under ``docs/`` that no document links.
"""
