"""The off-line optimiser of the LD parameters (paper section III-B, issue 4).

Modules, lowest first: ``tukey`` (HSD critical difference), ``race`` (one 1-D race), ``keys``
(trial keys and seeds), ``experiment`` (a validated experiment), ``experiment_checks`` and
``experiment_file`` (experiment YAML), ``optimizer`` (one optimisation run as an ask/tell object),
``baselines`` (Optuna TPE, random search), ``store`` (SQLite results), ``backends`` (in-process,
processes, Ray), ``runner`` (all runs of an experiment together), ``progress``, ``diagnostics``,
``analysis``, ``figures``, ``report_compare`` and ``report`` (the Markdown report). The command
line (``flock optimize``, ``flock report``) is ``flock_cli.optimize_cli``.
"""
