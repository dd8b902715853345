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
# # 06 · Your own arm model
#
# The framework runs any NumPyro program that follows the **arm-model contract** (`models/contract.py`): a program `program(contexts, outcomes=None, *, mask=None, n_outcomes, **hyperparameters)` with an observed site `"outcome"` wrapped in `numpyro.handlers.mask`, plus three facts: which sites are latent, how an arm's parameter comes from them (`arm_params`), and the outcome logits of a parameter at a context (`logits`). The batch back-ends (batch Laplace, NUTS, SVI) read the log density from the program alone; the predictive interface, the EFE policy, Thompson sampling, the runner and the `Agent` work from the facts.
#
# Here we write a softmax arm with a **heavy-tailed Student-t prior** on every entry of $\Theta$ (weights and bias), $\Theta_{cf} \sim t_\nu(0, s)$, with $p(o \mid \Theta, x) = \mathrm{softmax}(\tilde x^\top \Theta)_o$ (a few large spectral weights are plausible, most are small), register it, run the dynamic scenario with it next to the paper's Gaussian-prior arm, and drive an `Agent` with it. The last section checks the back-ends and EFE approximations against the Dirichlet arm's closed form.

# %%
import os

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
import numpyro
import numpyro.distributions as dist
from numpyro.distributions import constraints

from bandits.instance import synthetic_instance
from evaluation.experiment import run_scenario
from evaluation.results import final_regret_table
from models import ArmModel, ModelContractError, augment, flat_logits, flatten_theta, register_model
from inference.compilation_cache import enable_compilation_cache

enable_compilation_cache()  # compiled functions are kept in ~/.cache/aif-cmab/jax and reused by later runs

QUICK = os.environ.get("AIF_CMAB_QUICK") == "1"  # the test suite runs this notebook at a reduced size
N_RUNS, N_STEPS = (3, 8) if QUICK else (30, 80)
instance = synthetic_instance(0, n_arms=4, n_features=3, n_pixels=200) if QUICK else synthetic_instance(0, n_arms=6, n_features=4, n_pixels=500)
print(f"K = {instance.n_arms} sites, C = {instance.n_features} features, F = {instance.n_outcomes} labels")


# The entry points (Agent, run_scenario, analyze_efe) compute in float64 by default (precision=...);
# the lower-level functions called below follow JAX's own switch, so this notebook turns it on.
jax.config.update("jax_enable_x64", True)


# %% [markdown]
# ## The model: nine lines

# %%
def student_t_arm(contexts, outcomes=None, *, n_outcomes, df=3.0, scale=1.5, mask=None):
    theta = numpyro.sample("theta", dist.StudentT(df, 0.0, scale).expand((contexts.shape[1] + 1, n_outcomes)).to_event(2))
    with numpyro.plate("obs", contexts.shape[0]), numpyro.handlers.mask(mask=True if mask is None else mask):
        numpyro.sample("outcome", dist.Categorical(logits=augment(contexts) @ theta), obs=outcomes)


STUDENT_T_ARM = ArmModel(
    "student_t_arm", student_t_arm, latent=("theta",), arm_params=lambda sites: flatten_theta(sites["theta"]),
    logits=flat_logits, hyperparameters={"df": 3.0, "scale": 1.5}, softmax_layout=True,
    constraints={"df": constraints.positive, "scale": constraints.positive},  # a value outside is refused by name
)
register_model(STUDENT_T_ARM, replace=True);  # traced on a two-row history: every clause of the contract is checked


# %% [markdown]
# A program that breaks the contract is refused at registration, with the clause it breaks. Here the observation ignores the mask, so the fixed-capacity history buffer of the batch back-ends would count empty rows:

# %%
def unmasked(contexts, outcomes=None, *, n_outcomes, df=3.0, scale=1.5, mask=None):
    theta = numpyro.sample("theta", dist.StudentT(df, 0.0, scale).expand((contexts.shape[1] + 1, n_outcomes)).to_event(2))
    with numpyro.plate("obs", contexts.shape[0]):
        numpyro.sample("outcome", dist.Categorical(logits=augment(contexts) @ theta), obs=outcomes)


try:
    register_model(STUDENT_T_ARM._replace(name="unmasked", program=unmasked))
except ModelContractError as err:
    print(err)

# %% [markdown]
# ## An experiment with it
# The same scenario, draws and policies under the paper's softmax arm (online Laplace) and under the new model (batch Laplace over each arm's history, Monte Carlo EFE over the belief's draws). A model without an online update needs a batch back-end; left to the scenario, the run falls back to `laplace-batch` with a warning.

