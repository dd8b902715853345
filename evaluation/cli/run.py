"""``aif-cmab run``: one scenario's Monte Carlo experiment to a results netCDF."""

import time
from pathlib import Path

from evaluation.cli.common import (
    approximation_help,
    backend_help,
    backend_option_help,
    mode_help,
    model_help,
    model_option_help,
    named_instance,
    parse_options,
    policy_help,
)
from evaluation.scenarios import packaged_scenario_names


def add_parser(sub) -> None:
    """Add the ``run`` command to the subparsers ``sub``."""
    run = sub.add_parser(
        "run",
        help="run a Monte Carlo experiment and write its results to netCDF",
        description="Run every policy on the same pixel draws (common random numbers) and write one "
        "netCDF file with dims policy, run, step, arm, outcome.",
    )
    run.add_argument(
        "--scenario",
        default="stationary",
        help=f"a scenario name ({', '.join(packaged_scenario_names())}, or one in $AIF_CMAB_SCENARIOS) or a .toml file; it sets "
        "the preference schedule, runs, steps, policies and their hyperparameters, back-end and prior (default: stationary)",
    )
    run.add_argument("--runs", type=int, default=None, help="Monte Carlo runs (default: the scenario's, 100)")
    run.add_argument("--steps", type=int, default=None, help="decision steps (default: the scenario's, 100 stationary, 150 dynamic)")
    run.add_argument("--policies", default=None, help=policy_help() + " (default: the scenario's)")
    run.add_argument(
        "--mode",
        default=None,
        help=mode_help() + "; default: the scenario's",
    )
    run.add_argument(
        "--backend",
        default=None,
        help="inference back-end: " + backend_help() + "; default: the scenario's, laplace",
    )
    run.add_argument(
        "--backend-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=backend_option_help(),
    )
    run.add_argument(
        "--model",
        default=None,
        help=model_help() + "; default: the scenario's; a model without an online update runs with a batch back-end",
    )
    run.add_argument(
        "--model-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=model_option_help(),
    )
    run.add_argument(
        "--efe",
        default=None,
        help=f"EFE approximation of the aif policy (default: the scenario's, laplace): {approximation_help(None)}",
    )
    run.add_argument(
        "--instance",
        default="cuprite",
        help="bandit instance: cuprite (default; the synthetic Cuprite-like scene through the pipeline, built once "
        "and cached in $AIF_CMAB_CACHE or ~/.cache/aif-cmab), gaussian (seeded Gaussian context pools, no scene; "
        "quick), or an instance file written by 'aif-cmab instance build'",
    )
    run.add_argument("--seed", type=int, default=None, help="PRNG seed of the experiment (default: the scenario's, 0)")
    run.add_argument("--out", default="results/results.nc", help="netCDF file to write (default: results/results.nc)")
    run.add_argument(
        "--log",
        default=None,
        metavar="DIR",
        help="also write one decision log per policy into DIR (DIR/<policy>.nc: every site's context, the choice, the "
        "outcome, the preference and the policy's propensities), for 'aif-cmab fit' and 'aif-cmab ope'",
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=handle)


def handle(args) -> int:
    # Every check that needs no JAX comes first, so that a wrong argument answers at once (evaluation.cli.catalog).
    from bandits.files import check_output_path
    from evaluation.cli import catalog
    from evaluation.scenarios import get_scenario, scenario_policy_labels
    from inference.backends import check_backend
    from inference.validation import check_seed  # imports no JAX
    from models.registry import check_model_options

    if args.runs is not None and args.runs <= 0:
        raise ValueError(f"--runs must be positive, got {args.runs}")
    if args.steps is not None and args.steps <= 0:
        raise ValueError(f"--steps must be positive, got {args.steps}")
    if args.backend is not None:
        check_backend(args.backend)
    catalog.check_model_name(args.model)
    check_model_options(parse_options(args.model_option, flag="--model-option"))
    catalog.check_mode(args.mode)
    catalog.check_approximation_name(args.efe)
    if args.seed is not None:
        check_seed(args.seed, "--seed")
    check_output_path(args.out, what="--out")
    if args.log is not None:
        check_output_path(args.log, what="--log", folder=True)
    catalog.check_instance_spec(args.instance)
    if args.policies is not None:
        catalog.check_policy_names(args.policies, extra=scenario_policy_labels(args.scenario))
    scenario = get_scenario(args.scenario)  # a valid scenario is checked against the registries (imports JAX)
    check_backend(args.backend or scenario.backend)
    model_options = parse_options(args.model_option, flag="--model-option")
    backend_options = parse_options(args.backend_option)

    from bandits.policies import parse_policies
    from evaluation.experiment import results_dataset, simulate_scenario
    from evaluation.results import final_regret_table, trouble_lines, write_netcdf
    from models import get_model

    get_model(args.model)  # the model's contract, checked on its first use
    if args.policies is not None:
        parse_policies(args.policies, extra=scenario.policies)  # an empty or repeated list
    t0 = time.perf_counter()
    instance = named_instance(args.instance)
    simulation = simulate_scenario(
        scenario,
        policies=args.policies,
        n_runs=args.runs,
        n_steps=args.steps,
        mode=args.mode,
        seed=args.seed,
        backend=args.backend,
        backend_options=backend_options or None,
        efe=args.efe,
        instance=instance,
        progress=not args.quiet,
        model=args.model,
        model_options=model_options or None,
        precision=args.precision,
    )
    ds = results_dataset(simulation)
    path = write_netcdf(ds, args.out)
    realized, site = final_regret_table(ds, "realized_regret"), final_regret_table(ds, "site_regret")
    print(f"wrote {path} ({time.perf_counter() - t0:.1f} s)")
    print(f"final regret over {ds.sizes['run']} runs, {ds.sizes['step']} steps ({scenario.name}), mean ± sd:")
    width = max(len(str(n)) for n in realized["policy"].values)
    print(f"  {'policy':>{width}}  {'realised (paper)':>17}  {'site (eq. 2)':>15}")
    for name in realized["policy"].values:
        r, s = realized.sel(policy=name), site.sel(policy=name)
        print(f"  {name:>{width}}  {float(r['mean']):8.2f} ± {float(r['sd']):6.2f}  {float(s['mean']):7.2f} ± {float(s['sd']):5.2f}")
    for line in trouble_lines(ds):
        print(f"warning: {line}")
    if args.log is not None:
        from bandits.decision_log import log_file_name
        from evaluation.logs import logs_from_experiment, write_log

        spec, _, config, instance = simulation.experiment
        logs = logs_from_experiment(instance, simulation.draws, simulation.results, simulation.preferences, simulation.targets)
        for name, log in logs.items():
            log.attrs["scenario"] = spec.name
            print(f"wrote {write_log(log, Path(args.log) / log_file_name(name))} (decision log of {name})")
    return 0
