# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 01 · Quickstart: compose model + inference + policy by hand
#
# A robot chooses among K survey sites. Each site is an arm with a softmax outcome
# model over F mineral labels; the context is the PCA-reduced spectrum of the pixel
# the sensor points at. This notebook builds the pieces by hand, runs ten decisions,
# looks at the beliefs, and then runs a small Monte Carlo experiment.
#
# Set `AIF_CMAB_QUICK=1` for the reduced size used by the test suite.

# %%
import os

import jax
import jax.numpy as jnp
import numpy as np

from bandits import ActiveInference, Agent, expected_free_energy, synthetic_instance, target_preference
from inference import get_backend, laplace_update, logit_gaussian, prior_belief
from models.softmax_arm import softmax_arm
from inference.compilation_cache import enable_compilation_cache

enable_compilation_cache()  # compiled functions are kept in ~/.cache/aif-cmab/jax and reused by later runs

QUICK = os.environ.get("AIF_CMAB_QUICK") == "1"
N_STEPS = 10


# The entry points (Agent, run_scenario, analyze_efe) compute in float64 by default (precision=...);
# the lower-level functions called below follow JAX's own switch, so this notebook turns it on.
jax.config.update("jax_enable_x64", True)


# %% [markdown]
# ## The instance: true parameters and context pools per site
# A seeded synthetic instance with the paper's sizes: K = 10 sites, C = 8 PCA features,
# F = 14 mineral classes. Labels absent at a site have biases near -20.

# %%
instance = synthetic_instance(0)
print(instance.n_arms, "sites,", instance.n_features, "features,", instance.n_outcomes, "labels")
print("labels:", ", ".join(instance.label_names))
target = instance.label_index("pyrophyllite")
preference = target_preference(target, instance.n_outcomes)  # 0.8 on pyrophyllite, 0.2 shared

# %% [markdown]
# ## The model is a NumPyro program
# `softmax_arm` has one latent site `theta` of shape (C + 1, F): weights, then the bias row.
# With $\tilde x = [x, 1]$ the augmented context, an outcome $o$ at site $k$ has probability
#
# $$
# p(o \mid \Theta_k, x) = \mathrm{softmax}(\tilde x^\top \Theta_k)_o,
# \qquad \Theta_k \sim \mathcal N(0.5, 5 I) \text{ a priori.}
# $$

# %%
import numpyro

trace = numpyro.handlers.trace(numpyro.handlers.seed(softmax_arm, 0)).get_trace(
    jnp.asarray(instance.contexts[0, :5]), n_outcomes=instance.n_outcomes
)
print({name: site["value"].shape for name, site in trace.items()})

# %% [markdown]
# ## Belief, back-end and policy, composed by hand
# The online Laplace back-end updates one arm's Gaussian belief $\mathcal N(\mu_k, \Sigma_k)$ per
# observation, exactly, in logit space: the likelihood depends on $\theta$ only through the
# $F$ logits $z = \tilde x^\top \Theta$, so every Laplace quantity is an $F \times F$ problem.
# Active inference scores each site by its expected free energy, risk against the preferred
# outcome distribution plus ambiguity,
#
# $$
# G(k) = \mathrm{KL}\big[q(o \mid k) \,\|\, p_{\text{pref}}(o)\big]
#      + \mathbb{E}_{q(\theta_k)} \mathrm{H}\big[p(o \mid \theta_k, x_k)\big],
# $$
#
# and samples the site from $q(k) = \mathrm{softmax}(-\gamma G)_k$ with $\gamma = 30$.

# %%
backend = get_backend("laplace")
policy = ActiveInference(gamma=30.0)
# A back-end is three pure functions over one arm: init(key, prior) -> state,
# update(key, state, context, outcome) -> (state, info), belief(state).
state = backend.init(jax.random.PRNGKey(0), prior_belief(instance.n_features, instance.n_outcomes))
state, info = backend.update(jax.random.PRNGKey(1), state, jnp.asarray(instance.contexts[0, 0]), jnp.asarray(instance.labels[0, 0]))
print("one update of site 0: posterior sd of its first coefficient", float(jnp.sqrt(backend.belief(state).cov[0, 0])))

agent = Agent(instance.n_arms, instance.n_features, instance.label_names, policy=policy, preference="pyrophyllite")
rng = np.random.default_rng(0)
key = jax.random.PRNGKey(0)
for t in range(N_STEPS):
    pixels = rng.integers(instance.n_pixels)
    contexts = instance.contexts[np.arange(instance.n_arms), pixels]
    key, sub = jax.random.split(key)
    arm = agent.decide(sub, contexts)
    outcome = int(instance.labels[arm, pixels[arm]])
    agent.observe(arm, contexts[arm], outcome)
    print(f"t={t}: site {arm}, saw {instance.label_names[outcome]:>13}, G = {np.round(np.asarray(agent.last_info.efe), 2)}")

# %% [markdown]
# ## Look at the beliefs
# The predictive at each site's mean context, and how much the sampled sites have narrowed.

# %%
belief = agent.belief
site_means = jnp.asarray(instance.contexts.mean(axis=1))
efe = expected_free_energy(belief, site_means, preference)
for k in range(instance.n_arms):
    lg = logit_gaussian(jax.tree.map(lambda a: a[k], belief), site_means[k])
    print(f"site {k}: n={agent.counts[k]}, q(pyrophyllite)={float(efe.q[k, target]):.3f}, "
          f"G={float(efe.G[k]):.3f} (risk {float(efe.risk[k]):.3f} + ambiguity {float(efe.ambiguity[k]):.3f}), "
          f"logit sd {float(jnp.sqrt(jnp.diag(lg.cov)).mean()):.2f}")

# %% [markdown]
# ## A small Monte Carlo experiment
# All policies see the same pixel draws. Results are an xarray Dataset with named dims.

# %%
from evaluation import final_regret_table, run_scenario
from evaluation.plots import plot_cumulative_regret

ds = run_scenario("stationary", n_runs=3 if QUICK else 20, n_steps=10 if QUICK else 100, progress=False)
print(final_regret_table(ds).to_dataframe().round(2))
plot_cumulative_regret(ds);  # the regret curves of every policy, mean ± 1 sd over runs
