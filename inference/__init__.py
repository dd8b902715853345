"""Beliefs, inference back-ends and the predictive interface.

The online Laplace update and every Laplace quantity of the paper are computed
in logit space with F x F matrices (DESIGN.md section 3). The batch back-ends
(``laplace-batch``, ``nuts``, ``vi``) condition on each arm's whole history
through the NumPyro program's log density, for any registered arm model;
:func:`arm_beliefs` lifts a back-end to all K arms (one joint state for a
pooled model). The EFE approximations of the
outcome integrals are in :mod:`inference.outcome_integrals`.
"""

from inference.arms import ArmBeliefs, arm_beliefs
from inference.backend import BACKENDS, Backend, available_backends, check_backend, default_backend, get_backend
from inference.belief import GaussianBelief, LatentBelief, SampleBelief, is_draws, moment_belief, prior_belief
from inference.history import History, empty_history
from inference.laplace import laplace_update, online_laplace
from inference.laplace_mode import OutcomeLaplace, solve_all_outcomes, solve_outcome
from inference.logit_space import LogitGaussian, cross_covariance, project
from inference.predictive import (
    LaplacePredictive,
    laplace_outcomes,
    laplace_predictive,
    logit_gaussian,
    outcome_moments,
    sample_logits,
    sample_outcome_probs,
)
from models import _config  # noqa: F401  (float64 by default)

__all__ = [
    "ArmBeliefs",
    "BACKENDS",
    "Backend",
    "GaussianBelief",
    "LatentBelief",
    "arm_beliefs",
    "default_backend",
    "is_draws",
    "History",
    "SampleBelief",
    "check_backend",
    "empty_history",
    "moment_belief",
    "outcome_moments",
    "LaplacePredictive",
    "LogitGaussian",
    "OutcomeLaplace",
    "available_backends",
    "cross_covariance",
    "get_backend",
    "laplace_outcomes",
    "laplace_predictive",
    "laplace_update",
    "logit_gaussian",
    "online_laplace",
    "prior_belief",
    "project",
    "sample_logits",
    "sample_outcome_probs",
    "solve_all_outcomes",
    "solve_outcome",
]
