"""Off-policy evaluation: another policy's value estimated from a log with exact propensities.

The estimand (docs/design.md, section "Learning from logs") is the *per-decision*
value of a target policy ``pi`` on the log's histories: at each logged
decision n (history h_n, contexts x_n) the target would choose site k with
probability ``pi_n(k)`` (:func:`evaluation.logs.replay.replay_log`), and

.. math::

    V(\\pi) = \\frac{1}{N} \\sum_n \\sum_k \\pi_n(k)\\, r_n(k),

``r_n(k)`` the reward (target hit) site k would have given. With the
behaviour policy's propensities ``mu_n(k)`` and the weight
``w_n = pi_n(a_n) / mu_n(a_n)`` of the logged choice:

- **IPS**: ``(1/N) sum_n w_n r_n``, unbiased given every ``mu_n(k) > 0`` where ``pi_n(k) > 0``;
- **SNIPS**: ``sum_n w_n r_n / sum_n w_n``, biased O(1/N), smaller variance;
- **DR** (doubly robust): ``(1/N) sum_n [sum_k pi_n(k) m_n(k) + w_n (r_n - m_n(a_n))]``
  with ``m_n(k) = q_n(target | k)``, the framework's own posterior predictive
  from the history before n (so ``m_n`` is independent of ``r_n``), unbiased
  when either the propensities or ``m`` are right.

Given the outcome draws, the only randomness is the behaviour's choice, so
each is unbiased for ``V`` itself, which a simulator knows exactly from every
site's outcome (``counterfactual_outcome``). Standard errors are the sample
sd of the per-decision terms over sqrt(N) (SNIPS: by the delta method), and
the intervals are ``+-1.96 se``.

A learning target's *own* trajectory would differ from the log's (it would
have chosen, and so learnt, other things). Its on-policy mean reward is
estimated by **PDIS** (per-decision importance sampling, weights
``W_{r,t} = prod_{s <= t} w_{r,s}`` along each run) and **WPDIS** (the same
normalised over runs at each step): unbiased (PDIS) but with a variance that
grows with the horizon, which the effective sample size reports.

Support is checked, not assumed: a log without propensities has no
estimator but the direct method; the mass the target puts where the
behaviour's propensity is below ``min_propensity``, and the weights'
effective sample size, are reported and warned about.
"""

from typing import NamedTuple

import numpy as np
import xarray as xr

from bandits.decision_log import has_propensity

#: The estimators of :func:`evaluate_policy`, in the order they are reported.
ESTIMATORS = ("ips", "snips", "dr", "dm", "pdis", "wpdis")
#: A propensity below this counts as no support.
MIN_PROPENSITY = 1e-3
#: Warn when the weights' effective sample size is below this share of the decisions.
MIN_ESS_SHARE = 0.1
#: Warn when PDIS rests on fewer effective runs than this.
MIN_EFFECTIVE_RUNS = 5
#: Warn when the target puts more than this mass where the behaviour has no support.
MAX_UNSUPPORTED = 0.01


class Estimate(NamedTuple):
    """One estimator's value, standard error and 95 % interval."""

    value: float
    se: float

    @property
    def interval(self) -> tuple[float, float]:
        """``value +- 1.96 se``."""
        return self.value - 1.96 * self.se, self.value + 1.96 * self.se


class Evaluation(NamedTuple):
    """A target policy's off-policy evaluation on one log.

    Attributes
    ----------
    estimates : dict of estimator name -> Estimate (hit rate per decision)
    truth : float or None
        ``V(pi)`` from every site's outcome, when the log holds them (simulated logs).
    oracle_rate : float or None
        The best-fit oracle's hit rate on the log's draws (simulated logs), so
        that a regret per decision is ``oracle_rate - value``.
    behaviour_rate : float
        The logged policy's own hit rate.
    unsupported_mass : float
        Mean mass the target puts on sites with propensity below ``min_propensity``.
    ess : float
        Effective sample size ``(sum w)^2 / sum w^2`` of the per-decision weights.
    trajectory_ess : float
        Effective sample size of the PDIS weights at the last step, over runs.
    warnings : list of str
    """

    estimates: dict
    truth: float | None
    oracle_rate: float | None
    behaviour_rate: float
    unsupported_mass: float
    ess: float
    trajectory_ess: float
    n_decisions: int
    warnings: list


def _mean_se(terms: np.ndarray) -> Estimate:
    terms = np.ravel(terms)
    se = float(terms.std(ddof=1) / np.sqrt(terms.size)) if terms.size > 1 else float("nan")
    return Estimate(float(terms.mean()), se)


def _snips(w: np.ndarray, r: np.ndarray) -> Estimate:
    w, r = np.ravel(w), np.ravel(r)
    if not np.sum(w) > 0:  # the target gives no logged choice any weight: undefined
        return Estimate(float("nan"), float("nan"))
    value = float(np.sum(w * r) / np.sum(w))
    se = float(np.sqrt(np.sum(w**2 * (r - value) ** 2)) / np.sum(w))
    return Estimate(value, se)


def _ess(w: np.ndarray, axis=None) -> np.ndarray:
    return np.sum(w, axis=axis) ** 2 / np.maximum(np.sum(w**2, axis=axis), np.finfo(float).tiny)


def require_propensities(log: xr.Dataset) -> None:
    """Refuse, with one line, a log whose behaviour policy recorded no propensities."""
    if not has_propensity(log):
        behaviour = log.attrs.get("behaviour", "unknown")
        raise ValueError(
            f"the log's behaviour policy ({behaviour}) recorded no propensities, so IPS, SNIPS, DR and PDIS cannot weight "
            "its choices; log a policy with closed-form choice probabilities (aif, softmax, egreedy, ids, ucb)"
        )


