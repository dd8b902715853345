"""Beliefs, inference back-ends and the predictive interface.

The online Laplace update and every Laplace quantity of the paper are computed
in logit space with F x F matrices (docs/design.md, section 3). The batch back-ends
(``laplace-batch``, ``nuts``, ``vi``) condition on each arm's whole history
through the NumPyro program's log density, for any registered arm model;
:func:`arm_beliefs` lifts a back-end to all K arms (one joint state for a
pooled model). The EFE approximations of the
outcome integrals are in :mod:`inference.outcome_integrals`.
"""

from models._lazy import lazy_exports

#: Public name -> the module that defines it (imported on first use: :mod:`models._lazy`).
_EXPORTS = {
    "ArmBeliefs": "inference.arms",
    "arm_beliefs": "inference.arms",
    "BACKENDS": "inference.backends",
    "Backend": "inference.backends.base",
    "BackendEntry": "inference.backends",
    "available_backends": "inference.backends",
    "batch_backends": "inference.backends",
    "check_backend": "inference.backends",
    "default_backend": "inference.backends",
    "get_backend": "inference.backends",
    "GaussianBelief": "inference.belief",
    "LatentBelief": "inference.belief",
    "SampleBelief": "inference.belief",
    "is_draws": "inference.belief",
    "moment_belief": "inference.belief",
    "belief_draws": "inference.posterior_tree",
    "beliefs_to_datatree": "inference.posterior_tree",
    "prior_belief": "inference.belief",
    "History": "inference.history",
    "empty_history": "inference.history",
    "laplace_update": "inference.backends.online_laplace",
    "online_laplace": "inference.backends.online_laplace",
    "OutcomeLaplace": "inference.laplace_mode",
    "solve_all_outcomes": "inference.laplace_mode",
    "solve_outcome": "inference.laplace_mode",
    "LogitGaussian": "inference.logit_space",
    "cross_covariance": "inference.logit_space",
    "project": "inference.logit_space",
    "LaplacePredictive": "inference.predictive",
    "laplace_outcomes": "inference.predictive",
    "laplace_predictive": "inference.predictive",
    "logit_gaussian": "inference.predictive",
    "outcome_moments": "inference.predictive",
    "sample_logits": "inference.predictive",
    "sample_outcome_probs": "inference.predictive",
    "arms_outcome_probs": "inference.predictive",
    "arms_logit_draws": "inference.predictive",
    "arms_target_draws": "inference.predictive",
    "conditional_quantile": "inference.conditional_quantile",
}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
