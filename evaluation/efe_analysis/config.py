"""The analysis' options (:class:`AnalysisConfig`) and its constants."""

from dataclasses import dataclass, field

import numpy as np

from bandits.efe import METHODS
from inference.backends import check_backend
from inference.outcome_integrals import get_integrals
from inference.validation import check_count, repeated
from models import check_model_options, get_model

#: Draws of a Gaussian belief of a model other than the softmax arm (as :func:`inference.arms.arm_beliefs`).
BELIEF_DRAWS = 512


#: Reference draws kept per chain in the analysis file (thinned evenly; r_hat and ESS use all of them).
KEEP_DRAWS = 100


#: The (back-end, approximation) pair the others' regret is compared with: NUTS draws, Monte Carlo EFE.
REFERENCE_PAIR = ("nuts", "mc")


#: Options of the batch back-ends when they refit a state from the prior.
ANALYSIS_OPTIONS = {"nuts": {"num_warmup": 200, "num_samples": 200}, "vi": {"num_steps": 1000}}


@dataclass(frozen=True)
class AnalysisConfig:
    """Sizes of the analysis (JSON-safe).

    Attributes
    ----------
    scenario : scenario of the trajectories and of the regret runs.
    n_runs : trajectories; each gives one state per step of ``state_steps``.
    state_steps : steps at which the states are taken (decisions made so far).
    backends, approximations : the pairs compared.
    gamma : precision of ``q(a) = softmax(-gamma G)``.
    n_samples : draws of the ``mc`` approximation.
    reference_chains, reference_warmup, reference_draws : the reference NUTS.
    regret_runs, regret_steps : the experiment each pair drives (0 runs: skip).
    seed : PRNG seed.
    backend_options : back-end -> options for the refits (default :data:`ANALYSIS_OPTIONS`).
    runner_options : back-end -> options in the regret runs (the runner's defaults when empty).
    model : a registered arm model with one parameter per arm.
    model_options : further hyperparameters of its program.
    keep_draws : reference draws kept per chain in the file (evenly thinned; 0 keeps none).
        r_hat and ESS are computed from all of them first.
    gamma_grid : precisions at which every pair is tuned and evaluated at its best
        (:mod:`evaluation.approximation_study.gamma_grid`; empty: no grid).
    tuning_runs : runs of each tuning experiment of the grid (0: ``regret_runs``; the paper's
        initial trials used 20). The evaluation at the best gamma always has ``regret_runs``.
    """

    scenario: str = "dynamic"
    n_runs: int = 2
    state_steps: tuple = (5, 20, 50)
    backends: tuple = ("laplace", "laplace-batch", "nuts", "vi", "smc")
    approximations: tuple = METHODS
    gamma: float = 30.0
    n_samples: int = 1024
    reference_chains: int = 2
    reference_warmup: int = 300
    reference_draws: int = 500
    regret_runs: int = 10
    regret_steps: int = 40
    seed: int = 0
    backend_options: dict = field(default_factory=lambda: dict(ANALYSIS_OPTIONS))
    runner_options: dict = field(default_factory=dict)
    model: str = "softmax_arm"
    model_options: dict = field(default_factory=dict)
    keep_draws: int = KEEP_DRAWS
    gamma_grid: tuple = ()
    tuning_runs: int = 0

    def __post_init__(self):
        from evaluation.approximation_study.gamma_grid import check_gamma_grid

        check_count(self.keep_draws, "keep_draws", minimum=0)
        check_count(self.tuning_runs, "tuning_runs", minimum=0)
        if not np.isfinite(float(self.gamma)) or float(self.gamma) <= 0:
            raise ValueError(f"gamma must be finite and > 0, got {self.gamma}")
        object.__setattr__(self, "gamma_grid", check_gamma_grid(self.gamma_grid))
        for label, values in (("back-end", self.backends), ("approximation", self.approximations), ("state step", self.state_steps)):
            twice = repeated(values)
            if twice:
                raise ValueError(f"{label} listed twice: {', '.join(map(str, twice))} (each is compared once)")
        for name in self.backends:
            check_backend(name)
        model = get_model(self.model)
        check_model_options(self.model_options)
        if model.pooled:
            raise ValueError(f"the analysis refits each arm on its own history; the pooled model {model.name!r} has one joint belief")
        if "laplace" in self.backends and not model.gaussian_prior:
            raise ValueError(f"model {model.name!r} has no online update: leave 'laplace' out of the back-ends")
        for name in self.approximations:
            get_integrals(name)
        if not self.backends or not self.approximations:
            raise ValueError("need at least one back-end and one approximation")
        if int(self.n_runs) < 1 or not self.state_steps or min(self.state_steps) < 1:
            raise ValueError("need n_runs >= 1 and state steps >= 1 (a state after at least one decision)")
        if min(self.reference_chains, self.reference_warmup, self.reference_draws) < 1:
            raise ValueError("the reference NUTS needs positive chains, warmup and draws")
        if self.reference_chains < 2:
            raise ValueError("the reference needs >= 2 chains for r_hat")
        if self.tuning_runs and not self.gamma_grid:
            raise ValueError(f"tuning_runs={self.tuning_runs} without a gamma grid: give the grid's precisions too")
        if self.regret_runs < 0 or self.regret_steps < 1:
            raise ValueError("regret_runs must be >= 0 and regret_steps >= 1")
        from evaluation.scenarios import get_scenario

        horizon = get_scenario(self.scenario).n_steps
        if max(self.state_steps) >= horizon:
            raise ValueError(
                f"state steps {', '.join(map(str, self.state_steps))} reach past the horizon of scenario {self.scenario!r} "
                f"({horizon} steps: a state is taken after 1 .. {horizon - 1} decisions)"
            )
