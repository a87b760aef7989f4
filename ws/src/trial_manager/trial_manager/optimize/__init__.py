"""The off-line optimiser of the LD parameters (paper section III-B, issue 4).

Modules: ``tukey`` (HSD critical difference), ``race`` (one 1-D race), ``optimizer`` (one
optimisation run as an ask/tell object), ``baselines`` (Optuna TPE, random search),
``experiment`` (experiment YAML), ``keys`` (trial keys and seeds), ``store`` (SQLite results),
``backends`` (in-process, processes, Ray), ``runner`` (all runs of an experiment together),
``progress``, ``report`` and ``cli`` (``flock optimize``, ``flock report``).
"""

from .experiment import Experiment, ExperimentError, load_experiment
from .race import Race, RaceOutcome
from .tukey import critical_difference

__all__ = ["Experiment", "ExperimentError", "load_experiment", "Race", "RaceOutcome", "critical_difference"]