# %%
common = dict(policies="aif,ts", n_runs=N_RUNS, n_steps=N_STEPS, instance=instance, progress=not QUICK)
runs = {
    "softmax_arm (laplace)": run_scenario("dynamic", **common),
    "student_t_arm (laplace-batch, mc)": run_scenario("dynamic", model="student_t_arm", backend="laplace-batch", efe="mc", **common),
}
for label, ds in runs.items():
    table = final_regret_table(ds)
    print(label, {str(p): round(float(table.sel(policy=p)["mean"]), 2) for p in table["policy"].values})

# %%
fig, ax = plt.subplots(figsize=(7, 4))
for (label, ds), style in zip(runs.items(), ("-", "--")):
    for policy in ("aif", "ts"):
        mean = ds["cumulative_regret"].sel(policy=policy).mean("run")
        ax.plot(mean["step"], mean, style, label=f"{policy}, {label}")
ax.set_xlabel("step"); ax.set_ylabel("mean cumulative pseudo-regret"); ax.legend(fontsize=8)
fig.tight_layout()

# %% [markdown]
# The results file records the model in its config, so the analysis knows which approximation produced what:

# %%
import json

print(json.loads(runs["student_t_arm (laplace-batch, mc)"].attrs["config"])["model"])

# %% [markdown]
# ## An agent for the robot loop
# The same model drives an `Agent`; its state (here, each arm's history and Laplace belief) saves to netCDF and loads back exactly.

# %%
import tempfile

from bandits import Agent

agent = Agent(instance.n_arms, instance.n_features, instance.label_names, policy="aif", preference=instance.label_names[0],
              backend="laplace-batch", model="student_t_arm", capacity=32)
rng = np.random.default_rng(0)
for step in range(5):
    contexts = np.stack([np.asarray(instance.contexts[k, rng.integers(int(instance.n_pixels[k]))]) for k in range(instance.n_arms)])
    arm = agent.decide(jax.random.PRNGKey(step), contexts)
    agent.observe(arm, contexts[arm], int(rng.integers(instance.n_outcomes)))
path = os.path.join(tempfile.mkdtemp(), "agent.nc")
agent.save(path)
print("counts", agent.counts, "reloaded counts", Agent.load(path).counts)

# %% [markdown]
# ## The exact oracle: a Dirichlet arm
# `dirichlet_arm` is non-contextual, `p ~ Dir(alpha)`, so its posterior `Dir(alpha + n)` and its EFE are known in closed form. With $a = \alpha + n$ and $a_0 = \sum_o a_o$, $q(o) = a_o / a_0$ and the expected entropy is
#
# $$
# \mathbb{E}\,\mathrm{H}[p] = \psi(a_0 + 1) - \sum_o \frac{a_o}{a_0}\, \psi(a_o + 1),
# $$
#
# ($\psi$ the digamma function), so $G = \mathrm{KL}[q \,\|\, p_{\text{pref}}] + \mathbb{E}\,\mathrm{H}[p]$ exactly. Every back-end and every EFE approximation against it:

# %%
from bandits.efe import METHODS, expected_free_energy
from inference.arms import arm_beliefs
from models.dirichlet_arm import exact_efe

preference = jnp.array([0.1, 0.2, 0.7])
counts = [6, 2, 1]
outcomes = np.repeat(np.arange(3), counts)
g_exact = float(exact_efe(jnp.array(counts), jnp.log(preference))[0])
print(f"exact G = {g_exact:.4f}; relative errors:")
for backend in ("laplace-batch",) if QUICK else ("laplace-batch", "nuts", "vi"):
    arms = arm_beliefs(backend, n_arms=1, n_features=1, n_labels=3, capacity=16, model="dirichlet_arm")
    state, update = arms.init(jax.random.PRNGKey(100)), jax.jit(arms.update)
    for i, o in enumerate(outcomes):
        state, info = update(jax.random.PRNGKey(i), state, 0, jnp.zeros(1), jnp.asarray(o))  # info: what the update reports
    belief = arms.beliefs(state)
    errors = {m: abs(float(expected_free_energy(belief, jnp.zeros((1, 1)), preference, method=m, key=jax.random.PRNGKey(1)).G[0]) - g_exact) / g_exact for m in METHODS}
    print(f"  {backend:>13}: " + ", ".join(f"{m} {e:.3f}" for m, e in errors.items()))
