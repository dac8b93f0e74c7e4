"""Reports on stored runs: curves, tables and statistics (``glso.report.report``), the best designs
scored again with other MPPI seeds (``glso.report.rescore``), noise-aware runs' posterior-mean
incumbents beside their recorded best (``glso.report.incumbents``), figures (``glso.report.plots``),
bootstrap intervals and paired tests (``glso.report.statistics``) and a run's best design as files
(``glso.report.best``).

This package sits above ``glso.search`` and ``glso.study``: it reads the results store
(``glso.records``) and, to score designs again, evaluates them as a run does.
"""
