"""The approximation study: why the EFE approximations rank as they do in regret (docs/design.md section 9).

One algorithm per module, each reading the arrays of an EFE analysis
(:mod:`evaluation.efe_analysis`):

- :mod:`~evaluation.approximation_study.decomposition`: every EFE error split
  into the part that comes from the belief and the part that comes from the
  integral, for G, risk, ambiguity and information gain;
- :mod:`~evaluation.approximation_study.calibration`: each back-end's belief
  against the reference (sd ratios, interval coverage, predictive distance,
  mass on labels never seen);
- :mod:`~evaluation.approximation_study.exploration`: what each pair does in
  its regret runs (new sites after a switch, time to the best site, q(a)'s
  entropy, mass on unvisited sites);
- :mod:`~evaluation.approximation_study.gamma_grid`: each pair's regret over a
  grid of precisions, tuned on other draws, evaluated on the analysis' draws;
- :mod:`~evaluation.approximation_study.summary` and
  :mod:`~evaluation.approximation_study.figures`: its tables and figures;
- :mod:`~evaluation.approximation_study.verdicts`: the conditions and the verdicts
  on the proposed mechanism;
- :mod:`~evaluation.approximation_study.study_report`: ``ANALYSIS.md`` and its
  figures, every number read from a variable of the analysis file
  (:mod:`~evaluation.approximation_study.text` formats the numbers);
- :mod:`~evaluation.approximation_study.docs_data`: the analyses committed for the
  docs site.
"""
