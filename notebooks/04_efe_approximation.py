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
# # 04 · How the approximation changes EFE, decisions and regret
#
# The paper computes the expected free energy with a Laplace approximation. Under its wide prior N(0.5, 5 I) that approximation and a Monte Carlo estimate differ a lot (docs/design.md, section 3). This notebook asks what the choice of **inference back-end** (online Laplace, batch Laplace, NUTS, SVI) and of **EFE approximation** (Laplace, Monte Carlo, unscented, probit, Laplace bridge) does to the EFE of each site, to the site chosen, and to the regret.
#
# Set `AIF_CMAB_QUICK=1` for the reduced size of the test suite; without it the notebook runs the size of `aif-cmab analyze-efe` (about half an hour on 2 cores, mostly the regret runs of NUTS and SVI).

# %%
import os
from pathlib import Path

import arviz as az
import jax
import numpy as np
from IPython.display import Image, display

from bandits.scene import default_instance
from evaluation.efe_analysis import AnalysisConfig, analyze_efe, summary_markdown
from evaluation.efe_plots import plot_all
from inference.compilation_cache import enable_compilation_cache

enable_compilation_cache()  # compiled functions are kept in ~/.cache/aif-cmab/jax and reused by later runs

QUICK = os.environ.get("AIF_CMAB_QUICK") == "1"
instance = default_instance(progress=not QUICK)
print(instance.n_arms, "sites,", instance.n_features, "PCA features,", instance.n_outcomes, "labels")


# The entry points (Agent, run_scenario, analyze_efe) compute in float64 by default (precision=...);
# the lower-level functions called below follow JAX's own switch, so this notebook turns it on.
jax.config.update("jax_enable_x64", True)


# %% [markdown]
# ## One arm, one context: the five approximations side by side
# A belief after a few observations, the logits' Gaussian at one context, and the two integrals every approximation computes: the predictive q(o) and the ambiguity (expected entropy). With $z = \tilde x^\top \Theta \sim \mathcal N(m, S)$ the logits' Gaussian,
#
# $$
# q(o) = \mathbb{E}_{z}\big[\mathrm{softmax}(z)_o\big], \qquad
# \text{ambiguity} = \mathbb{E}_{z}\Big[-\sum_o \mathrm{softmax}(z)_o \log \mathrm{softmax}(z)_o\Big],
# \qquad G = \mathrm{KL}\big[q \,\|\, p_{\text{pref}}\big] + \text{ambiguity}.
# $$
#
# Monte Carlo averages over draws of $z$; the unscented rule over $2F + 1$ sigma points; probit uses MacKay's
# $q(o) \approx \mathrm{softmax}\big(m / \sqrt{1 + \pi\, \mathrm{diag}(S) / 8}\big)_o$; the Laplace bridge matches a Dirichlet;
# the paper's Laplace rule takes each outcome's Laplace evidence.

# %%
from bandits.efe import METHODS, expected_free_energy
from bandits.preferences import target_preference
from inference import laplace_update, prior_belief

rng = np.random.default_rng(0)
n_pix = int(instance.n_pixels[0])
pool = np.asarray(instance.contexts[0, :n_pix])
labels = np.asarray(instance.labels[0, :n_pix])
belief = prior_belief(instance.n_features, instance.n_outcomes)
for i in rng.choice(len(pool), 5, replace=False):
    belief = laplace_update(belief, pool[i], int(labels[i]))
pref = target_preference(list(instance.label_names).index("kaolinite"), instance.n_outcomes)
x = pool[rng.integers(len(pool))]
ref = expected_free_energy(belief, x, pref, method="mc", key=jax.random.PRNGKey(1), n_samples=200_000)
print(f"{'approximation':>15} {'G':>7} {'risk':>7} {'ambiguity':>9}  rel. error of G vs 200k-draw MC")
for name in METHODS:
    e = expected_free_energy(belief, x, pref, method=name, key=jax.random.PRNGKey(2))
    print(f"{name:>15} {float(e.G):7.3f} {float(e.risk):7.3f} {float(e.ambiguity):9.3f}  {float((e.G - ref.G) / ref.G):+.3f}")

