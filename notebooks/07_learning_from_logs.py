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
# # 07 · Learning from logs
#
# A rover has explored with active inference, and its operator changed the preferred mineral twice. All we keep is its **decision log**: at every step the context each site showed, the site chosen, the label seen, and the rover's choice probabilities $q(a) = \mathrm{softmax}(-\gamma G)$. From the log alone we
#
# 1. fit the rover's precision $\gamma$ and its operator's preference (which mineral, how strongly) by NUTS over the choice model $a_t \sim \mathrm{softmax}(-\gamma\, G_t(a; p))$, with the beliefs replayed from the log (*inverse active inference*);
# 2. estimate what two other policies would have scored on the same histories (*off-policy evaluation*: IPS, self-normalised IPS and doubly robust), using the rover's exact propensities.
#
# The rover is simulated, so the truth is known and printed beside every estimate. The mathematics is in `docs/design.md`, section 8.

# %%
import os
from pathlib import Path

import arviz as az
import jax
import numpy as np
from IPython.display import Image

from bandits.decision_log import logs_from_experiment, read_log, write_log
from bandits.instance import synthetic_instance
from bandits.policies import ActiveInference, EpsilonGreedy
from bandits.preferences import ScheduledPreference
from evaluation.logs.figures import plot_evaluation, plot_fit
from evaluation.logs.inverse_aif import fit_preferences
from evaluation.logs.off_policy import evaluate_policy, evaluation_dataset
from evaluation.logs.replay import replay_log
from evaluation.runner import ExperimentConfig, run_experiment
from inference.compilation_cache import enable_compilation_cache

enable_compilation_cache()
jax.config.update("jax_enable_x64", True)  # the lower-level functions below follow JAX's own switch

QUICK = os.environ.get("AIF_CMAB_QUICK") == "1"  # the docs build runs this notebook at a reduced size
N_RUNS, N_STEPS = (16, 60) if QUICK else (40, 120)
FIGS = Path("figures_logs")
instance = synthetic_instance(1, n_arms=4, n_features=2, n_outcomes=4, n_pixels=50)
print(f"K = {instance.n_arms} sites, C = {instance.n_features} features, labels {instance.label_names}")

# %% [markdown]
# ## The rover's missions
#
# Every run is one mission of the same rover: $\gamma = 20$, target label 2 for 20 steps, then 0, then 3, each with $p_{\text{target}} = 0.8$. On the same draws (common random numbers) an *explorer* (epsilon-greedy, $\epsilon = 0.5$) leaves a second log, and the two policies we shall evaluate also run, so that their on-policy rates are at hand.

# %%
GAMMA, P_TARGET = 20.0, 0.8
preferences, targets = ScheduledPreference([2, 0, 3], instance.n_outcomes, period=20, p_target=P_TARGET).table(N_STEPS)
targets_ = {"egreedy": EpsilonGreedy(), "aif (gamma 5)": ActiveInference(gamma=5.0)}
policies = {"rover": ActiveInference(gamma=GAMMA), "explorer": EpsilonGreedy(epsilon=0.5), **targets_}
draws, results = run_experiment(instance, policies, preferences, targets, ExperimentConfig(n_runs=N_RUNS, n_steps=N_STEPS), progress=False)
logs = logs_from_experiment(instance, draws, results, preferences, targets)
path = write_log(logs["rover"], FIGS / "rover.nc")
log = read_log(path)
log

# %% [markdown]
# ## Which mineral was the operator after?
#
# The fit replays the rover's beliefs (online Laplace, the paper's Laplace EFE: what the rover used) and samples $\gamma$, $p_{\text{target}}$ and, for each *segment* of steps with one logged target, the target itself (summed out exactly; its posterior comes with the draws). The log's own preferences are used only to cut the segments.

# %%
replay = replay_log(log)
tree = fit_preferences(log, replay, runs="joint", num_warmup=300 if QUICK else 500, num_samples=300 if QUICK else 500)
print(az.summary(tree, var_names=["gamma", "p_target"], kind="stats", round_to=3))
probs = tree["posterior"]["target_probs"].mean(("chain", "draw")).values
for s, logged in enumerate(tree.attrs["segment_logged_target"]):
    print(f"segment {s}: most probable target {instance.label_names[probs[s].argmax()]} "
          f"({probs[s].max():.2f}), logged {instance.label_names[logged]}")

# %%
Image(filename=str(plot_fit(tree, FIGS / "fit.png", truth={"gamma": GAMMA, "p_target": P_TARGET})))

# %% [markdown]
# The central 90 % intervals of $\gamma$ and $p_{\text{target}}$ hold the truth (20 and 0.8) here; over many simulated logs they cover it at about their nominal rate (the guide's "Learning from logs" has the table).
#
# ## What would two other policies have scored?
#
# At every logged decision the replay asks each target policy for its choice probabilities at the rover's history, and weights the rover's rewards by target over rover propensity. The truth is the same mixture of every site's actual outcome (known only here, in simulation).

# %%
rows = {}
for behaviour in ("rover", "explorer"):
    replay = replay_log(logs[behaviour], policies=targets_)
    evaluations = {name: evaluate_policy(logs[behaviour], replay.policy_probs[name], replay.predicted_reward) for name in targets_}
    rows[behaviour] = evaluation_dataset(evaluations, logs[behaviour])
    print(f"from the {behaviour}'s log (its own hit rate {float(logs[behaviour]['reward'].mean()):.3f}):")
    for name, ev in evaluations.items():
        est = ", ".join(f"{e} {ev.estimates[e].value:.3f} ± {ev.estimates[e].se:.3f}" for e in ("ips", "snips", "dr", "dm"))
        print(f"  {name}: {est}; truth {ev.truth:.3f}; unsupported mass {ev.unsupported_mass:.3f}; its own runs {results[name].reward.mean():.3f}")
        for w in ev.warnings:
            print("     warning:", w)
Image(filename=str(plot_evaluation(rows["rover"], FIGS / "ope_rover.png")))

# %%
Image(filename=str(plot_evaluation(rows["explorer"], FIGS / "ope_explorer.png")))

# %% [markdown]
# What the numbers show, rather than hide:
#
# - **Support decides.** At $\gamma = 20$ the rover almost never returns to a site it believes poor (propensities below $10^{-3}$), so a target that would go there (epsilon-greedy explores uniformly) has mass on choices the log cannot weigh: IPS is biased low, and the evaluation says so (the "no support" warning, with the mass). From the explorer's log, which visits every site, IPS and DR land within their intervals of the truth.
# - The **direct method** alone (the replayed posterior predictive of the target) is biased: under the wide N(0.5, 5) prior a site seldom visited keeps a flat predictive, so its error is the model's; DR corrects it with the weights where there is support.
# - The estimand is the value of each policy's *next decision on the log's histories*. A learning policy run on its own would have learnt other things (its on-policy rate, printed beside, differs); that value is what PDIS estimates, and its weights collapse over a long mission (its effective runs are in the warnings).
