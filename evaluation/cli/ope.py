"""``aif-cmab ope``: other policies' value estimated from a decision log (off-policy evaluation)."""

import time
from pathlib import Path

from evaluation.cli.common import add_replay_arguments, check_replay_arguments, parse_options, replay_config_from


def add_parser(sub) -> None:
    """Add the ``ope`` command to the subparsers ``sub``."""
    ope = sub.add_parser(
        "ope",
        help="estimate other policies' hit rate from a decision log with propensities (IPS, SNIPS, DR, PDIS)",
        description="Replays the log's histories, asks each target policy what it would choose at every logged "
        "decision, and weights the logged rewards by target / behaviour propensity: IPS, self-normalised IPS, "
        "doubly robust (the direct method from the replayed posterior predictive), the direct method alone, and "
        "PDIS / WPDIS for the target's own trajectory. A simulated log also gives the truth from every site's "
        "outcome. Writes OUT/ope.nc and OUT/ope.png.",
    )
    ope.add_argument("log", help="a decision log with propensities (aif-cmab run --log, or aif-cmab log convert with a propensity column)")
    ope.add_argument(
        "--policy",
        action="append",
        required=True,
        metavar="NAME[:KEY=VALUE,...]",
        help="a target policy with its hyperparameters, repeatable: aif:gamma=10, egreedy:epsilon=0.1, softmax:tau=0.2, ts, "
        "ucb, ids, bayes-ucb (oracle only on a simulated log)",
    )
    add_replay_arguments(ope)
    ope.add_argument(
        "--policy-draws",
        type=int,
        default=256,
        help="selections per decision for a policy without closed-form probabilities (ts; default: 256)",
    )
    ope.add_argument("--out", default="results/ope", help="folder for ope.nc and ope.png (default: results/ope)")
    ope.set_defaults(func=handle)


def parse_policy(spec: str) -> tuple[str, dict]:
    """``"aif:gamma=10,method=mc"`` -> ``("aif", {"gamma": 10, "method": "mc"})``."""
    name, _, options = spec.partition(":")
    pairs = [p for p in options.split(",") if p.strip()]
    return name.strip(), parse_options(pairs, flag="--policy option")


def handle(args) -> int:
    from bandits.files import check_output_path
    from evaluation.cli import catalog
    from inference.validation import check_count

    specs = [parse_policy(s) for s in args.policy]
    for name, _ in specs:
        catalog.check_policy_names(name)
    labels = [s.strip() for s in args.policy]
    if len(set(labels)) != len(labels):
        raise ValueError(f"a --policy is repeated: {', '.join(labels)}")
    check_count(args.policy_draws, "--policy-draws")
    check_replay_arguments(args)
    check_output_path(args.out, what="--out", folder=True)
    from bandits.netcdf import write_netcdf
    from bandits.policies import make_policy
    from evaluation.logs import read_log
    from evaluation.logs.figures import plot_evaluation
    from evaluation.logs.off_policy import evaluate_policy, evaluation_dataset, require_propensities
    from evaluation.logs.replay import replay_log

    policies = {}
    for label, (name, options) in zip(labels, specs):
        try:
            policies[label] = make_policy(name, **options)
        except TypeError as err:
            raise ValueError(f"--policy {label}: {err}") from None
    log = read_log(args.log)
    t0 = time.perf_counter()
    require_propensities(log)  # before the replay's work
    replay = replay_log(
        log,
        config=replay_config_from(args, log),
        method=args.efe,
        policies=policies,
        n_policy_draws=args.policy_draws,
        precision=args.precision,
    )
    evaluations = {name: evaluate_policy(log, replay.policy_probs[name], replay.predicted_reward) for name in policies}
    ds = evaluation_dataset(evaluations, log)
    ds.attrs["log"] = str(args.log)
    out = Path(args.out)
    path = write_netcdf(ds, out / "ope.nc")
    figure = plot_evaluation(ds, out / "ope.png")
    print(f"wrote {path} and {figure} ({time.perf_counter() - t0:.1f} s)")
    for line in summary_lines(evaluations, log):
        print(line)
    return 0


def summary_lines(evaluations: dict, log) -> list[str]:
    """A table of each target policy's estimates (hit rate per decision, 95 % interval), truth and warnings."""
    n = next(iter(evaluations.values())).n_decisions
    lines = [
        f"hit rate per decision on the log's {n} decisions (behaviour {log.attrs.get('behaviour', '?')}: "
        f"{float(log['reward'].values.mean()):.3f}), estimate ± se:"
    ]
    width = max(len(p) for p in evaluations)
    shown = ("ips", "snips", "dr", "dm")
    header = f"  {'policy':>{width}}  " + "  ".join(f"{e:>13}" for e in shown) + f"  {'pdis':>13}  {'truth':>6}"
    lines.append(header)
    for name, ev in evaluations.items():
        cells = "  ".join(f"{ev.estimates[e].value:6.3f} ± {ev.estimates[e].se:.3f}" for e in shown)
        pdis = ev.estimates["pdis"]
        truth = "   n/a" if ev.truth is None else f"{ev.truth:6.3f}"
        lines.append(f"  {name:>{width}}  {cells}  {pdis.value:6.3f} ± {pdis.se:.3f}  {truth}")
        if ev.oracle_rate is not None:
            regret = ev.oracle_rate - ev.estimates["dr"].value
            lines.append(f"  {'':>{width}}  realised regret per decision (oracle {ev.oracle_rate:.3f} minus DR): {regret:.3f}")
    for name, ev in evaluations.items():
        for w in ev.warnings:
            lines.append(f"warning: {name}: {w}")
    return lines
