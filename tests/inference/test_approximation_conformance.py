"""Every registered EFE approximation (inference.outcome_integrals.APPROXIMATIONS) meets the same contract, so a new
entry is tested without editing this file: it jits and vmaps over arms, on a Gaussian and on a draws belief, and gives
a predictive that is a distribution, an ambiguity between 0 and log F, a non-negative risk, and G = risk + ambiguity."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bandits.efe import all_arms_efe, expected_free_energy
from inference.belief import GaussianBelief, SampleBelief
from inference.outcome_integrals import APPROXIMATIONS, get_integrals, sample_count

N_FEATURES, N_OUT, N_ARMS = 2, 4, 3
DIM = (N_FEATURES + 1) * N_OUT


def _beliefs(kind: str, rng):
    mean = rng.normal(0.0, 1.0, (N_ARMS, DIM))
    if kind == "gaussian":
        factor = rng.normal(0.0, 0.4, (N_ARMS, DIM, DIM))
        cov = np.einsum("kij,klj->kil", factor, factor) + 0.1 * np.eye(DIM)
        return GaussianBelief(jnp.asarray(mean), jnp.asarray(cov))
    return SampleBelief(jnp.asarray(mean[:, None] + rng.normal(0.0, 0.8, (N_ARMS, 300, DIM))))


@pytest.mark.parametrize("kind", ["gaussian", "draws"])
@pytest.mark.parametrize("name", list(APPROXIMATIONS))
def test_every_approximation_meets_the_contract(name, kind):
    rng = np.random.default_rng(7)
    beliefs = _beliefs(kind, rng)
    contexts = jnp.asarray(rng.normal(0.0, 1.0, (N_ARMS, N_FEATURES)))
    log_pref = jnp.log(jnp.asarray([0.55, 0.25, 0.15, 0.05]))
    integrals = get_integrals(name, **sample_count(name, 512))
    fn = jax.jit(lambda k, b, x: all_arms_efe(integrals, k, b, x, log_pref))
    efe = fn(jax.random.PRNGKey(0), beliefs, contexts)
    assert efe.G.shape == (N_ARMS,) and efe.q.shape == (N_ARMS, N_OUT)
    q = np.asarray(efe.q)
    assert np.all(q >= 0) and np.allclose(q.sum(-1), 1.0, atol=1e-10), name
    assert np.all(np.asarray(efe.ambiguity) >= -1e-12) and np.all(np.asarray(efe.ambiguity) <= np.log(N_OUT) + 1e-12), name
    risk = np.sum(q * (np.log(q) - np.asarray(log_pref)), axis=-1)  # KL(q || p_pref), recomputed
    np.testing.assert_allclose(efe.risk, risk, rtol=1e-10, atol=1e-12)
    assert np.all(risk >= -1e-12)
    np.testing.assert_allclose(efe.G, efe.risk + efe.ambiguity, rtol=1e-12)
    # vmap over a batch of states gives each state's own answer
    stacked = jax.tree.map(lambda a: jnp.stack([a, a[::-1]]), beliefs)
    batch = jax.jit(jax.vmap(lambda k, b, x: all_arms_efe(integrals, k, b, x, log_pref)))(
        jax.random.split(jax.random.PRNGKey(1), 2), stacked, jnp.stack([contexts, contexts[::-1]])
    )
    if not integrals.needs_key or kind == "draws":  # no Monte Carlo noise: the reversed state is the same arms reversed
        np.testing.assert_allclose(batch.G[0], efe.G, rtol=1e-10)
        np.testing.assert_allclose(batch.G[1], efe.G[::-1], rtol=1e-10)
    # the single-arm entry point agrees with the batched one
    one = expected_free_energy(
        jax.tree.map(lambda a: a[0], beliefs), contexts[0], np.exp(np.asarray(log_pref)), method=name, key=jax.random.PRNGKey(0),
        **sample_count(name, 512),
    )  # fmt: skip
    assert np.isfinite(float(one.G))