def evaluate_policy(
    log: xr.Dataset, target_probs: np.ndarray, predicted_reward: np.ndarray, *, min_propensity: float = MIN_PROPENSITY
) -> Evaluation:
    """Every estimator of :data:`ESTIMATORS` for one target policy.

    Parameters
    ----------
    log : Dataset
        A decision log with propensities.
    target_probs : (R, T, K)
        The target's choice probabilities at the logged histories (the replay's ``policy_probs[name]``).
    predicted_reward : (R, T, K)
        The direct method's reward model (the replay's ``predicted_reward``).
    min_propensity : float

    Raises
    ------
    ValueError
        For a log without propensities, or arrays that do not fit it.
    """
    require_propensities(log)
    mu = log["propensity"].values
    if target_probs.shape != mu.shape or predicted_reward.shape != mu.shape:
        raise ValueError(f"target probabilities {target_probs.shape} and predictions {predicted_reward.shape} must be the log's {mu.shape}")
    choice = log["choice"].values[..., None]
    r = log["reward"].values.astype(float)
    pick = lambda a: np.take_along_axis(a, choice, axis=-1)[..., 0]  # noqa: E731
    w = pick(target_probs) / pick(mu)
    m = predicted_reward
    dm_terms = np.sum(target_probs * m, axis=-1)
    dr_terms = dm_terms + w * (r - pick(m))
    trajectory = np.cumprod(w, axis=1)  # (R, T)
    wpdis = np.sum(trajectory * r, axis=0) / np.maximum(np.sum(trajectory, axis=0), np.finfo(float).tiny)
    estimates = {
        "ips": _mean_se(w * r),
        "snips": _snips(w, r),
        "dr": _mean_se(dr_terms),
        "dm": _mean_se(dm_terms),
        "pdis": _mean_se(np.mean(trajectory * r, axis=1)),  # runs are the independent units
        "wpdis": Estimate(float(np.mean(wpdis)), float("nan")),
    }
    unsupported = float(np.mean(np.sum(np.where(mu < min_propensity, target_probs, 0.0), axis=-1)))
    ess, trajectory_ess = float(_ess(w)), float(_ess(trajectory[:, -1]))
    truth = oracle = None
    if "counterfactual_outcome" in log:
        hits = (log["counterfactual_outcome"].values == log["target"].values[..., None]).astype(float)
        truth = float(np.mean(np.sum(target_probs * hits, axis=-1)))
        if "psi" in log:
            best = np.argmax(log["psi"].values, axis=-1)[..., None]
            oracle = float(np.mean(np.take_along_axis(hits, best, axis=-1)))
    n = int(w.size)
    warnings = []
    if unsupported > MAX_UNSUPPORTED:
        warnings.append(
            f"no support: the target puts {unsupported:.1%} of its mass on sites the behaviour chose with probability below "
            f"{min_propensity:g}; IPS, SNIPS and DR see what those choices would have given only through a handful of rare "
            "choices (none at a propensity of 0), so they tend to be low there"
        )
    if ess < MIN_ESS_SHARE * n:
        warnings.append(f"the weights' effective sample size is {ess:.0f} of {n} decisions: the importance-weighted estimates are noisy")
    if trajectory_ess < max(MIN_EFFECTIVE_RUNS, MIN_ESS_SHARE * log.sizes["run"]):
        warnings.append(
            f"PDIS/WPDIS rest on {trajectory_ess:.1f} effective runs of {log.sizes['run']}: "
            "the target's own trajectory is too far from the log's"
        )
    return Evaluation(estimates, truth, oracle, float(r.mean()), unsupported, ess, trajectory_ess, n, warnings)


def evaluation_dataset(evaluations: dict, log: xr.Dataset) -> xr.Dataset:
    """Evaluations per target policy as a Dataset (dims ``policy, estimator``), for a netCDF file."""
    names = list(evaluations)
    value = np.array([[evaluations[p].estimates[e].value for e in ESTIMATORS] for p in names])
    se = np.array([[evaluations[p].estimates[e].se for e in ESTIMATORS] for p in names])
    scalar = lambda f: ("policy", np.array([np.nan if f(evaluations[p]) is None else f(evaluations[p]) for p in names], float))  # noqa: E731
    ds = xr.Dataset(
        {
            "value": (("policy", "estimator"), value),
            "se": (("policy", "estimator"), se),
            "truth": scalar(lambda e: e.truth),
            "oracle_rate": scalar(lambda e: e.oracle_rate),
            "unsupported_mass": scalar(lambda e: e.unsupported_mass),
            "ess": scalar(lambda e: e.ess),
            "trajectory_ess": scalar(lambda e: e.trajectory_ess),
        },
        coords={"policy": names, "estimator": list(ESTIMATORS)},
    )
    ds["value"].attrs["long_name"] = "estimated hit rate of the target label per decision"
    ds["truth"].attrs["long_name"] = "the per-decision value from every site's outcome (simulated logs; NaN otherwise)"
    ds.attrs.update({"title": "aif-cmab off-policy evaluation", "behaviour": str(log.attrs.get("behaviour", "unknown"))})
    ds.attrs["behaviour_rate"] = float(log["reward"].values.mean())
    ds.attrs["warnings"] = "\n".join(f"{p}: {w}" for p in names for w in evaluations[p].warnings)
    return ds
