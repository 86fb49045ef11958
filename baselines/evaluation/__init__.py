"""Evaluation of policies on the warehouse env: metrics, recording, sweeps, reports, plots.

The metrics are pure functions of recorded trajectories (:mod:`.metrics`); :mod:`.runner` runs
episodes and sweeps described by an :class:`~.experiment.ExperimentConfig`; :mod:`.report`
summarises ``results.csv``; :mod:`.plots` draws it. See docs/evaluation.md.
"""

from __future__ import annotations

from baselines.evaluation.experiment import (
    EvaluationError,
    ExperimentConfig,
    PolicySpec,
    ResultsCorruptError,
    build_policy,
    load_experiment,
)
from baselines.evaluation.runner import EpisodeTask, run_episode, run_experiment

__all__ = [
    "EpisodeTask",
    "EvaluationError",
    "ExperimentConfig",
    "PolicySpec",
    "ResultsCorruptError",
    "build_policy",
    "load_experiment",
    "run_episode",
    "run_experiment",
]
