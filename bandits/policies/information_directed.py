"""Information-directed sampling (Russo and Van Roy 2014, 2018), variance-based form, on the arm beliefs.

The reward of arm ``a`` is a hit of the current target, with mean ``psi_a =
p(f_p | theta_a, x_a)`` under the belief. With ``A* = argmax_k psi_k`` the
(random) best site, from ``M`` joint posterior draws ``psi^(s)`` (arms
independent within each draw; a Gaussian belief's are computed in float32,
see ``inference.predictive.arms_target_draws``):

.. math::

    p^*(a) &= P(A^* = a), \\qquad
    \\rho^* = E[\\max_k \\psi_k], \\qquad
    \\Delta_a = \\rho^* - E[\\psi_a],\\\\
    v_a &= \\sum_{a^*} p^*(a^*) \\, \\big(E[\\psi_a \\mid A^* = a^*] - E[\\psi_a]\\big)^2 .

``Delta_a`` is the expected regret of choosing ``a``; ``v_a`` is the
variance-based information gain about the identity of the best site: the
variance of ``E[psi_a | A*]``, which for rewards in [0, 1] is at most half the
mutual information ``I(A*; Y_a)`` (Pinsker's inequality; Russo and Van Roy
2018), so a small variance ratio bounds the information ratio. The policy plays
the distribution ``pi`` that minimises the information ratio

.. math::

    \\Psi(\\pi) = \\frac{(\\pi^\\top \\Delta)^2}{\\pi^\\top v},

whose minimiser randomises over at most two arms (Russo and Van Roy): for
each pair ``(i, j)`` and ``pi = q e_i + (1 - q) e_j`` the ratio is minimised
over ``q`` in closed form, ``q^* = \\Delta_j / (\\Delta_i - \\Delta_j) - 2 v_j / (v_i - v_j)``
clipped to [0, 1] (with the ends ``q = 0`` and ``q = 1`` as candidates), and
the best pair is played. A pure ratio 0/0 (an arm certainly best and
nothing left to learn) counts as 0.
"""

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from bandits.policies.base import DecisionView, PolicyInfo, sample_arm, target_probability_draws, traced_hyperparameters


class IdsTerms(NamedTuple):
    """Per-arm terms of the variance-based IDS, each ``(K,)``."""

    regret: Array  # Delta_a
    gain: Array  # v_a
    best_prob: Array  # p*(a)


def ids_terms(psi_draws: Array) -> IdsTerms:
    """``Delta``, ``v`` and ``p*`` from joint draws ``(M, K)`` of the arms' hit probabilities (module docstring)."""
    m, k = psi_draws.shape
    best = jax.nn.one_hot(jnp.argmax(psi_draws, axis=-1), k, dtype=psi_draws.dtype)  # (M, K*)
    n_best = best.sum(axis=0)  # (K*,)
    p_best = n_best / m
    mean = psi_draws.mean(axis=0)  # (K,)
    cond = (best.T @ psi_draws) / jnp.maximum(n_best, 1)[:, None]  # (K*, K): E[psi_a | A* = a*]
    gain = jnp.sum(p_best[:, None] * (cond - mean[None, :]) ** 2, axis=0)
    regret = jnp.maximum(psi_draws.max(axis=-1).mean() - mean, 0.0)
    return IdsTerms(regret, gain, p_best)


def _ratio(regret: Array, gain: Array) -> Array:
    """``regret^2 / gain`` with 0/0 = 0 and x/0 = inf."""
    safe = jnp.where(gain > 0, gain, 1.0)
    return jnp.where(gain > 0, regret**2 / safe, jnp.where(regret > 0, jnp.inf, 0.0))


def ids_distribution(regret: Array, gain: Array) -> tuple[Array, Array]:
    """The action distribution ``(K,)`` of least information ratio over at most two arms, and that ratio."""
    k = regret.shape[0]
    di, dj = regret[:, None], regret[None, :]
    vi, vj = gain[:, None], gain[None, :]
    d_delta, d_gain = di - dj, vi - vj
    ok = (d_delta != 0) & (d_gain != 0)
    q_star = jnp.where(ok, dj / jnp.where(ok, d_delta, 1.0) - 2 * vj / jnp.where(ok, d_gain, 1.0), 0.0)
    candidates = jnp.stack([jnp.zeros_like(q_star), jnp.ones_like(q_star), jnp.clip(q_star, 0.0, 1.0)])  # (3, K, K)
    ratios = _ratio(candidates * di + (1 - candidates) * dj, candidates * vi + (1 - candidates) * vj)
    flat = jnp.argmin(ratios.reshape(-1))
    c, i, j = jnp.unravel_index(flat, ratios.shape)
    q = candidates[c, i, j]
    probs = jnp.zeros(k, regret.dtype).at[i].add(q).at[j].add(1.0 - q)
    return probs, ratios[c, i, j]


@traced_hyperparameters()
@dataclass(frozen=True)
class InformationDirectedSampling:
    """Variance-based information-directed sampling (module docstring) from ``n_samples`` posterior draws per arm."""

    n_samples: int = 512
    uses_belief = True

    def __post_init__(self):
        if int(self.n_samples) < 2:
            raise ValueError(f"ids: n_samples must be at least 2, got {self.n_samples}")

    def select(self, key, view: DecisionView):
        """Sample from the IDS distribution over the best pair of arms (least information ratio; module docstring)."""
        key_draw, key_arm = jax.random.split(key)
        terms = ids_terms(target_probability_draws(key_draw, view, int(self.n_samples)))
        probs, _ = ids_distribution(terms.regret, terms.gain)
        return sample_arm(key_arm, probs), PolicyInfo.without_efe(probs)
