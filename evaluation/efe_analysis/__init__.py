"""How the approximation choice changes EFE, decisions and regret: the analysis behind ``aif-cmab analyze-efe``.

One stage per module: :mod:`~evaluation.efe_analysis.trajectories`, :mod:`~evaluation.efe_analysis.reference`,
:mod:`~evaluation.efe_analysis.beliefs`, :mod:`~evaluation.efe_analysis.agreement`,
:mod:`~evaluation.efe_analysis.regret`; :mod:`~evaluation.efe_analysis.dataset` assembles the Dataset,
:mod:`~evaluation.efe_analysis.file_format` writes and reads it, :mod:`~evaluation.efe_analysis.summary` tabulates it
and :mod:`~evaluation.efe_analysis.pipeline` runs the stages (the options: :mod:`~evaluation.efe_analysis.config`).
Every public name is importable from the package itself.

Any registered arm model with one parameter per arm (``model``; the softmax
arm by default) goes through the same steps, its latent in the unconstrained
space of its sites.

1. **States.** The AIF agent (online Laplace, the paper's; batch Laplace for
   a model without an online update) runs real trajectories of a scenario; at chosen steps the state is each arm's history
   so far, the contexts the sites show and the preference.
2. **Beliefs.** Every back-end computes its belief from the same histories:
   the online Laplace replays its updates; the batch back-ends condition on the
   whole history from the prior in one update (their definition; NUTS and SVI
   get the analysis options, longer than the runner's warm-started ones).
3. **Reference.** A long NUTS run per (state, arm) from the prior
   (``reference_chains`` chains, checked by ArviZ ``rhat`` and ``ess``); the
   reference EFE is Monte Carlo over its draws, with its standard error.
4. **EFE.** Every (back-end, approximation) pair evaluates every arm of every
   state: a Dataset with dims ``(state, arm, backend, approximation)``. The
   states themselves are stored too (``history_context``,
   ``history_observed``, ``history_mask``, ``context``), so any other
   back-end or approximation can be evaluated on them later.
5. **Metrics** against the reference: relative EFE error, Spearman rank
   agreement of the arms, agreement of the chosen arm (argmin G),
   ``KL(q_ref(a) || q(a))`` between the action distributions
   ``q(a) = softmax(-gamma G)``, and the final regret when the pair drives
   the agent (a short experiment per pair on the same draws).

In memory the analysis is one Dataset (:func:`analyze_efe`). On disk
(:func:`write_analysis`) it is an ArviZ DataTree in netCDF groups:
``posterior`` (the reference NUTS draws, dims ``chain, draw, state, arm`` and
the parameter's dims, thinned to ``keep_draws`` per chain), ``sample_stats``
(their divergences, acceptance, tree depth and step size), ``efe`` (G, risk,
ambiguity, q per pair, and the reference's), ``efe_error``, ``metrics`` and
``states``; :func:`open_analysis` reads it (and the older one-group files)
back into the Dataset.
"""

from evaluation.efe_analysis.agreement import action_kl, agreement_metrics
from evaluation.efe_analysis.beliefs import efe_grid, fit_beliefs
from evaluation.efe_analysis.config import ANALYSIS_OPTIONS, BELIEF_DRAWS, KEEP_DRAWS, REFERENCE_PAIR, AnalysisConfig
from evaluation.efe_analysis.dataset import analysis_dataset
from evaluation.efe_analysis.file_format import GROUPS, SAMPLE_STATS, TITLE, analysis_tree, open_analysis, require_groups, write_analysis
from evaluation.efe_analysis.pipeline import analyze_efe
from evaluation.efe_analysis.reference import Reference, ReferenceRun, reference_draws, reference_stage
from evaluation.efe_analysis.regret import RECORD_FIELDS, REGRET_DIMS, pair_record, regret_stage, with_regret
from evaluation.efe_analysis.summary import paired_regret_difference, summary_markdown, summary_table
from evaluation.efe_analysis.trajectories import Inputs, States, analysis_inputs, analysis_spec, collect_states, latent_belief, map_states

__all__ = [
    "ANALYSIS_OPTIONS",
    "AnalysisConfig",
    "BELIEF_DRAWS",
    "GROUPS",
    "Inputs",
    "KEEP_DRAWS",
    "RECORD_FIELDS",
    "REFERENCE_PAIR",
    "REGRET_DIMS",
    "Reference",
    "ReferenceRun",
    "SAMPLE_STATS",
    "States",
    "TITLE",
    "action_kl",
    "agreement_metrics",
    "analysis_dataset",
    "analysis_inputs",
    "analysis_spec",
    "analysis_tree",
    "analyze_efe",
    "collect_states",
    "efe_grid",
    "fit_beliefs",
    "latent_belief",
    "map_states",
    "open_analysis",
    "pair_record",
    "paired_regret_difference",
    "reference_draws",
    "reference_stage",
    "regret_stage",
    "require_groups",
    "summary_markdown",
    "summary_table",
    "with_regret",
    "write_analysis",
]
