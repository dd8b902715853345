"""The validation study of learning from logs: recovery of gamma and preferences, and off-policy estimates against the truth.

``python -m evaluation.logs.validation [--runs R] [--steps T]`` simulates logs on a
small seeded instance (4 sites, 2 features, 4 labels) where the truth is
known, and prints two Markdown tables (the numbers of docs/guide/logs.md):

- **recovery**: for operators with known (gamma, p_target) in both scenarios,
  each run one log fitted on its own (``runs="each"``): coverage of the
  central 90 % intervals, posterior-mean error and sd of log gamma and
  p_target at T/3 and T steps, and how often the most probable target is the
  logged one;
- **off-policy**: for logs of two behaviour policies and four target policies
  on the same draws, each run one log: bias (mean estimate minus truth),
  its standard error, the sd of the estimates, and the coverage of the 95 %
  intervals of IPS, SNIPS and DR; the target's mass without support and the
  target's on-policy hit rate (its own runs) beside the per-decision truth.
"""

import argparse
import time

import numpy as np

from bandits.decision_log import logs_from_experiment
from bandits.instance import synthetic_instance
from bandits.policies import ActiveInference, Boltzmann, EpsilonGreedy, ThompsonSampling
from bandits.preferences import ScheduledPreference, StationaryPreference
from evaluation.logs.inverse_aif import fit_preferences
from evaluation.logs.off_policy import evaluate_policy
from evaluation.logs.replay import Replay, replay_log
from evaluation.runner import ExperimentConfig, run_experiment
from models import with_precision

N_LABELS = 4
OPERATORS = [("stationary", 5.0, 0.9), ("stationary", 30.0, 0.45), ("dynamic", 5.0, 0.45), ("dynamic", 20.0, 0.9)]


def _instance():
    return synthetic_instance(1, n_arms=4, n_features=2, n_outcomes=N_LABELS, n_pixels=50)


def _schedule(scenario: str, p_target: float):
    if scenario == "stationary":
        return StationaryPreference(2, N_LABELS, p_target)
    return ScheduledPreference([2, 0, 3], N_LABELS, 20, p_target)


