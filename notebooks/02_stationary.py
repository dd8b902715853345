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
# # 02 · Stationary preference: pyrophyllite, all the time
#
# The paper's first experiment: a scientist wants pyrophyllite (p = 0.8 on it, 0.2 shared by the other 13), T = 100. The paper finds AIF and softmax best, and about 35 % of runs stuck or still exploring.
#
# The scenario is a TOML file (`evaluation/scenario_files/stationary.toml`); `get_scenario` loads it. Set `AIF_CMAB_QUICK=1` for the reduced size used by the test suite; without it the notebook runs the paper's 100 runs (a few minutes, mostly active inference).

# %%
import os
from pathlib import Path

from IPython.display import Image, display

from evaluation import final_regret_table, get_scenario, run_scenario
from evaluation.paper_figures import plot_choice_traces, plot_regret_split, stuck_share
from evaluation.plots import plot_cumulative_regret
from evaluation.report import random_choice_regret, target_landscape
from inference.compilation_cache import enable_compilation_cache

enable_compilation_cache()  # compiled functions are kept in ~/.cache/aif-cmab/jax and reused by later runs

QUICK = os.environ.get("AIF_CMAB_QUICK") == "1"
spec = get_scenario("stationary")
print(spec.description)
print({n: p for n, p in spec.policies.items()})
FIGS = Path("figures_stationary")
FIGS.mkdir(exist_ok=True)

# %% [markdown]
# ## Run the scenario's policies on the default instance
# The paper's six, and IDS and Bayes-UCB on the same beliefs. All policies see the same pixel draws (common random numbers), so differences between them are paired. The table is the paper's **realised regret** (the best-fit oracle's reward minus the policy's); `final_regret_table(ds, "site_regret")` gives the site regret of eq. 2 and `"cumulative_regret"` the contextual pseudo-regret.
#
# With $\psi_k = \frac{1}{|P_k|}\sum_{x \in P_k} \mathrm{softmax}(\tilde x^\top \Theta^*_k)_{f_p}$ the mean probability
# that site $k$ shows the preferred label $f_p$, $r_t$ the policy's reward (1 when the sampled pixel is $f_p$) and
# $r^*_t$ the oracle's on the same draws,
#
# $$
# \text{realised regret}_T = \sum_{t \le T} (r^*_t - r_t), \qquad
# \text{site regret}_T = T \max_k \psi_k - \sum_k N_T(k)\, \psi_k \quad \text{(eq. 2)}.
# $$

# %%
ds = run_scenario(spec, n_runs=3 if QUICK else spec.n_runs, n_steps=12 if QUICK else None, progress=not QUICK)
print(final_regret_table(ds).to_dataframe().round(2))
print("random sites: %.2f ± %.2f (realised regret)" % random_choice_regret(ds, "realized_regret"))
print(target_landscape(ds))

# %% [markdown]
# ## Cumulative realised regret, and the runs above and below the mean

# %%
plot_cumulative_regret(ds, FIGS / "regret.png", title=f"{spec.name}: mean ± 1 sd")
plot_regret_split(ds, FIGS / "split.png")
display(Image(str(FIGS / "regret.png"), width=560), Image(str(FIGS / "split.png")))

# %% [markdown]
# ## Which site each policy chose, in its best and its worst run

# %%
plot_choice_traces(ds, FIGS / "choices.png", ('aif', 'softmax'))
display(Image(str(FIGS / "choices.png")))

# %% [markdown]
# ## Runs stuck or still exploring
# Two rules (`evaluation.paper_figures.STUCK_RULES`). `best-site` (`evaluation.metrics.stuck_by_site`): the run chose the best site (highest mean psi of the target) at fewer than half of the last quarter's steps. `regret-rate` (`evaluation.metrics.stuck_runs`): the pseudo-regret rate over the last quarter is more than half the rate over the first quarter.

# %%
{rule: {k: f"{v:.0%}" for k, v in stuck_share(ds, rule).items()} for rule in ("best-site", "regret-rate")}
