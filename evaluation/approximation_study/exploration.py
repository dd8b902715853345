r"""What a pair does with its EFE: exploration measures of its regret runs.

From one policy's choices :math:`a_{r,t}`, its action distribution
:math:`q_{r,t}(a) = \mathrm{softmax}(-\gamma G_{r,t})(a)`, the target
:math:`f_t` and the best site :math:`k^\star_t` (highest
:math:`\psi_k(f_t)`, :func:`evaluation.metrics.best_sites`), with the
preference switches at the steps where :math:`f_t` changes (and at 0):

- ``new_site_picks`` (per run): choices of a site not chosen since the last
  switch (the first choice after a switch counts);
- ``best_share`` (per run): share of the steps at the best site;
- ``first_best_step`` (per run): steps from a switch to the first choice of
  that segment's best site, averaged over the segments (a segment in which
  the best site is never chosen counts its whole length: censored);
- curves over steps, averaged over runs: ``best_rate`` (choice at the best
  site), ``action_entropy`` :math:`H[q_{r,t}]`, ``unvisited_mass``
  :math:`\sum_{k \text{ never chosen before } t} q_{r,t}(k)` (the mass on
  sites whose belief is still the prior).
"""

import numpy as np
from scipy.special import xlogy

#: Per-run measures, then curves over steps.
PER_RUN = ("new_site_picks", "best_share", "first_best_step")
CURVES = ("best_rate", "action_entropy", "unvisited_mass")


def segment_starts(targets) -> np.ndarray:
    """Steps at which a preference segment starts: 0 and every step whose target differs from the previous one."""
    targets = np.asarray(targets)
    return np.flatnonzero(np.r_[True, targets[1:] != targets[:-1]])


def exploration_measures(choice, action_prob, targets, best) -> dict:
    """The measures of the module docstring.

    Parameters
    ----------
    choice : (R, T) int
    action_prob : (R, T, K) the policy's q(a) at each decision (NaN rows give NaN curves)
    targets : (T,) the target label of each step
    best : (T,) the best site of each step

    Returns
    -------
    dict: :data:`PER_RUN` -> (R,) arrays, :data:`CURVES` -> (T,) arrays.
    """
    choice = np.asarray(choice)
    action_prob = np.asarray(action_prob, float)
    best = np.asarray(best)
    n_runs, n_steps = choice.shape
    n_arms = action_prob.shape[-1]
    starts = segment_starts(targets)
    ends = np.r_[starts[1:], n_steps]
    onehot = choice[..., None] == np.arange(n_arms)
    new_pick = np.zeros((n_runs, n_steps), bool)
    ever = np.zeros((n_runs, n_steps, n_arms), bool)
    seen_segment = np.zeros((n_runs, n_arms), bool)
    seen_ever = np.zeros((n_runs, n_arms), bool)
    is_start = np.isin(np.arange(n_steps), starts)
    for t in range(n_steps):  # ever[r, t, k]: site k chosen before step t; seen_segment: since the last switch
        if is_start[t]:
            seen_segment[:] = False
        ever[:, t] = seen_ever
        new_pick[:, t] = ~seen_segment[np.arange(n_runs), choice[:, t]]
        seen_segment |= onehot[:, t]
        seen_ever |= onehot[:, t]
    at_best = choice == best[None]
    first = np.zeros((n_runs, starts.size))
    for j, (s, e) in enumerate(zip(starts, ends)):
        hit = at_best[:, s:e]
        first[:, j] = np.where(hit.any(axis=1), hit.argmax(axis=1), e - s)
    return {
        "new_site_picks": new_pick.sum(axis=1).astype(float),
        "best_share": at_best.mean(axis=1),
        "first_best_step": first.mean(axis=1),
        "best_rate": at_best.mean(axis=0),
        "action_entropy": (-np.sum(xlogy(action_prob, action_prob), axis=-1)).mean(axis=0),
        "unvisited_mass": np.sum(np.where(ever, 0.0, action_prob), axis=-1).mean(axis=0),
    }


def results_exploration(results, policy: str = "aif") -> dict:
    """:func:`exploration_measures` of one policy of a results Dataset (:func:`evaluation.results.to_dataset`)."""
    one = results.sel(policy=policy)
    return exploration_measures(one["choice"].values, one["action_prob"].values, results["target"].values, results["best_site"].values)