def recovery_rows(n_runs: int, n_steps: int, *, num_warmup: int = 300, num_samples: int = 300) -> list[dict]:
    """One row per operator of :data:`OPERATORS` (module docstring)."""
    rows = []
    instance = _instance()
    for scenario, gamma, p_target in OPERATORS:
        preferences, targets = _schedule(scenario, p_target).table(n_steps)
        config = ExperimentConfig(n_runs=n_runs, n_steps=n_steps, seed=int(gamma * 10 + p_target * 100))
        draws, results = run_experiment(instance, {"aif": ActiveInference(gamma=gamma)}, preferences, targets, config, progress=False)
        log = logs_from_experiment(instance, draws, results, preferences, targets)["aif"]
        replay = replay_log(log)
        row = {"scenario": scenario, "gamma": gamma, "p_target": p_target}
        for steps in (n_steps // 3, n_steps):
            part = Replay(replay.q[:, :steps], replay.ambiguity[:, :steps], {}, replay.predicted_reward[:, :steps])
            tree = fit_preferences(log.isel(step=slice(0, steps)), part, runs="each", num_warmup=num_warmup, num_samples=num_samples)
            post = tree["posterior"]
            for name, truth, f in (("gamma", gamma, np.log), ("p_target", p_target, lambda x: x)):
                draws_ = f(post[name].values.reshape(-1, n_runs))
                lo, hi = np.quantile(draws_, [0.05, 0.95], axis=0)
                row[f"{name}_cover_{steps}"] = float(np.mean((lo <= f(truth)) & (f(truth) <= hi)))
                row[f"{name}_error_{steps}"] = float(np.mean(np.abs(draws_.mean(0) - f(truth))))
                row[f"{name}_sd_{steps}"] = float(np.mean(draws_.std(0)))
            probs = post["target_probs"].mean(("chain", "draw")).values
            row[f"target_right_{steps}"] = float(np.mean(probs.argmax(-1) == np.asarray(tree.attrs["segment_logged_target"])))
            row[f"divergences_{steps}"] = int(tree["sample_stats"]["diverging"].values.sum())
        rows.append(row)
    return rows


def off_policy_rows(n_runs: int, n_steps: int) -> list[dict]:
    """One row per (behaviour, target, estimator) (module docstring)."""
    instance = _instance()
    preferences, targets = StationaryPreference(2, N_LABELS).table(n_steps)
    behaviours = {"aif (gamma 5)": ActiveInference(gamma=5.0), "egreedy (epsilon 0.5)": EpsilonGreedy(epsilon=0.5)}
    policies = {
        "aif (gamma 30)": ActiveInference(gamma=30.0),
        "egreedy (epsilon 0.3)": EpsilonGreedy(),
        "softmax (tau 0.1)": Boltzmann(),
        "ts": ThompsonSampling(),
    }
    config = ExperimentConfig(n_runs=n_runs, n_steps=n_steps, seed=7)
    draws, results = run_experiment(instance, {**behaviours, **policies}, preferences, targets, config, progress=False)
    logs = logs_from_experiment(instance, draws, results, preferences, targets)
    rows = []
    for behaviour in behaviours:
        replay = replay_log(logs[behaviour], policies=policies)
        for name in policies:
            per_log = [
                evaluate_policy(logs[behaviour].isel(run=[r]), replay.policy_probs[name][r : r + 1], replay.predicted_reward[r : r + 1])
                for r in range(n_runs)
            ]
            truth = np.array([e.truth for e in per_log])
            for estimator in ("ips", "snips", "dr", "dm"):
                values = np.array([e.estimates[estimator].value for e in per_log])
                ses = np.array([e.estimates[estimator].se for e in per_log])
                errors = values - truth
                rows.append(
                    {
                        "behaviour": behaviour,
                        "target": name,
                        "estimator": estimator,
                        "truth": float(truth.mean()),
                        "on_policy": float(results[name].reward.mean()),
                        "bias": float(errors.mean()),
                        "bias_se": float(errors.std(ddof=1) / np.sqrt(n_runs)),
                        "sd": float(values.std(ddof=1)),
                        "coverage": float(np.mean(np.abs(errors) <= 1.96 * ses)),
                        "unsupported": float(np.mean([e.unsupported_mass for e in per_log])),
                    }
                )
    return rows


def recovery_table(rows: list[dict], n_steps: int) -> str:
    """The recovery rows as Markdown."""
    short = n_steps // 3
    head = (
        "| scenario | gamma | p_target | 90 % cover gamma | 90 % cover p_target | error log gamma "
        f"({short} -> {n_steps} steps) | sd log gamma | error p_target | sd p_target | target right | divergences |"
    )
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['gamma']:g} | {r['p_target']:g} | {r[f'gamma_cover_{n_steps}']:.2f} | "
            f"{r[f'p_target_cover_{n_steps}']:.2f} | {r[f'gamma_error_{short}']:.3f} -> {r[f'gamma_error_{n_steps}']:.3f} | "
            f"{r[f'gamma_sd_{short}']:.3f} -> {r[f'gamma_sd_{n_steps}']:.3f} | "
            f"{r[f'p_target_error_{short}']:.3f} -> {r[f'p_target_error_{n_steps}']:.3f} | "
            f"{r[f'p_target_sd_{short}']:.3f} -> {r[f'p_target_sd_{n_steps}']:.3f} | {r[f'target_right_{n_steps}']:.2f} | "
            f"{r[f'divergences_{short}']} / {r[f'divergences_{n_steps}']} |"
        )
    return "\n".join(lines)


def off_policy_table(rows: list[dict]) -> str:
    """The off-policy rows as Markdown."""
    lines = [
        "| behaviour | target | estimator | truth (per decision) | on-policy (own runs) | bias ± se | sd | 95 % cover | unsupported mass |",
        "|" + "---|" * 9,
    ]
    for r in rows:
        lines.append(
            f"| {r['behaviour']} | {r['target']} | {r['estimator']} | {r['truth']:.3f} | {r['on_policy']:.3f} | "
            f"{r['bias']:+.3f} ± {r['bias_se']:.3f} | {r['sd']:.3f} | {r['coverage']:.2f} | {r['unsupported']:.3f} |"
        )
    return "\n".join(lines)


@with_precision
def main(argv=None, precision: str = "float64") -> int:
    """Run both studies and print their tables."""
    parser = argparse.ArgumentParser(prog="python -m evaluation.logs.validation", description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=40, help="logs per operator and per behaviour (default: 40)")
    parser.add_argument("--steps", type=int, default=60, help="decisions per log (default: 60)")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    print(f"## Recovery ({args.runs} logs per operator)\n")
    print(recovery_table(recovery_rows(args.runs, args.steps), args.steps))
    print(f"\n## Off-policy evaluation ({args.runs} logs per behaviour, {args.steps} steps)\n")
    print(off_policy_table(off_policy_rows(args.runs, args.steps)))
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