# %% [markdown]
# ## The analysis along real trajectories
# States are taken along AIF trajectories of the dynamic scenario. Every back-end computes its belief on the same histories, and every approximation evaluates the EFE of every site. The reference is Monte Carlo over long NUTS draws (two chains, checked by ArviZ).

# %%
if QUICK:
    config = AnalysisConfig(
        n_runs=1, state_steps=(3, 8), backends=("laplace", "laplace-batch"), approximations=("laplace", "mc"),
        reference_warmup=100, reference_draws=200, regret_runs=0,
        backend_options={"nuts": {"num_warmup": 50, "num_samples": 100}},
    )
else:
    config = AnalysisConfig()
ds = analyze_efe(instance, config, progress=not QUICK)
ds

# %%
print(summary_markdown(ds))

# %% [markdown]
# ## Figures
# The error distributions come from ArviZ: every (state, arm) is one draw of the error of a pair.

# %%
figs = plot_all(ds, Path("figures_efe"))
for f in figs:
    display(Image(filename=str(f)))

# %% [markdown]
# ## The analysis file in ArviZ
# `efe_analysis.nc` is an ArviZ DataTree: the reference NUTS draws are its `posterior` group (dims `chain, draw, state, arm, coef, outcome`, thinned to `keep_draws` per chain), their sampler statistics its `sample_stats`, and the EFE, errors, metrics and histories are the groups `efe`, `efe_error`, `metrics` and `states`. `az.summary` gives r_hat and ESS of every coefficient of the file as it is; `coords` picks one state and one site.
#
# A back-end's belief becomes the same kind of tree with `inference.beliefs_to_datatree` (`Agent.to_arviz()` for an agent), so one `az.plot_forest` puts the batch Laplace belief of that site beside the reference posterior: where the Laplace mean sits away from the NUTS draws, the posterior is skewed.

# %%
import jax.numpy as jnp
import matplotlib.pyplot as plt
import xarray as xr

from evaluation.efe_analysis import fit_beliefs, write_analysis
from inference import History, beliefs_to_datatree, prior_belief
from inference.belief import GaussianBelief

path = write_analysis(ds, Path("figures_efe") / "efe_analysis.nc")
tree = az.from_netcdf(path)
print("groups:", list(tree.children))
s = ds.sizes["state"] - 1
k = int(np.argmax(ds["n_obs"].values[s]))
site, target = str(ds["arm"].values[k]), "pyrophyllite"
print(f"state {s}: site {site}, {int(ds['n_obs'].values[s, k])} observations")
display(az.summary(tree, coords={"state": [s], "arm": [site], "outcome": [target]}))

# the batch Laplace belief on the same histories (the states group), as an ArviZ posterior
hist = History(jnp.asarray(ds["history_context"].values), jnp.asarray(ds["history_observed"].values),
               jnp.asarray(ds["history_mask"].values.astype(bool)), jnp.asarray(ds["n_obs"].values, jnp.int32))
beliefs = fit_beliefs("laplace-batch", hist, prior_belief(instance.n_features, instance.n_outcomes), jax.random.PRNGKey(0))
shape = tree["posterior"].sizes  # as many chains and draws as the reference, so that ArviZ lines them up
laplace = beliefs_to_datatree(GaussianBelief(beliefs.mean[s], beliefs.cov[s]), n_chains=shape["chain"],
                              n_draws=shape["draw"], arm_names=instance.site_names,
                              label_names=instance.label_names, feature_names=[f"pc{i + 1}" for i in range(instance.n_features)])
reference = xr.DataTree.from_dict({"posterior": tree["posterior"].to_dataset().sel(state=s, drop=True)})
forest = az.plot_forest({"reference NUTS": reference, "laplace-batch": laplace}, var_names=["theta"],
                        coords={"arm": [site], "outcome": [target]}, combined=True)
forest.add_legend("model")
fig = plt.gcf()
fig.suptitle(f"theta of site {site} for {target}: batch Laplace against the reference NUTS draws")
fig.savefig("figures_efe/reference_vs_laplace.png", dpi=100)
plt.close(fig)
display(Image(filename="figures_efe/reference_vs_laplace.png"))
