r"""Quantiles of one outcome's probability under Gaussian logits, by conditional Monte Carlo.

Bayes-UCB (:mod:`bandits.policies.bayes_ucb`) needs, per arm, a high quantile
of ``psi = softmax(z)_p`` with ``z ~ N(m, S)`` the arm's logits (F dimensions)
and ``p`` the target label. The empirical quantile of ``M`` draws of ``psi``
resolves a level ``1 - 1/t`` only through its top ``M / t`` draws; this module
integrates the target's own logit out of each draw exactly instead
(Rao-Blackwellisation), so that each draw contributes a smooth normal tail.

Write ``psi = sigma(w)`` with ``w = z_p - LSE_{f != p} z_f`` (``sigma`` the
logistic function, ``LSE`` the log-sum-exp). Given the other logits
``z_{-p}``, the target's is normal (Gaussian conditioning with the precision
``Lambda = S^{-1}``):

.. math::

    z_p \mid z_{-p} \sim \mathcal N\Big(m_p - \sum_{f \ne p} \frac{\Lambda_{pf}}{\Lambda_{pp}} (z_f - m_f),\;
    \sigma_c^2 = \frac{1}{\Lambda_{pp}}\Big),

so with ``a(z_{-p}) = E[z_p | z_{-p}] - LSE_{f != p} z_f``

.. math::

    P(\psi \le \sigma(c)) = P(w \le c) = E_{z_{-p}}\Big[\Phi\Big(\frac{c - a(z_{-p})}{\sigma_c}\Big)\Big]
    \approx \frac{1}{M} \sum_{s=1}^M \Phi\Big(\frac{c - a_s}{\sigma_c}\Big).

The draws ``z^{(s)}`` are the shared-row joint draws of
:func:`inference.predictive.arms_logit_draws` (their ``z_p`` is simply not
used). This estimate of the distribution function is unbiased, and its
variance is at most the empirical one's at every ``c`` (Rao-Blackwell); the
level-``q`` quantile is ``sigma(c_q)`` with ``c_q`` its root. The root is found
on the smaller tail, ``r = min(q, 1 - q)``, with ``b_s = +-a_s / sigma_c``
(``+`` for ``q >= 1/2``) and the standardised ``u = c / sigma_c``:

.. math::

    h(u) = \log \sum_s \Phi(b_s - u) - \log(M r) = 0, \qquad
    h'(u) = -\frac{\sum_s \varphi(b_s - u)}{\sum_s \Phi(b_s - u)},

by Newton's method from the bracket's upper end ``max_s b_s + Phi^{-1}(1 - r)``
(where every term is at most ``r``, so ``h <= 0``; at the lower end
``min_s b_s + Phi^{-1}(1 - r)`` it is at least 0). ``h`` is a log-sum of
log-concave tails, so the iterates approach the root from above; a step that
leaves the bracket is replaced by bisection. :data:`NEWTON_STEPS` steps reach
round-off at the levels Bayes-UCB uses (checked against SciPy's ``brentq`` in
the tests). Level 0 gives 0 and level 1 gives 1 (the ends of ``psi``'s
support).
"""

import jax
import jax.numpy as jnp
from jax import Array
from jax.scipy.special import erfc, logsumexp, ndtri

from inference.logit_space import LogitGaussian
from inference.triangular import back_substitution_transposed, forward_substitution

#: Newton steps of the quantile's root (see the module docstring).
NEWTON_STEPS = 6


def precision_row(chol: Array, outcome) -> Array:
    """Row ``outcome`` of ``Lambda = S^{-1}`` from the Cholesky factor ``L`` of ``S``: ``L^{-T} L^{-1} e_p`` (F,)."""
    unit = jax.nn.one_hot(outcome, chol.shape[-1], dtype=chol.dtype)
    return back_substitution_transposed(chol, forward_substitution(chol, unit))


def conditional_offsets(logits: LogitGaussian, draws: Array, outcome) -> tuple[Array, Array]:
    """``a_s`` (M,) and ``sigma_c`` () of one arm (module docstring), from its logit Gaussian and draws ``(M, F)``."""
    row = precision_row(logits.chol, outcome)
    lam = row[outcome]
    others = jnp.arange(logits.mean.shape[-1]) != outcome
    beta = jnp.where(others, -row / lam, 0.0)
    centred = draws - logits.mean
    mean_target = logits.mean[outcome] + centred @ beta
    return mean_target - logsumexp(jnp.where(others, draws, -jnp.inf), axis=-1), 1.0 / jnp.sqrt(lam)


def mixture_quantile(offsets: Array, scale: Array, level: Array, steps: int = NEWTON_STEPS) -> Array:
    """The level-quantile ``c_q`` of ``(1/M) sum_s N(offsets_s, scale^2)`` (module docstring's Newton)."""
    upper = level >= 0.5
    b = jnp.where(upper, offsets, -offsets) / scale
    tail = jnp.clip(jnp.where(upper, 1.0 - level, level), jnp.finfo(b.dtype).tiny, 0.5)
    log_target = jnp.log(tail) + jnp.log(b.shape[-1])
    shift = -ndtri(tail)
    lo, hi = jnp.min(b) + shift, jnp.max(b) + shift
    half_log_2pi = 0.5 * jnp.log(2 * jnp.pi)

    def newton(_, state):
        u, lo, hi = state
        d = b - u
        log_mass = jnp.log(jnp.sum(0.5 * erfc(-d / jnp.sqrt(2.0))))  # Phi(d); XLA:CPU runs erfc in 0.6 the time of ndtr
        h = log_mass - log_target
        slope = -jnp.exp(logsumexp(-0.5 * d**2) - half_log_2pi - log_mass)
        lo, hi = jnp.where(h > 0, u, lo), jnp.where(h < 0, u, hi)
        step = u - h / slope
        return jnp.where((step >= lo) & (step <= hi), step, 0.5 * (lo + hi)), lo, hi

    u = jax.lax.fori_loop(0, steps, newton, (hi, lo, hi))[0]
    return scale * jnp.where(upper, u, -u)


def conditional_quantile(logits: LogitGaussian, draws: Array, outcome, level: Array) -> Array:
    """The level-quantile of ``psi = softmax(z)_outcome`` for one arm (module docstring): ``()``.

    Parameters
    ----------
    logits : LogitGaussian of the arm (mean (F,), chol (F, F)).
    draws : (M, F) draws of ``z`` from ``logits`` (only the other outcomes' logits are read).
    outcome : () int, the label ``p``.
    level : () in [0, 1].
    """
    offsets, scale = conditional_offsets(logits, draws, outcome)
    q = jax.nn.sigmoid(mixture_quantile(offsets, scale, level))
    return jnp.where(level <= 0, 0.0, jnp.where(level >= 1, 1.0, q))
